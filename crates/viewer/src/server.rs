//! The HTTP side: the page and its assets, embedded in the binary, and one
//! WebSocket a tab. Every request must carry the access token, and its `Host` (and
//! `Origin`, when there is one) must name this server, so that neither another
//! local user without the URL nor a web page through DNS rebinding can drive it.
use crate::protocol::{ClientMessage, parse_client, tiles_message};
use crate::render_loop::{Command, Shared};
use axum::Router;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use serde::Deserialize;
use std::sync::Arc;
use std::sync::atomic::Ordering;

const PAGE: &str = include_str!("../assets/index.html");
const SCRIPT: &str = include_str!("../assets/viewer.js");
const STYLE: &str = include_str!("../assets/viewer.css");

/// How long a tab's first image may wait to be drawn before the work goes on anyway.
const SHOWN_WAIT: std::time::Duration = std::time::Duration::from_millis(250);

pub(crate) struct App {
    pub shared: Arc<Shared>,
    pub token: String,
    /// The `host:port` requests must name: the address the server listens on, or
    /// `localhost:port` for a loopback one (see `hosts` in `lib.rs`).
    pub hosts: Vec<String>,
    /// The image's size, which `set` messages are checked against.
    pub size: (u32, u32),
}

#[derive(Deserialize)]
pub(crate) struct Access {
    token: Option<String>,
}

impl App {
    /// Refuses requests without the token or from a foreign host or origin.
    fn check(&self, access: &Access, headers: &HeaderMap) -> Result<(), Response> {
        let host = headers.get(header::HOST).and_then(|h| h.to_str().ok()).unwrap_or("");
        if !self.hosts.iter().any(|h| h == host) {
            return Err((StatusCode::FORBIDDEN, "unknown Host").into_response());
        }
        if let Some(origin) = headers.get(header::ORIGIN) {
            let origin = origin.to_str().unwrap_or("");
            let named = |h: &String| origin == format!("http://{h}") || origin == format!("https://{h}");
            if !self.hosts.iter().any(named) {
                return Err((StatusCode::FORBIDDEN, "foreign Origin").into_response());
            }
        }
        if access.token.as_deref() != Some(self.token.as_str()) {
            return Err((StatusCode::FORBIDDEN, "missing or wrong token").into_response());
        }
        Ok(())
    }
}

pub(crate) fn router(app: Arc<App>) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/image.png", get(image_png))
        .route("/image.exr", get(image_exr))
        .route("/state.json", get(state_json))
        .route("/stats.json", get(stats_json))
        .route("/ws", get(socket))
        .with_state(app)
}

async fn page(State(app): State<Arc<App>>, Query(access): Query<Access>, headers: HeaderMap) -> Response {
    // One response holds the page, its style and its script: the socket opens, and
    // the first image comes, without waiting for more requests. The links name the
    // token the page was opened with.
    let page = PAGE.replace("{{style}}", STYLE).replace("{{script}}", SCRIPT).replace("{{token}}", &app.token);
    asset(&app, &access, &headers, "text/html; charset=utf-8", page)
}

fn asset(app: &App, access: &Access, headers: &HeaderMap, kind: &'static str, body: impl Into<String>) -> Response {
    match app.check(access, headers) {
        Ok(()) => ([(header::CONTENT_TYPE, kind), (header::CACHE_CONTROL, "no-store")], body.into()).into_response(),
        Err(refused) => refused,
    }
}

/// The image as it stands, as a PNG to save.
async fn image_png(State(app): State<Arc<App>>, Query(access): Query<Access>, headers: HeaderMap) -> Response {
    if let Err(refused) = app.check(&access, &headers) {
        return refused;
    }
    let image = {
        let p = app.shared.published.lock().expect("the render thread never panics holding it");
        crescendo_film::Rgb8Image { width: p.width, height: p.height, bytes: p.rgb.clone() }
    };
    match crescendo_film::png_bytes(&image) {
        Ok(png) => (
            [
                (header::CONTENT_TYPE, "image/png"),
                (header::CONTENT_DISPOSITION, "attachment; filename=\"crescendo.png\""),
            ],
            png,
        )
            .into_response(),
        Err(e) => (StatusCode::INTERNAL_SERVER_ERROR, e.to_string()).into_response(),
    }
}

