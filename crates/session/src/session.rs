use crate::auto::{AutoProgress, AutoReport, KeptQueue};
use crate::control::{Flow, PixelRect, Progress};
use crate::params::{ParamChange, Params, ParamsInForce, Reconstruction, WidthParams};
use crate::store::{Frontier, Layout, Point, PointStore, Record};
use crate::walk::Walk;
use crate::width::{CellState, Pass, Refinement, SceneLighting, Surfaces};
use crescendo_film::{Encoding, Image, Rgb8Image, quantize};
use crescendo_refine::{Cells, Rule, reconstruct_with};
use crescendo_scene::Color;
use crescendo_tracer::{CameraRays, RayCounts, Tracer, Window};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// What a cell takes: itself, what the inclusion test remembers of it, its
/// place in a split group and in `auto`'s queue.
const CELL_BYTES: u64 = (std::mem::size_of::<crescendo_refine::Cell>() + 1 + 2 * 8 + 4 + 16 + 4) as u64;
/// The most points a split makes: the centre and four edge midpoints.
const MAX_SPLIT_POINTS: u64 = 5;
use std::time::{Duration, Instant};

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
    /// Cells this step split only because of the inclusion test of the eye rays (their
    /// boundary was homogeneous).
    pub inclusion_splits: u64,
    /// Cells this step split only because of the secondary inclusion test: homogeneous,
    /// nothing in their pyramid, but something in their shadow or reflected rays.
    pub secondary_splits: u64,
    /// Homogeneous cells this step gave the inclusion test (a pyramid query each).
    pub inclusion_tests: u64,
    /// Eye rays of this step (among `rays.eye`) intersected with the candidate
    /// objects of their cell instead of the whole BVH.
    pub candidate_eye_rays: u64,
    /// Pixels whose eye ray this step followed to its first hit, to place the edges
    /// of mixed cells (`reconstruct=edges`): no shading, no shadow or secondary ray.
    pub edge_probes: u64,
    /// What an `auto` step did; `None` for the other steps.
    pub auto: Option<AutoReport>,
    /// Whether the step left cells unsplit because more would pass the session's
    /// memory limit ([`Session::set_memory_limit`]).
    pub memory_limited: bool,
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
///
/// A step runs at once ([`Session::step`]) or incrementally: [`Session::begin`] sets
/// its parameters, and [`Session::run`] works in bounded batches, telling a callback
/// after each which pixels changed and stopping when it says so; the next `run` goes
/// on from there, and a step stopped any number of times ends with the image it would
/// have made in one go.
pub struct Session<'a> {
    pub(crate) tracer: Tracer<'a>,
    /// The scene's lights and materials as the secondary inclusion test sees them.
    pub(crate) lighting: SceneLighting,
    /// The scene's surfaces, once the edge-aware reconstruction asks for them.
    pub(crate) surfaces: std::sync::OnceLock<Vec<u32>>,
    pub(crate) camera: CameraRays,
    /// The part of the frame the session renders; its size is `width x height`.
    pub(crate) window: Window,
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) params: Params,
    /// The width parameters in force; `None` in pixel mode.
    pub(crate) width_params: Option<WidthParams>,
    pub(crate) store: PointStore,
    /// The cells, in cell mode.
    pub(crate) cells: Option<CellState>,
    /// Whether eye rays inside a cell's pyramid are intersected with its candidates only.
    pub(crate) candidate_eye_rays: bool,
    /// The last `auto` step's queue, for the next to pick up.
    pub(crate) auto_queue: Option<KeptQueue>,
    /// In pixel mode, once [`Session::rgb8_into`] has been asked for the deepest
    /// level computed: that image, which each deeper walk keeps up to date.
    kept_image: Option<KeptImage>,
    /// The step begun and not yet finished.
    pub(crate) ongoing: Option<Ongoing>,
    pub(crate) steps: usize,
    /// The most bytes width refinement may grow the session to.
    memory_limit: Option<u64>,
}

