use crate::cells::{
    AutoProgress, CellMode, Context, MemoryRoom, Ongoing, RefinementCounts, SceneLighting, finest, surfaces_of,
};
use crate::control::{Flow, PixelRect, Progress};
use crate::params::{DepthParams, ParamChange, WidthParams};
use crate::stats::StepReport;
use crate::store::{Layout, Point, PointStore, Record};
use crate::walk::{Points, Position};
use crescendo_film::Window;
use crescendo_film::{Encoding, Image, Rgb8Image, quantize};
use crescendo_refine::{CellSize, Lattice};
use crescendo_scene::Color;
use crescendo_tracer::{CameraRays, RayCounts, Tracer};
use rayon::prelude::*;
use std::time::{Duration, Instant};

/// A progressive render of one view, refined in depth and, in cell mode, in width.
///
/// In pixel mode (until a step names a width parameter) there is one sample point per
/// pixel centre, point `i` being pixel `i` in row-major order. In cell mode the points
/// are the corners of the cells of a lattice ([`crescendo_refine::Lattice`]), kept in
/// its slots and made as cells split. Entering cell mode, or changing `cell`, starts
/// the points afresh: the cells and their points are made again and traced at the
/// depth in force (pixel-mode points are not carried over).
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
    pub(crate) params: DepthParams,
    pub(crate) store: PointStore,
    pub(crate) mode: Mode,
    /// The finest `min-cell` the announced steps ask for ([`Session::plan`]): the
    /// spacing the lattice's slots are laid out at from the start.
    pub(crate) planned_fine: Option<CellSize>,
    /// Whether eye rays inside a cell's pyramid are intersected with its candidates only.
    pub(crate) candidate_eye_rays: bool,
    /// In pixel mode, once [`Session::rgb8_into`] has been asked for the deepest
    /// level computed: that image, which each deeper walk keeps up to date.
    kept_image: Option<KeptImage>,
    /// The step begun and not yet finished.
    pub(crate) ongoing: Option<Ongoing>,
    pub(crate) steps: usize,
    /// The most bytes width refinement may grow the session to.
    memory_limit: Option<u64>,
}

/// Where the session's points are: one a pixel, or the corners of cells.
pub(crate) enum Mode {
    Pixels,
    Cells(Box<CellMode>),
}

impl Mode {
    pub fn cells(&self) -> Option<&CellMode> {
        match self {
            Mode::Cells(c) => Some(c),
            Mode::Pixels => None,
        }
    }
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
    /// The finest `min-cell` among the steps in cell mode.
    fine: Option<CellSize>,
}

impl Planned {
    fn new(params: &DepthParams, width: Option<&WidthParams>, depth: u32, changes: &[ParamChange]) -> Planned {
        let mut params = params.clone();
        let mut width = width.cloned();
        let mut planned = Planned { depth, levels: false, reuse: params.reuse, fine: None };
        for change in changes {
            params.apply(change);
            planned.levels |= params.depth < planned.depth || change.auto;
            planned.depth = planned.depth.max(params.depth);
            planned.reuse = planned.reuse.max(params.reuse);
            if change.names_width() {
                let w = width.get_or_insert_with(WidthParams::default);
                w.apply(change);
            }
            if let Some(w) = &width {
                planned.fine = Some(planned.fine.map_or(w.min_cell, |f| f.min(w.min_cell)));
            }
        }
        planned
    }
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
    /// A session of the whole `width x height` frame seen by `tracer`'s scene, in
    /// pixel mode with the default depth parameters; nothing is traced before the
    /// first step.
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
            params: DepthParams::default(),
            store: PointStore::new(points, Layout::Pixels { width }),
            mode: Mode::Pixels,
            planned_fine: None,
            candidate_eye_rays: true,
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

    /// About the bytes the session holds: its points with what each keeps, what
    /// cell mode keeps of its cells, and its kept rays.
    pub fn memory(&self) -> u64 {
        let cells = self.mode.cells().map_or(0, |c| c.bytes());
        self.points_bytes() + cells + self.store.kept.held()
    }

    /// The bytes of the points (every slot in cell mode) and what each keeps.
    fn points_bytes(&self) -> u64 {
        self.store.len() as u64 * self.point_bytes()
    }

