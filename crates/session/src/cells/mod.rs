//! Cell mode: the paper's width refinement (its section 3) on the lattice
//! ([`crescendo_refine::Lattice`]).
//!
//! The points are the corners of the cells, kept in the lattice's slots
//! ([`crate::store::Slots`]); a split marks one byte and makes points of the slots of
//! [`Lattice::split_sites`] that held none, which are traced at once, at the depth
//! reached, in slot order (tile by tile). What decides the splits:
//!
//! - `pass.rs`: a fixed step tests every eligible leaf on one snapshot of the
//!   colours, splits the condemned, and tests their children and the leaves whose
//!   boundary gained points again, until a pass splits nothing;
//! - `auto.rs`: an `auto` step takes the cells whose split is worth most per ray
//!   first, with the next shading level competing;
//! - `verdicts.rs`: the tests themselves (homogeneity, the inclusion test of the eye
//!   rays, the secondary test of the rays a surface sends on) and what they remember
//!   per cell;
//! - `edges.rs`: the probes that place edges in mixed leaves (`reconstruct=edges`);
//! - `drawn.rs`: the image, drawn again only in the blocks of pixels that changed.
//!
//! A leaf is *eligible* when it is larger than `min-cell` and overlaps the region (and
//! the image: cells reaching past the right or bottom edge are not refined beyond it).
//! Each step starts from every eligible leaf, since a new depth changes the colours
//! and new parameters change the verdicts; cells are never merged.
mod auto;
mod drawn;
mod edges;
mod pass;
mod verdicts;

pub(crate) use auto::{AutoProgress, KeptQueue};
pub use auto::{AutoReport, Stop};
pub(crate) use edges::{PixelLabels, surfaces_of};
pub(crate) use pass::Passes;
pub(crate) use verdicts::{Memory, SceneLighting, SplitVerdict};

use crate::control::{Flow, PixelRect};
use crate::params::{DepthParams, Reconstruction, WidthParams};
use crate::store::{Point, PointStore};
use crate::walk::{Points, Position, Walk};
use crescendo_accel::PyramidContents;
use crescendo_refine::edges::{SEARCH_RADIUS, Surfaces};
use crescendo_refine::{Bits, Cell, CellId, CellSize, LATTICE_PER_PIXEL, Lattice, LatticeError, Slot};
use crescendo_tracer::{CameraRays, RayCounts, Tracer};
use drawn::Drawn;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::{Arc, Mutex};

/// The longest candidate list an eye ray is intersected with instead of the BVH:
/// a longer one is no faster than the BVH (SPD gears' 16-pixel cells have 183
/// candidates on average, and take the same time either way).
pub(crate) const MAX_EYE_CANDIDATES: usize = 64;

/// A step begun, in either mode: what it has done so far, and where it stands.
/// Its home is here, beside the width refinement's progress that makes most of it,
/// so that the cell mode needs nothing of the session's file.
#[derive(Serialize, Deserialize)]
pub(crate) struct Ongoing {
    pub auto: bool,
    pub elapsed: std::time::Duration,
    pub rays: RayCounts,
    pub finished_skipped: u64,
    pub refinement: RefinementCounts,
    /// A fixed step's width refinement.
    pub passes: Passes,
    pub auto_progress: AutoProgress,
    /// Cells were left unsplit at the memory limit.
    pub memory_limited: bool,
}

/// What one step's width refinement did ([`crate::StepReport::refinement`]; in
/// `stats.json`, keys of the same names in the step's record). All 0 in pixel mode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RefinementCounts {
    /// Cells split, for any of the tests.
    pub cells_split: u64,
    /// Cells split only because of the inclusion test of the eye rays (their
    /// boundary was homogeneous).
    pub inclusion_splits: u64,
    /// Cells split only because of the secondary inclusion test: homogeneous,
    /// nothing in their pyramid, but something in their shadow or reflected rays.
    pub secondary_splits: u64,
    /// Homogeneous cells given the inclusion test (a pyramid query each).
    pub inclusion_tests: u64,
    /// Eye rays (among the step's `rays.eye`) intersected with the candidate
    /// objects of their cell instead of the whole BVH.
    pub candidate_eye_rays: u64,
    /// Pixels whose eye ray was followed to its first hit, to place the edges of
    /// mixed cells (`reconstruct=edges`): no shading, no shadow or secondary ray.
    /// Counted among the eye rays too (`rays.probes`).
    pub edge_probes: u64,
}

