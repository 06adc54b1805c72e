//! `auto` steps: the session decides what to refine next (beyond the paper, whose
//! future work this is).
//!
//! Every eligible leaf that the homogeneity or the inclusion test would split is
//! queued by the estimated image error its split removes per ray
//! ([`crescendo_refine::priority`]), and one more action competes with them: shading
//! the next level of every tree, up to `depth`. The queue is no heap: a cell goes in
//! one of a few hundred *classes*, log-spaced in priority (four to an octave), so
//! that queueing is a push and the best cells are the top class's. The step takes
//! the best first: a batch of cells is split and their new points traced, the leaves
//! that gained points are tested again and queued; when the next level is worth more
//! per ray than the best cell, every tree is deepened by one level and, since every
//! colour changed, the queue is built again. The step ends at its `budget` (rays
//! cast), its `time`, or when nothing is left: every eligible cell homogeneous at
//! `tolerance` and clear of the inclusion test, and the depth at `depth`.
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
//! A batch is a thirty-second of the queue (at least [`MIN_BATCH`] cells), cut short
//! where the next level would beat the next class and where the budget's estimate
//! would run out; within a class, cells go by id, tile by tile, so a batch's points
//! are near one another. The queue outlives the step: the next `auto` step picks it
//! up when nothing it depends on changed (no level added, no other step's split, the
//! same parameters). Everything is decided from counts and colours, never from the
//! clock, so a step with a budget gives the same image on any thread count; a
//! `time` limit cannot. A caller may stop the step after any batch, or between two
//! batches of a level's walk: the queue and the step's counts are kept, and the next
//! run goes on with them.
use super::edges::label_of;
use super::verdicts::TEST_CHUNK;
use super::{CellMode, Context, Ongoing, SplitVerdict};
use crate::control::{Flow, Progress};
use crate::params::{InclusionTest, Reconstruction, Region};
use crescendo_refine::edges::spread_within_surfaces;
use crescendo_refine::{Cell, CellId, Estimate, Lattice, Slot, next_level, reconstruct, split_gain};
use crescendo_scene::Color;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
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
/// Priority classes per doubling of the priority.
const CLASSES_PER_OCTAVE: f64 = 4.0;
/// The class of priority 1.
const CLASS_OF_ONE: f64 = 160.0;
/// Not queued.
const NONE: u8 = 0;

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
    /// Its name as shown and serialised.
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
    /// Why it stopped.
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

/// The class of a priority: higher is better; never [`NONE`].
fn class_of(priority: f64) -> u8 {
    let k = (priority.log2() * CLASSES_PER_OCTAVE + CLASS_OF_ONE).floor();
    if k.is_nan() { 1 } else { k.clamp(1.0, 255.0) as u8 }
}

/// The least priority of a class.
fn class_floor(class: u8) -> f64 {
    ((class as f64 - CLASS_OF_ONE) / CLASSES_PER_OCTAVE).exp2()
}

/// The cells waiting to be split, by class. An entry is stale once its cell was
/// split or queued again in another class: each cell's current class is kept, and
/// an entry is live only while it matches it.
#[derive(Default, Serialize, Deserialize)]
struct Queue {
    /// Per class, the cells queued in it; `sorted` says whether by id, highest first.
    classes: Vec<Vec<CellId>>,
    sorted: Vec<bool>,
    /// Per cell: its class while queued, the test that asked for its split, and
    /// the error its split is expected to remove.
    #[serde(with = "crate::checkpoint::pod")]
    class: Vec<u8>,
    #[serde(with = "crate::checkpoint::pod")]
    verdict: Vec<u8>,
    #[serde(with = "crate::checkpoint::pod")]
    gain: Vec<f32>,
    live: usize,
}

impl Queue {
    fn new(cells: usize) -> Queue {
        Queue {
            classes: vec![Vec::new(); 256],
            sorted: vec![true; 256],
            class: vec![NONE; cells],
            verdict: vec![0; cells],
            gain: vec![0.0; cells],
            live: 0,
        }
    }

    /// Queues each cell whose entry says so in its class, forgetting any earlier
    /// entry of it; forgets the others.
    fn set_all(&mut self, entries: impl Iterator<Item = (CellId, Option<(Estimate, SplitVerdict)>)>) {
        for (cell, entry) in entries {
            let c = cell as usize;
            let old = self.class[c];
            let new = entry.map_or(NONE, |(e, _)| class_of(e.priority()));
            self.live -= (old != NONE) as usize;
            self.live += (new != NONE) as usize;
            self.class[c] = new;
            if let Some((e, v)) = entry {
                self.gain[c] = e.gain as f32;
                self.verdict[c] = v as u8;
                if new != old {
                    let k = new as usize;
                    if self.classes[k].last().is_some_and(|&l| l < cell) {
                        self.sorted[k] = false;
                    }
                    self.classes[k].push(cell);
                }
            }
        }
    }