    /// What a point takes: its record, its level records, and in cell mode its
    /// eye hit and its bit of the slots used.
    fn point_bytes(&self) -> u64 {
        let cell_mode = if self.mode.cells().is_some() { std::mem::size_of::<crate::store::PackedHit>() } else { 0 };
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

    /// The depth parameters in force.
    pub fn params(&self) -> &DepthParams {
        &self.params
    }

    /// The width parameters in force: `None` in pixel mode.
    pub fn width_params(&self) -> Option<&WidthParams> {
        self.mode.cells().map(|c| &c.params)
    }

    /// The cells, in cell mode.
    pub fn lattice(&self) -> Option<&Lattice> {
        self.mode.cells().map(|c| &c.lattice)
    }

    /// The film position of every sample point (pixels, y down), in point order.
    pub fn positions(&self) -> Vec<[f32; 2]> {
        match (&self.mode, self.store.slots()) {
            (Mode::Cells(c), Some(slots)) => {
                slots.used.ones().map(|s| c.lattice.slot_film(s as u32).to_array()).collect()
            }
            _ => (0..self.store.len()).map(|p| crate::store::pixel_centre(p, self.width)).collect(),
        }
    }

    /// The part of the frame the session renders.
    pub fn window(&self) -> Window {
        self.window
    }

    /// The image's width in pixels (the window's, for a tile of a larger frame).
    pub fn width(&self) -> u32 {
        self.width
    }

    /// The camera the session sees through: its scene's.
    pub fn camera(&self) -> &crescendo_scene::Camera {
        &self.tracer.scene.camera
    }

    /// The image's height in pixels (the window's, for a tile of a larger frame).
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Bytes the session holds per sample point (per slot in cell mode), kept rays apart.
    pub fn bytes_per_point(&self) -> usize {
        std::mem::size_of::<Point>() + std::mem::size_of::<Record>() * self.store.stride()
    }

    /// Announces the steps about to run, so that the per-point level records are
    /// laid out once, wide enough for the deepest of them, rather than spread
    /// again at every deeper step (or not kept at all, when no step lowers the
    /// depth and none is `auto`), so that the walk reaching that depth keeps
    /// no rays for a deeper one, and so that the lattice's slots are laid out at
    /// once for the finest cell. Steps not announced still work: one deeper than
    /// the plan re-traces what would have been kept, one that needs the records
    /// the plan did without traces the points again from their eye rays, and one
    /// with a finer `min-cell` lays the slots out again.
    pub fn plan(&mut self, changes: &[ParamChange]) {
        let planned = Planned::new(&self.params, self.width_params(), self.store.planned_depth, changes);
        self.store.planned_depth = planned.depth;
        if self.store.deepest() == 0 {
            self.store.keep_levels = planned.levels;
        }
        self.planned_fine = match (self.planned_fine, planned.fine) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
    }

    /// The bytes a fresh `width x height` session announced `changes`
    /// ([`Session::plan`]) takes: a point a pixel (a slot in cell mode, at the
    /// finest cell of the steps), with its level records, and the most the steps
    /// let it keep of rays for the next level (`reuse`). What the tests of cell
    /// mode remember of candidates adds to it as cells split.
    pub fn memory_at_start(width: u32, height: u32, changes: &[ParamChange]) -> u64 {
        let planned = Planned::new(&DepthParams::default(), None, 0, changes);
        let stride = if planned.levels { planned.depth.saturating_sub(1).max(1) as u64 } else { 0 };
        let mut per_point = std::mem::size_of::<Point>() as u64 + std::mem::size_of::<Record>() as u64 * stride;
        let mut points = width as u64 * height as u64;
        let mut cells = 0;
        if let Some(fine) = planned.fine {
            // The lattice at the finest cell: its slots, a bit and an eye hit each;
            // its cells, two bytes each; the image drawn and labelled.
            let root = changes.iter().rev().find_map(|c| c.cell).unwrap_or(WidthParams::default().cell);
            let fine = fine.min(root);
            let per_pixel = (crescendo_refine::LATTICE_PER_PIXEL as f64 / fine.lattice() as f64).powi(2);
            let span = |n: u32| (n as u64 * 8).div_ceil(root.lattice() as u64) + 1;
            let pad = (span(width) * span(height)) as f64 * (root.lattice() as f64 / 8.0).powi(2);
            points = (pad * per_pixel).max(points as f64) as u64;
            per_point += std::mem::size_of::<crate::store::PackedHit>() as u64;
            cells = points * 3 + width as u64 * height as u64 * 20;
        }
        // A point's tree has at most 2^(d-1) rays at level d, the deepest kept for.
        let rays = points.saturating_mul(1 << planned.depth.clamp(1, 20).saturating_sub(1));
        points * per_point + cells + planned.reuse.min(rays.saturating_mul(crate::kept_rays::RAY_BYTES))
    }

    /// Changes the parameters and brings the image to them: first the depth (every
    /// point deepened), then, in cell mode, the width (cells split and their new
    /// points traced at the depth reached). An `auto` step instead grows depth and
    /// width together, by priority, within its budget and time (`cells/auto.rs`).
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
        let points = self.store.count();
        let rule_before = self.width_params().map(|w| w.reconstruct);
        self.params.apply(change);
        if change.names_width() {
            let mut width = self.width_params().cloned().unwrap_or_default();
            width.apply(change);
            let root = width.cell;
            match &mut self.mode {
                Mode::Cells(c) if c.lattice.root() == root => c.params = width,
                _ => self.restart_cells(width),
            }
        }
        // Unannounced steps that need level records the plan said they would not.
        let deepest = self.store.deepest();
        if !self.store.keep_levels && (self.params.depth < deepest || change.auto && deepest > 1) {
            self.store.start_over_with_levels();
            self.kept_image = None;
        }
        self.store.kept.shrink_to(self.params.reuse);
        let rule = self.width_params().map(|w| w.reconstruct);
        // The points started again, the depth each shows changed, or the rule that
        // draws them: everywhere.
        let restarted = self.store.count() != points || self.store.deepest() == 0 || rule != rule_before;
        let everywhere = restarted || self.params.depth.min(self.store.deepest()) != shown;
        if let (true, Mode::Cells(c)) = (everywhere, &mut self.mode) {
            c.touch_all();
        }
        // If the reconstruction turned to `edges`, its edges are placed at once.
        let mut refinement = RefinementCounts::default();
        let mut rays = RayCounts::default();
        let placed = self.probe_edges(&mut refinement, &mut rays);
        self.ongoing = Some(Ongoing {
            auto: change.auto,
            elapsed: Duration::ZERO,
            rays,
            finished_skipped: 0,
            refinement,
            passes: Default::default(),
            auto_progress: AutoProgress::default(),
            memory_limited: false,
        });
        match everywhere {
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
        let placed = self.probe_edges(&mut ongoing.refinement, &mut ongoing.rays);
        if !placed.is_empty() {
            after_batch(&Progress { changed: placed, rays: ongoing.rays });
        }
        ongoing.elapsed += start.elapsed();
        Some(self.report(ongoing))
    }

    /// Places the edges of the image drawn next (`reconstruct=edges`: probes the
    /// pixels of mixed leaves not probed yet). A step does it when it finishes; a
    /// caller that draws a step stopped part-way (the viewer) calls this first. The
    /// probes count in the step under way, among its eye rays. Not done at every
    /// stop, since a caller that only saves a checkpoint there would probe leaves
    /// soon split again. Returns the pixels it changed.
    pub fn place_edges(&mut self) -> PixelRect {
        let (mut probes, mut rays) = (RefinementCounts::default(), RayCounts::default());
        let changed = self.probe_edges(&mut probes, &mut rays);
        if let Some(o) = self.ongoing.as_mut() {
            o.refinement.edge_probes += probes.edge_probes;
            o.rays += rays;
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

    /// The image error `auto` expects its queue to remove, as a mean absolute
    /// difference per channel of the displayed image (`0` to `1`): the gains of the
    /// cells it holds and of the next level. An estimate the session ranks by, not
    /// a measure: it is `0` when nothing is left to do, whatever the image's real
    /// error. `None` when no queue is current: before the first `auto` batch, while
    /// a level is shaded, or once anything the queue depends on changed.
    pub fn estimated_error(&mut self) -> Option<f64> {
        let (cx, cells) = self.context();
        cells?.estimated_error(&cx)
    }

    /// What cell mode works with, and cell mode itself (`None` in pixel mode).
    fn context(&mut self) -> (Context<'_, 'a>, Option<&mut CellMode>) {
        let memory = self.memory_limit.map(|limit| MemoryRoom { limit, points: self.points_bytes() });
        let Session { tracer, lighting, surfaces, camera, store, params, mode, candidate_eye_rays, .. } = self;
        let cx = Context {
            tracer,
            camera,
            lighting,
            surfaces: surfaces_of(tracer, surfaces),
            store,
            params,
            candidate_eye_rays: *candidate_eye_rays,
            memory,
        };
        let cells = match mode {
            Mode::Cells(c) => Some(&mut **c),
            Mode::Pixels => None,
        };
        (cx, cells)
    }

    fn advance(&mut self, o: &mut Ongoing, start: Instant, after_batch: &mut dyn FnMut(&Progress) -> Flow) -> Flow {
        // A deepening stopped part-way is finished first: the rest builds on every
        // point having the same depth.
        if let Some(f) = self.store.frontier
            && self.deepen(f.to, o, after_batch) == Flow::Stop
        {
            return Flow::Stop;
        }
        let depth = self.params.depth;
        let (mut cx, cells) = self.context();
        let Some(cells) = cells else {
            return match depth > self.store.computed {
                true => self.deepen(depth, o, after_batch),
                false => Flow::Continue,
            };
        };
        // A finer `min-cell` than the slots allow: the slots are laid out finer, if
        // they fit (4 times the points for each halving); else the cells stop at
        // the slots' spacing.
        let fine = cells.lattice.fine();
        if cells.params.min_cell < fine.min(cells.params.cell) {
            let more = (fine.lattice() / cells.params.min_cell.lattice()).trailing_zeros();
            let points = cx.memory.map_or(0, |m| m.points) << (2 * more);
            let fits = cx.memory.is_none_or(|m| points + (cells.bytes() << (2 * more)) <= m.limit);
            if !fits || cells.refine_slots(more, cx.store).is_err() {
                o.memory_limited = true;
            }
        }
        if o.auto {
            return cells.refine_auto(&mut cx, o, start, after_batch);
        }
        if depth > cx.store.computed && cells.deepen(&mut cx, depth, o, after_batch) == Flow::Stop {
            return Flow::Stop;
        }
        cells.refine(&mut cx, o, after_batch)
    }

    fn report(&mut self, o: Ongoing) -> StepReport {
        self.steps += 1;
        let traced = self.store.traced() as u64;
        StepReport {
            index: self.steps,
            params: self.params.clone(),
            width: self.width_params().cloned(),
            elapsed: o.elapsed,
            points_traced: traced,
            points_fraction: traced as f64 / (self.width as f64 * self.height as f64).max(1.0),
            rays: o.rays,
            finished_skipped: o.finished_skipped,
            reuse_held: self.store.kept.held(),
            cells: self.lattice().map_or(0, |l| l.leaf_count()),
            refinement: o.refinement,
            auto: o.auto.then_some(o.auto_progress.report),
            memory_limited: o.memory_limited,
        }
    }

    /// The image at the depth in force: in pixel mode each pixel's point, the sum of
    /// levels `1..=depth`; in cell mode the points' colours at that depth,
    /// reconstructed from the cells ([`crescendo_refine::reconstruct_blocks`]).
    pub fn image(&self) -> Image {
        let pixels = match &self.mode {
            Mode::Pixels => {
                let mut colors = Vec::new();
                self.store.append_colors_at(self.params.depth, 0..self.store.len(), &mut colors);
                colors
            }
            Mode::Cells(c) => c.image(&self.store, &surfaces_of(&self.tracer, &self.surfaces), self.params.depth),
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
        if self.mode.cells().is_some() || self.params.depth < deepest || deepest == 0 {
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
        match &self.mode {
            Mode::Pixels => {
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
            Mode::Cells(c) => {
                let surfaces = surfaces_of(&self.tracer, &self.surfaces);
                c.rgb8_into(&self.store, &surfaces, self.params.depth, encoding, bytes);
            }
        }
    }

    /// `image` dimmed, with every traced sample point drawn over it as a white pixel
    /// (the pixel its film position falls in): where the session has looked.
    pub fn points_image(&self, image: &Image) -> Image {
        const DIM: f32 = 0.35;
        let mut out =
            Image { width: image.width, height: image.height, pixels: image.pixels.iter().map(|c| *c * DIM).collect() };
        let traced: Vec<[f32; 2]> = match (&self.mode, self.store.slots()) {
            (Mode::Cells(c), Some(slots)) => slots
                .used
                .ones()
                .filter(|&s| self.store.is_traced(s))
                .map(|s| c.lattice.slot_film(s as u32).to_array())
                .collect(),
            _ => self.positions().into_iter().take(self.store.traced()).collect(),
        };
        for [x, y] in traced {
            let (i, j) = (x.floor(), y.floor());
            if i >= 0.0 && j >= 0.0 && (i as u32) < out.width && (j as u32) < out.height {
                out.pixels[j as usize * out.width as usize + i as usize] = Color::ONE;
            }
        }
        out
    }

    /// Cell mode from scratch: root cells of side `width.cell`, their corners the
    /// only points, nothing traced yet (the step's deepening traces them).
    fn restart_cells(&mut self, width: WidthParams) {
        let fine = finest(&width, self.planned_fine);
        let (keep_levels, planned_depth) = (self.store.keep_levels, self.store.planned_depth);
        let mut params = width;
        let cells = loop {
            match CellMode::start(
                params.clone(),
                self.width,
                self.height,
                finest(&params, None).min(fine),
                &mut self.store,
            ) {
                Ok(cells) => break cells,
                // Slots that cannot be numbered: as fine as they can be.
                Err(_) if params.min_cell < params.cell => {
                    params.min_cell = CellSize::from_lattice(params.min_cell.lattice() * 2).expect("below the root");
                }
                Err(e) => panic!("{e}: the image is too large for cell mode"),
            }
        };
        self.store.keep_levels = keep_levels;
        self.store.planned_depth = planned_depth;
        self.kept_image = None;
        self.mode = Mode::Cells(Box::new(cells));
    }

    /// Probes the pixels of the mixed leaves not probed yet, when the reconstruction
    /// places edges: when a step is begun or finishes, and when a caller draws a step
    /// stopped part-way ([`Session::place_edges`]). The probes are eye rays, added
    /// to `rays`. Returns the pixels it changed.
    fn probe_edges(&mut self, report: &mut RefinementCounts, rays: &mut RayCounts) -> PixelRect {
        let Mode::Cells(cells) = &mut self.mode else { return PixelRect::EMPTY };
        if cells.params.reconstruct != crate::params::Reconstruction::Edges {
            return PixelRect::EMPTY;
        }
        let surfaces = surfaces_of(&self.tracer, &self.surfaces);
        let (probes, changed) = cells.probe(&self.store, &surfaces, &self.camera);
        report.edge_probes += probes;
        rays.eye += probes;
        rays.probes += probes;
        changed
    }

    /// Shades levels `computed+1..=to` of every point whose tree goes on, or, after a
    /// deepening to `to` stopped part-way, of the points it had not reached.
    pub(crate) fn deepen(&mut self, to: u32, o: &mut Ongoing, after_batch: &mut dyn FnMut(&Progress) -> Flow) -> Flow {
        let (mut cx, cells) = self.context();
        if let Some(cells) = cells {
            return cells.deepen(&mut cx, to, o, after_batch);
        }
        let n = self.store.len();
        let (width, step_rays) = (self.width, o.rays);
        let display = self.kept_image.as_mut().map(|d| (&mut d.image.bytes[..], d.encoding));
        let deepened = self.store.deepen(
            &self.tracer,
            &self.camera,
            Points::Range(0..n),
            Position::Pixels { width },
            to,
            self.params.reuse,
            display,
            &mut |_, span, so_far| {
                let mut rays = step_rays;
                rays += so_far;
                after_batch(&Progress { changed: PointStore::changed_pixels(span, width), rays })
            },
        );
        o.rays += deepened.counts;
        o.finished_skipped += deepened.skipped;
        deepened.flow
    }
}

#[cfg(test)]
mod tests;

/// The 8-bit image of the deepest level computed, as [`Session::rgb8_into`] gives it.
struct KeptImage {
    encoding: Encoding,
    image: Rgb8Image,
}
