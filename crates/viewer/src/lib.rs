//! The live viewer: `crescendo view` serves a page on which a person watches the
//! session's image grow and steers it (depth, cells, tolerance, inclusion,
//! reconstruction, reuse, a region, `auto` or fixed steps), over the session's
//! incremental API.
//!
//! Three parts: the render thread (`render_loop.rs`) owns the session and runs it a
//! slice of a frame at a time, taking the page's messages between slices; the
//! server (`server.rs`, axum on one tokio thread, so that the tracer keeps the
//! cores) sends each tab the tiles that changed; the protocol (`protocol.rs`,
//! `docs/viewer-protocol.md`) is what passes between them and the page
//! (`assets/`, embedded in the binary).
#![warn(missing_docs)]

mod error;
mod farm;
mod frames;
mod overlay;
mod protocol;
mod quality;
mod render_loop;
mod server;

/// How the server reads the page's messages, for the fuzz target that feeds it.
pub use protocol::parse_client;

pub use error::ViewerError;

use crescendo_film::Encoding;
use crescendo_scene::Scene;
use render_loop::{Shared, render_loop};
use server::App;
use std::hash::{BuildHasher, Hasher};
use std::net::{IpAddr, SocketAddr, TcpListener};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc;
use std::time::Duration;

/// Reads the scene file again, as the command read it first.
pub type Load = Box<dyn Fn(&Path) -> Result<Scene, String> + Send + Sync>;

/// What `crescendo view` serves.
pub struct Options {
    /// The scene to render.
    pub scene: Scene,
    /// The scene's file, watched: saving it reloads the scene with `load`.
    pub watch: Option<(PathBuf, Load)>,
    /// tev, to stream the image to as well.
    pub display: Option<crescendo_tev::DisplayServer>,
    /// The scene's name, as the page shows it.
    pub name: String,
    /// The image's width and height.
    pub size: (u32, u32),
    /// The encoding of the 8-bit images the page shows.
    pub encoding: Encoding,
    /// The most bytes a session may hold ([`crescendo_session::Session::set_memory_limit`]).
    pub memory_limit: Option<u64>,
    /// How long the scene took to read, for the page's `stats.json`.
    pub parse_ms: f64,
    /// The address to listen on.
    pub bind: IpAddr,
    /// 0 picks a free port.
    pub port: u16,
    /// Host names a proxy's requests may name besides the server's own.
    pub allow_hosts: Vec<String>,
}

/// Serves the viewer until the process ends; prints its URL (with the access
/// token) on standard output first.
pub fn serve(options: Options) -> Result<(), ViewerError> {
    let Options { scene, watch, display, name, size, encoding, memory_limit, parse_ms, bind, port, allow_hosts } =
        options;
    let (server, shared, received) = Server::open(bind, port, size, &allow_hosts)?;
    let picture = render_loop::Picture { size, encoding, memory_limit, parse_ms };
    std::thread::scope(|scope| {
        let shared = &*shared;
        let name = name.as_str();
        scope.spawn(move || render_loop(scene, name, picture, display, shared, received));
        let watcher = match &watch {
            Some((path, load)) => Some(watch_scene(scope, path, load, shared)?),
            None => None,
        };
        server.run(shared, watcher)
    })
}

/// What `crescendo view --farm` serves: frame `frame` of the tile plan in `dir`,
/// as its tiles land.
pub struct FarmOptions {
    /// The plan's folder.
    pub dir: PathBuf,
    /// The frame shown.
    pub frame: usize,
    /// The address to listen on.
    pub bind: IpAddr,
    /// The port; 0 picks a free one.
    pub port: u16,
    /// Host names a proxy's requests may name besides the server's own.
    pub allow_hosts: Vec<String>,
}

/// Serves a farm's frame until the process ends, merged again each time a
/// tile file in the plan's folder changes; prints the URL first.
pub fn serve_farm(options: FarmOptions) -> Result<(), ViewerError> {
    let FarmOptions { dir, frame, bind, port, allow_hosts } = options;
    let plan = crescendo_farm::Plan::read(&dir).map_err(ViewerError::Farm)?;
    if frame >= plan.frames.len() {
        return Err(ViewerError::NoFrame { frame, frames: plan.frames.len() });
    }
    let scene = plan.scene_path(&dir, frame);
    // A scene outside the plan's folder is whatever its path reaches: quoted not at all.
    let inside = plan.scene_inside(frame);
    let quoted = |e: crescendo_scene::SceneError| if inside { e } else { crescendo_scene::without_excerpt(e) };
    let camera = crescendo_scene::load(&scene).map_err(|e| ViewerError::Scene(quoted(e)))?.camera;
    let name = format!("{} (frame {frame} of the plan in {})", scene.display(), dir.display());
    let (server, shared, received) = Server::open(bind, port, plan.frame, &allow_hosts)?;
    let commands = shared.commands.lock().expect("no sender panicked").clone();
    let watcher = watch_folder(&dir.join("tiles"), move |p| {
        if p.extension().is_some_and(|e| e == "exr") {
            let _ = commands.send(render_loop::Command::Tiles);
        }
    })?;
    std::thread::scope(|scope| {
        let shared = &*shared;
        let farm = farm::FarmFrame { dir: &dir, plan: &plan, frame, name: &name, camera };
        scope.spawn(move || farm::farm_loop(farm, shared, received));
        server.run(shared, Some(watcher))
    })
}

