use crate::params::{ParamChange, Params, ParamsInForce, WidthParams};
use crate::pending::{PendingChunks, RAY_BYTES};
use crate::width::{Applied, CellState, Refinement, Scope};
use crescendo_accel::PyramidContents;
use crescendo_film::{Encoding, Image, Rgb8Image, quantize};
use crescendo_refine::{Cells, reconstruct};
use crescendo_scene::Color;
use crescendo_tracer::{CameraRays, EyeHit, LevelWalk, MAX_DEPTH, PendingRay, RayCounts, ShadowCache, Tracer};
use half::f16;
use rayon::prelude::*;
use std::ops::Range;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

mod auto;
pub use auto::{AutoReport, Stop};

/// One sample point: its colour so far and which branches of its tree go on
/// below the deepest level computed. 20 bytes (plus 8 for its position).
#[derive(Clone, Copy, Debug, Default)]
struct Point {
    /// Sum of the contributions of levels `1..=computed`.
    sum: Color,
    /// [`LevelWalk::open_paths`] of the last walk.
    open_paths: u32,
    /// [`LevelWalk::open_weight`] of the last walk: what the automatic mode
    /// expects of the next level.
    open_weight: f32,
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
    /// The width parameters in force: `None` in pixel mode.
    pub width: Option<WidthParams>,
    pub elapsed: Duration,
    /// Sample points whose eye ray has been traced, so far.
    pub points_traced: u64,
    /// Points over pixels: 1 in pixel mode, above 1 with cells below a pixel.
    pub points_fraction: f64,
    /// Rays cast by this step.
    pub rays: RayCounts,
    /// Points skipped because their tree had already ended.
    pub finished_skipped: u64,
    /// Bytes of pending rays held after the step.
    pub reuse_held: u64,
    /// Cell mode: the leaf cells now (0 in pixel mode).
    pub cells: u64,
    /// Cells this step split, for either test.
    pub cells_split: u64,
    /// Cells this step split only because of the inclusion test (their boundary was homogeneous).
    pub inclusion_splits: u64,
    /// Homogeneous cells this step gave the inclusion test (a pyramid query each).
    pub inclusion_tests: u64,
    /// Eye rays of this step (among `rays.eye`) intersected with the candidate
    /// objects of their cell instead of the whole BVH.
    pub candidate_eye_rays: u64,
    /// What an `auto` step did; `None` for the other steps.
    pub auto: Option<AutoReport>,
}

impl StepReport {
    /// The paper's Table 2 overhead: re-traced rays over all the other rays of the step.
    pub fn overhead_relative(&self) -> f64 {
        let r = &self.rays;
        let new = r.eye + r.reflected + r.transmitted + r.shadow;
        if new == 0 { 0.0 } else { r.retraced as f64 / new as f64 }
    }

    /// Every parameter in force, depth and width, as `stats.json` writes them.
    pub fn params_in_force(&self) -> ParamsInForce {
        ParamsInForce { depth: self.params.clone(), width: self.width.clone() }
    }
}

/// A progressive render of one view, refined in depth and, in cell mode, in width.
///
/// In pixel mode (until a step names a width parameter) there is one sample point per
/// pixel centre, point `i` being pixel `i` in row-major order. In cell mode the points
/// are the corners of a quadtree of cells ([`crescendo_refine::Cells`]), point ids its
/// ids: sparse, appended as cells split (`width.rs` decides which).
/// Entering cell mode, or changing `cell`, starts the points afresh: the tree and its
/// points are rebuilt and traced again at the depth in force (pixel-mode points are not
/// carried over).
pub struct Session<'a> {
    tracer: Tracer<'a>,
    camera: CameraRays,
    width: u32,
    height: u32,
    params: Params,
    /// The width parameters in force; `None` in pixel mode.
    width_params: Option<WidthParams>,
    points: Vec<Point>,
    /// Film position of each point (pixels, y down), in cell mode; a pixel-mode
    /// point's is its pixel's centre.
    positions: Vec<[f32; 2]>,
    /// Per point, the contributions of levels `2..=computed`, so lowering the
    /// depth needs no tracing (level 1 is the sum minus the rest). Empty when
    /// `keep_levels` is off.
    levels: Vec<Record>,
    /// Whether `levels` are kept: off only for steps announced by [`Session::plan`]
    /// that never lower the depth and are not `auto`.
    keep_levels: bool,
    /// Deepest level in every point's sum; 0 before the first step.
    computed: u32,
    /// What each level `1..=computed` cost, for the automatic mode's estimates.
    level_costs: Vec<LevelCost>,
    /// Deepest level the steps announced by [`Session::plan`] reach: the level
    /// records are laid out for it from the start, and no rays are kept below it.
    planned_depth: u32,
    pending: PendingChunks,
    /// The cells, in cell mode.
    cells: Option<CellState>,
    /// Whether eye rays inside a cell's pyramid are intersected with its candidates only.
    candidate_eye_rays: bool,
    /// The last `auto` step's queue, for the next to pick up.
    auto_queue: Option<auto::KeptQueue>,
    /// In pixel mode, once [`Session::rgb8_into`] has been asked for the deepest
    /// level computed: that image, which each deeper walk keeps up to date.
    kept_image: Option<KeptImage>,
    steps: usize,
}

