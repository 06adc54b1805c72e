use crate::params::{ParamChange, Params};
use crate::pending::PendingChunks;
use crescendo_film::Image;
use crescendo_scene::Color;
use crescendo_tracer::{CameraRays, LevelWalk, MAX_DEPTH, PendingRay, RayCounts, Tracer};
use half::f16;
use rayon::prelude::*;
use std::ops::Range;
use std::time::{Duration, Instant};


/// One sample point: its colour so far and which branches of its tree go on
/// below the deepest level computed. 16 bytes (plus 8 for its position).
#[derive(Clone, Copy, Debug, Default)]
struct Point {
    /// Sum of the contributions of levels `1..=computed`.
    sum: Color,
    /// [`LevelWalk::open_paths`] of the last walk.
    open_paths: u32,
}

impl Point {
    fn is_open(&self) -> bool {
        self.open_paths & 2 != 0
    }
}

/// What one step did.
#[derive(Clone, Debug)]
pub struct StepReport {
    pub index: usize,
    pub params: Params,
    pub elapsed: Duration,
    /// Sample points whose eye ray has been traced, so far.
    pub points_traced: u64,
    pub points_fraction: f64,
    /// Rays cast by this step.
    pub rays: RayCounts,
    /// Points skipped because their tree had already ended.
    pub finished_skipped: u64,
    /// Bytes of pending rays held after the step.
    pub reuse_held: u64,
}

impl StepReport {
    /// The paper's Table 2 overhead: re-traced rays over all the other rays of the step.
    pub fn overhead_relative(&self) -> f64 {
        let r = &self.rays;
        let new = r.eye + r.reflected + r.transmitted + r.shadow;
        if new == 0 { 0.0 } else { r.retraced as f64 / new as f64 }
    }
}

/// A progressive render of one view: one sample per pixel centre, refined in depth.
pub struct Session<'a> {
    tracer: Tracer<'a>,
    camera: CameraRays,
    width: u32,
    height: u32,
    params: Params,
    points: Vec<Point>,
    /// Film position of each point (pixels, y down).
    positions: Vec<[f32; 2]>,
    /// Per point, the contributions of levels `2..=computed` as half floats, so
    /// lowering the depth needs no tracing (level 1 is the sum minus the rest).
    levels: Vec<[f16; 3]>,
    /// Deepest level in every point's sum; 0 before the first step.
    computed: u32,
    pending: PendingChunks,
    steps: usize,
}

