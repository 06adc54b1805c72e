//! `crescendo plan`: a frame, or an animation's frames, cut into tiles of even
//! cost, written as a plan folder for a farm's tasks.
use crate::args::{EncodingArg, PlanArgs, SceneArgs};
use crate::load::{image_size, load_scene};
use crate::report::seconds;
use crescendo_accel::Aggregate;
use crescendo_farm::{CostMap, Frame, PLAN_FILE, Plan, relative_to};
use crescendo_session::scene_fingerprint;
use crescendo_tracer::{TraceOptions, Tracer};
use std::time::Instant;

/// Probe rays of the coarse pass, per frame: a few tens of milliseconds.
const PROBES: u64 = 1 << 16;

pub fn run(args: PlanArgs) -> Result<(), String> {
    let start = Instant::now();
    let dir = &args.out_dir;
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: cannot create: {e}", dir.display()))?;
    let dir_abs = dir.canonicalize().map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut frames = Vec::new();
    let mut total: Option<CostMap> = None;
    let mut frame_size = None;
    let mut encoding = None;
    for path in &args.scenes {
        let loaded = load_scene(&SceneArgs { scene: Some(path.clone()), two_sided: args.two_sided })?;
        let size = match frame_size {
            Some(size) => size,
            None => *frame_size.insert(image_size(args.size, &loaded)?),
        };
        encoding.get_or_insert(EncodingArg::or_scene(args.encoding, loaded.scene.encoding));
        let aggregate = Aggregate::build(&loaded.scene);
        let options = TraceOptions { max_depth: args.depth, ..TraceOptions::default() };
        let map = CostMap::measure(&Tracer::new(&loaded.scene, &aggregate, options), size, args.align, PROBES);
        match &mut total {
            None => total = Some(map),
            Some(t) => t.costs.iter_mut().zip(&map.costs).for_each(|(t, c)| *t += c),
        }
        let abs = path.canonicalize().map_err(|e| format!("{}: {e}", path.display()))?;
        frames.push(Frame {
            scene: relative_to(&abs, &dir_abs),
            two_sided: args.two_sided,
            fingerprint: format!("{:016x}", scene_fingerprint(&loaded.scene)),
        });
    }
    let (map, size) = (total.expect("at least one scene"), frame_size.expect("at least one scene"));
    let encoding = encoding.expect("at least one scene");
    let plan = Plan::new(size, args.align, encoding, frames, &map, args.tiles as usize)?;
    if let Ok(old) = Plan::read(dir)
        && old.id() != plan.id()
    {
        eprintln!(
            "crescendo: warning: {}: replaces another plan; tiles the old one left are refused from now on",
            dir.join(PLAN_FILE).display()
        );
    }
    plan.write(dir).map_err(|e| format!("{}: cannot write: {e}", dir.join(PLAN_FILE).display()))?;

    let mean = map.total() as f64 / plan.tiles.len() as f64;
    println!("tile      origin        size  cost/mean");
    for (k, t) in plan.tiles.iter().enumerate() {
        let origin = format!("{},{}", t.origin.0, t.origin.1);
        let size = format!("{}x{}", t.size.0, t.size.1);
        println!("{k:>4} {origin:>11} {size:>11} {:>10.3}", t.cost as f64 / mean);
    }
    let most = plan.tiles.iter().map(|t| t.cost).max().unwrap_or(0) as f64;
    eprintln!(
        "{} frame(s) of {}x{} in {} tiles: {} tasks, costliest tile {:.2}x the mean, planned in {} -> {}",
        plan.frames.len(),
        size.0,
        size.1,
        plan.tiles.len(),
        plan.tasks(),
        most / mean.max(1.0),
        seconds(start.elapsed()),
        dir.join(PLAN_FILE).display()
    );
    Ok(())
}