/// What announced steps ask of the point store.
struct Planned {
    /// The deepest level they reach.
    depth: u32,
    /// Whether they need each level's record: to lower the depth, and for `auto`
    /// steps, which value the next level by the light the eye rays found.
    levels: bool,
    /// The largest `reuse` budget among them.
    reuse: u64,
}

impl Planned {
    fn new(params: &Params, depth: u32, changes: &[ParamChange]) -> Planned {
        let mut params = params.clone();
        let mut planned = Planned { depth, levels: false, reuse: params.reuse };
        for change in changes {
            params.apply(change);
            planned.levels |= params.depth < planned.depth || change.auto;
            planned.depth = planned.depth.max(params.depth);
            planned.reuse = planned.reuse.max(params.reuse);
        }
        planned
    }
}

/// A step begun: what it has done so far, and where it stands.
#[derive(Serialize, Deserialize)]
pub(crate) struct Ongoing {
    pub auto: bool,
    pub elapsed: Duration,
    pub rays: RayCounts,
    pub finished_skipped: u64,
    pub refinement: Refinement,
    /// A fixed step's width refinement: `None` before it starts, then the pass under
    /// way, until one leaves nothing to test.
    pub pass: Option<Option<Pass>>,
    pub auto_progress: AutoProgress,
    /// Cells were left unsplit at the memory limit.
    pub memory_limited: bool,
}

/// The memory a session starts with, one point a pixel, made apart from it so that
/// a caller may have its pages faulted in while it builds the BVH (on another
/// thread: the build is serial), instead of before the first step.
pub struct SessionMemory {
    window: Window,
    points: Vec<Point>,
}

impl SessionMemory {
    /// None at all, for a session whose points come from elsewhere (a checkpoint).
    pub(crate) fn empty(window: Window) -> Self {
        SessionMemory { window, points: Vec::new() }
    }

    /// For a session of the whole `width x height` frame.
    pub fn new(width: u32, height: u32) -> Self {
        Self::window(Window::whole(width, height))
    }

    /// For a session of a window of the frame (a tile of a larger picture).
    pub fn window(window: Window) -> Self {
        let n = window.size.0 as usize * window.size.1 as usize;
        // Built in parallel: faulting in their pages is most of the cost.
        SessionMemory { window, points: (0..n).into_par_iter().map(|_| Point::default()).collect() }
    }
}

impl<'a> Session<'a> {
    pub fn new(tracer: Tracer<'a>, width: u32, height: u32) -> Self {
        Self::with_memory(tracer, SessionMemory::new(width, height))
    }

    /// [`Session::new`] with its memory made already.
    pub fn with_memory(tracer: Tracer<'a>, memory: SessionMemory) -> Self {
        let SessionMemory { window, points } = memory;
        let camera = CameraRays::window(&tracer.scene.camera, &window);
        let (width, height) = window.size;
        Session {
            lighting: SceneLighting::new(tracer.scene),
            surfaces: std::sync::OnceLock::new(),
            tracer,
            camera,
            window,
            width,
            height,
            params: Params::default(),
            width_params: None,
            store: PointStore::new(points, Layout::Pixels { width }),
            cells: None,
            candidate_eye_rays: true,
            auto_queue: None,
            kept_image: None,
            ongoing: None,
            steps: 0,
            memory_limit: None,
        }
    }

    /// The most bytes the session may hold ([`Session::memory`]): width
    /// refinement splits no cell that would take it past them, and says so
    /// ([`StepReport::memory_limited`]; an `auto` step stops with [`crate::Stop::Memory`]).
    /// Decided from counts, so the same on any thread count. `None`: no limit.
    pub fn set_memory_limit(&mut self, bytes: Option<u64>) {
        self.memory_limit = bytes;
    }

