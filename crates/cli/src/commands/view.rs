//! `crescendo view`: the scene and the flags into [`crescendo_viewer::Options`].
use crate::args::{EncodingArg, ViewArgs};
use crate::load::{check_memory, image_size, load_scene, memory_limit};
use crescendo_session::Session;

pub fn run(args: ViewArgs) -> Result<(), String> {
    let loaded = load_scene(&args.scene)?;
    let size = image_size(args.image.size, &loaded)?;
    // The viewer's session runs `auto` steps, which keep every level; and its images.
    let auto = crescendo_session::parse_steps("auto").expect("a valid step");
    let images = |w: u32, h: u32| w as u64 * h as u64 * (12 + 3 * 2);
    let need = |w: u32, h: u32| Session::memory_at_start(w, h, &auto) + images(w, h);
    let limit = memory_limit(args.image.max_memory);
    check_memory(size, limit.clone(), need)?;
    let scene = loaded.scene;
    let encoding = EncodingArg::or_scene(args.encoding, scene.encoding);
    if !args.bind.is_loopback() {
        eprintln!("crescendo: warning: listening on {}: other machines can reach the viewer", args.bind);
    }
    let scene_args = args.scene.clone();
    let watch = args.scene.scene.clone().map(|path| {
        let load: crescendo_viewer::Load =
            Box::new(move |_: &std::path::Path| load_scene(&scene_args).map(|l| l.scene));
        (path, load)
    });
    let display = match &args.display_server {
        Some(address) => Some(crescendo_viewer::DisplayServer::connect(address, &loaded.name, size.0, size.1)?),
        None => None,
    };
    crescendo_viewer::serve(crescendo_viewer::Options {
        scene,
        watch,
        display,
        name: loaded.name,
        size,
        encoding,
        // Width refinement splits no cell past what the limit leaves beside the images.
        memory_limit: limit.map(|(most, _)| most.saturating_sub(images(size.0, size.1))),
        bind: args.bind,
        port: args.port,
    })
}