/// What the cell mode works with that the session owns: the tracer and camera,
/// the points, and the step's depth parameters.
pub(crate) struct Context<'s, 'a> {
    pub tracer: &'s Tracer<'a>,
    pub camera: &'s CameraRays,
    pub lighting: &'s SceneLighting,
    pub surfaces: Surfaces<'s>,
    pub store: &'s mut PointStore,
    pub params: &'s DepthParams,
    /// Whether the eye rays of points a split made inside a queried pyramid are
    /// intersected with its candidates only.
    pub candidate_eye_rays: bool,
    /// The most bytes the session may grow to, and what it holds besides the cells.
    pub memory: Option<MemoryRoom>,
}

/// The room width refinement has under the session's memory limit.
#[derive(Clone, Copy)]
pub(crate) struct MemoryRoom {
    pub limit: u64,
    /// What the points take.
    pub points: u64,
}

/// The session's state in cell mode.
pub(crate) struct CellMode {
    pub params: WidthParams,
    pub lattice: Lattice,
    /// What the inclusion tests remember per cell.
    pub memory: Memory,
    /// What probes found of the pixels of mixed leaves.
    pub labels: PixelLabels,
    /// The last `auto` step's queue, for the next to pick up.
    pub queue: Option<KeptQueue>,
    /// The image as last drawn (made again from the rest when taken up from a checkpoint).
    drawn: Mutex<Drawn>,
    /// Scratch: the cells and tiles a batch of splits made new or touched.
    fresh_cells: Bits,
    fresh_tiles: Bits,
}

/// Whether cells of `level` may be split by their size: the lattice goes below
/// them and they are larger than `min` (lattice units).
pub(crate) fn splittable(lattice: &Lattice, level: u32, min: u32) -> bool {
    level < lattice.depth() && lattice.size(level).lattice() > min
}

/// Which leaves may be split: larger than `min-cell`, overlapping the region.
pub(crate) struct Scope {
    min: u32,
    /// The region clipped to the image, as a film rectangle `x0, y0, x1, y1`.
    rect: [f32; 4],
}

impl Scope {
    pub fn new(params: &WidthParams, width: u32, height: u32) -> Scope {
        Scope { min: params.min_cell.lattice(), rect: params.region.film_rect(width, height) }
    }

    pub fn eligible(&self, lattice: &Lattice, cell: Cell) -> bool {
        if !splittable(lattice, cell.level, self.min) || !lattice.is_leaf(cell) {
            return false;
        }
        // Overlap with positive area: a cell that only touches the region's edge does
        // not cover any of its pixels.
        let (lo, hi) = lattice.film_rect(cell);
        let [x0, y0, x1, y1] = self.rect;
        lo.x < x1 && hi.x > x0 && lo.y < y1 && hi.y > y0
    }
}

/// What [`CellMode::apply`] did.
pub(crate) struct Applied {
    /// The slots the splits made points of, ascending, to be traced.
    pub new_points: Vec<Slot>,
    /// Parallel to `new_points`: the candidates of the pyramid of the split that
    /// made each, when the inclusion test asked for it and they are few (an index
    /// into `candidates`, the cell split and its candidates' primitives).
    pub within: Vec<Option<u32>>,
    pub candidates: Vec<(Cell, Arc<[u32]>)>,
    /// The next pass's worklist: the children and the touched leaves that are
    /// eligible, by id.
    pub next: Vec<CellId>,
    /// The pixels the splits may have changed, and their tiles.
    pub changed: PixelRect,
    pub tiles: Vec<u32>,
}