/// The HTTP server, bound and ready, before the thread that publishes images starts.
struct Server {
    listener: TcpListener,
    app: Arc<App>,
    runtime: tokio::runtime::Runtime,
}

impl Server {
    /// Binds the port and prints the URL (with a new access token); hands back
    /// what the publishing thread shares with the connections, and its commands.
    fn open(
        bind: IpAddr,
        port: u16,
        (width, height): (u32, u32),
        allow_hosts: &[String],
    ) -> Result<(Server, Arc<Shared>, mpsc::Receiver<render_loop::Command>), ViewerError> {
        let addr = SocketAddr::new(bind, port);
        let listen = |error| ViewerError::Listen { addr, error };
        let listener = TcpListener::bind(addr).map_err(listen)?;
        let addr = listener.local_addr().map_err(listen)?;
        listener.set_nonblocking(true).map_err(listen)?;
        let hosts = hosts(addr, &machine_names(), allow_hosts);
        let token = new_token();
        println!("crescendo view: http://{addr}/?token={token}");
        let (commands, received) = mpsc::channel();
        let shared = Arc::new(Shared::new(width, height, commands));
        let app = Arc::new(App { shared: shared.clone(), token, hosts, size: (width, height) });
        let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().map_err(ViewerError::Serve)?;
        Ok((Server { listener, app, runtime }, shared, received))
    }

    /// Serves until the process ends; then stops the watcher and the publishing thread.
    fn run(self, shared: &Shared, watcher: Option<notify::RecommendedWatcher>) -> Result<(), ViewerError> {
        let Server { listener, app, runtime } = self;
        let served = runtime.block_on(async move {
            let listener = tokio::net::TcpListener::from_std(listener).map_err(ViewerError::Serve)?;
            axum::serve(listener, server::router(app)).await.map_err(ViewerError::Serve)
        });
        drop(watcher);
        shared.send(render_loop::Command::Quit);
        served
    }
}

/// The `Host` values requests may carry: the address listened on; on a
/// loopback address `localhost` too; on a wildcard (`0.0.0.0`, `::`), which
/// takes connections to any of the machine's addresses, the loopback ones,
/// `localhost` and `machine` (its names and addresses); and each of `allowed`
/// alone (a proxy on its default port) or with the port. Each with `:port`.
fn hosts(addr: SocketAddr, machine: &[String], allowed: &[String]) -> Vec<String> {
    let port = addr.port();
    let with_port = |host: &str| match host.parse::<std::net::Ipv6Addr>() {
        Ok(v6) => format!("[{v6}]:{port}"),
        Err(_) => format!("{host}:{port}"),
    };
    let mut hosts = vec![addr.to_string()];
    let ip = addr.ip();
    if ip.is_loopback() || ip.is_unspecified() {
        hosts.push(with_port("localhost"));
    }
    if ip.is_unspecified() {
        hosts.extend(["127.0.0.1", "::1"].map(with_port));
        hosts.extend(machine.iter().map(|m| with_port(m)));
    }
    for name in allowed {
        hosts.push(name.clone());
        if !name.contains(':') || name.starts_with('[') && name.ends_with(']') {
            hosts.push(format!("{name}:{port}"));
        }
    }
    hosts.sort();
    hosts.dedup();
    hosts
}