    /// Whether `cell`, found in class `k`, is queued there and unsplit.
    fn is_live(&self, cell: CellId, k: usize, lattice: &Lattice) -> bool {
        self.class[cell as usize] as usize == k && !lattice.is_split(lattice.cell(cell))
    }

    /// The best class with a live entry, its stale entries above dropped.
    fn top(&mut self, lattice: &Lattice) -> Option<u8> {
        for k in (1..256).rev() {
            while let Some(&cell) = self.classes[k].last() {
                if self.is_live(cell, k, lattice) {
                    break;
                }
                self.classes[k].pop();
            }
            if !self.classes[k].is_empty() {
                self.sort(k);
                // Sorting brought another entry last: look again.
                while let Some(&cell) = self.classes[k].last() {
                    if self.is_live(cell, k, lattice) {
                        return Some(k as u8);
                    }
                    self.classes[k].pop();
                }
            }
        }
        None
    }

    fn sort(&mut self, k: usize) {
        if !self.sorted[k] {
            self.classes[k].sort_unstable_by(|a, b| b.cmp(a));
            self.classes[k].dedup();
            self.sorted[k] = true;
        }
    }

    /// Up to `most` live entries, best class first and by id within a class, none
    /// from a class below `floor` but the first; each with the test that asked for
    /// its split.
    fn pop_batch(&mut self, lattice: &Lattice, most: usize, floor: f64) -> Vec<(CellId, SplitVerdict)> {
        let mut batch = Vec::new();
        while batch.len() < most {
            let Some(k) = self.top(lattice) else { break };
            if !batch.is_empty() && class_floor(k) < floor {
                break;
            }
            let k = k as usize;
            while batch.len() < most {
                let Some(cell) = self.classes[k].pop() else { break };
                if !self.is_live(cell, k, lattice) {
                    continue;
                }
                self.class[cell as usize] = NONE;
                self.live -= 1;
                batch.push((cell, verdict_of(self.verdict[cell as usize])));
            }
        }
        batch
    }

    /// The best live entry's priority, at least: its class's floor.
    fn best(&mut self, lattice: &Lattice) -> Option<f64> {
        self.top(lattice).map(class_floor)
    }

    /// The error the live entries expect to remove.
    fn gains(&self) -> f64 {
        self.class.par_iter().zip(&self.gain).filter(|(c, _)| **c != NONE).map(|(_, &g)| g as f64).sum()
    }

    fn bytes(&self) -> u64 {
        (self.class.len() * 6 + self.classes.iter().map(|c| c.capacity() * 4).sum::<usize>()) as u64
    }
}