/// The finest cell a lattice needs for the width parameters `params` after a plan
/// that reaches down to `planned` (`None`: nothing announced): never finer than it
/// must be, since its slots cover the image.
pub(crate) fn finest(params: &WidthParams, planned: Option<CellSize>) -> CellSize {
    params.min_cell.min(planned.unwrap_or(params.min_cell)).min(params.cell)
}

impl CellMode {
    /// Cell mode from scratch over `store`'s image: root cells of side
    /// `params.cell`, slots at spacing `fine`, their corners the only points,
    /// nothing traced yet. Replaces the store's points.
    pub fn start(
        params: WidthParams,
        width: u32,
        height: u32,
        fine: CellSize,
        store: &mut PointStore,
    ) -> Result<CellMode, LatticeError> {
        let lattice = Lattice::new(width, height, params.cell, fine)?;
        let mut used = Bits::new(lattice.slot_count());
        lattice.mark_corners(&mut used);
        store.start_slots(used);
        Ok(CellMode::with(params, lattice, Memory::default(), PixelLabels::default(), None))
    }

    /// The cell mode of parts made before (a checkpoint's).
    pub fn with(
        params: WidthParams,
        lattice: Lattice,
        memory: Memory,
        labels: PixelLabels,
        queue: Option<KeptQueue>,
    ) -> CellMode {
        let mut memory = memory;
        memory.fit(&lattice);
        let drawn = Mutex::new(Drawn::new(&lattice));
        let cells = lattice.cell_count();
        CellMode {
            params,
            memory,
            labels,
            queue,
            drawn,
            fresh_cells: Bits::new(cells),
            fresh_tiles: Bits::new(lattice.tile_count() as usize),
            lattice,
        }
    }

    /// Whether what is kept per cell and per slot fits the lattice and the store
    /// (a checkpoint's state is checked with it before it is used).
    pub fn agrees(&self, store: &PointStore) -> bool {
        let slots = store.slots();
        slots.is_some_and(|s| s.used.len() == self.lattice.slot_count() && s.hits.len() == self.lattice.slot_count())
            && store.len() == self.lattice.slot_count()
            && self.memory.agrees(&self.lattice)
            && self.labels.agrees(&self.lattice)
            && self.queue.as_ref().is_none_or(|q| q.agrees(&self.lattice))
    }

    /// Whether every primitive the points' hits and the tests' memory name is below
    /// `prims` (a checkpoint's state is checked with it against its scene).
    pub fn prims_below(&self, store: &PointStore, prims: u32) -> bool {
        let hits = store.slots().is_none_or(|s| s.hits.iter().all(|h| h.prim().is_none_or(|p| p < prims)));
        hits && self.memory.prims_below(prims)
    }

    /// Lays the points out on slots `2^more` times finer, for a smaller `min-cell`:
    /// every point, cell and memory moves along; the rays kept for the next level
    /// are dropped (the next level traces them again).
    pub fn refine_slots(&mut self, more: u32, store: &mut PointStore) -> Result<(), LatticeError> {
        let finer = self.lattice.finer(more)?;
        let map: Vec<Slot> =
            (0..self.lattice.slot_count() as Slot).map(|s| self.lattice.slot_in_finer(&finer, s)).collect();
        store.move_slots(&map, finer.slot_count());
        self.memory.move_cells(&self.lattice, &finer);
        self.labels.forget_tiles(&finer);
        self.queue = None;
        self.lattice = finer;
        self.fresh_cells = Bits::new(self.lattice.cell_count());
        *self.drawn.get_mut().expect("not poisoned") = Drawn::new(&self.lattice);
        Ok(())
    }

    pub fn scope(&self) -> Scope {
        Scope::new(&self.params, self.lattice.width(), self.lattice.height())
    }

    /// Every leaf that may be split, by id.
    pub fn eligible_leaves(&self, scope: &Scope) -> Vec<CellId> {
        let mut out = Vec::new();
        for t in 0..self.lattice.tile_count() {
            self.lattice.for_each_leaf(t, |c| {
                if scope.eligible(&self.lattice, c) {
                    out.push(self.lattice.id(c));
                }
            });
        }
        out.sort_unstable();
        out
    }