/// The memory a session starts with, one point a pixel, made apart from it so that
/// a caller may have its pages faulted in while it builds the BVH (on another
/// thread: the build is serial), instead of before the first step.
pub struct SessionMemory {
    width: u32,
    height: u32,
    points: Vec<Point>,
}

impl SessionMemory {
    pub fn new(width: u32, height: u32) -> Self {
        let n = width as usize * height as usize;
        // Built in parallel: faulting in their pages is most of the cost.
        SessionMemory { width, height, points: (0..n).into_par_iter().map(|_| Point::default()).collect() }
    }
}

impl<'a> Session<'a> {
    pub fn new(tracer: Tracer<'a>, width: u32, height: u32) -> Self {
        Self::with_memory(tracer, SessionMemory::new(width, height))
    }

    /// [`Session::new`] with its memory made already.
    pub fn with_memory(tracer: Tracer<'a>, memory: SessionMemory) -> Self {
        let SessionMemory { width, height, points } = memory;
        let camera = CameraRays::new(&tracer.scene.camera, width, height);
        Session {
            tracer,
            camera,
            width,
            height,
            params: Params::default(),
            width_params: None,
            points,
            positions: Vec::new(),
            levels: Vec::new(),
            keep_levels: true,
            computed: 0,
            level_costs: Vec::new(),
            planned_depth: 0,
            pending: PendingChunks::default(),
            cells: None,
            candidate_eye_rays: true,
            auto_queue: None,
            kept_image: None,
            steps: 0,
        }
    }

    /// Whether the eye rays of the points a split made inside a pyramid the inclusion
    /// test queried are intersected with that query's candidates only (the default)
    /// or with the whole BVH: the switch that measures the paper's "hierarchical
    /// ordering". Either finds the same first hits, but for rays grazing a tiny
    /// sphere or cone, where the order of the BVH's own tests decides (see
    /// [`crescendo_accel::Aggregate::intersect_candidates`]).
    pub fn set_candidate_eye_rays(&mut self, on: bool) {
        self.candidate_eye_rays = on;
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The width parameters in force: `None` in pixel mode.
    pub fn width_params(&self) -> Option<&WidthParams> {
        self.width_params.as_ref()
    }

    /// The quadtree of cells, in cell mode.
    pub fn cells(&self) -> Option<&Cells> {
        self.cells.as_ref().map(|c| &c.cells)
    }

    /// The film position of every sample point (pixels, y down), by point id.
    pub fn positions(&self) -> impl ExactSizeIterator<Item = [f32; 2]> + '_ {
        (0..self.points.len()).map(|p| self.position(p))
    }

