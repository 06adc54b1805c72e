//! Reading the scene a command names, or the built-in one.
use crate::args::SceneArgs;
use crescendo_film::MAX_PIXELS;
use crescendo_scene::Scene;
use crescendo_session::{ParamChange, Session};
use std::path::Path;
use std::time::{Duration, Instant};

/// The scene the binary ships, so `crescendo render` works with no files.
const BUILT_IN: &str = include_str!("../../../scenes/showcase.toml");
const BUILT_IN_NAME: &str = "<built-in showcase.toml>";

pub struct Loaded {
    pub scene: Scene,
    pub name: String,
    pub parse_time: Duration,
}

pub fn load_scene(args: &SceneArgs) -> Result<Loaded, String> {
    load_scene_quoting(args, true)
}

/// [`load_scene`], with errors that quote nothing of the file unless `quote`:
/// for a path that someone else wrote, which may reach a file this user's
/// errors should not show.
pub fn load_scene_quoting(args: &SceneArgs, quote: bool) -> Result<Loaded, String> {
    let start = Instant::now();
    let quoted = |e: crescendo_scene::SceneError| if quote { e } else { crescendo_scene::without_excerpt(e) };
    let (mut scene, name) = match &args.scene {
        Some(path) => (crescendo_scene::load(path).map_err(|e| quoted(e).to_string())?, path.display().to_string()),
        None => (
            crescendo_scene::native::parse(BUILT_IN, Path::new(BUILT_IN_NAME)).map_err(|e| e.to_string())?,
            BUILT_IN_NAME.to_string(),
        ),
    };
    if args.two_sided {
        scene.make_two_sided();
    }
    if scene.skipped > 0 {
        eprintln!("crescendo: warning: {name}: skipped {} degenerate primitive(s)", scene.skipped);
    }
    for warning in &scene.warnings {
        eprintln!("crescendo: warning: {name}: {warning}");
    }
    Ok(Loaded { scene, name, parse_time: start.elapsed() })
}

/// The image size a command renders at: `--size`, or the scene's; refused when it
/// has more than [`MAX_PIXELS`] pixels, saying where the size came from.
pub fn image_size(size: Option<(u32, u32)>, loaded: &Loaded) -> Result<(u32, u32), String> {
    let (w, h) = size.unwrap_or((loaded.scene.camera.width, loaded.scene.camera.height));
    let pixels = w as u64 * h as u64;
    if pixels > MAX_PIXELS {
        let from = if size.is_some() { "--size".to_string() } else { format!("{}'s resolution", loaded.name) };
        return Err(format!(
            "{from}: {w}x{h} is {pixels} pixels, more than the {MAX_PIXELS} (16384x16384) crescendo renders; \
             give a smaller --size"
        ));
    }
    Ok((w, h))
}

/// The most memory a render may take, and where that figure comes from:
/// `--max-memory`, or three quarters of the machine's memory (none where the
/// machine does not say).
pub fn memory_limit(max_memory: Option<u64>) -> Option<(u64, String)> {
    if let Some(m) = max_memory {
        return Some((m, "--max-memory".into()));
    }
    let total = machine_memory()?;
    Some((total / 4 * 3, format!("three quarters of this machine's {}", bytes(total))))
}

#[cfg(unix)]
fn machine_memory() -> Option<u64> {
    // SAFETY: sysconf reads a value; it has no preconditions.
    let (pages, page) = unsafe { (libc::sysconf(libc::_SC_PHYS_PAGES), libc::sysconf(libc::_SC_PAGESIZE)) };
    (pages > 0 && page > 0).then(|| pages as u64 * page as u64)
}

#[cfg(not(unix))]
fn machine_memory() -> Option<u64> {
    None
}

/// Refuses a `width x height` render that needs more than `limit`, before it
/// starts, saying which size of the same shape would fit. `need` is the bytes a
/// render of a size takes.
pub fn check_memory(
    (width, height): (u32, u32),
    limit: Option<(u64, String)>,
    need: impl Fn(u32, u32) -> u64,
) -> Result<(), String> {
    let scaled = |s: f64| ((width as f64 * s) as u32, (height as f64 * s) as u32);
    let Some((most, from)) = limit.filter(|(most, _)| need(width, height) > *most) else { return Ok(()) };
    // The largest scale that fits (what a render needs grows with its size).
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..40 {
        let mid = (lo + hi) / 2.0;
        let (w, h) = scaled(mid);
        if need(w, h) <= most { lo = mid } else { hi = mid }
    }
    let (w, h) = scaled(lo);
    let needed = need(width, height);
    let fits = match w > 0 && h > 0 {
        true => format!("{w}x{h} would fit (--size), or give --max-memory"),
        false => format!("no image of its shape fits: give --max-memory of at least {}", bytes(need(1, 1).max(1))),
    };
    Err(format!(
        "a {width}x{height} render needs about {}, more than the {} allowed ({from}); {fits}",
        bytes(needed),
        bytes(most)
    ))
}

/// A session's memory, for `render --steps` and `view`: refuses before it starts
/// one of `size` running `changes` whose points and images would not fit the
/// limit, and returns what the limit leaves the session beside its images (the
/// float and 8-bit images of a step), with where the limit comes from: the
/// bound its width refinement keeps to.
pub fn session_memory(
    size: (u32, u32),
    changes: &[ParamChange],
    max_memory: Option<u64>,
) -> Result<Option<(u64, String)>, String> {
    for (k, change) in changes.iter().enumerate() {
        crescendo_session::check_for_image(change, size).map_err(|e| format!("--steps: step {}: {e}", k + 1))?;
    }
    let images = |w: u32, h: u32| w as u64 * h as u64 * (12 + 3 * 2);
    let limit = memory_limit(max_memory);
    check_memory(size, limit.clone(), |w, h| Session::memory_at_start(w, h, changes) + images(w, h))?;
    Ok(limit.map(|(most, from)| (most.saturating_sub(images(size.0, size.1)), from)))
}

/// Bytes as people read them.
fn bytes(n: u64) -> String {
    match n {
        n if n >= 1 << 30 => format!("{:.1} GiB", n as f64 / (1u64 << 30) as f64),
        n if n >= 1 << 20 => format!("{:.1} MiB", n as f64 / (1u64 << 20) as f64),
        n => format!("{:.1} KiB", n as f64 / (1u64 << 10) as f64),
    }
}

/// `--display-server ADDRESS`: tev, connected before any work so that a wrong
/// address costs nothing, with an image called `name` of `size`.
pub fn display_server(address: &str, name: &str, size: (u32, u32)) -> Result<crescendo_tev::DisplayServer, String> {
    crescendo_tev::DisplayServer::connect(address, name, size.0, size.1).map_err(|e| format!("--display-server {e}"))
}