    /// The bytes cell mode holds beyond the points: a byte a cell for its splits
    /// and one for what its tests passed, what they remember of candidates and
    /// obstacles, the pixels' labels, the drawn image and the scratch bits.
    pub fn bytes(&self) -> u64 {
        let cells = self.lattice.cell_count() as u64 * 2;
        let drawn = self.lattice.width() as u64 * self.lattice.height() as u64 * 3;
        let queue = self.queue.as_ref().map_or(0, |q| q.bytes());
        cells + self.memory.bytes() + self.labels.bytes() + drawn + queue + self.fresh_cells.bytes()
    }

    /// Splits the cells `condemned` condemns (leaves, by id ascending), making the
    /// points of their split sites that were none yet.
    pub fn apply(
        &mut self,
        store: &mut PointStore,
        condemned: &[(CellId, SplitVerdict)],
        scope: &Scope,
        candidate_eye_rays: bool,
        report: &mut RefinementCounts,
    ) -> Applied {
        let CellMode { lattice, memory, fresh_cells, fresh_tiles, labels, .. } = self;
        let used = &mut store.slots_mut().used;
        // New slots and cells are listed as they come (the bits keep each once),
        // and sorted: a batch's splits lie anywhere, so scanning the bits would
        // cost the whole lattice's words at every batch.
        let (mut new_points, mut cells): (Vec<Slot>, Vec<CellId>) = (Vec::new(), Vec::new());
        let mut made_by: Vec<(Slot, u32)> = Vec::new();
        let mut candidates = Vec::new();
        // The midpoints the splits made, with the cell across them.
        let mut across: Vec<Cell> = Vec::new();
        let (mut lo, mut hi) = ((u32::MAX, u32::MAX), (0, 0));
        for &(id, verdict) in condemned {
            let cell = lattice.cell(id);
            lattice.split(cell);
            report.cells_split += 1;
            report.inclusion_splits += (verdict == SplitVerdict::SplitObject) as u64;
            report.secondary_splits += (verdict == SplitVerdict::SplitSecondary) as u64;
            let maker = match memory.candidates_of(id) {
                Some(c) if candidate_eye_rays && c.len() <= MAX_EYE_CANDIDATES => {
                    candidates.push((cell, c.clone()));
                    Some(candidates.len() as u32 - 1)
                }
                _ => None,
            };
            let children = cell.children().map(|c| lattice.id(c));
            memory.inherit(id, children, splittable(lattice, cell.level + 1, scope.min));
            for c in children {
                if fresh_cells.insert(c as usize) {
                    cells.push(c);
                }
            }
            let (x, y) = lattice.origin(cell);
            let s = lattice.side(cell.level);
            // The cells of its size across its top, right, bottom and left edges.
            let (l, i, j) = (cell.level, cell.i, cell.j);
            let beyond = [
                j.checked_sub(1).map(|j| Cell { level: l, i, j }),
                Some(Cell { level: l, i: i + 1, j }),
                Some(Cell { level: l, i, j: j + 1 }),
                i.checked_sub(1).map(|i| Cell { level: l, i, j }),
            ];
            for (k, site) in lattice.split_sites(cell).into_iter().enumerate() {
                if used.insert(site as usize) {
                    new_points.push(site);
                    if let Some(m) = maker {
                        made_by.push((site, m));
                    }
                    if k > 0
                        && let Some(b) = beyond[k - 1]
                    {
                        across.push(b);
                    }
                }
            }
            let (a, b) = (lattice.origin(cell), (x + s, y + s));
            lo = (lo.0.min(a.0), lo.1.min(a.1));
            hi = (hi.0.max(b.0), hi.1.max(b.1));
        }
        // The leaves across the new midpoints gained a boundary point: tested again
        // (one split in this batch has its children tested anyway).
        for cell in across {
            if let Some(leaf) = lattice.leaf_over(cell) {
                let id = lattice.id(leaf);
                if fresh_cells.insert(id as usize) {
                    cells.push(id);
                }
            }
        }
        new_points.sort_unstable();
        let next: Vec<CellId> = take_listed(fresh_cells, cells)
            .into_iter()
            .filter(|&id| scope.eligible(lattice, lattice.cell(id)))
            .collect();
        made_by.sort_unstable();
        let mut makers = made_by.into_iter().peekable();
        let within = new_points.iter().map(|&s| makers.next_if(|&(m, _)| m == s).map(|(_, k)| k)).collect();
        store.slots_mut().count += new_points.len();
        // A split changes its cell's pixels and, through the area-averaged pixels,
        // a pixel around it; through the edge-aware rule, a new point reaches the
        // pixels whose nearest points it is, up to `SEARCH_RADIUS` away.
        let edges = self.params.reconstruct == Reconstruction::Edges;
        let reach = 1.0 + if edges { SEARCH_RADIUS as f32 } else { 0.0 };
        let sub_pixel = lattice.fine() < CellSize::PIXEL;
        let (w, h) = (lattice.width(), lattice.height());
        let around = |lo: (u32, u32), hi: (u32, u32), reach: f32| {
            let (a, b) = (lattice.film(lo.0, lo.1), lattice.film(hi.0, hi.1));
            film_rect(a.x - reach, a.y - reach, b.x + reach, b.y + reach, w, h)
        };
        let drawn = self.drawn.get_mut().expect("not poisoned");
        let mut tiles = Vec::new();
        for &(id, _) in condemned {
            let cell = lattice.cell(id);
            let (x, y) = lattice.origin(cell);
            let s = lattice.side(cell.level);
            drawn.touch(match sub_pixel {
                true => around((x, y), (x + s, y + s), 1.0),
                false => pixels_of(lattice, cell),
            });
            if edges {
                // The probes' and the nearest points' reach: the tiles around.
                let rect = around((x, y), (x + s, y + s), reach);
                drawn.touch_near(rect);
                let (ta, tb) = tiles_under(lattice, rect);
                for j in ta.1..tb.1 {
                    for i in ta.0..tb.0 {
                        let t = j * lattice.tiles().0 + i;
                        if fresh_tiles.insert(t as usize) {
                            tiles.push(t);
                        }
                    }
                }
            }
        }
        let tiles = take_listed(fresh_tiles, tiles);
        let changed = if condemned.is_empty() { PixelRect::EMPTY } else { around(lo, hi, reach) };
        labels.look_again(&tiles);
        Applied { new_points, within, candidates, next, changed, tiles }
    }