    fn position(&self, point: usize) -> [f32; 2] {
        match self.width_params {
            Some(_) => self.positions[point],
            None => pixel_centre(point, self.width),
        }
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// Bytes the session holds per sample point, pending rays apart.
    pub fn bytes_per_point(&self) -> usize {
        std::mem::size_of::<Point>() + std::mem::size_of::<Record>() * self.stride()
    }

    /// Announces the steps about to run, so that the per-point level records are
    /// laid out once, wide enough for the deepest of them, rather than spread
    /// again at every deeper step (or not kept at all, when no step lowers the
    /// depth and none is `auto`), and so that the walk reaching that depth keeps
    /// no rays for a deeper one. Steps not announced still work: one deeper than
    /// the plan re-traces what would have been kept, and one that needs the
    /// records the plan did without traces the points again from their eye rays.
    pub fn plan(&mut self, changes: &[ParamChange]) {
        let mut params = self.params.clone();
        // Records serve a lower depth, and `auto` steps, which value the next level
        // by the light the eye rays found (level 1).
        let mut needs_levels = false;
        for change in changes {
            params.apply(change);
            needs_levels |= params.depth < self.planned_depth || change.auto;
            self.planned_depth = self.planned_depth.max(params.depth);
        }
        if self.computed == 0 {
            self.keep_levels = needs_levels;
        }
    }

    /// Changes the parameters and brings the image to them: first the depth (every
    /// point deepened), then, in cell mode, the width (cells split and their new
    /// points traced at the depth reached). An `auto` step instead grows depth and
    /// width together, by priority, within its budget and time (`auto.rs`).
    pub fn step(&mut self, change: &ParamChange) -> StepReport {
        let start = Instant::now();
        self.params.apply(change);
        if change.names_width() {
            let width = self.width_params.get_or_insert_with(WidthParams::default);
            width.apply(change);
            let root = width.cell;
            if self.cells.as_ref().is_none_or(|c| c.cells.root_size() != root) {
                self.restart_cells(root);
            }
        }
        // Unannounced steps that need level records the plan said they would not.
        if !self.keep_levels && (self.params.depth < self.computed || change.auto && self.computed > 1) {
            self.start_points_over();
        }
        self.pending.shrink_to(self.params.reuse);
        let mut rays = RayCounts::default();
        let mut finished_skipped = 0;
        let mut auto = None;
        let refined = if change.auto {
            let width = self.width_params.clone().expect("`auto` names a width parameter");
            let (refined, report) = self.refine_auto(&width, &mut rays, start);
            auto = Some(report);
            refined
        } else {
            if self.params.depth > self.computed {
                (rays, finished_skipped) = self.deepen(self.params.depth);
            }
            match self.width_params.clone() {
                Some(width) => self.refine(&width, &mut rays),
                None => Refinement::default(),
            }
        };
        self.steps += 1;
        let traced = if self.computed > 0 { self.points.len() as u64 } else { 0 };
        StepReport {
            index: self.steps,
            params: self.params.clone(),
            width: self.width_params.clone(),
            elapsed: start.elapsed(),
            points_traced: traced,
            points_fraction: traced as f64 / (self.width as f64 * self.height as f64).max(1.0),
            rays,
            finished_skipped,
            reuse_held: self.pending.held(),
            cells: self.cells.as_ref().map_or(0, |c| c.cells.leaf_count() as u64),
            cells_split: refined.cells_split,
            inclusion_splits: refined.inclusion_splits,
            inclusion_tests: refined.inclusion_tests,
            candidate_eye_rays: refined.candidate_eye_rays,
            auto,
        }
    }

    /// The image at the depth in force: in pixel mode each pixel's point, the sum of
    /// levels `1..=depth`; in cell mode the points' colours at that depth,
    /// reconstructed from the cells ([`crescendo_refine::reconstruct()`]).
    pub fn image(&self) -> Image {
        let pixels = match &self.cells {
            None => self.point_colors(0..self.points.len()),
            Some(state) => reconstruct(&state.cells, &self.point_colors(0..self.points.len())),
        };
        Image { width: self.width, height: self.height, pixels }
    }

    /// [`Session::image`] quantized to 8 bits a channel into `out`, reusing its
    /// buffer: what a PNG of the step holds, without the float image between.
    ///
    /// In pixel mode at the deepest level computed, the session keeps that image
    /// from then on: a deeper step rewrites only the pixels whose trees went on,
    /// and this is a copy, instead of a pass over every point.
    pub fn rgb8_into(&mut self, encoding: Encoding, out: &mut Rgb8Image) {
        out.resize(self.width, self.height);
        let deepest = self.cells.is_none() && self.params.depth >= self.computed && self.computed > 0;
        if !deepest {
            self.quantize_into(encoding, &mut out.bytes);
            return;
        }
        if self.kept_image.as_ref().is_none_or(|d| d.encoding != encoding) {
            let mut image = std::mem::take(&mut self.kept_image).map(|d| d.image).unwrap_or_default();
            image.resize(self.width, self.height);
            self.quantize_into(encoding, &mut image.bytes);
            self.kept_image = Some(KeptImage { encoding, image });
        }
        out.bytes.copy_from_slice(&self.kept_image.as_ref().expect("just made").image.bytes);
    }

    /// Every pixel of [`Session::image`] quantized into `bytes`.
    fn quantize_into(&self, encoding: Encoding, bytes: &mut [u8]) {
        /// Pixels a task quantizes at once, from colours gathered on its stack.
        const BLOCK: usize = 1024;
        match &self.cells {
            None => {
                let color = self.color_at(self.params.depth.min(self.computed));
                bytes.par_chunks_mut(3 * BLOCK).enumerate().for_each(|(b, bytes)| {
                    let mut colors = [Color::ZERO; BLOCK];
                    let colors = &mut colors[..bytes.len() / 3];
                    for (k, c) in colors.iter_mut().enumerate() {
                        *c = color(b * BLOCK + k);
                    }
                    quantize(colors, encoding, bytes);
                });
            }
            Some(_) => {
                let image = self.image();
                bytes
                    .par_chunks_mut(3 * BLOCK)
                    .zip(image.pixels.par_chunks(BLOCK))
                    .for_each(|(bytes, colors)| quantize(colors, encoding, bytes));
            }
        }
    }

    /// `image` dimmed, with every traced sample point drawn over it as a white pixel
    /// (the pixel its film position falls in): where the session has looked.
    pub fn points_image(&self, image: &Image) -> Image {
        const DIM: f32 = 0.35;
        let mut out =
            Image { width: image.width, height: image.height, pixels: image.pixels.iter().map(|c| *c * DIM).collect() };
        if self.computed == 0 {
            return out;
        }
        for [x, y] in self.positions() {
            let (i, j) = (x.floor(), y.floor());
            if i >= 0.0 && j >= 0.0 && (i as u32) < out.width && (j as u32) < out.height {
                out.pixels[j as usize * out.width as usize + i as usize] = Color::ONE;
            }
        }
        out
    }

    /// The colours of the points in `range` at the depth in force: each point's sum
    /// with the levels deeper than shown taken off.
    fn point_colors(&self, range: Range<usize>) -> Vec<Color> {
        let mut colors = Vec::new();
        self.append_point_colors(range, &mut colors);
        colors
    }

    /// [`Session::point_colors`] appended to `colors`.
    fn append_point_colors(&self, range: Range<usize>, colors: &mut Vec<Color>) {
        self.append_colors_at(self.params.depth.min(self.computed), range, colors);
    }

    /// The colours of the points in `range` at depth `shown` (at most `computed`),
    /// appended to `colors`.
    fn append_colors_at(&self, shown: u32, range: Range<usize>, colors: &mut Vec<Color>) {
        colors.par_extend(range.into_par_iter().map(self.color_at(shown)));
    }

    /// Point id -> its colour at depth `shown` (at most `computed`).
    fn color_at(&self, shown: u32) -> impl Fn(usize) -> Color + Sync + '_ {
        let stride = self.stride();
        // Record k holds level k + 2; the levels deeper than shown are taken off.
        let drop = (shown.max(1) - 1) as usize..self.computed.saturating_sub(1) as usize;
        debug_assert!(drop.is_empty() || self.keep_levels, "levels {drop:?} taken off, but none were kept");
        move |p| {
            let mut c = self.points[p].sum;
            if !drop.is_empty() {
                for level in &self.levels[p * stride..][drop.clone()] {
                    c -= decode_level(level);
                }
            }
            c
        }
    }