fn verdict_of(v: u8) -> SplitVerdict {
    match v {
        x if x == SplitVerdict::SplitObject as u8 => SplitVerdict::SplitObject,
        x if x == SplitVerdict::SplitSecondary as u8 => SplitVerdict::SplitSecondary,
        _ => SplitVerdict::SplitColours,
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

impl KeptQueue {
    pub fn agrees(&self, lattice: &Lattice) -> bool {
        let q = &self.queue;
        let cells = lattice.cell_count();
        q.class.len() == cells
            && q.verdict.len() == cells
            && q.gain.len() == cells
            && q.classes.len() == 256
            && q.sorted.len() == 256
            && q.classes.iter().flatten().all(|&c| (c as usize) < cells)
            && q.live == q.class.iter().filter(|&&c| c != NONE).count()
    }

    pub fn bytes(&self) -> u64 {
        self.queue.bytes()
    }
}

/// Everything a queue's verdicts and priorities depend on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct QueueKey {
    computed: u32,
    depth: u32,
    points: usize,
    leaves: u64,
    min_cell: u32,
    tolerance: u32,
    inclusion: InclusionTest,
    reconstruct: Reconstruction,
    region: Region,
}

impl CellMode {
    fn queue_key(&self, cx: &Context) -> QueueKey {
        let p = &self.params;
        QueueKey {
            computed: cx.store.computed,
            depth: cx.params.depth,
            points: cx.store.count(),
            leaves: self.lattice.leaf_count(),
            min_cell: p.min_cell.lattice(),
            tolerance: p.tolerance.to_bits(),
            inclusion: p.inclusion,
            reconstruct: p.reconstruct,
            region: p.region,
        }
    }

    /// An `auto` step (see the module docs), or what is left of one stopped before.
    pub(crate) fn refine_auto(
        &mut self,
        cx: &mut Context,
        o: &mut Ongoing,
        start: Instant,
        after_batch: &mut dyn FnMut(&Progress) -> Flow,
    ) -> Flow {
        let max_depth = cx.params.depth;
        if cx.store.computed == 0 {
            // The first image: the root corners at level 1.
            o.auto_progress.report.levels_added += 1;
            if self.deepen(cx, 1, o, after_batch) == Flow::Stop {
                return Flow::Stop;
            }
        }
        let scope = self.scope();
        let (budget, time) = (self.params.budget, self.params.time);
        let mut kept = self.queue.take().filter(|k| k.key == self.queue_key(cx));
        let elapsed = o.elapsed;
        let (stopped, queue, level) = 'step: loop {
            let (mut queue, level) = match kept.take() {
                Some(k) => (k.queue, k.level),
                None => {
                    // Every colour is new (a first pass, or a level added): every leaf is judged again.
                    let mut queue = Queue::new(self.lattice.cell_count());
                    let work = self.eligible_leaves(&scope);
                    self.queue_cells(cx, &work, &mut o.refinement, &mut queue);
                    let level = if cx.store.computed < max_depth { self.next_level_estimate(cx) } else { None };
                    (queue, level)
                }
            };
            loop {
                // The probes the edges of the leaves made so far will take, at the
                // step's end, are spent already.
                let probes = self.labels.pending_probes();
                let left = budget.map(|b| b.saturating_sub(o.rays.total() + probes) as f64);
                if left == Some(0.0) {
                    break 'step (Stop::Budget, queue, level);
                }
                if time.is_some_and(|ms| (elapsed + start.elapsed()).as_millis() >= ms as u128) {
                    break 'step (Stop::Time, queue, level);
                }
                let best = queue.best(&self.lattice);
                if let Some(l) = level
                    && best.is_none_or(|b| l.priority() > b)
                {
                    // A level is one action over every tree: a step that has not acted
                    // yet takes it whatever its budget (or depth could never grow
                    // under a small one); a step that has stops, and the next starts with it.
                    if o.auto_progress.acted && left.is_some_and(|left| l.rays > left) {
                        break 'step (Stop::Budget, queue, level);
                    }
                    o.auto_progress.report.levels_added += 1;
                    o.auto_progress.acted = true;
                    if self.deepen(cx, cx.store.computed + 1, o, after_batch) == Flow::Stop {
                        // The queue is stale once the level is finished.
                        return Flow::Stop;
                    }
                    continue 'step;
                }
                if best.is_none() {
                    break 'step (Stop::Done, queue, level);
                }
                if self.at_memory_limit(cx) {
                    o.memory_limited = true;
                    break 'step (Stop::Memory, queue, level);
                }
                // As many cells as the budget's estimate allows, a share of the queue at most.
                let per_split = POINTS_PER_SPLIT * cx.store.rays_per_new_point();
                let affordable = left.map_or(usize::MAX, |left| (left / per_split).ceil() as usize);
                let most = (queue.live / QUEUE_SHARE_PER_BATCH).max(MIN_BATCH).min(affordable).max(1);
                let floor = level.map_or(f64::NEG_INFINITY, |l| l.priority());
                let batch = queue.pop_batch(&self.lattice, most, floor);
                let applied = self.apply(cx.store, &batch, &scope, cx.candidate_eye_rays, &mut o.refinement);
                o.auto_progress.report.batches += 1;
                o.auto_progress.acted = true;
                o.rays += self.trace_new(cx, &applied, &mut o.refinement);
                self.queue_cells(cx, &applied.next, &mut o.refinement, &mut queue);
                if self.params.reconstruct == Reconstruction::Edges {
                    self.labels.estimate(&applied.tiles, &self.lattice, cx.store, &cx.surfaces);
                }
                if after_batch(&Progress { changed: applied.changed, rays: o.rays }) == Flow::Stop {
                    self.queue = Some(KeptQueue { queue, level, key: self.queue_key(cx) });
                    return Flow::Stop;
                }
            }
        };
        // Done with the cells the slots allow, which the memory limit kept coarse.
        o.auto_progress.report.stopped = if stopped == Stop::Done && o.memory_limited { Stop::Memory } else { stopped };
        self.queue = Some(KeptQueue { queue, level, key: self.queue_key(cx) });
        Flow::Continue
    }

    /// The image error `auto` expects its queue to remove: the gains of the cells it
    /// holds and of the next level, as a mean absolute difference per channel of the
    /// displayed image (`0` to `1`). `None` when no queue is current.
    pub(crate) fn estimated_error(&self, cx: &Context) -> Option<f64> {
        let kept = self.queue.as_ref()?;
        if kept.key != self.queue_key(cx) {
            return None;
        }
        let level = kept.level.map_or(0.0, |l| l.gain);
        let pixels = self.lattice.width() as f64 * self.lattice.height() as f64;
        Some((kept.queue.gains() + level) / (3.0 * pixels).max(1.0))
    }

    /// Tests `work` and queues the cells to split with their priority; remembers the
    /// ones that passed the inclusion test.
    fn queue_cells(&mut self, cx: &Context, work: &[CellId], report: &mut super::RefinementCounts, queue: &mut Queue) {
        let (verdicts, spreads) = self.memory.test(cx, &self.lattice, work, &self.params, true, report);
        let per_point = cx.store.rays_per_new_point();
        let lattice = &self.lattice;
        let slots = cx.store.slots().expect("cell mode keeps its points in slots");
        let color = cx.store.color_at(cx.params.depth);
        // Placed edges leave a mixed cell only the contrast within each surface.
        let edges = self.params.reconstruct == Reconstruction::Edges;
        let surfaces = &cx.surfaces;
        let entry = |(&id, (&verdict, &boundary_spread)): (&CellId, (&SplitVerdict, &f32))| {
            let included = match verdict {
                SplitVerdict::Keep => return None,
                SplitVerdict::SplitColours => false,
                SplitVerdict::SplitObject | SplitVerdict::SplitSecondary => true,
            };
            let cell = lattice.cell(id);
            // Only leaves narrow enough for probes get their edges placed.
            let probed = lattice.size(cell.level).lattice() < super::edges::PROBE_BELOW;
            let spread = match edges && probed {
                true => spread_of_mixed(
                    lattice,
                    cell,
                    |s| (color(s as usize), label_of(surfaces, slots.hits[s as usize])),
                    |s| slots.used.get(s as usize),
                ),
                false => None,
            };
            let spread = spread.unwrap_or(boundary_spread);
            let gain = split_gain(spread, area_in_image(lattice, cell), included);
            let rays = split_cost(lattice, cell, &slots.used) as f64 * per_point;
            Some((Estimate { gain, rays }, verdict))
        };
        // In chunks, as the verdicts were made: the entries are transient.
        for (k, ids) in work.chunks(TEST_CHUNK).enumerate() {
            let at = k * TEST_CHUNK..k * TEST_CHUNK + ids.len();
            let entries: Vec<Option<(Estimate, SplitVerdict)>> =
                ids.par_iter().zip(verdicts[at.clone()].par_iter().zip(&spreads[at])).map(entry).collect();
            queue.set_all(ids.iter().copied().zip(entries));
        }
    }

    /// What shading level `computed + 1` would gain and cost.
    fn next_level_estimate(&self, cx: &Context) -> Option<Estimate> {
        let store = &*cx.store;
        let lattice = &self.lattice;
        let weight = |s: Slot| Color::splat(store.points[s as usize].open_weight);
        let open_weight = reconstruct(lattice, &weight).iter().map(|w| w.x as f64).sum();
        let pixels = (lattice.width() as f64 * lattice.height() as f64).max(1.0);
        let level_one = store.color_at(1);
        let level_one = |s: Slot| level_one(s as usize);
        let radiance = reconstruct(lattice, &level_one)
            .iter()
            .map(|c| c.clamp(Color::ZERO, Color::ONE).element_sum() as f64)
            .sum::<f64>()
            / pixels;
        let costs: Vec<Option<f64>> = store.level_costs.iter().map(|c| c.alone.then_some(c.rays_per_point)).collect();
        next_level(open_weight, radiance, &costs, store.count())
    }
}

