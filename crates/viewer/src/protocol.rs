//! The messages between the page and the server (`docs/viewer-protocol.md`).
//!
//! The page sends JSON text messages; the server answers with JSON text messages
//! (the session's state, errors) and binary messages (tiles of the image).
use crate::overlay::Overlay;
use crescendo_session::{ParamChange, PixelRect, parse_steps};
use serde::Deserialize;

/// The longest message the page may send, in bytes.
pub const MAX_CLIENT_MESSAGE: usize = 4096;

/// What the page asks for.
#[derive(Clone, Debug, PartialEq)]
pub enum ClientMessage {
    /// Change parameters, in the `--steps` syntax of one step (`depth=3 tolerance=0.02`).
    Set(ParamChange),
    /// Refine by priority (`auto`) or with fixed steps.
    Auto(bool),
    /// Look from somewhere else: the session starts again, the parameters kept.
    Camera(View),
    /// Show the image, or the points or cells over it, or its difference from the final image.
    Overlay(Overlay),
    /// Render the final image (the conventional render at the depth in force) between
    /// the session's slices, for the difference overlay and the quality chart.
    Final,
    /// The page has drawn its first image: the work may take the cores again.
    Shown,
}

/// Where the camera is: the scene's `from`, `at`, `up` and vertical field of view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub from: [f32; 3],
    pub at: [f32; 3],
    pub up: [f32; 3],
    pub fov: f32,
}

#[derive(Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
enum Wire {
    Set { params: String },
    Auto { on: bool },
    Camera { from: [f32; 3], at: [f32; 3], up: [f32; 3], fov: f32 },
    Overlay { show: Overlay },
    Final {},
    Shown {},
}

/// Reads one message from the page; the error says what is wrong with it.
pub fn parse_client(text: &str) -> Result<ClientMessage, String> {
    if text.len() > MAX_CLIENT_MESSAGE {
        return Err(format!("message of {} bytes, the most is {MAX_CLIENT_MESSAGE}", text.len()));
    }
    match serde_json::from_str::<Wire>(text).map_err(|e| format!("bad message: {e}"))? {
        Wire::Set { params } => {
            let mut changes = parse_steps(&params).map_err(|e| e.to_string())?;
            if changes.len() != 1 {
                return Err(format!("expected the parameters of one step, found {}", changes.len()));
            }
            let change = changes.pop().expect("one");
            if change.auto {
                return Err("`auto` is a mode: send {\"type\":\"auto\",\"on\":true}".into());
            }
            Ok(ClientMessage::Set(change))
        }
        Wire::Auto { on } => Ok(ClientMessage::Auto(on)),
        Wire::Overlay { show } => Ok(ClientMessage::Overlay(show)),
        Wire::Final {} => Ok(ClientMessage::Final),
        Wire::Shown {} => Ok(ClientMessage::Shown),
        Wire::Camera { from, at, up, fov } => {
            // A camera at 3e38 looking at -3e38 has an infinite view direction:
            // its rays are NaN, and the session it starts took 750 MB and 3 s.
            let reach = crescendo_scene::MAX_REACH as f32;
            if !from.iter().chain(&at).all(|v| v.abs() <= reach) || !up.iter().all(|v| v.is_finite()) {
                return Err(format!("a camera's `from` and `at` must lie within {reach:e} of the origin"));
            }
            if !(fov > 0.0 && fov < 180.0) {
                return Err(format!("expected a field of view between 0 and 180 degrees, found {fov}"));
            }
            let camera =
                crescendo_scene::Camera { from: from.into(), at: at.into(), up: up.into(), ..Default::default() };
            if !camera.has_view() {
                return Err("expected `at` away from `from`, and `up` not along the view".into());
            }
            Ok(ClientMessage::Camera(View { from, at, up, fov }))
        }
    }
}