    /// Level records per point: levels `2..=computed`, or up to the planned
    /// depth, and at least one slot; none when they are not kept.
    fn stride(&self) -> usize {
        self.stride_for(self.computed.max(self.planned_depth))
    }

    fn stride_for(&self, depth: u32) -> usize {
        if self.keep_levels { depth.saturating_sub(1).max(1) as usize } else { 0 }
    }

    /// Forgets every point's colour, to trace the points again from their eye rays
    /// with level records from now on: how a session without them lowers the depth
    /// (or runs an `auto` step, which reads level 1).
    fn start_points_over(&mut self) {
        self.keep_levels = true;
        self.computed = 0;
        self.level_costs.clear();
        self.levels = Vec::new();
        self.pending = PendingChunks::default();
        self.kept_image = None;
        self.points.par_iter_mut().for_each(|p| *p = Point::default());
    }

    /// Cell mode from scratch: root cells of side `root`, their corners the only
    /// points, nothing traced yet (the step's deepening traces them).
    fn restart_cells(&mut self, root: crescendo_refine::CellSize) {
        let cells = Cells::new(self.width, self.height, root);
        let n = cells.points_len();
        self.points = vec![Point::default(); n];
        self.positions = (0..n as u32).map(|p| cells.film_position(p).to_array()).collect();
        self.levels = Vec::new();
        self.computed = 0;
        self.level_costs.clear();
        self.pending = PendingChunks::default();
        self.auto_queue = None;
        self.kept_image = None;
        self.cells = Some(CellState::new(cells));
    }

    /// Splits cells until every one in the region is homogeneous (and passes the
    /// inclusion test) or as small as allowed, tracing the new points as it goes.
    fn refine(&mut self, params: &WidthParams, rays: &mut RayCounts) -> Refinement {
        let mut state = self.cells.take().expect("cell mode has cells");
        let scope = Scope::new(params, self.width, self.height);
        let mut colors = self.point_colors(0..self.points.len());
        let mut report = Refinement::default();
        let mut work = state.eligible_leaves(&scope);
        while !work.is_empty() {
            let (verdicts, _) = state.test(&work, &colors, params, &self.tracer, &self.camera, &mut report);
            let applied = state.apply(&work, &verdicts, &scope, &mut report);
            self.trace_applied(&mut state, &applied, rays, &mut colors, &mut report);
            work = applied.next;
        }
        self.cells = Some(state);
        report
    }

    /// Traces the points a pass's splits made and appends their colours.
    fn trace_applied(
        &mut self,
        state: &mut CellState,
        applied: &Applied,
        rays: &mut RayCounts,
        colors: &mut Vec<Color>,
        report: &mut Refinement,
    ) {
        if applied.new_points.is_empty() {
            return;
        }
        // A long list is no faster than the BVH (SPD gears' 16-pixel cells have 183
        // candidates on average, and take the same time either way).
        let candidates: Vec<_> = match self.candidate_eye_rays {
            true => applied.candidates.iter().filter(|(_, c)| c.len() <= MAX_EYE_CANDIDATES).cloned().collect(),
            false => Vec::new(),
        };
        report.candidate_eye_rays += candidates.iter().map(|(points, _)| points.len() as u64).sum::<u64>();
        *rays += self.trace_new(state, applied.new_points.clone(), &candidates);
        self.append_point_colors(applied.new_points.clone(), colors);
    }