    /// Traces the points `applied` made, levels `1..=computed` like every older
    /// point. Their eye rays go through their split's candidates where it has them.
    pub fn trace_new(&self, cx: &mut Context, applied: &Applied, report: &mut RefinementCounts) -> RayCounts {
        if applied.new_points.is_empty() {
            return RayCounts::default();
        }
        debug_assert!(cx.store.frontier.is_none(), "points are made at one depth");
        // Each list as the candidates of its cell's pyramid, ordered by their depths.
        let lists: Vec<PyramidContents> = applied
            .candidates
            .par_iter()
            .map(|(cell, prims)| {
                let directions = self.lattice.corners(*cell).map(|s| {
                    let f = self.lattice.slot_film(s);
                    cx.camera.direction(f.x, f.y)
                });
                let pyramid = crescendo_accel::Pyramid::new(cx.camera.eye(), directions);
                let mut contents = PyramidContents::new();
                cx.tracer.aggregate.query_prims_within(&pyramid, prims, &mut contents);
                cx.tracer.aggregate.order(&pyramid, &mut contents);
                contents
            })
            .collect();
        let within: Option<Vec<Option<&PyramidContents>>> =
            (!lists.is_empty()).then(|| applied.within.iter().map(|m| m.map(|k| &lists[k as usize])).collect());
        report.candidate_eye_rays += applied.within.iter().filter(|m| m.is_some()).count() as u64;
        let walk = Walk {
            points: Points::List(&applied.new_points),
            position: Position::Lattice(&self.lattice),
            from: 1,
            to: cx.store.computed,
            budget: cx.params.reuse,
            within: within.as_deref(),
            display: None,
        };
        cx.store.walk(cx.tracer, cx.camera, walk, &mut |_, _, _| Flow::Continue).counts
    }

