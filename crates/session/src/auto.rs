//! `auto` steps: the session decides what to refine next (beyond the paper, whose
//! future work this is).
//!
//! One priority queue holds every eligible leaf cell that the homogeneity or the
//! inclusion test would split, and one more entry competes with them: shading the next
//! level of every tree, up to `depth`. Each is keyed by the estimated image error it
//! removes per ray ([`crescendo_refine::priority`]). The step takes the best first:
//! a batch of cells is split and their new points traced, the leaves that gained points
//! are tested again and queued; when the next level is worth more per ray than the best
//! cell, every tree is deepened by one level and, since every colour changed, the
//! queue is rebuilt. The step ends at its `budget` (rays cast), its `time`, or when
//! nothing is left: every eligible cell homogeneous at `tolerance` and clear of the inclusion test, and the depth at `depth`.
//! A batch is sized to the budget left, but a level is one action over every tree,
//! which a small budget may never cover: so a step whose best action is a level that
//! does not fit takes it anyway if it has done nothing else yet (the only way a step
//! passes its budget by more than an estimate's error), and otherwise stops there,
//! leaving it to the next step.
//! So an `auto` step run to the end leaves what a fixed step with the same parameters
//! does, every eligible cell passing both tests at the final depth, reached in a
//! better order (not always the very same cells: one split while the depth was lower
//! stays split).
//!
//! A batch is a thirty-second of the queue (at least [`MIN_BATCH`] cells), cut short where
//! the next level would beat the next cell and where the budget's estimate would run
//! out: cells go to the threads together, and the order within a batch matters little.
//! The queue outlives the step: the next `auto` step picks it up when nothing it
//! depends on changed (no level added, no other step's split, the same parameters).
//! Everything is decided from counts and colours, never from the clock, so a step with
//! a budget gives the same image on any thread count; a `time` limit cannot.
//! A caller may stop the step after any batch, or between two batches of a level's
//! walk: the queue and the step's counts are kept, and the next run goes on with them.
use crate::Session;
use crate::control::{Flow, Progress};
use crate::params::{InclusionTest, Reconstruction, Region, WidthParams};
use crate::session::Ongoing;
use crate::width::{Refinement, Scope, SplitVerdict, Surfaces};
use crescendo_refine::{CellId, Cells, Estimate, next_level, reconstruct, split_gain};
use crescendo_scene::Color;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::time::Instant;

/// The fewest cells split together (while the budget allows).
const MIN_BATCH: usize = 32;
/// A batch takes at most this share of the queue: cells go to the threads together,
/// and the order within a batch matters little, but a smaller share lets the next
/// level or a better cell in sooner.
const QUEUE_SHARE_PER_BATCH: usize = 32;
/// What a split is assumed to cost in new points, for how many splits the budget
/// affords: a split makes up to five, most often four (corners shared with neighbours).
const POINTS_PER_SPLIT: f64 = 4.0;

/// Why an `auto` step stopped. Shown and serialised as `budget`, `time`, `done`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    /// It spent its ray budget, or the next action would not fit in what was left.
    Budget,
    /// It ran out of time.
    Time,
    /// Nothing was left to refine.
    Done,
    /// Splitting more cells would pass the session's memory limit.
    Memory,
}

impl Stop {
    pub fn as_str(self) -> &'static str {
        match self {
            Stop::Budget => "budget",
            Stop::Time => "time",
            Stop::Done => "done",
            Stop::Memory => "memory",
        }
    }
}

impl Serialize for Stop {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for Stop {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        [Stop::Budget, Stop::Time, Stop::Done, Stop::Memory]
            .into_iter()
            .find(|s| s.as_str() == name)
            .ok_or_else(|| serde::de::Error::unknown_variant(&name, &["budget", "time", "done", "memory"]))
    }
}

/// What an `auto` step did, besides what every step reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct AutoReport {
    /// Shading-tree levels added to every point.
    pub levels_added: u32,
    /// Batches of cells split.
    pub batches: u32,
    pub stopped: Stop,
}

/// What an `auto` step has done so far.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub(crate) struct AutoProgress {
    pub report: AutoReport,
    /// Whether the step has split or deepened yet (the first image aside).
    pub acted: bool,
}