    /// About the bytes the session holds: its points with what each keeps, its
    /// cells with what the tests remember of each, and its kept rays.
    pub fn memory(&self) -> u64 {
        let cells =
            self.cells.as_ref().map_or(0, |c| c.cells.len() as u64 * CELL_BYTES + c.reached_bytes() + c.label_bytes());
        self.store.len() as u64 * self.point_bytes() + cells + self.store.kept.held()
    }

    /// How many more cell splits fit in the memory limit.
    /// Each new point may also keep its open rays, up to `2^computed` of them (the
    /// children of its deepest level's rays), until `reuse` is reached.
    pub(crate) fn splits_that_fit(&self) -> usize {
        let Some(limit) = self.memory_limit else { return usize::MAX };
        let room = limit.saturating_sub(self.memory());
        let split = MAX_SPLIT_POINTS * self.point_bytes() + 4 * CELL_BYTES;
        let kept = MAX_SPLIT_POINTS * (1u64 << self.store.computed.min(16)) * crate::kept_rays::RAY_BYTES;
        let kept_room = self.params.reuse.saturating_sub(self.store.kept.held());
        let fit = (room / (split + kept)).max(room.saturating_sub(kept_room) / split);
        fit.try_into().unwrap_or(usize::MAX)
    }

    /// What a point takes: its record, its level records, and in cell mode its
    /// film position, lattice key and eye hit.
    fn point_bytes(&self) -> u64 {
        let cell_mode = if self.cells.is_some() { 8 + 8 + std::mem::size_of::<crescendo_tracer::EyeHit>() } else { 0 };
        (self.bytes_per_point() + cell_mode) as u64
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
        (0..self.store.len()).map(|p| self.store.position(p))
    }