    /// Shades levels `computed+1..=to` of every point whose tree goes on, or, after a
    /// deepening to `to` stopped part-way, of the points it had not reached.
    pub fn deepen(
        &mut self,
        cx: &mut Context,
        to: u32,
        o: &mut Ongoing,
        after_batch: &mut dyn FnMut(&crate::control::Progress) -> Flow,
    ) -> Flow {
        let used: Vec<Slot> =
            cx.store.slots().expect("cell mode keeps its points in slots").used.ones().map(|s| s as Slot).collect();
        let step_rays = o.rays;
        let this = &*self;
        let deepened = cx.store.deepen(
            cx.tracer,
            cx.camera,
            Points::List(&used),
            Position::Lattice(&this.lattice),
            to,
            cx.params.reuse,
            None,
            &mut |_, span, so_far| {
                let mut rays = step_rays;
                rays += so_far;
                after_batch(&crate::control::Progress { changed: this.walked(span), rays })
            },
        );
        o.rays += deepened.counts;
        o.finished_skipped += deepened.skipped;
        deepened.flow
    }

    /// The pixels that points of slots `span` (a walk's batch) can change, their
    /// tiles marked to be drawn again.
    fn walked(&self, span: std::ops::Range<usize>) -> PixelRect {
        if span.is_empty() {
            return PixelRect::EMPTY;
        }
        let l = &self.lattice;
        let (a, b) = (l.xy(span.start as Slot), l.xy(span.end as Slot - 1));
        // Slots are numbered tile by tile: the span covers the tiles between its ends.
        let side = l.side(0);
        let (t0, t1) = (a.1 / side, b.1 / side);
        let (x0, x1) = if t0 == t1 { (a.0 / side * side, (b.0 / side + 1) * side) } else { (0, l.tiles().0 * side) };
        let (lo, hi) = (l.film(x0, t0 * side), l.film(x1, (t1 + 1) * side));
        let root = l.root().in_pixels();
        let changed = film_rect(lo.x - root, lo.y - root, hi.x + root, hi.y + root, l.width(), l.height());
        self.drawn.lock().expect("not poisoned").touch(changed);
        changed
    }

    /// Every pixel drawn again (the depth shown, or the rule, changed).
    pub fn touch_all(&mut self) {
        self.drawn.get_mut().expect("not poisoned").touch_all();
    }

    /// The image at depth `shown`: the points' colours reconstructed from the cells.
    pub fn image(&self, store: &PointStore, surfaces: &Surfaces, shown: u32) -> Vec<crescendo_scene::Color> {
        drawn::image(&self.lattice, store, &self.labels, surfaces, shown, self.params.reconstruct)
    }

    /// [`CellMode::image`] quantized to 8 bits a channel into `out`: drawn again
    /// only where something changed since the last time.
    pub fn rgb8_into(
        &self,
        store: &PointStore,
        surfaces: &Surfaces,
        shown: u32,
        encoding: crescendo_film::Encoding,
        out: &mut [u8],
    ) {
        let mut drawn = self.drawn.lock().expect("not poisoned");
        let rule = self.params.reconstruct;
        out.copy_from_slice(drawn.rgb8(&self.lattice, store, &self.labels, surfaces, shown, rule, encoding));
    }

    /// Whether the session is at its memory limit: no more splits.
    pub fn at_memory_limit(&self, cx: &Context) -> bool {
        cx.memory.is_some_and(|m| m.points + cx.store.kept.held() + self.bytes() >= m.limit)
    }

    /// Probes the pixels of the mixed leaves not probed yet (`reconstruct=edges`);
    /// returns the probes made and the pixels whose labels changed.
    pub fn probe(&mut self, store: &PointStore, surfaces: &Surfaces, camera: &CameraRays) -> (u64, PixelRect) {
        let (probes, changed, labelled) = self.labels.probe(&self.lattice, store, surfaces, camera);
        let drawn = self.drawn.get_mut().expect("not poisoned");
        for (x, y) in labelled {
            drawn.touch(PixelRect { x0: x, y0: y, x1: x + 1, y1: y + 1 });
        }
        (probes, changed)
    }
}

