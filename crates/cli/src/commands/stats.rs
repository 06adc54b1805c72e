use crate::args::StatsArgs;
use crate::load::{image_size, load_scene};
use crate::report::progress_bar;
use crescendo_accel::Aggregate;
use crescendo_tracer::{CameraRays, TraceOptions, Tracer, trace_grid};

/// SPD's "Testing Procedures": eye rays at the (W+1) x (H+1) pixel corners,
/// every ray of the tree counted.
pub fn run(args: StatsArgs) -> Result<(), String> {
    let loaded = load_scene(&args.scene)?;
    let scene = &loaded.scene;
    let (width, height) = image_size(args.size, &loaded)?;
    let aggregate = Aggregate::build(scene);
    let options = TraceOptions { weightless_rays: true, ..args.trace.options() };
    let tracer = Tracer::new(scene, &aggregate, options);
    let camera = CameraRays::new(&scene.camera, width, height);
    let bar = progress_bar(height as u64 + 1);
    let (_, c) = trace_grid(&tracer, &camera, width + 1, height + 1, |i, j| (i as f32, j as f32), &|n| bar.inc(n));
    bar.finish_and_clear();
    if args.json {
        let json = serde_json::json!({
            "scene": loaded.name,
            "width": width,
            "height": height,
            "depth": args.trace.depth,
            "eye": c.eye,
            "eye_hit": c.eye_hit,
            "reflect": c.reflected,
            "refract": c.transmitted,
            "shadow": c.shadow,
        });
        println!("{json}");
    } else {
        println!("scene          {}", loaded.name);
        println!("eye rays       {} ({}x{} corners)", c.eye, width + 1, height + 1);
        println!("eye hit rays   {}", c.eye_hit);
        println!("reflect rays   {}", c.reflected);
        println!("refract rays   {}", c.transmitted);
        println!("shadow rays    {}", c.shadow);
    }
    Ok(())
}