/// The image as it stands in linear float, as an EXR to save: the render thread
/// makes it between two batches.
async fn image_exr(State(app): State<Arc<App>>, Query(access): Query<Access>, headers: HeaderMap) -> Response {
    if let Err(refused) = app.check(&access, &headers) {
        return refused;
    }
    let (reply, answer) = std::sync::mpsc::channel();
    app.shared.send(Command::Exr(reply));
    let made = tokio::task::spawn_blocking(move || answer.recv_timeout(std::time::Duration::from_secs(60))).await;
    match made {
        Ok(Ok(Ok(exr))) => (
            [
                (header::CONTENT_TYPE, "image/x-exr"),
                (header::CONTENT_DISPOSITION, "attachment; filename=\"crescendo.exr\""),
            ],
            exr,
        )
            .into_response(),
        Ok(Ok(Err(e))) => (StatusCode::INTERNAL_SERVER_ERROR, e).into_response(),
        _ => (StatusCode::SERVICE_UNAVAILABLE, "the render thread did not answer").into_response(),
    }
}

/// The session's state (the page's panel), as JSON to save.
async fn state_json(State(app): State<Arc<App>>, Query(access): Query<Access>, headers: HeaderMap) -> Response {
    saved_json(&app, &access, &headers, "crescendo-state.json", |p| p.state.clone())
}

/// `stats.json` of the session's finished steps, as `render --steps` writes it.
async fn stats_json(State(app): State<Arc<App>>, Query(access): Query<Access>, headers: HeaderMap) -> Response {
    saved_json(&app, &access, &headers, "stats.json", |p| p.stats.clone())
}

fn saved_json(
    app: &App,
    access: &Access,
    headers: &HeaderMap,
    name: &str,
    json: impl Fn(&crate::frames::Published) -> String,
) -> Response {
    if let Err(refused) = app.check(access, headers) {
        return refused;
    }
    let body = json(&app.shared.published.lock().expect("the render thread never panics holding it"));
    let disposition = format!("attachment; filename=\"{name}\"");
    ([(header::CONTENT_TYPE, "application/json".to_string()), (header::CONTENT_DISPOSITION, disposition)], body)
        .into_response()
}

/// A `set` message whose parameters mean nothing on this image (a cell larger
/// than it needs, a region outside it) is refused like a malformed one.
fn checked(message: Result<ClientMessage, String>, size: (u32, u32)) -> Result<ClientMessage, String> {
    match message? {
        ClientMessage::Set(change) => {
            crescendo_session::check_for_image(&change, size).map_err(|e| e.to_string())?;
            Ok(ClientMessage::Set(change))
        }
        m => Ok(m),
    }
}

/// The close frame for a connection's error: the WebSocket code for its kind and
/// what happened, cut to the 123 bytes a close reason may hold.
fn close_frame(e: &axum::Error) -> axum::extract::ws::CloseFrame {
    let text = std::error::Error::source(e).map_or_else(|| e.to_string(), |s| s.to_string());
    let code = if text.contains("too long") || text.contains("too big") || text.contains("Space limit") {
        1009
    } else if text.contains("UTF-8") || text.contains("utf-8") || text.contains("Utf8") {
        1007
    } else {
        1002
    };
    let mut reason = text;
    while reason.len() > 123 {
        reason.pop();
    }
    axum::extract::ws::CloseFrame { code, reason: reason.into() }
}