/// The pixels whose centres lie in the half-open cell: those a split of it changes
/// when no pixel is averaged over cells below a pixel.
fn pixels_of(lattice: &Lattice, cell: Cell) -> PixelRect {
    let (x, y, size) = lattice.square(cell);
    let p = LATTICE_PER_PIXEL;
    let (w, h) = (lattice.width(), lattice.height());
    PixelRect {
        x0: x.div_ceil(p).min(w),
        y0: y.div_ceil(p).min(h),
        x1: (x + size).div_ceil(p).min(w),
        y1: (y + size).div_ceil(p).min(h),
    }
}

/// `ones`, the bits set in `bits` since the last time, in order, and cleared.
fn take_listed(bits: &mut Bits, mut ones: Vec<u32>) -> Vec<u32> {
    ones.sort_unstable();
    for &i in &ones {
        bits.clear(i as usize);
    }
    ones
}

/// The pixels of a film rectangle, clipped to a `width x height` image.
fn film_rect(x0: f32, y0: f32, x1: f32, y1: f32, width: u32, height: u32) -> PixelRect {
    let clip = |v: f32, most: u32| v.clamp(0.0, most as f32) as u32;
    PixelRect {
        x0: clip(x0.floor(), width),
        y0: clip(y0.floor(), height),
        x1: clip(x1.ceil(), width),
        y1: clip(y1.ceil(), height),
    }
}

/// The tiles whose pixels (those whose centres lie in them) meet `rect`: those
/// from the first corner (across, down) to before the second.
fn tiles_under(lattice: &Lattice, rect: PixelRect) -> ((u32, u32), (u32, u32)) {
    if rect.is_empty() {
        return ((0, 0), (0, 0));
    }
    let root = lattice.root().lattice();
    let tile = |pixel: u32| pixel * LATTICE_PER_PIXEL / root;
    let (tx, ty) = lattice.tiles();
    ((tile(rect.x0), tile(rect.y0)), ((tile(rect.x1 - 1) + 1).min(tx), (tile(rect.y1 - 1) + 1).min(ty)))
}

impl PointStore {
    /// Cell mode's points: the slots `used` marks, none traced, nothing kept.
    fn start_slots(&mut self, used: Bits) {
        let n = used.len();
        let count = used.count();
        self.points = bytemuck::zeroed_vec::<Point>(n);
        self.layout = crate::store::Layout::Slots(crate::store::Slots { used, count, hits: bytemuck::zeroed_vec(n) });
        self.forget_levels();
    }

    fn slots_mut(&mut self) -> &mut crate::store::Slots {
        match &mut self.layout {
            crate::store::Layout::Slots(s) => s,
            crate::store::Layout::Pixels { .. } => unreachable!("cell mode keeps its points in slots"),
        }
    }

    /// Moves every slot's point `s` to `map[s]` among `len` slots; the kept rays
    /// are dropped.
    fn move_slots(&mut self, map: &[Slot], len: usize) {
        let stride = self.stride();
        let mut points = bytemuck::zeroed_vec::<Point>(len);
        let mut levels = vec![crate::store::Record::default(); len * stride];
        let slots = self.slots_mut();
        let mut used = Bits::new(len);
        let mut hits = bytemuck::zeroed_vec(len);
        for s in slots.used.ones() {
            let to = map[s] as usize;
            used.set(to);
            hits[to] = slots.hits[s];
        }
        slots.used = used;
        slots.hits = hits;
        for (s, &to) in map.iter().enumerate() {
            points[to as usize] = self.points[s];
            levels[to as usize * stride..(to as usize + 1) * stride]
                .copy_from_slice(&self.levels[s * stride..(s + 1) * stride]);
        }
        self.points = points;
        self.levels = levels;
        self.kept = Default::default();
        debug_assert!(self.frontier.is_none(), "the slots move between steps, every point at one depth");
    }
}