/// For a mixed leaf (its corners met different surfaces), the spread of its
/// boundary that the edge-aware reconstruction leaves
/// ([`crescendo_refine::edges::spread_within_surfaces`]); `None` for another leaf,
/// or when that is not known.
fn spread_of_mixed(
    lattice: &Lattice,
    cell: Cell,
    point: impl Fn(Slot) -> (Color, crescendo_refine::Label),
    used: impl Fn(Slot) -> bool,
) -> Option<f32> {
    if !crescendo_refine::edges::is_mixed(lattice.corners(cell).map(|s| point(s).1)) {
        return None;
    }
    let mut boundary = Vec::new();
    lattice.boundary(cell, |s| {
        if used(s) {
            boundary.push(point(s));
        }
    });
    spread_within_surfaces(boundary)
}

/// How many points a split of the cell would make: its centre, and the edge
/// midpoints no neighbour has made yet.
fn split_cost(lattice: &Lattice, cell: Cell, used: &crescendo_refine::Bits) -> u32 {
    lattice.split_sites(cell).iter().filter(|&&s| !used.get(s as usize)).count() as u32
}

/// The cell's area in pixels, the part past the image's edges apart.
fn area_in_image(lattice: &Lattice, cell: Cell) -> f32 {
    let (lo, hi) = lattice.film_rect(cell);
    let w = hi.x.min(lattice.width() as f32) - lo.x;
    let h = hi.y.min(lattice.height() as f32) - lo.y;
    w.max(0.0) * h.max(0.0)
}