    /// Appends points `range` (just made by splits) and traces them to the depth
    /// reached, levels `1..=computed`, like every older point. The eye rays of the
    /// points in `candidates` are intersected with their cell's candidate objects only.
    fn trace_new(
        &mut self,
        state: &mut CellState,
        range: Range<usize>,
        candidates: &[(Range<u32>, Arc<PyramidContents>)],
    ) -> RayCounts {
        debug_assert_eq!(range.start, self.points.len());
        let stride = self.stride();
        self.points.resize(range.end, Point::default());
        self.positions.extend(range.clone().map(|p| state.cells.film_position(p as u32).to_array()));
        self.levels.resize(range.end * stride, Record::default());
        let within = (!candidates.is_empty()).then(|| Self::eye_candidates(range.clone(), candidates));
        let mut eye_hits = Vec::with_capacity(range.len());
        let first = range.start;
        let rays = self.walk_points(range, 1, self.computed, stride, within.as_deref(), Some(&mut eye_hits)).0;
        state.record_hits(first, eye_hits);
        rays
    }

    /// For each point of `range`, the candidates of the pyramid it lies in, if any
    /// (the others' eye rays go through the BVH).
    fn eye_candidates(
        range: Range<usize>,
        candidates: &[(Range<u32>, Arc<PyramidContents>)],
    ) -> Vec<Option<&PyramidContents>> {
        let mut within = vec![None; range.len()];
        for (points, contents) in candidates {
            within[points.start as usize - range.start..points.end as usize - range.start].fill(Some(&**contents));
        }
        within
    }

    /// Shades levels `computed+1..=to` of every sample whose tree goes on.
    fn deepen(&mut self, to: u32) -> (RayCounts, u64) {
        let from = self.computed + 1;
        let (old_stride, new_stride) = (self.stride(), self.stride_for(to.max(self.planned_depth)));
        if self.levels.is_empty() || new_stride != old_stride {
            widen(&mut self.levels, self.points.len(), old_stride, new_stride);
        }
        // In cell mode the first walk meets every eye hit the inclusion test will ask for.
        let mut eye_hits = (from == 1 && self.cells.is_some()).then(Vec::new);
        let (total, skipped) = self.walk_points(0..self.points.len(), from, to, new_stride, None, eye_hits.as_mut());
        if let (Some(hits), Some(state)) = (eye_hits, self.cells.as_mut()) {
            state.record_hits(0, hits);
        }
        self.computed = to;
        let levels = (to - from + 1) as usize;
        let per_level = total.total() as f64 / self.points.len().max(1) as f64 / levels as f64;
        self.level_costs.truncate(from as usize - 1);
        self.level_costs.resize(to as usize, LevelCost { rays_per_point: per_level, alone: levels == 1 });
        (total, skipped)
    }

