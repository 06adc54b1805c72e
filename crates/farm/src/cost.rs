//! What each part of a frame costs to render, measured by a coarse trace.
use crescendo_film::Window;
use crescendo_tracer::{CameraRays, RayCounts, ShadowCache, Tracer};
use rayon::prelude::*;

/// Rays a conventional render traces in each block of `block x block` pixels
/// (the last column and row of blocks may be cut by the frame's edge), estimated
/// from a coarse grid of probe rays.
#[derive(Clone, Debug, PartialEq)]
pub struct CostMap {
    /// A block's side, in pixels.
    pub block: u32,
    /// Blocks across the frame.
    pub columns: u32,
    /// Blocks down the frame.
    pub rows: u32,
    /// Row by row.
    pub costs: Vec<u64>,
}

impl CostMap {
    /// Traces about `probes` eye rays, whole trees, spread evenly over the
    /// frame (one every `s x s` pixels, `s` a power of two no larger than
    /// `block`, so every block has one), each standing for the `s x s` pixels around it.
    pub fn measure(tracer: &Tracer, frame: (u32, u32), block: u32, probes: u64) -> CostMap {
        let (w, h) = frame;
        let per_probe = (w as f64 * h as f64 / probes.max(1) as f64).sqrt().ceil() as u32;
        let s = per_probe.max(1).next_power_of_two().min(block.max(1));
        let (columns, rows) = (w.div_ceil(block), h.div_ceil(block));
        let camera = CameraRays::window(&tracer.scene.camera, &Window::whole(w, h));
        let probe_rows = h.div_ceil(s);
        let per_row: Vec<Vec<u64>> = (0..probe_rows)
            .into_par_iter()
            .map(|j| {
                let mut row = vec![0u64; columns as usize];
                let mut shadows = ShadowCache::default();
                let y = (j * s + s / 2).min(h - 1);
                let xs: Vec<u32> = (0..w.div_ceil(s)).map(|i| (i * s + s / 2).min(w - 1)).collect();
                // The probes of one block traced as one run, their rays counted together.
                for run in xs.chunk_by(|a, b| a / block == b / block) {
                    let eyes: Vec<_> = run.iter().map(|&x| camera.ray(x as f32 + 0.5, y as f32 + 0.5)).collect();
                    let mut colors = vec![Default::default(); eyes.len()];
                    let mut counts = RayCounts::default();
                    tracer.trace_eyes(&eyes, &mut colors, &mut counts, &mut shadows);
                    row[(run[0] / block) as usize] += counts.total() * (s as u64 * s as u64);
                }
                row
            })
            .collect();
        let mut costs = vec![0u64; columns as usize * rows as usize];
        for (j, row) in per_row.iter().enumerate() {
            let y = (j as u32 * s + s / 2).min(h - 1);
            let at = (y / block) as usize * columns as usize;
            for (c, cost) in costs[at..at + columns as usize].iter_mut().zip(row) {
                *c += cost;
            }
        }
        CostMap { block, columns, rows, costs }
    }

    /// The whole frame's estimated rays.
    pub fn total(&self) -> u64 {
        self.costs.iter().sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crescendo_accel::Aggregate;
    use crescendo_tracer::TraceOptions;

    #[test]
    fn every_block_is_probed_and_the_sphereflake_costs_more_than_the_floor() {
        let scene = crescendo_testkit::scene("spd/balls.nff.gz");
        let aggregate = Aggregate::build(&scene);
        let tracer = Tracer::new(&scene, &aggregate, TraceOptions::default());
        let map = CostMap::measure(&tracer, (256, 200), 32, 4096);
        assert_eq!((map.columns, map.rows), (8, 7), "the last row of blocks cut by the frame's edge");
        assert!(map.costs.iter().all(|&c| c > 0), "{:?}", map.costs);
        let at = |x: usize, y: usize| map.costs[y * 8 + x];
        // Trees of reflections and their shadow rays in the middle; an eye ray and a
        // shadow ray a light on the floor in the top corner.
        let (middle, corner) = (at(3, 3) + at(4, 3) + at(3, 4) + at(4, 4), at(0, 0) + at(1, 0) + at(0, 1) + at(1, 1));
        assert!(2 * middle > 3 * corner, "middle {middle} rays, corner {corner} rays: {:?}", map.costs);
    }
}
