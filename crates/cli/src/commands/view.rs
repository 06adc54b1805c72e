//! `crescendo view`: the scene and the flags into [`crescendo_viewer::Options`]
//! (or, with `--farm`, a plan's folder into [`crescendo_viewer::FarmOptions`]).
use crate::args::{EncodingArg, ViewArgs};
use crate::load::{image_size, load_scene, session_memory};
use crescendo_viewer::ViewerError;

pub fn run(args: ViewArgs) -> Result<(), String> {
    if !args.bind.is_loopback() {
        eprintln!("crescendo: warning: listening on {}: other machines can reach the viewer", args.bind);
    }
    if let Some(dir) = args.farm {
        let options = crescendo_viewer::FarmOptions {
            dir,
            frame: args.frame,
            bind: args.bind,
            port: args.port,
            allow_hosts: args.allow_host,
        };
        return crescendo_viewer::serve_farm(options).map_err(|e| match e {
            ViewerError::NoFrame { frame, frames } => {
                format!("--frame {frame}: the plan has frames 0 to {}", frames.saturating_sub(1))
            }
            e => e.to_string(),
        });
    }
    let loaded = load_scene(&args.scene)?;
    let size = image_size(args.image.size, &loaded)?;
    // The viewer's session runs `auto` steps, which keep every level.
    let auto = crescendo_session::parse_steps("auto").expect("a valid step");
    let limit = session_memory(size, &auto, args.image.max_memory)?;
    let scene = loaded.scene;
    let encoding = EncodingArg::or_scene(args.encoding, scene.encoding);
    let scene_args = args.scene.clone();
    let watch = args.scene.scene.clone().map(|path| {
        let load: crescendo_viewer::Load =
            Box::new(move |_: &std::path::Path| load_scene(&scene_args).map(|l| l.scene));
        (path, load)
    });
    let display = match &args.display_server {
        Some(address) => Some(crate::load::display_server(address, &loaded.name, size)?),
        None => None,
    };
    crescendo_viewer::serve(crescendo_viewer::Options {
        scene,
        watch,
        display,
        name: loaded.name,
        size,
        encoding,
        memory_limit: limit.map(|(most, _)| most),
        parse_ms: loaded.parse_time.as_secs_f64() * 1e3,
        bind: args.bind,
        port: args.port,
        allow_hosts: args.allow_host,
    })
    .map_err(|e| e.to_string())
}