    /// Walks levels `from..=to` of the points in `range`, keeping their pending rays
    /// within the budget. Deepening (`from > 1`) walks every point; a walk from the eye
    /// may also cover only the newest points (a suffix), which may share their first
    /// chunk with older points: that chunk's kept rays are then extended with theirs,
    /// or, if it was not kept, it stays unkept (its older points have no rays there).
    /// `within`, indexed from `range.start`, gives the candidates an eye ray can only
    /// hit; a walk from the eye appends every point's eye hit to `eye_hits` if given.
    fn walk_points(
        &mut self,
        range: Range<usize>,
        from: u32,
        to: u32,
        stride: usize,
        within: Option<&[Option<&PyramidContents>]>,
        mut eye_hits: Option<&mut Vec<EyeHit>>,
    ) -> (RayCounts, u64) {
        debug_assert!(from == 1 || range == (0..self.points.len()), "deepening walks every point");
        debug_assert_eq!(range.end, self.points.len(), "a walk ends with the newest point");
        debug_assert!(from == 1 || eye_hits.is_none(), "only a walk from the eye meets every eye hit");
        let budget = self.params.reuse;
        // Emptied vectors for the pieces to fill: the spares, then each vector of
        // kept rays as soon as its piece has walked from it, so that a step's rays
        // mostly go where the last step's were instead of into fresh pages.
        let pool = Mutex::new(self.pending.take_spares());
        let ctx = ChunkContext {
            tracer: &self.tracer,
            camera: &self.camera,
            from,
            to,
            stride,
            width: self.width,
            encoding: self.kept_image.as_ref().map_or(Encoding::Linear, |d| d.encoding),
            // No announced step goes deeper than the plan: rays below it would never be used.
            collect: budget > 0 && (self.planned_depth == 0 || to < self.planned_depth),
            eye_hits: eye_hits.is_some(),
            pool: &pool,
        };
        let mut total = RayCounts::default();
        let mut skipped = 0;
        // Chunks go in batches so the rays kept for the next step are decided in
        // point order, whatever the thread count, and never exceed the budget.
        let first_chunk = range.start / CHUNK;
        let last_chunk = range.end.div_ceil(CHUNK);
        // A batch's rays wait beside the kept ones until the batch is decided:
        // at one ray a point they take at most a quarter of the budget. With
        // nothing to keep, or room enough, every chunk is one batch, which leaves
        // the threads one barrier to wait at instead of one a batch.
        let batch_chunks = if ctx.collect {
            (budget / (4 * CHUNK as u64 * RAY_BYTES)).clamp(MIN_BATCH_CHUNKS as u64, usize::MAX as u64) as usize
        } else {
            usize::MAX
        };
        for batch in (first_chunk..last_chunk).step_by(batch_chunks) {
            let chunks = batch..batch.saturating_add(batch_chunks).min(last_chunk);
            let span = (chunks.start * CHUNK).max(range.start)..(chunks.end * CHUNK).min(range.end);
            let mut old: Vec<Option<Vec<PendingRay>>> = chunks.clone().map(|c| self.pending.take(c)).collect();
            // Pieces never cross a chunk: whole chunks when the batch has tasks
            // enough, else of at most PIECE points, so that a few points (the first
            // image's corners, a refinement pass) still spread over the threads.
            // Each piece gets the kept rays of its own points.
            let piece_len = if span.len() >= WHOLE_CHUNK_PIECES * CHUNK { CHUNK } else { PIECE };
            // Deepening walks every point: a piece of a whole chunk then owns its kept rays.
            let mut whole = if from > 1 && piece_len == CHUNK { std::mem::take(&mut old) } else { Vec::new() };
            let mut pieces = Vec::new();
            let mut points = &mut self.points[span.clone()];
            // Listed in cell mode; in pixel mode each point's is its pixel's centre.
            let mut positions = if self.width_params.is_some() { &self.positions[span.clone()] } else { &[] };
            let mut levels = &mut self.levels[span.start * stride..span.end * stride];
            // Deepening every pixel-mode point from the level the kept image shows.
            let mut display: &mut [u8] = match self.kept_image.as_mut() {
                Some(d) if from == self.computed + 1 && self.cells.is_none() => {
                    &mut d.image.bytes[span.start * 3..span.end * 3]
                }
                _ => &mut [],
            };
            let mut at = span.start;
            while at < span.end {
                let chunk = at / CHUNK;
                let end = (at + piece_len).min((chunk + 1) * CHUNK).min(span.end);
                let (p, rest) = std::mem::take(&mut points).split_at_mut(end - at);
                points = rest;
                let (xy, rest) = positions.split_at(if positions.is_empty() { 0 } else { end - at });
                positions = rest;
                let (l, rest) = std::mem::take(&mut levels).split_at_mut((end - at) * stride);
                levels = rest;
                let shown = if display.is_empty() { 0 } else { (end - at) * 3 };
                let (d, rest) = std::mem::take(&mut display).split_at_mut(shown);
                display = rest;
                let (kept, owned) = match whole.get_mut(chunk - chunks.start) {
                    Some(rays) => (None, rays.take()),
                    None => {
                        let kept = old[chunk - chunks.start].as_deref().map(|rays| {
                            let lo = rays.partition_point(|r| (r.sample as usize) < at);
                            let hi = rays.partition_point(|r| (r.sample as usize) < end);
                            &rays[lo..hi]
                        });
                        (kept, None)
                    }
                };
                let within = within.map(|h| &h[at - range.start..end - range.start]);
                pieces.push(Piece {
                    chunk,
                    first: at,
                    points: p,
                    positions: xy,
                    levels: l,
                    display: d,
                    kept,
                    owned,
                    within,
                });
                at = end;
            }
            let results: Vec<(usize, ChunkResult)> =
                pieces.into_par_iter().map(|piece| (piece.chunk, ctx.chunk(piece))).collect();
            for (_, r) in &results {
                total += r.counts;
                skipped += r.skipped;
                if let Some(hits) = eye_hits.as_deref_mut() {
                    hits.extend_from_slice(&r.eye_hits);
                }
            }
            if !ctx.collect {
                continue;
            }
            // Each chunk's pieces joined in point order; the rays of a chunk walked
            // as one piece are moved, not copied.
            let mut results = results.into_iter().peekable();
            // The chunks walked whole gave their kept rays to the pool already.
            old.resize_with(chunks.len(), || None);
            for (c, old) in chunks.zip(old) {
                let mut rays: Option<Vec<PendingRay>> = None;
                while let Some((_, r)) = results.next_if(|(chunk, _)| *chunk == c) {
                    match rays.as_mut() {
                        None => rays = Some(r.pending),
                        Some(joined) => {
                            joined.extend_from_slice(&r.pending);
                            ctx.give_back(r.pending);
                        }
                    }
                }
                let rays = rays.unwrap_or_default();
                if c * CHUNK >= range.start {
                    if let Some(refused) = self.pending.offer(c, rays, budget) {
                        ctx.give_back(refused);
                    }
                    if let Some(old) = old {
                        ctx.give_back(old);
                    }
                } else if let Some(mut kept) = old {
                    // Older points of this chunk keep their rays; the new ones follow
                    // them, in sample order.
                    kept.extend_from_slice(&rays);
                    ctx.give_back(rays);
                    if let Some(refused) = self.pending.offer(c, kept, budget) {
                        ctx.give_back(refused);
                    }
                }
            }
        }
        // What the pool still holds stays a spare, as far as the budget allows.
        for rays in pool.into_inner().expect("no walk panicked") {
            self.pending.recycle(rays, budget);
        }
        (total, skipped)
    }
}

