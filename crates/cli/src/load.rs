//! Reading the scene a command names, or the built-in one.
use crate::args::SceneArgs;
use crescendo_scene::Scene;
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
    let start = Instant::now();
    let (mut scene, name) = match &args.scene {
        Some(path) => (crescendo_scene::load(path).map_err(|e| e.to_string())?, path.display().to_string()),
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

/// The most pixels an image may have: 16384 x 16384. A conventional render holds 15
/// bytes a pixel, a session over 40, so beyond this the memory runs out before the
/// image is done; better to say so before any work.
pub const MAX_PIXELS: u64 = 1 << 28;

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