/// A frame's binary message: its tiles. A 16-byte header (kind 1, the image's
/// width and height, the number of tiles: four little-endian `u32`), then each
/// tile: its `x0, y0, width, height` (four `u32`) and its pixels as RGBA bytes
/// (alpha 255), row by row: what a canvas takes as it is. One message a frame,
/// however many tiles: a browser pays for each message.
pub fn tiles_message(image: &[u8], width: u32, rects: &[PixelRect]) -> Vec<u8> {
    let height = (image.len() / 3 / width.max(1) as usize) as u32;
    let pixels: u32 = rects.iter().map(|r| (r.x1 - r.x0) * (r.y1 - r.y0)).sum();
    let mut out = Vec::with_capacity(16 + 16 * rects.len() + pixels as usize * 4);
    for v in [1, width, height, rects.len() as u32] {
        out.extend_from_slice(&u32::to_le_bytes(v));
    }
    for rect in rects {
        let (w, h) = (rect.x1 - rect.x0, rect.y1 - rect.y0);
        for v in [rect.x0, rect.y0, w, h] {
            out.extend_from_slice(&u32::to_le_bytes(v));
        }
        for y in rect.y0..rect.y1 {
            let row = (y as usize * width as usize + rect.x0 as usize) * 3;
            for rgb in image[row..row + w as usize * 3].chunks_exact(3) {
                out.extend_from_slice(&[rgb[0], rgb[1], rgb[2], 255]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_sets_parameters_and_the_mode() {
        match parse_client(r#"{"type":"set","params":"depth=3 tolerance=0.02"}"#).unwrap() {
            ClientMessage::Set(c) => {
                assert_eq!(c.depth, Some(3));
                assert_eq!(c.tolerance, Some(0.02));
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(parse_client(r#"{"type":"auto","on":false}"#).unwrap(), ClientMessage::Auto(false));
        assert_eq!(
            parse_client(r#"{"type":"overlay","show":"cells"}"#).unwrap(),
            ClientMessage::Overlay(Overlay::Cells)
        );
        assert_eq!(
            parse_client(r#"{"type":"overlay","show":"difference"}"#).unwrap(),
            ClientMessage::Overlay(Overlay::Difference)
        );
        assert_eq!(parse_client(r#"{"type":"final"}"#).unwrap(), ClientMessage::Final);
        assert_eq!(parse_client(r#"{"type":"shown"}"#).unwrap(), ClientMessage::Shown);
        let camera = r#"{"type":"camera","from":[0,1,5],"at":[0,0,0],"up":[0,1,0],"fov":40}"#;
        assert_eq!(
            parse_client(camera).unwrap(),
            ClientMessage::Camera(View { from: [0.0, 1.0, 5.0], at: [0.0; 3], up: [0.0, 1.0, 0.0], fov: 40.0 })
        );
    }

    #[test]
    fn malformed_messages_say_why() {
        let cases = [
            ("{", "bad message"),
            (r#"{"type":"fly"}"#, "bad message"),
            (r#"{"type":"set","params":"depth=99"}"#, "depth"),
            (r#"{"type":"set","params":"depth=2; depth=3"}"#, "one step"),
            (r#"{"type":"set","params":"auto"}"#, "a mode"),
            (r#"{"type":"auto","on":true,"extra":1}"#, "bad message"),
            (r#"{"type":"overlay","show":"rays"}"#, "bad message"),
            (r#"{"type":"final","depth":3}"#, "bad message"),
            (r#"{"type":"camera","from":[0,0,0],"at":[0,0,0],"up":[0,1,0],"fov":40}"#, "away from"),
            (r#"{"type":"camera","from":[0,0,5],"at":[0,0,0],"up":[0,0,1],"fov":40}"#, "not along"),
            (r#"{"type":"camera","from":[0,0,5],"at":[0,0,0],"up":[0,1,0],"fov":180}"#, "field of view"),
            (r#"{"type":"camera","from":[0,0,5],"at":[0,0],"up":[0,1,0],"fov":40}"#, "bad message"),
            (r#"{"type":"camera","from":[3e38,0,0],"at":[-3e38,0,0],"up":[0,1,0],"fov":40}"#, "within 1e18"),
        ];
        for (text, expected) in cases {
            let e = parse_client(text).unwrap_err();
            assert!(e.contains(expected), "{text}: {e}");
        }
        let long = format!(r#"{{"type":"set","params":"{}"}}"#, " ".repeat(MAX_CLIENT_MESSAGE));
        assert!(parse_client(&long).unwrap_err().contains("the most is"));
    }

    #[test]
    fn a_frame_carries_its_tiles_rectangles_and_rows() {
        // A 4 x 3 image whose pixel (x, y) is (x, y, 7).
        let image: Vec<u8> = (0..3).flat_map(|y| (0..4).flat_map(move |x| [x, y, 7])).collect();
        let rects = [PixelRect { x0: 1, y0: 1, x1: 3, y1: 3 }, PixelRect { x0: 3, y0: 0, x1: 4, y1: 1 }];
        let m = tiles_message(&image, 4, &rects);
        let word = |k: usize| u32::from_le_bytes(m[4 * k..4 * k + 4].try_into().unwrap());
        assert_eq!((0..8).map(word).collect::<Vec<_>>(), vec![1, 4, 3, 2, 1, 1, 2, 2]);
        assert_eq!(&m[32..48], &[1, 1, 7, 255, 2, 1, 7, 255, 1, 2, 7, 255, 2, 2, 7, 255]);
        let second = 48;
        assert_eq!((12..16).map(word).collect::<Vec<_>>(), vec![3, 0, 1, 1]);
        assert_eq!(&m[second + 16..], &[3, 0, 7, 255]);
        assert_eq!(tiles_message(&image, 4, &[]).len(), 16, "a frame of no tiles is its header");
    }
}