async fn socket(
    State(app): State<Arc<App>>,
    Query(access): Query<Access>,
    headers: HeaderMap,
    upgrade: WebSocketUpgrade,
) -> Response {
    if let Err(refused) = app.check(&access, &headers) {
        return refused;
    }
    upgrade.max_message_size(crate::protocol::MAX_CLIENT_MESSAGE * 2).on_upgrade(move |ws| connection(ws, app))
}

/// One tab: its messages go to the render thread; each new frame sends it what
/// changed since the last frame it got (frames it was too slow for are merged).
async fn connection(mut ws: WebSocket, app: Arc<App>) {
    let shared = &app.shared;
    let mut frames = shared.frames.subscribe();
    let mut sent = 0;
    // The tab counts (and the work goes on for it) once it has drawn its first
    // image, or SHOWN_WAIT after it was sent: on a machine with few cores the
    // tracer would otherwise delay the browser drawing it.
    let mut counted = false;
    let mut first_sent: Option<tokio::time::Instant> = None;
    let count = |counted: &mut bool| {
        if !*counted {
            *counted = true;
            shared.clients.fetch_add(1, Ordering::AcqRel);
            shared.send(Command::Wake);
        }
    };
    'tab: loop {
        let (tiles, state) = {
            let p = shared.published.lock().expect("the render thread never panics holding it");
            let rects = p.changed_since(sent);
            let tiles = (!rects.is_empty()).then(|| tiles_message(&p.rgb, p.width, &rects));
            sent = p.seq;
            (tiles, p.state.clone())
        };
        if let Some(tiles) = tiles
            && ws.send(Message::Binary(tiles.into())).await.is_err()
        {
            break;
        }
        if ws.send(Message::Text(state.into())).await.is_err() {
            break;
        }
        if sent > 0 && first_sent.is_none() {
            first_sent = Some(tokio::time::Instant::now());
        }
        loop {
            let shown_wait = async {
                match first_sent.filter(|_| !counted) {
                    Some(at) => tokio::time::sleep_until(at + SHOWN_WAIT).await,
                    None => std::future::pending().await,
                }
            };
            tokio::select! {
                () = shown_wait => count(&mut counted),
                frame = frames.changed() => {
                    if frame.is_err() { break 'tab; }
                    break;
                }
                message = ws.recv() => match message {
                    Some(Ok(Message::Text(text))) => match checked(parse_client(&text), app.size) {
                        Ok(ClientMessage::Shown) => count(&mut counted),
                        Ok(m) => shared.send(Command::Message(m)),
                        Err(e) => {
                            let reply = serde_json::json!({ "type": "error", "message": e }).to_string();
                            if ws.send(Message::Text(reply.into())).await.is_err() { break 'tab; }
                        }
                    },
                    Some(Ok(Message::Binary(_))) => {
                        let reply = r#"{"type":"error","message":"the page sends text messages only"}"#;
                        if ws.send(Message::Text(reply.into())).await.is_err() { break 'tab; }
                    }
                    Some(Ok(_)) => {}
                    Some(Err(e)) => {
                        // A frame too large, text that is not UTF-8, an unmasked
                        // frame: the page is told why before the socket closes.
                        let _ = ws.send(Message::Close(Some(close_frame(&e)))).await;
                        break 'tab;
                    }
                    None => break 'tab,
                },
            }
        }
    }
    if counted {
        shared.clients.fetch_sub(1, Ordering::AcqRel);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_messages_are_checked_against_the_image() {
        let set = |params: &str| checked(parse_client(&format!(r#"{{"type":"set","params":"{params}"}}"#)), (128, 128));
        assert!(set("cell=128").is_ok());
        assert_eq!(set("cell=4096").unwrap_err(), "cell=4096: larger than a 128x128 image needs (at most cell=128)");
        assert!(set("region=0,0,128,128").is_ok());
        assert_eq!(set("region=100,100,200,200").unwrap_err(), "region=100,100,200,200: outside the 128x128 image");
    }
}