/// What shading one level cost, per sample point (re-traced rays included).
#[derive(Clone, Copy, Debug)]
struct LevelCost {
    rays_per_point: f64,
    /// Shaded on its own: when several levels were shaded in one walk, each is
    /// given an equal share.
    alone: bool,
}

/// The longest candidate list an eye ray is intersected with instead of the BVH.
const MAX_EYE_CANDIDATES: usize = 64;

/// Points per unit of kept rays (all of a chunk's rays are kept, or none).
const CHUNK: usize = 4096;
/// Chunks walked in parallel between two decisions on what to keep, at least.
const MIN_BATCH_CHUNKS: usize = 16;
/// Points per parallel task, at most, in a batch of fewer than
/// `WHOLE_CHUNK_PIECES` chunks' points.
const PIECE: usize = 256;
/// Chunks' worth of points from which a batch's tasks are its whole chunks.
const WHOLE_CHUNK_PIECES: usize = 4;

/// Spreads per-point level records to a wider stride in place, the new levels
/// zeroed: moving from the last point back never overwrites a record not yet moved.
fn widen(levels: &mut Vec<Record>, points: usize, old: usize, new: usize) {
    if levels.is_empty() {
        *levels = vec![Record::default(); points * new];
        return;
    }
    levels.resize(points * new, Record::default());
    for i in (0..points).rev() {
        levels.copy_within(i * old..(i + 1) * old, i * new);
        levels[i * new + old..(i + 1) * new].fill(Record::default());
    }
}

/// One level's contribution to a point: R, G, B as the bits of half floats.
/// Plain integers, so that a new buffer of them comes zeroed from the
/// allocator, its pages first touched by the parallel walk that fills them.
type Record = [u16; 3];

fn encode_level(c: Color) -> Record {
    [f16::from_f32(c.x).to_bits(), f16::from_f32(c.y).to_bits(), f16::from_f32(c.z).to_bits()]
}

fn decode_level(r: &Record) -> Color {
    Color::new(f16::from_bits(r[0]).to_f32(), f16::from_bits(r[1]).to_f32(), f16::from_bits(r[2]).to_f32())
}

struct ChunkContext<'s, 'a> {
    tracer: &'s Tracer<'a>,
    camera: &'s CameraRays,
    from: u32,
    to: u32,
    stride: usize,
    /// The image's width, for pixel-mode points' positions.
    width: u32,
    /// How the kept 8-bit image is encoded, when a piece has its pixels.
    encoding: Encoding,
    collect: bool,
    /// Record each point's eye hit ([`ChunkResult::eye_hits`]).
    eye_hits: bool,
    /// Emptied vectors of kept rays, to fill again.
    pool: &'s Mutex<Vec<Vec<PendingRay>>>,
}

/// Consecutive points of one chunk, walked as one task.
struct Piece<'p> {
    chunk: usize,
    /// Index of the first point.
    first: usize,
    points: &'p mut [Point],
    /// Their film positions; empty in pixel mode ([`pixel_centre`]).
    positions: &'p [[f32; 2]],
    levels: &'p mut [Record],
    /// Their pixels of the kept 8-bit image, to rewrite; empty when there is none.
    display: &'p mut [u8],
    /// The kept rays of these points, if their chunk was kept.
    kept: Option<&'p [PendingRay]>,
    /// Or all of their chunk's kept rays, when the piece is the whole chunk:
    /// emptied into the pool once walked.
    owned: Option<Vec<PendingRay>>,
    /// The candidates an eye ray can only hit, per point.
    within: Option<&'p [Option<&'p PyramidContents>]>,
}

struct ChunkResult {
    counts: RayCounts,
    skipped: u64,
    pending: Vec<PendingRay>,
    /// Each point's eye hit, in point order, when asked for.
    eye_hits: Vec<EyeHit>,
}