impl Default for AutoProgress {
    fn default() -> Self {
        AutoProgress { report: AutoReport { levels_added: 0, batches: 0, stopped: Stop::Done }, acted: false }
    }
}

/// A queued cell split. Ordered by priority, then the lower cell id first, so the
/// order never depends on how the heap was built. 16 bytes: the heap's sifting is
/// most of what the queue costs, and it is bound by memory.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
struct Entry {
    priority: f64,
    cell: CellId,
    /// The cell's generation when queued, and in the top two bits which test asked
    /// for the split ([`Entry::verdict`]).
    tag: u32,
}

const VERDICT_SHIFT: u32 = 30;
const GENERATION: u32 = (1 << VERDICT_SHIFT) - 1;

impl Entry {
    /// Which test asked for the split.
    fn verdict(&self) -> SplitVerdict {
        match self.tag >> VERDICT_SHIFT {
            0 => SplitVerdict::SplitColours,
            1 => SplitVerdict::SplitObject,
            _ => SplitVerdict::SplitSent,
        }
    }

    fn generation(&self) -> u32 {
        self.tag & GENERATION
    }
}

impl PartialEq for Entry {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        self.priority.total_cmp(&other.priority).then(other.cell.cmp(&self.cell))
    }
}

/// The cells waiting to be split. An entry is stale once its cell was split or queued
/// again with a new verdict: each cell's generation counts its verdicts, and an entry
/// is live only while it carries its cell's latest.
#[derive(Default, Serialize, Deserialize)]
struct Queue {
    heap: BinaryHeap<Entry>,
    generation: Vec<u32>,
}

impl Queue {
    /// Forgets each cell's earlier entry; queues it again when its entry says so.
    /// All at once: a queue built afresh is heapified, not pushed to entry by entry.
    fn set_all(&mut self, entries: impl Iterator<Item = (CellId, Option<(f64, SplitVerdict)>)>) {
        let generation = &mut self.generation;
        self.heap.extend(entries.filter_map(|(cell, entry)| {
            if generation.len() <= cell as usize {
                generation.resize(cell as usize + 1, 0);
            }
            let g = &mut generation[cell as usize];
            *g += 1;
            debug_assert!(*g <= GENERATION, "a cell's verdicts fit in 30 bits");
            entry.map(|(priority, verdict)| {
                let kind = match verdict {
                    SplitVerdict::SplitObject => 1,
                    SplitVerdict::SplitSent => 2,
                    _ => 0,
                };
                Entry { priority, cell, tag: *g | kind << VERDICT_SHIFT }
            })
        }));
    }

    /// Forgets the cell's earlier entry; queues it again when `entry` says so.
    #[cfg(test)]
    fn set(&mut self, cell: CellId, entry: Option<(f64, SplitVerdict)>) {
        self.set_all(std::iter::once((cell, entry)));
    }

    /// Whether `entry` still stands: its cell unsplit, and this its latest verdict.
    fn is_live(&self, entry: &Entry, cells: &Cells) -> bool {
        cells.cell(entry.cell).is_leaf() && self.generation[entry.cell as usize] == entry.generation()
    }

    /// The best live entry, with the stale ones above it dropped.
    fn peek(&mut self, cells: &Cells) -> Option<Entry> {
        while let Some(&top) = self.heap.peek() {
            if self.is_live(&top, cells) {
                return Some(top);
            }
            self.heap.pop();
        }
        None
    }

    /// Up to `most` live entries, best first, none below `floor`.
    fn pop_batch(&mut self, cells: &Cells, most: usize, floor: f64) -> Vec<Entry> {
        let mut batch = Vec::new();
        while batch.len() < most {
            match self.peek(cells) {
                Some(e) if batch.is_empty() || e.priority >= floor => {
                    self.heap.pop();
                    batch.push(e);
                }
                _ => break,
            }
        }
        batch
    }
}