impl<'a> Session<'a> {
    pub fn new(tracer: Tracer<'a>, width: u32, height: u32) -> Self {
        let camera = CameraRays::new(&tracer.scene.camera, width, height);
        Session {
            tracer,
            camera,
            width,
            height,
            params: Params::default(),
            points: vec![Point::default(); width as usize * height as usize],
            positions: (0..height)
                .flat_map(|y| (0..width).map(move |x| [x as f32 + 0.5, y as f32 + 0.5]))
                .collect(),
            levels: Vec::new(),
            computed: 0,
            pending: PendingChunks::default(),
            steps: 0,
        }
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// Bytes the session holds per sample point, pending rays apart.
    pub fn bytes_per_point(&self) -> usize {
        std::mem::size_of::<Point>() + std::mem::size_of::<[f16; 3]>() * self.stride()
    }

    /// Changes the parameters and brings the image to them.
    pub fn step(&mut self, change: &ParamChange) -> StepReport {
        let start = Instant::now();
        self.params.apply(change);
        self.pending.shrink_to(self.params.reuse);
        let mut rays = RayCounts::default();
        let mut finished_skipped = 0;
        if self.params.depth > self.computed {
            (rays, finished_skipped) = self.deepen(self.params.depth);
        }
        self.steps += 1;
        let traced = if self.computed > 0 { self.points.len() as u64 } else { 0 };
        StepReport {
            index: self.steps,
            params: self.params.clone(),
            elapsed: start.elapsed(),
            points_traced: traced,
            points_fraction: traced as f64 / self.points.len() as f64,
            rays,
            finished_skipped,
            reuse_held: self.pending.held(),
        }
    }

    /// The image at the depth in force: the sum of levels `1..=depth`.
    pub fn image(&self) -> Image {
        let shown = self.params.depth.min(self.computed);
        let stride = self.stride();
        // Record k holds level k + 2; the levels deeper than shown are taken off.
        let drop = (shown.max(1) - 1) as usize..self.computed.saturating_sub(1) as usize;
        let mut image = Image::new(self.width, self.height);
        image.pixels.par_iter_mut().enumerate().for_each(|(i, px)| {
            let mut c = self.points[i].sum;
            for level in &self.levels[i * stride..][drop.clone()] {
                c -= Color::new(level[0].to_f32(), level[1].to_f32(), level[2].to_f32());
            }
            *px = c;
        });
        image
    }

    /// Level records per point: levels `2..=computed`, and at least one slot.
    fn stride(&self) -> usize {
        stride_for(self.computed)
    }

    /// Shades levels `computed+1..=to` of every sample whose tree goes on.
    fn deepen(&mut self, to: u32) -> (RayCounts, u64) {
        let from = self.computed + 1;
        let (old_stride, new_stride) = (self.stride(), stride_for(to));
        if self.levels.is_empty() || new_stride != old_stride {
            self.levels = widen(&self.levels, self.points.len(), old_stride, new_stride);
        }
        let (total, skipped) = self.walk_points(0..self.points.len(), from, to, new_stride);
        self.computed = to;
        (total, skipped)
    }

    /// Walks levels `from..=to` of the points in `range` (whole chunks, or the
    /// tail of the last one), keeping their pending rays within the budget.
    fn walk_points(&mut self, range: Range<usize>, from: u32, to: u32, stride: usize) -> (RayCounts, u64) {
        let budget = self.params.reuse;
        let ctx = ChunkContext { tracer: &self.tracer, camera: &self.camera, from, to, stride, collect: budget > 0 };
        let mut total = RayCounts::default();
        let mut skipped = 0;
        // Chunks go in batches so the rays kept for the next step are decided in
        // point order, whatever the thread count, and never exceed the budget.
        let first_chunk = range.start / CHUNK;
        let last_chunk = range.end.div_ceil(CHUNK);
        for batch in (first_chunk..last_chunk).step_by(BATCH_CHUNKS) {
            let chunks = batch..(batch + BATCH_CHUNKS).min(last_chunk);
            let span = (chunks.start * CHUNK).max(range.start)..(chunks.end * CHUNK).min(range.end);
            let old: Vec<Option<Vec<PendingRay>>> = chunks.clone().map(|c| self.pending.take(c)).collect();
            let results: Vec<ChunkResult> = self.points[span.clone()]
                .par_chunks_mut(CHUNK)
                .zip(self.positions[span.clone()].par_chunks(CHUNK))
                .zip(self.levels[span.start * stride..span.end * stride].par_chunks_mut(CHUNK * stride))
                .zip(old.into_par_iter())
                .enumerate()
                .map(|(k, (((p, xy), l), o))| ctx.chunk(span.start + k * CHUNK, p, xy, l, o))
                .collect();
            for (k, r) in results.into_iter().enumerate() {
                total += r.counts;
                skipped += r.skipped;
                if budget > 0 {
                    self.pending.offer(chunks.start + k, r.pending, budget);
                }
            }
        }
        (total, skipped)
    }
}

/// Points per unit of kept rays (all of a chunk's rays are kept, or none).
const CHUNK: usize = 4096;
/// Chunks walked in parallel between two decisions on what to keep.
const BATCH_CHUNKS: usize = 16;

fn stride_for(depth: u32) -> usize {
    depth.saturating_sub(1).max(1) as usize
}

/// Copies per-point level records into a wider stride, the new levels zeroed.
fn widen(levels: &[[f16; 3]], points: usize, old: usize, new: usize) -> Vec<[f16; 3]> {
    let mut out = vec![[f16::ZERO; 3]; points * new];
    if !levels.is_empty() {
        for (dst, src) in out.chunks_mut(new).zip(levels.chunks(old)) {
            dst[..old].copy_from_slice(src);
        }
    }
    out
}

struct ChunkContext<'s, 'a> {
    tracer: &'s Tracer<'a>,
    camera: &'s CameraRays,
    from: u32,
    to: u32,
    stride: usize,
    collect: bool,
}

struct ChunkResult {
    counts: RayCounts,
    skipped: u64,
    pending: Vec<PendingRay>,
}

impl ChunkContext<'_, '_> {
    /// Walks one chunk's points; `first` is the index of its first point.
    fn chunk(
        &self,
        first: usize,
        points: &mut [Point],
        positions: &[[f32; 2]],
        levels: &mut [[f16; 3]],
        old: Option<Vec<PendingRay>>,
    ) -> ChunkResult {
        let mut result = ChunkResult { counts: RayCounts::default(), skipped: 0, pending: Vec::new() };
        let kept = old.is_some();
        let old = old.unwrap_or_default();
        let mut next_old = 0;
        let n = (self.to - self.from + 1) as usize;
        let mut contributions = [Color::ZERO; MAX_DEPTH as usize];
        for (k, (point, &[x, y])) in points.iter_mut().zip(positions).enumerate() {
            let sample = (first + k) as u32;
            // This sample's kept rays, if its chunk was kept: they are stored in sample order.
            let start = next_old;
            while next_old < old.len() && old[next_old].sample == sample {
                next_old += 1;
            }
            if self.from > 1 && !point.is_open() {
                result.skipped += 1;
                continue;
            }
            let c = &mut contributions[..n];
            c.fill(Color::ZERO);
            let mut walk = LevelWalk {
                from: self.from,
                to: self.to,
                sample,
                levels: c,
                counts: &mut result.counts,
                pending: self.collect.then_some(&mut result.pending),
                known_open: point.open_paths,
                open_paths: 0,
            };
            if kept && self.from > 1 {
                for ray in &old[start..next_old] {
                    self.tracer.walk_from_pending(ray, &mut walk);
                }
            } else {
                self.tracer.walk_from_eye(&self.camera.ray(x, y), &mut walk);
            }
            point.open_paths = walk.open_paths;
            let record = &mut levels[k * self.stride..(k + 1) * self.stride];
            for (j, c) in contributions[..n].iter().enumerate() {
                point.sum += *c;
                let level = self.from as usize + j;
                if level >= 2 {
                    record[level - 2] = [f16::from_f32(c.x), f16::from_f32(c.y), f16::from_f32(c.z)];
                }
            }
        }
        result
    }
}