impl crate::store::PointStore {
    /// Rays one new point costs at the depth reached: the levels' costs per point.
    pub(crate) fn rays_per_new_point(&self) -> f64 {
        self.level_costs.iter().map(|c| c.rays_per_point).sum::<f64>().max(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crescendo_refine::CellSize;

    fn estimate(priority: f64) -> Option<(Estimate, SplitVerdict)> {
        Some((Estimate { gain: priority, rays: 1.0 }, SplitVerdict::SplitColours))
    }

    #[test]
    fn the_queue_gives_the_best_class_first_and_by_id_within_it() {
        let mut l = Lattice::new(64, 16, CellSize::pixels(16).unwrap(), CellSize::PIXEL).unwrap();
        let mut q = Queue::new(l.cell_count());
        let root = |i| l.id(Cell { level: 0, i, j: 0 });
        let ids: Vec<CellId> = (0..4).map(root).collect();
        q.set_all([(ids[0], estimate(1.0)), (ids[1], estimate(3.0)), (ids[3], estimate(2.0))].into_iter());
        q.set_all([(ids[2], Some((Estimate { gain: 3.05, rays: 1.0 }, SplitVerdict::SplitObject)))].into_iter());
        // Queued again lower: the first entry is stale.
        q.set_all([(ids[1], estimate(0.5))].into_iter());
        assert_eq!(q.live, 4);
        assert_eq!(q.pop_batch(&l, 1, f64::NEG_INFINITY), vec![(ids[2], SplitVerdict::SplitObject)]);
        // A split cell is no longer queued.
        l.split(Cell { level: 0, i: 3, j: 0 });
        let batch: Vec<CellId> = q.pop_batch(&l, 10, f64::NEG_INFINITY).iter().map(|e| e.0).collect();
        assert_eq!(batch, vec![ids[0], ids[1]]);
        assert!(q.best(&l).is_none());
    }

    #[test]
    fn one_class_holds_priorities_within_a_quarter_octave() {
        assert_eq!(class_of(1.0), class_of(1.1));
        assert!(class_of(1.0) < class_of(1.2));
        assert!(class_floor(class_of(0.37)) <= 0.37 && 0.37 < class_floor(class_of(0.37) + 1));
        assert_eq!(class_of(0.0), 1);
        assert_eq!(class_of(f64::INFINITY), 255);
    }

    #[test]
    fn a_batch_stops_at_the_floor_but_never_comes_back_empty() {
        let l = Lattice::new(64, 16, CellSize::pixels(16).unwrap(), CellSize::PIXEL).unwrap();
        let mut q = Queue::new(l.cell_count());
        let ids: Vec<CellId> = (0..4).map(|i| l.id(Cell { level: 0, i, j: 0 })).collect();
        for (k, p) in [4.0, 3.0, 2.0, 1.0].into_iter().enumerate() {
            q.set_all([(ids[k], estimate(p))].into_iter());
        }
        let cells_of = |b: Vec<(CellId, SplitVerdict)>| b.iter().map(|e| e.0).collect::<Vec<_>>();
        assert_eq!(cells_of(q.pop_batch(&l, 10, 2.5)), vec![ids[0], ids[1]]);
        assert_eq!(cells_of(q.pop_batch(&l, 10, 9.0)), vec![ids[2]], "the best is taken whatever the floor");
        q.set_all([(ids[3], None)].into_iter());
        assert!(q.pop_batch(&l, 10, 0.0).is_empty(), "forgotten");
    }
}