    /// The part of the frame the session renders.
    pub fn window(&self) -> Window {
        self.window
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    /// The camera the session sees through: its scene's.
    pub fn camera(&self) -> &crescendo_scene::Camera {
        &self.tracer.scene.camera
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// Bytes the session holds per sample point, kept rays apart.
    pub fn bytes_per_point(&self) -> usize {
        std::mem::size_of::<Point>() + std::mem::size_of::<Record>() * self.store.stride()
    }

    /// Announces the steps about to run, so that the per-point level records are
    /// laid out once, wide enough for the deepest of them, rather than spread
    /// again at every deeper step (or not kept at all, when no step lowers the
    /// depth and none is `auto`), and so that the walk reaching that depth keeps
    /// no rays for a deeper one. Steps not announced still work: one deeper than
    /// the plan re-traces what would have been kept, and one that needs the
    /// records the plan did without traces the points again from their eye rays.
    pub fn plan(&mut self, changes: &[ParamChange]) {
        let planned = Planned::new(&self.params, self.store.planned_depth, changes);
        self.store.planned_depth = planned.depth;
        if self.store.deepest() == 0 {
            self.store.keep_levels = planned.levels;
        }
    }

    /// The bytes a fresh `width x height` session announced `changes`
    /// ([`Session::plan`]) takes before width refinement adds points: a point a
    /// pixel with its level records, and the most the steps let it keep of rays
    /// for the next level (`reuse`). Cells below a pixel add to it as they split.
    pub fn memory_at_start(width: u32, height: u32, changes: &[ParamChange]) -> u64 {
        let planned = Planned::new(&Params::default(), 0, changes);
        let stride = if planned.levels { planned.depth.saturating_sub(1).max(1) as u64 } else { 0 };
        let per_point = std::mem::size_of::<Point>() as u64 + std::mem::size_of::<Record>() as u64 * stride;
        let points = width as u64 * height as u64;
        // A point's tree has at most 2^(d-1) rays at level d, the deepest kept for.
        let rays = points.saturating_mul(1 << planned.depth.clamp(1, 20).saturating_sub(1));
        points * per_point + planned.reuse.min(rays.saturating_mul(crate::kept_rays::RAY_BYTES))
    }

    /// Changes the parameters and brings the image to them: first the depth (every
    /// point deepened), then, in cell mode, the width (cells split and their new
    /// points traced at the depth reached). An `auto` step instead grows depth and
    /// width together, by priority, within its budget and time (`auto.rs`).
    pub fn step(&mut self, change: &ParamChange) -> StepReport {
        self.begin(change);
        self.run(&mut |_| Flow::Continue).expect("a step not stopped runs to its end")
    }

    /// Begins a step: sets its parameters, which the image shows at once where no
    /// tracing is needed (a lower depth), and leaves the work to [`Session::run`].
    /// A step begun before and not finished is left where it stands: what it did is
    /// kept, and the new step goes on from there. Returns the pixels the new
    /// parameters changed at once (no batch reports those).
    pub fn begin(&mut self, change: &ParamChange) -> PixelRect {
        self.ongoing = None;
        let shown = self.params.depth.min(self.store.deepest());
        let points = self.store.len();
        let rule_before = self.width_params.as_ref().map(|w| w.reconstruct);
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
        let deepest = self.store.deepest();
        if !self.store.keep_levels && (self.params.depth < deepest || change.auto && deepest > 1) {
            self.store.start_over_with_levels();
            self.kept_image = None;
        }
        self.store.kept.shrink_to(self.params.reuse);
        // If the reconstruction turned to `edges`, its edges are placed at once.
        let rule = self.width_params.as_ref().map(|w| w.reconstruct);
        let mut refinement = Refinement::default();
        let placed = self.probe_edges(&mut refinement);
        self.ongoing = Some(Ongoing {
            auto: change.auto,
            elapsed: Duration::ZERO,
            rays: RayCounts::default(),
            finished_skipped: 0,
            refinement,
            pass: None,
            auto_progress: AutoProgress::default(),
            memory_limited: false,
        });
        // The points started again, the depth each shows changed, or the rule that
        // draws them: everywhere.
        let restarted = self.store.len() != points || self.store.deepest() == 0 || rule != rule_before;
        match restarted || self.params.depth.min(self.store.deepest()) != shown {
            true => PixelRect::whole(self.width, self.height),
            false => placed,
        }
    }

    /// Runs the step begun, batch by batch, calling `after_batch` after each with what
    /// it changed; stops there when it says [`Flow::Stop`]. Returns the step's report
    /// once it has finished; `None` when stopped before (or when no step was begun).
    pub fn run(&mut self, after_batch: &mut dyn FnMut(&Progress) -> Flow) -> Option<StepReport> {
        let mut ongoing = self.ongoing.take()?;
        let start = Instant::now();
        let flow = self.advance(&mut ongoing, start, after_batch);
        if flow == Flow::Stop {
            ongoing.elapsed += start.elapsed();
            self.ongoing = Some(ongoing);
            return None;
        }
        // The step's image has its edges placed: one more batch.
        let placed = self.probe_edges(&mut ongoing.refinement);
        if !placed.is_empty() {
            after_batch(&Progress { changed: placed, rays: ongoing.rays });
        }
        ongoing.elapsed += start.elapsed();
        Some(self.report(ongoing))
    }

    /// Places the edges of the image drawn next (`reconstruct=edges`: probes the
    /// pixels of mixed leaves not probed yet). A step does it when it finishes; a
    /// caller that draws a step stopped part-way (the viewer) calls this first. The
    /// probes count in the step under way. Not done at every stop, since a caller
    /// that only saves a checkpoint there would probe leaves soon split again.
    /// Returns the pixels it changed.
    pub fn place_edges(&mut self) -> PixelRect {
        let mut probes = Refinement::default();
        let changed = self.probe_edges(&mut probes);
        if let Some(o) = self.ongoing.as_mut() {
            o.refinement.edge_probes += probes.edge_probes;
        }
        changed
    }

    /// Whether a step was begun and has not finished.
    pub fn in_step(&self) -> bool {
        self.ongoing.is_some()
    }

    /// Steps finished so far (the last report's [`StepReport::index`]).
    pub fn steps_done(&self) -> usize {
        self.steps
    }

    fn advance(&mut self, o: &mut Ongoing, start: Instant, after_batch: &mut dyn FnMut(&Progress) -> Flow) -> Flow {
        // A deepening stopped part-way is finished first: the rest builds on every
        // point having the same depth.
        if let Some(f) = self.store.frontier
            && self.deepen(f.to, o, after_batch) == Flow::Stop
        {
            return Flow::Stop;
        }
        if o.auto {
            return self.refine_auto(o, start, after_batch);
        }
        if self.params.depth > self.store.computed && self.deepen(self.params.depth, o, after_batch) == Flow::Stop {
            return Flow::Stop;
        }
        match self.width_params.clone() {
            Some(width) => self.refine(&width, o, after_batch),
            None => Flow::Continue,
        }
    }

    fn report(&mut self, o: Ongoing) -> StepReport {
        self.steps += 1;
        let traced = self.store.traced() as u64;
        let r = o.refinement;
        StepReport {
            index: self.steps,
            params: self.params.clone(),
            width: self.width_params.clone(),
            elapsed: o.elapsed,
            points_traced: traced,
            points_fraction: traced as f64 / (self.width as f64 * self.height as f64).max(1.0),
            rays: o.rays,
            finished_skipped: o.finished_skipped,
            reuse_held: self.store.kept.held(),
            cells: self.cells.as_ref().map_or(0, |c| c.cells.leaf_count() as u64),
            cells_split: r.cells_split,
            inclusion_splits: r.inclusion_splits,
            secondary_splits: r.secondary_splits,
            inclusion_tests: r.inclusion_tests,
            candidate_eye_rays: r.candidate_eye_rays,
            edge_probes: r.edge_probes,
            auto: o.auto.then_some(o.auto_progress.report),
            memory_limited: o.memory_limited,
        }
    }

    /// The image at the depth in force: in pixel mode each pixel's point, the sum of
    /// levels `1..=depth`; in cell mode the points' colours at that depth,
    /// reconstructed from the cells ([`crescendo_refine::reconstruct()`]).
    pub fn image(&self) -> Image {
        let colors = self.point_colors(0..self.store.len());
        let pixels = match &self.cells {
            None => colors,
            Some(state) => {
                let mut pixels = vec![Color::ZERO; self.width as usize * self.height as usize];
                let edges = self.width_params.as_ref().is_some_and(|w| w.reconstruct == Reconstruction::Edges);
                let (points, centres) = match edges {
                    true => (state.point_labels(&self.surfaces()), state.centres()),
                    false => Default::default(),
                };
                let rule = match edges {
                    true => Rule::Edges(state.labels(&points, &centres)),
                    false => Rule::Bilinear,
                };
                reconstruct_with(&state.cells, &colors, rule, &mut pixels);
                pixels
            }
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
        let deepest = self.store.deepest();
        if self.cells.is_some() || self.params.depth < deepest || deepest == 0 {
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
                let color = self.store.color_at(self.params.depth);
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
        for [x, y] in self.positions().take(self.store.traced()) {
            let (i, j) = (x.floor(), y.floor());
            if i >= 0.0 && j >= 0.0 && (i as u32) < out.width && (j as u32) < out.height {
                out.pixels[j as usize * out.width as usize + i as usize] = Color::ONE;
            }
        }
        out
    }

    /// The colours of the points in `range` at the depth in force: each point's sum
    /// with the levels deeper than shown taken off.
    pub(crate) fn point_colors(&self, range: Range<usize>) -> Vec<Color> {
        let mut colors = Vec::new();
        self.store.append_colors_at(self.params.depth, range, &mut colors);
        colors
    }

    /// Cell mode from scratch: root cells of side `root`, their corners the only
    /// points, nothing traced yet (the step's deepening traces them).
    fn restart_cells(&mut self, root: crescendo_refine::CellSize) {
        let cells = Cells::new(self.width, self.height, root);
        let n = cells.points_len();
        let positions = (0..n as u32).map(|p| cells.film_position(p).to_array()).collect();
        let (keep_levels, planned_depth) = (self.store.keep_levels, self.store.planned_depth);
        self.store = PointStore::new(vec![Point::default(); n], Layout::Film(positions));
        self.store.keep_levels = keep_levels;
        self.store.planned_depth = planned_depth;
        self.auto_queue = None;
        self.kept_image = None;
        self.cells = Some(CellState::new(cells));
    }

    /// The scene's surfaces, made the first time they are asked for.
    pub(crate) fn surfaces(&self) -> Surfaces<'_> {
        Surfaces::of(&self.tracer, &self.surfaces)
    }

    /// How far from a point the pixels it changes may lie: its own pixel in pixel
    /// mode; in cell mode those of any cell with it on its boundary.
    pub(crate) fn reach(&self) -> f32 {
        self.cells.as_ref().map_or(0.0, |c| c.cells.root_size().in_pixels())
    }

    /// Tells `after_batch` what the points of `range` changed.
    pub(crate) fn progress(
        &self,
        range: Range<usize>,
        rays: RayCounts,
        after_batch: &mut dyn FnMut(&Progress) -> Flow,
    ) -> Flow {
        let changed = self.store.changed(range, self.width, self.height, self.reach());
        after_batch(&Progress { changed, rays })
    }

    /// Shades levels `computed+1..=to` of every point whose tree goes on, or, after a
    /// deepening to `to` stopped part-way, of the points it had not reached.
    pub(crate) fn deepen(&mut self, to: u32, o: &mut Ongoing, after_batch: &mut dyn FnMut(&Progress) -> Flow) -> Flow {
        let from = self.store.computed + 1;
        let (start, mut counts) = match self.store.frontier {
            Some(f) => {
                debug_assert_eq!(f.to, to, "a stopped deepening is finished first");
                (f.done, f.counts)
            }
            None => {
                self.store.widen_for(to);
                // From here on the records are laid out for `to`.
                self.store.frontier = Some(Frontier { to, done: 0, counts: RayCounts::default() });
                (0, RayCounts::default())
            }
        };
        let n = self.store.len();
        // In cell mode the first walk meets every eye hit the inclusion test will ask for.
        let mut eye_hits = (from == 1 && self.cells.is_some()).then(Vec::new);
        let (width, height, reach, step_rays) = (self.width, self.height, self.reach(), o.rays);
        let display = match (&mut self.kept_image, &self.cells) {
            (Some(d), None) => Some((&mut d.image.bytes[start * 3..n * 3], d.encoding)),
            _ => None,
        };
        let walk = Walk {
            range: start..n,
            from,
            to,
            budget: self.params.reuse,
            within: None,
            eye_hits: eye_hits.as_mut(),
            display,
        };
        let mut flow = Flow::Continue;
        let walked = self.store.walk(&self.tracer, &self.camera, walk, &mut |store, span, so_far| {
            let changed = store.changed(span, width, height, reach);
            let mut rays = step_rays;
            rays += so_far;
            flow = after_batch(&Progress { changed, rays });
            flow
        });
        if let (Some(hits), Some(state)) = (eye_hits, self.cells.as_mut()) {
            state.record_hits(start, hits);
        }
        o.rays += walked.counts;
        o.finished_skipped += walked.skipped;
        counts += walked.counts;
        if walked.end == n {
            self.store.finish_levels(from, to, counts);
        } else {
            self.store.frontier = Some(Frontier { to, done: walked.end, counts });
        }
        flow
    }
}

#[cfg(test)]
mod tests;

/// The 8-bit image of the deepest level computed, as [`Session::rgb8_into`] gives it.
struct KeptImage {
    encoding: Encoding,
    image: Rgb8Image,
}
