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