/// This machine's host name and the addresses of its interfaces, as a `Host`
/// header names them.
#[cfg(unix)]
fn machine_names() -> Vec<String> {
    let mut names = Vec::new();
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is writable for its length; the name is NUL-terminated
    // within it when the call succeeds.
    if unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } == 0
        && let Ok(name) = std::ffi::CStr::from_bytes_until_nul(&buf)
        && let Ok(name) = name.to_str()
        && !name.is_empty()
    {
        names.push(name.to_owned());
    }
    let mut list: *mut libc::ifaddrs = std::ptr::null_mut();
    // SAFETY: getifaddrs fills `list` with a linked list that freeifaddrs frees;
    // each entry's address, when not null, points to a sockaddr of its family.
    unsafe {
        if libc::getifaddrs(&mut list) == 0 {
            let mut entry = list;
            while !entry.is_null() {
                let address = (*entry).ifa_addr;
                if !address.is_null() {
                    match (*address).sa_family as i32 {
                        libc::AF_INET => {
                            let v4 = &*(address as *const libc::sockaddr_in);
                            names.push(std::net::Ipv4Addr::from(u32::from_be(v4.sin_addr.s_addr)).to_string());
                        }
                        libc::AF_INET6 => {
                            let v6 = &*(address as *const libc::sockaddr_in6);
                            names.push(std::net::Ipv6Addr::from(v6.sin6_addr.s6_addr).to_string());
                        }
                        _ => {}
                    }
                }
                entry = (*entry).ifa_next;
            }
            libc::freeifaddrs(list);
        }
    }
    names
}

#[cfg(not(unix))]
fn machine_names() -> Vec<String> {
    Vec::new()
}

/// How long the scene file must stay unchanged before it is read: an editor's
/// save is often several writes, or a write and a rename.
const QUIET: Duration = Duration::from_millis(100);

/// Watches the scene file's folder (editors often replace the file rather than
/// write it) and sends the render thread the scene read again once writes to the
/// file have stopped for [`QUIET`]. The watch ends when the watcher is dropped.
fn watch_scene<'scope>(
    scope: &'scope std::thread::Scope<'scope, '_>,
    path: &'scope Path,
    load: &'scope Load,
    shared: &'scope Shared,
) -> Result<notify::RecommendedWatcher, ViewerError> {
    let file = path.file_name().map(|f| f.to_os_string());
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let (events, changed) = mpsc::channel();
    let watcher = watch_folder(&folder, move |p| {
        if p.file_name().map(|f| f.to_os_string()) == file {
            let _ = events.send(());
        }
    })?;
    scope.spawn(move || {
        while changed.recv().is_ok() {
            while changed.recv_timeout(QUIET).is_ok() {}
            shared.send(render_loop::Command::Scene(load(path)));
        }
    });
    Ok(watcher)
}

/// Watches `folder` (not its subfolders) and calls `changed` with each path
/// in it that is written, made or removed, until the watcher is dropped.
fn watch_folder(
    folder: &Path,
    changed: impl Fn(&Path) + Send + 'static,
) -> Result<notify::RecommendedWatcher, ViewerError> {
    use notify::Watcher;
    let mut watcher = notify::recommended_watcher(move |event: notify::Result<notify::Event>| {
        if let Ok(event) = event
            && !event.kind.is_access()
        {
            event.paths.iter().for_each(|p| changed(p));
        }
    })
    .map_err(|error| ViewerError::Watch { folder: folder.to_path_buf(), error })?;
    watcher
        .watch(folder, notify::RecursiveMode::NonRecursive)
        .map_err(|error| ViewerError::Watch { folder: folder.to_path_buf(), error })?;
    Ok(watcher)
}

/// 128 bits from the operating system's randomness (the keys std draws for each
/// new hasher), as 32 hex digits.
fn new_token() -> String {
    let word = || std::collections::hash_map::RandomState::new().build_hasher().finish();
    format!("{:016x}{:016x}", word(), word())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wildcard_takes_the_machines_names_and_the_allowed_ones_only() {
        let machine = ["node7".to_string(), "10.1.2.3".to_string(), "fe80::1".to_string()];
        let allowed = ["viewer.example".to_string()];
        let wild = hosts("0.0.0.0:7878".parse().unwrap(), &machine, &allowed);
        for host in [
            "0.0.0.0:7878",
            "127.0.0.1:7878",
            "localhost:7878",
            "[::1]:7878",
            "node7:7878",
            "10.1.2.3:7878",
            "[fe80::1]:7878",
            "viewer.example",
            "viewer.example:7878",
        ] {
            assert!(wild.iter().any(|h| h == host), "{host} refused: {wild:?}");
        }
        assert!(!wild.iter().any(|h| h == "evil.example:7878" || h == "node7:80"));
        // Loopback: the address and localhost; another address: itself alone.
        assert_eq!(hosts("127.0.0.1:80".parse().unwrap(), &machine, &[]), ["127.0.0.1:80", "localhost:80"]);
        assert_eq!(hosts("10.1.2.3:80".parse().unwrap(), &machine, &[]), ["10.1.2.3:80"]);
        assert!(machine_names().iter().any(|n| n == "127.0.0.1"), "{:?}", machine_names());
    }
}
