//! `crescendo plan`: a frame, or an animation's frames, cut into tiles of even
//! cost, written as a plan folder for a farm's tasks.
use crate::args::{EncodingArg, PlanArgs, SceneArgs};
use crate::load::{image_size, load_scene};
use crate::report::seconds;
use crescendo_accel::Aggregate;
use crescendo_farm::{CostMap, Frame, PLAN_FILE, Plan, balance, relative_to};
use crescendo_session::scene_fingerprint;
use crescendo_tracer::{TraceOptions, Tracer};
use std::time::Instant;

/// Probe rays of the coarse pass, per frame: a few tens of milliseconds.
const PROBES: u64 = 1 << 16;

/// What a ray costs on one thread, about (85-122 ns on SPD's scenes, 2026-12-18):
/// the probes' ray counts into seconds of work.
const SECONDS_PER_RAY: f64 = 100e-9;
/// What a task costs besides its tile's rays: the process, reading the scene,
/// building the BVH, writing the tile and its stats (30-60 ms on SPD's scenes,
/// 2026-12-23; docs/performance.md).
const TASK_START_SECONDS: f64 = 0.05;

/// The default tile count of frames whose probes estimate `rays` in all, cut
/// into `blocks` blocks. N tiles of a frame of W seconds of work add N starts
/// (a share N s / W), and the slots finish up to about a tile apart (a share of
/// about 1 / N, tiles' true costs varying by a third around their estimate):
/// the sum is least at N = sqrt(W / s). At least one, at most one a block.
fn default_tiles(rays: u64, frames: usize, blocks: usize) -> usize {
    let work = rays as f64 * SECONDS_PER_RAY / frames.max(1) as f64;
    ((work / TASK_START_SECONDS).sqrt().round() as usize).clamp(1, blocks.max(1))
}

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
    let tiles = match args.tiles {
        Some(n) => n as usize,
        None => {
            let n = default_tiles(map.total(), frames.len(), map.costs.len());
            let work = map.total() as f64 * SECONDS_PER_RAY / frames.len() as f64;
            eprintln!(
                "tiles: {n}, for the {work:.1} s of work (on one thread) a frame is estimated at \
                 and a task's start of {TASK_START_SECONDS} s"
            );
            n
        }
    };
    let tiles =
        balance(&map, size, tiles).map_err(|e| format!("{e} (ask for fewer tiles, or give a smaller --align)"))?;
    let plan = Plan::new(size, args.align, encoding, frames, tiles).map_err(|e| e.to_string())?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_tile_count_weighs_the_starts_against_the_tail() {
        // 20 s of work a frame: sqrt(20 / 0.05) = 20 tiles, a second of starts.
        assert_eq!(default_tiles(200_000_000, 1, 4096), 20);
        assert_eq!(default_tiles(400_000_000, 2, 4096), 20);
        assert_eq!(default_tiles(1000, 1, 4096), 1);
        assert_eq!(default_tiles(u64::MAX / 2, 1, 64), 64);
    }
}