impl ChunkContext<'_, '_> {
    /// Walks consecutive points of one chunk.
    fn chunk(&self, piece: Piece) -> ChunkResult {
        let Piece { first, points, positions, levels, display, kept, owned, within, .. } = piece;
        let mut pending = Vec::new();
        if self.collect {
            pending = self.pool.lock().expect("no walk panicked").pop().unwrap_or_default();
            // A fresh vector gets room for a ray a point (most trees spawn fewer,
            // and the pages it does not fill are never touched); one from the pool
            // grows from its room, if it must.
            if pending.capacity() == 0 {
                pending.reserve(points.len());
            }
        }
        let mut result = ChunkResult {
            counts: RayCounts::default(),
            skipped: 0,
            pending,
            eye_hits: Vec::with_capacity(if self.eye_hits { points.len() } else { 0 }),
        };
        let mut contributions = [Color::ZERO; MAX_DEPTH as usize];
        let contributions = &mut contributions[..(self.to - self.from + 1) as usize];
        let mut shadows = ShadowCache::default();
        let stride = self.stride;
        match owned.as_deref().or(kept) {
            // The kept rays, in sample order, belong to exactly the points whose
            // tree goes on: the others are skipped without being read.
            Some(rays) if self.from > 1 => {
                let mut walked = 0;
                for group in rays.chunk_by(|a, b| a.sample == b.sample) {
                    let k = group[0].sample as usize - first;
                    let record = &mut levels[k * stride..(k + 1) * stride];
                    self.walk_point(
                        group[0].sample,
                        &mut points[k],
                        record,
                        contributions,
                        &mut shadows,
                        &mut result,
                        |walk| {
                            for ray in group {
                                self.tracer.walk_from_pending(ray, walk);
                            }
                        },
                    );
                    self.show(display, k, points[k].sum);
                    walked += 1;
                }
                result.skipped = (points.len() - walked) as u64;
            }
            _ => {
                for (k, point) in points.iter_mut().enumerate() {
                    if self.from > 1 && !point.is_open() {
                        result.skipped += 1;
                        continue;
                    }
                    let [x, y] = if positions.is_empty() { pixel_centre(first + k, self.width) } else { positions[k] };
                    let eye = self.camera.ray(x, y);
                    let candidates = within.and_then(|w| w[k]);
                    let record = &mut levels[k * stride..(k + 1) * stride];
                    self.walk_point(
                        (first + k) as u32,
                        point,
                        record,
                        contributions,
                        &mut shadows,
                        &mut result,
                        |walk| match candidates {
                            Some(c) => {
                                let hit = self.tracer.aggregate.intersect_candidates(&eye, c);
                                self.tracer.walk_from_eye_hit(&eye, hit, walk)
                            }
                            None => self.tracer.walk_from_eye(&eye, walk),
                        },
                    );
                    self.show(display, k, point.sum);
                }
            }
        }
        // A walk that keeps no rays (the plan's last) has no vector to refill: it frees them.
        if let Some(rays) = owned.filter(|_| self.collect) {
            self.give_back(rays);
        }
        result
    }

    /// Empties a vector of kept rays into the pool, for a later piece to fill.
    fn give_back(&self, mut rays: Vec<PendingRay>) {
        rays.clear();
        self.pool.lock().expect("no walk panicked").push(rays);
    }

    /// Rewrites point `k`'s pixel of the kept 8-bit image, if the piece has its pixels.
    fn show(&self, display: &mut [u8], k: usize, color: Color) {
        if !display.is_empty() {
            quantize(&[color], self.encoding, &mut display[3 * k..3 * k + 3]);
        }
    }

    /// Walks one point's levels `from..=to` with `trace`, and adds what they found
    /// to the point.
    #[allow(clippy::too_many_arguments)] // one point's share of the chunk's state
    fn walk_point(
        &self,
        sample: u32,
        point: &mut Point,
        record: &mut [Record],
        contributions: &mut [Color],
        shadows: &mut ShadowCache,
        result: &mut ChunkResult,
        trace: impl FnOnce(&mut LevelWalk),
    ) {
        contributions.fill(Color::ZERO);
        let mut walk = LevelWalk {
            from: self.from,
            to: self.to,
            sample,
            levels: contributions,
            counts: &mut result.counts,
            shadows,
            pending: self.collect.then_some(&mut result.pending),
            known_open: point.open_paths,
            open_paths: 0,
            open_weight: 0.0,
            eye_hit: EyeHit::Unknown,
        };
        trace(&mut walk);
        if self.eye_hits {
            result.eye_hits.push(walk.eye_hit);
        }
        point.open_paths = walk.open_paths;
        point.open_weight = walk.open_weight;
        for (j, c) in contributions.iter().enumerate() {
            point.sum += *c;
            let level = self.from as usize + j;
            // Without records (`stride` 0) the sum is all a point keeps.
            if level >= 2 && !record.is_empty() {
                record[level - 2] = encode_level(*c);
            }
        }
    }
}

/// The 8-bit image of the deepest level computed, as [`Session::rgb8_into`] gives it.
struct KeptImage {
    encoding: Encoding,
    image: Rgb8Image,
}

/// A pixel-mode point's film position: its pixel's centre.
fn pixel_centre(point: usize, width: u32) -> [f32; 2] {
    let w = width as usize;
    [(point % w) as f32 + 0.5, (point / w) as f32 + 0.5]
}