/// A queue kept from one `auto` step to the next, and what it was built for: a step
/// that finds the same picks it up instead of judging every leaf again (the viewer
/// runs one small step a frame).
#[derive(Serialize, Deserialize)]
pub(crate) struct KeptQueue {
    queue: Queue,
    /// Made when the queue was built, and kept as cells split, not scaled with the
    /// points made since: where light shows two levels down (glass over a floor),
    /// one level's look-ahead already undervalues depth, and a cost that grew with
    /// the points would delay it further.
    level: Option<Estimate>,
    key: QueueKey,
}

/// Everything a queue's verdicts and priorities depend on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct QueueKey {
    computed: u32,
    depth: u32,
    points: usize,
    cells: usize,
    min_cell: u32,
    tolerance: u32,
    inclusion: InclusionTest,
    reconstruct: Reconstruction,
    region: Region,
}

impl Session<'_> {
    fn queue_key(&self, params: &WidthParams) -> QueueKey {
        QueueKey {
            computed: self.store.computed,
            depth: self.params.depth,
            points: self.store.len(),
            cells: self.cells.as_ref().map_or(0, |c| c.cells.len()),
            min_cell: params.min_cell.lattice(),
            tolerance: params.tolerance.to_bits(),
            inclusion: params.inclusion,
            reconstruct: params.reconstruct,
            region: params.region,
        }
    }

    /// An `auto` step (see the module docs), or what is left of one stopped before.
    pub(crate) fn refine_auto(
        &mut self,
        o: &mut Ongoing,
        start: Instant,
        after_batch: &mut dyn FnMut(&Progress) -> Flow,
    ) -> Flow {
        let params = self.width_params.clone().expect("`auto` names a width parameter");
        let max_depth = self.params.depth;
        if self.store.computed == 0 {
            // The first image: the root corners at level 1.
            o.auto_progress.report.levels_added += 1;
            if self.deepen(1, o, after_batch) == Flow::Stop {
                return Flow::Stop;
            }
        }
        let scope = Scope::new(&params, self.width, self.height);
        let mut kept = self.auto_queue.take().filter(|k| k.key == self.queue_key(&params));
        let elapsed = o.elapsed;
        let (stopped, queue, level) = 'step: loop {
            let mut colors = self.point_colors(0..self.store.len());
            let (mut queue, level) = match kept.take() {
                Some(k) => (k.queue, k.level),
                None => {
                    // Every colour is new (a first pass, or a level added): every leaf is judged again.
                    let mut queue = Queue::default();
                    let work = self.cells.as_ref().expect("`auto` runs in cell mode").eligible_leaves(&scope);
                    self.queue_cells(&work, &colors, &params, &mut o.refinement, &mut queue);
                    let level = if self.store.computed < max_depth { self.next_level_estimate() } else { None };
                    (queue, level)
                }
            };
            loop {
                let left = params.budget.map(|b| b.saturating_sub(o.rays.total()) as f64);
                if left == Some(0.0) {
                    break 'step (Stop::Budget, queue, level);
                }
                if params.time.is_some_and(|ms| (elapsed + start.elapsed()).as_millis() >= ms as u128) {
                    break 'step (Stop::Time, queue, level);
                }
                let cells = &self.cells.as_ref().expect("`auto` runs in cell mode").cells;
                let best = queue.peek(cells);
                if let Some(l) = level
                    && best.is_none_or(|b| l.priority() > b.priority)
                {
                    // A level is one action over every tree: a step that has not acted
                    // yet takes it whatever its budget (or depth could never grow
                    // under a small one); a step that has stops, and the next starts with it.
                    if o.auto_progress.acted && left.is_some_and(|left| l.rays > left) {
                        break 'step (Stop::Budget, queue, level);
                    }
                    o.auto_progress.report.levels_added += 1;
                    o.auto_progress.acted = true;
                    if self.deepen(self.store.computed + 1, o, after_batch) == Flow::Stop {
                        // The queue is stale once the level is finished.
                        return Flow::Stop;
                    }
                    continue 'step;
                }
                if best.is_none() {
                    break 'step (Stop::Done, queue, level);
                }
                // As many cells as the budget's estimate allows, a share of the queue at most.
                let per_split = POINTS_PER_SPLIT * self.store.rays_per_new_point();
                let affordable = left.map_or(usize::MAX, |left| (left / per_split).ceil() as usize);
                let fit = self.splits_that_fit();
                if fit == 0 {
                    o.memory_limited = true;
                    break 'step (Stop::Memory, queue, level);
                }
                let most = (queue.heap.len() / QUEUE_SHARE_PER_BATCH).max(MIN_BATCH).min(affordable).max(1).min(fit);
                let floor = level.map_or(f64::NEG_INFINITY, |l| l.priority());
                let batch = queue.pop_batch(cells, most, floor);
                let ids: Vec<CellId> = batch.iter().map(|e| e.cell).collect();
                let verdicts: Vec<SplitVerdict> = batch.iter().map(Entry::verdict).collect();
                let state = self.cells.as_mut().expect("`auto` runs in cell mode");
                let applied = state.apply(&ids, &verdicts, &scope, &mut o.refinement);
                o.auto_progress.report.batches += 1;
                o.auto_progress.acted = true;
                self.trace_applied(&applied, &mut o.rays, &mut colors, &mut o.refinement);
                self.queue_cells(&applied.next, &colors, &params, &mut o.refinement, &mut queue);
                if self.progress(applied.new_points, o.rays, after_batch) == Flow::Stop {
                    self.auto_queue = Some(KeptQueue { queue, level, key: self.queue_key(&params) });
                    return Flow::Stop;
                }
            }
        };
        o.auto_progress.report.stopped = stopped;
        self.auto_queue = Some(KeptQueue { queue, level, key: self.queue_key(&params) });
        Flow::Continue
    }

    /// The image error `auto` expects its queue to remove: the gains of the cells it
    /// holds and of the next level, as a mean absolute difference per channel of the
    /// displayed image (`0` to `1`). An estimate the session ranks by, not a measure:
    /// it is `0` when nothing is left to do, whatever the image's real error. `None`
    /// when no queue is current: before the first `auto` batch, while a level is
    /// shaded, or once anything the queue depends on changed.
    pub fn estimated_error(&self) -> Option<f64> {
        let kept = self.auto_queue.as_ref()?;
        if kept.key != self.queue_key(self.width_params.as_ref()?) {
            return None;
        }
        let cells = &self.cells.as_ref()?.cells;
        let per_point = self.store.rays_per_new_point();
        let queue = &kept.queue;
        // An entry keeps its priority, the gain per ray; its cost is the split's now.
        let queued: f64 = queue
            .heap
            .iter()
            .filter(|e| queue.is_live(e, cells))
            .map(|e| e.priority * (cells.split_cost(e.cell) as f64 * per_point).max(1.0))
            .sum();
        let level = kept.level.map_or(0.0, |l| l.gain);
        Some((queued + level) / (3.0 * self.width as f64 * self.height as f64).max(1.0))
    }

    /// Tests `work` and queues the cells to split with their priority; remembers the
    /// ones that passed the inclusion test.
    fn queue_cells(
        &mut self,
        work: &[CellId],
        colors: &[Color],
        params: &WidthParams,
        refinement: &mut Refinement,
        queue: &mut Queue,
    ) {
        let state = self.cells.as_mut().expect("`auto` runs in cell mode");
        let depth = self.store.computed;
        let (verdicts, ranges) =
            state.test(work, colors, params, depth, &self.tracer, &self.lighting, &self.camera, refinement);
        let per_point = self.store.rays_per_new_point();
        let (cells, width, height) = (&state.cells, self.width, self.height);
        // Placed edges leave a mixed cell only the contrast within each surface.
        let edges = params.reconstruct == Reconstruction::Edges;
        let surfaces = edges.then(|| Surfaces::of(&self.tracer, &self.surfaces));
        let entries: Vec<Option<(f64, SplitVerdict)>> = work
            .par_iter()
            .zip(&verdicts)
            .zip(&ranges)
            .map_init(Vec::new, |boundary, ((&id, &verdict), range)| {
                let included = match verdict {
                    SplitVerdict::Keep => return None,
                    SplitVerdict::SplitColours => false,
                    SplitVerdict::SplitObject | SplitVerdict::SplitSent => true,
                };
                let spread = surfaces.as_ref().and_then(|s| state.spread_within_surfaces(id, colors, s, boundary));
                let spread = spread.unwrap_or_else(|| range.spread());
                let gain = split_gain(spread, area_in_image(cells, id, width, height), included);
                let rays = cells.split_cost(id) as f64 * per_point;
                Some((Estimate { gain, rays }.priority(), verdict))
            })
            .collect();
        queue.set_all(work.iter().copied().zip(entries));
    }

    /// What shading level `computed + 1` would gain and cost.
    fn next_level_estimate(&self) -> Option<Estimate> {
        let cells = &self.cells.as_ref().expect("`auto` runs in cell mode").cells;
        let store = &self.store;
        let weights: Vec<Color> = store.points.iter().map(|p| Color::splat(p.open_weight)).collect();
        let open_weight = reconstruct(cells, &weights).iter().map(|w| w.x as f64).sum();
        let pixels = (self.width as f64 * self.height as f64).max(1.0);
        let mut level_one = Vec::with_capacity(store.len());
        store.append_colors_at(1, 0..store.len(), &mut level_one);
        let radiance = image_light(cells, &level_one) / pixels;
        let costs: Vec<Option<f64>> = store.level_costs.iter().map(|c| c.alone.then_some(c.rays_per_point)).collect();
        next_level(open_weight, radiance, &costs, store.len())
    }
}

