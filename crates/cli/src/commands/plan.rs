//! `crescendo plan`: a frame, or an animation's frames, cut into tiles of even
//! cost (interleaved rows, or with `--rects` rectangles), written as a plan
//! folder for a farm's tasks.
use crate::args::{EncodingArg, PlanArgs, SceneArgs};
use crate::load::{image_size, load_scene};
use crate::report::seconds;
use crescendo_accel::Aggregate;
use crescendo_farm::{CostMap, Frame, PLAN_FILE, Plan, Tile, balance, interleave, relative_to};
use crescendo_session::scene_fingerprint;
use crescendo_tracer::{TraceOptions, Tracer};
use std::time::Instant;

/// Probe rays of the coarse pass, per frame: a few tens of milliseconds.
const PROBES: u64 = 1 << 16;

/// What a ray costs on one thread, about (85-122 ns on SPD's scenes, 2026-12-18):
/// the probes' ray counts into seconds of work.
const SECONDS_PER_RAY: f64 = 100e-9;
/// What a task costs besides its tile's rays: the process, reading the scene,
/// building the BVH, writing the tile and its stats (24-27 ms on balls, rings
/// and mount, a one-row tile, 2026-12-24; docs/performance.md).
const TASK_START_SECONDS: f64 = 0.03;

/// The share of a frame's work its tasks' starts may add, in the default tile count.
const STARTS_SHARE: f64 = 0.01;

/// The default tile count of frames whose probes estimate `rays` in all, for
/// tasks run `slots` at a time, at most `most`. Tiles that cost alike finish
/// together when their count is a multiple of the slots; more of them a slot
/// even out slots of unequal speed and lose less to a task run again, at a
/// start each: as many a slot as keep the starts within [`STARTS_SHARE`] of the work.
fn default_tiles(rays: u64, frames: usize, slots: usize, most: usize) -> usize {
    let work = rays as f64 * SECONDS_PER_RAY / frames.max(1) as f64;
    // Less work than a start a slot is not worth cutting.
    if work < slots as f64 * TASK_START_SECONDS {
        return 1;
    }
    let per_slot = (work * STARTS_SHARE / (slots as f64 * TASK_START_SECONDS)).floor().max(1.0) as usize;
    let n = slots.saturating_mul(per_slot).min(most.max(1));
    // Fewer rows than that: a multiple of the slots still, where there is one.
    if n >= slots { n - n % slots } else { n }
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
            let most = if args.rects { map.costs.len() } else { size.1 as usize };
            let n = default_tiles(map.total(), frames.len(), args.slots as usize, most);
            let work = map.total() as f64 * SECONDS_PER_RAY / frames.len() as f64;
            eprintln!(
                "tiles: {n}, for {} slots, the {work:.1} s of work (on one thread) a frame is estimated at \
                 and a task's start of {TASK_START_SECONDS} s",
                args.slots
            );
            n
        }
    };
    let tiles = match args.rects {
        true => balance(&map, size, tiles).map_err(|e| format!("{e} (ask for fewer tiles, or give a smaller --align)")),
        false => interleave(&map, size, tiles).map_err(|e| format!("{e} (ask for fewer tiles)")),
    }?;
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
        let (origin, size) = match *t {
            Tile::Rows { first, every, .. } => (format!("row {first}"), format!("every {every}")),
            Tile::Rect { origin, size, .. } => (format!("{},{}", origin.0, origin.1), format!("{}x{}", size.0, size.1)),
        };
        println!("{k:>4} {origin:>11} {size:>11} {:>10.3}", t.cost() as f64 / mean);
    }
    let most = plan.tiles.iter().map(Tile::cost).max().unwrap_or(0) as f64;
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
    fn the_default_tile_count_is_a_multiple_of_the_slots_whose_starts_cost_a_percent() {
        // 60 s of work a frame on 2 slots: 0.6 s of starts, 20 tiles, 10 a slot.
        assert_eq!(default_tiles(600_000_000, 1, 2, 4096), 20);
        assert_eq!(default_tiles(1_200_000_000, 2, 2, 4096), 20);
        assert_eq!(default_tiles(600_000_000, 1, 8, 4096), 16);
        // Less work than a start a slot is not cut; a little more fills the slots.
        assert_eq!(default_tiles(1000, 1, 3, 4096), 1);
        assert_eq!(default_tiles(2_000_000, 1, 3, 4096), 3);
        // Capped by the frame's rows: a multiple of the slots below the cap, or
        // every row where there are fewer rows than slots.
        assert_eq!(default_tiles(u64::MAX / 2, 1, 3, 64), 63);
        assert_eq!(default_tiles(u64::MAX / 2, 1, 8, 5), 5);
    }
}