impl crate::store::PointStore {
    /// Rays one new point costs at the depth reached: the levels' costs per point.
    fn rays_per_new_point(&self) -> f64 {
        self.level_costs.iter().map(|c| c.rays_per_point).sum::<f64>().max(1.0)
    }
}

/// The cell's area in pixels, the part past the image's edges apart.
fn area_in_image(cells: &Cells, id: CellId, width: u32, height: u32) -> f32 {
    let (lo, hi) = cells.cell(id).film_rect();
    let w = hi.x.min(width as f32) - lo.x;
    let h = hi.y.min(height as f32) - lo.y;
    w.max(0.0) * h.max(0.0)
}

/// The L1 sum, over the reconstructed image's pixels and channels, of `colors`
/// clamped to what the image shows.
fn image_light(cells: &Cells, colors: &[Color]) -> f64 {
    reconstruct(cells, colors).iter().map(|c| c.clamp(Color::ZERO, Color::ONE).element_sum() as f64).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_queue_gives_the_best_live_entry_first() {
        let mut cells = Cells::new(64, 16, crescendo_refine::CellSize::pixels(16).unwrap());
        let mut q = Queue::default();
        let (colours, object, sent) = (SplitVerdict::SplitColours, SplitVerdict::SplitObject, SplitVerdict::SplitSent);
        q.set(0, Some((1.0, colours)));
        q.set(1, Some((3.0, colours)));
        q.set(2, Some((3.0, object)));
        q.set(3, Some((2.0, sent)));
        // Queued again with a lower priority: the first entry is stale.
        q.set(1, Some((0.5, colours)));
        assert_eq!(q.peek(&cells).map(|e| (e.cell, e.verdict())), Some((2, object)));
        // A split cell is no longer a leaf.
        cells.split(2).unwrap();
        let batch: Vec<CellId> = q.pop_batch(&cells, 10, f64::NEG_INFINITY).iter().map(|e| e.cell).collect();
        assert_eq!(batch, vec![3, 0, 1]);
        assert!(q.peek(&cells).is_none());
    }

    #[test]
    fn a_batch_stops_at_the_floor_but_never_comes_back_empty() {
        let cells = Cells::new(64, 16, crescendo_refine::CellSize::pixels(16).unwrap());
        let mut q = Queue::default();
        for (id, p) in [(0, 4.0), (1, 3.0), (2, 2.0), (3, 1.0)] {
            q.set(id, Some((p, SplitVerdict::SplitColours)));
        }
        let cells_of = |b: Vec<Entry>| b.iter().map(|e| e.cell).collect::<Vec<_>>();
        assert_eq!(cells_of(q.pop_batch(&cells, 10, 2.5)), vec![0, 1]);
        assert_eq!(cells_of(q.pop_batch(&cells, 10, 9.0)), vec![2], "the best is taken whatever the floor");
        q.set(3, None);
        assert!(q.pop_batch(&cells, 10, 0.0).is_empty(), "forgotten");
    }
}
