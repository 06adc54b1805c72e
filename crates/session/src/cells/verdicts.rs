//! The tests that decide whether a leaf is split, and what they remember per cell.
//!
//! Per leaf, over a worklist tested on one snapshot of the colours, in parallel:
//! 1. homogeneity ([`crescendo_refine::within_tolerance`]) over the colours of every
//!    point on its boundary ([`Lattice::boundary`]), at the depth in force; a cell
//!    that fails it is split;
//! 2. if homogeneous and `inclusion=eye` or `all`, the object-inclusion test: the
//!    pyramid from the eye through the four corners' eye-ray directions, queried
//!    against the BVH ([`Aggregate::query_pyramid`]), then [`inclusion_test`] with the
//!    corner rays' first hits; split on [`crescendo_refine::Inclusion::Split`]. The
//!    verdict depends on geometry only, so a cell that passes is remembered and not
//!    queried again, nor are its children if it is split later (their pyramids lie
//!    inside its own); a cell that fails it keeps its candidates, for `auto` steps
//!    that leave it unsplit, for the eye rays of the points its split makes, and for
//!    the queries of the cells below it, which test only those candidates
//!    ([`Aggregate::query_pyramid_within`]): the paper's hierarchical ordering. The
//!    corner hits are the points' eye hits, which the walk records as it traces
//!    each point: the test casts no ray of its own.
//! 3. with `inclusion=all`, a cell one object covers is also given the secondary
//!    test ([`crescendo_refine::secondary`]): may an object lie in the shadow rays
//!    its surface sends to the lights, or, at depths from 2, in its reflected rays?
//!    Split if so. Each part is remembered like the eye test's ([`part`]).
use super::{Context, MAX_EYE_CANDIDATES, RefinementCounts, splittable};
use crate::params::{InclusionTest, WidthParams};
use crescendo_accel::{Aggregate, Pyramid, PyramidContents};
use crescendo_refine::{
    CellId, ColorRange, Held, Inclusion, Lattice, Lighting, Obstacles, Reach, Sends, covering_object, inclusion_test,
    secondary_test, within_tolerance,
};
use crescendo_tracer::EyeHit;
use glam::{Vec3, Vec3A};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;

/// Whether a leaf cell is split, and why.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) enum SplitVerdict {
    /// Kept: homogeneous, and clear of the inclusion tests asked for.
    Keep,
    /// Split: its boundary's colours are not homogeneous.
    SplitColours,
    /// Split: homogeneous, but an object may hide inside.
    SplitObject,
    /// Split: homogeneous and no object inside, but the secondary test found one
    /// that may lie in the rays its surface sends on (a shadow, a reflection).
    SplitSecondary,
}

impl SplitVerdict {
    pub fn splits(self) -> bool {
        self != SplitVerdict::Keep
    }
}

/// The parts of the inclusion test, as bits of what a cell passed. A pass that
/// geometry alone decided (and which rays the depth traces) is remembered, and a
/// cell's children inherit it: their pyramids, and the rays their surface sends
/// on, lie inside its own. A secondary pass that relied on the colours (what is
/// in the way cannot change them enough) is not: what was in the way is kept
/// instead ([`Reached`]).
pub(crate) mod part {
    /// The paper's test, of the eye rays.
    pub const EYE: u8 = 1;
    /// The shadow rays of a covered cell's surface.
    pub const SHADOWS: u8 = 2;
    /// Its reflected and refracted rays.
    pub const REFLECTIONS: u8 = 4;
}

/// The parts `test` asks for at `depth`: reflected rays are traced from depth 2.
fn parts_needed(test: InclusionTest, depth: u32) -> u8 {
    match test {
        InclusionTest::Off => 0,
        InclusionTest::Eye => part::EYE,
        InclusionTest::All if depth >= 2 => part::EYE | part::SHADOWS | part::REFLECTIONS,
        InclusionTest::All => part::EYE | part::SHADOWS,
    }
}

/// What one leaf's inclusion tests found.
struct Tested {
    /// The parts it passed for good.
    passed: u8,
    split: Option<SplitVerdict>,
    /// The eye pyramid's candidates, when they were queried and the leaf fails.
    candidates: Option<Arc<[u32]>>,
    /// What its secondary test found, when it ran.
    reached: Option<Reached>,
    /// And what its pyramids held, when something was in the way.
    obstacles: Option<Arc<Obstacles>>,
}

/// What a cell's secondary test found in the way ([`Reach`]), for the parts it
/// asked: for the cell itself, and a bound for the cells below it.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub(crate) struct Reached {
    reach: Reach,
    asks: u8,
}

/// The lights and materials as the secondary test sees them ([`Lighting`]), made
/// once for the session's scene.
pub(crate) struct SceneLighting {
    positions: Vec<Vec3A>,
    colors: Vec<Vec3>,
    opaque: Vec<bool>,
    radiance: Vec3,
}

impl SceneLighting {
    pub fn new(scene: &crescendo_scene::Scene) -> SceneLighting {
        SceneLighting {
            positions: scene.lights.iter().map(|l| Vec3A::from(l.position)).collect(),
            colors: scene.lights.iter().map(|l| l.color).collect(),
            opaque: scene.materials.iter().map(|m| !m.is_transmitting()).collect(),
            radiance: radiance_bound(scene),
        }
    }

    fn view(&self) -> Lighting<'_> {
        Lighting { positions: &self.positions, colors: &self.colors, opaque: &self.opaque, radiance: self.radiance }
    }
}

/// A bound on the colour any ray brings back, per channel: a surface's own light
/// (ambient, and each light's diffuse and highlight terms at most) plus the weight
/// of its reflected and transmitted rays times the same bound, or the background.
/// Unbounded when some material passes on all it receives.
fn radiance_bound(scene: &crescendo_scene::Scene) -> Vec3 {
    let lights: Vec3 = scene.lights.iter().map(|l| l.color).sum();
    let (mut local, mut passed) = (Vec3::ZERO, 0.0f32);
    for m in &scene.materials {
        let diffuse = m.color * m.kd;
        local = local.max(scene.ambient * diffuse + lights * (diffuse + Vec3::splat(m.ks)));
        passed = passed.max(m.ks + m.transmittance);
    }
    if passed >= 1.0 { Vec3::INFINITY } else { scene.background.max(local / (1.0 - passed)) }
}

/// What the tests remember per cell, by cell id.
///
/// What geometry alone decided stays: the parts each cell passed, a bit each. What
/// speeds up the tests of the cells below one, or of one tested again, goes once it
/// has served: the candidates of a cell whose eye test failed (kept for a leaf when
/// short enough for its eye rays, or while its split's children wait for their
/// test), and what its secondary test found in the way; the cells below one look
/// these up at their nearest ancestor that has them.
#[derive(Default, Serialize, Deserialize)]
pub(crate) struct Memory {
    /// The parts of the inclusion test each cell passed ([`part`]).
    #[serde(with = "crate::checkpoint::pod")]
    clear: Vec<u8>,
    /// The candidates of the cells whose eye test failed, as their primitives; in
    /// the order of their depth bounds when short.
    #[serde(with = "crate::checkpoint::shared")]
    candidates: BTreeMap<CellId, Arc<[u32]>>,
    /// The cells whose secondary test found something in the way: whether it splits
    /// them depends on their colours, tested again when those change, without a
    /// query; and for the cells below them, a bound.
    reached: BTreeMap<CellId, Reached>,
    /// What their pyramids held: the cells below them look there first.
    #[serde(with = "crate::checkpoint::obstacles")]
    obstacles: BTreeMap<CellId, Arc<Obstacles>>,
    /// The cells split since the last test: what is kept of them goes once their
    /// children have been tested.
    split: Vec<CellId>,
    /// The bytes the candidate lists hold.
    #[serde(skip)]
    list_bytes: u64,
    /// The bytes the obstacles hold.
    #[serde(skip)]
    obstacle_bytes: u64,
}

/// Leaves tested together, at most: the verdicts' buffers then take a few MB.
pub(crate) const TEST_CHUNK: usize = 1 << 16;

/// What a candidate list takes beside its entries.
const LIST_BYTES: u64 = 64;

fn list_bytes(prims: &[u32]) -> u64 {
    LIST_BYTES + 4 * prims.len() as u64
}

fn obstacle_bytes(o: &Obstacles) -> u64 {
    LIST_BYTES + 8 * o.shadows.len() as u64
}

impl Memory {
    /// Lays the per-cell bytes out for `lattice`'s cells.
    pub fn fit(&mut self, lattice: &Lattice) {
        self.clear.resize(lattice.cell_count(), 0);
        self.list_bytes = self.candidates.values().map(|c| list_bytes(c)).sum();
        self.obstacle_bytes = self.obstacles.values().map(|o| obstacle_bytes(o)).sum();
    }

    pub fn agrees(&self, lattice: &Lattice) -> bool {
        let cells = lattice.cell_count();
        let fits = |id: &CellId| (*id as usize) < cells;
        self.clear.len() == cells
            && self.candidates.keys().all(fits)
            && self.reached.keys().all(fits)
            && self.obstacles.keys().all(fits)
            && self.split.iter().all(fits)
    }

    pub fn bytes(&self) -> u64 {
        self.list_bytes + self.obstacle_bytes + self.reached.len() as u64 * 64 + self.split.len() as u64 * 4
    }

    /// Whether every primitive it names is below `prims`.
    pub fn prims_below(&self, prims: u32) -> bool {
        let held = |h: &Held| !matches!(h, Held::Some(p) if *p >= prims);
        self.candidates.values().all(|c| c.iter().all(|&p| p < prims))
            && self.obstacles.values().all(|o| o.shadows.iter().chain([&o.reflections]).all(held))
    }

    /// The candidates of a cell whose eye test failed, if they are kept.
    pub fn candidates_of(&self, id: CellId) -> Option<&Arc<[u32]>> {
        self.candidates.get(&id)
    }

    /// A cell was split into `children`: they start from the parts it passed. What
    /// is kept for it serves their tests; if they will have none (`tested` false),
    /// it goes now.
    pub fn inherit(&mut self, parent: CellId, children: [CellId; 4], tested: bool) {
        let clear = self.clear[parent as usize];
        for c in children {
            self.clear[c as usize] = clear;
        }
        if tested {
            self.split.push(parent);
        } else {
            self.forget(parent);
        }
    }

    fn forget(&mut self, id: CellId) {
        if let Some(c) = self.candidates.remove(&id) {
            self.list_bytes -= list_bytes(&c);
        }
        self.reached.remove(&id);
        if let Some(o) = self.obstacles.remove(&id) {
            self.obstacle_bytes -= obstacle_bytes(&o);
        }
    }

    /// The same memory on `finer`, the lattice `lattice` became with finer slots.
    pub fn move_cells(&mut self, lattice: &Lattice, finer: &Lattice) {
        let mut clear = vec![0; finer.cell_count()];
        for (id, &c) in self.clear.iter().enumerate() {
            clear[finer.id(lattice.cell(id as CellId)) as usize] = c;
        }
        self.clear = clear;
        let to = |id: CellId| finer.id(lattice.cell(id));
        self.candidates = std::mem::take(&mut self.candidates).into_iter().map(|(id, c)| (to(id), c)).collect();
        self.reached = std::mem::take(&mut self.reached).into_iter().map(|(id, r)| (to(id), r)).collect();
        self.obstacles = std::mem::take(&mut self.obstacles).into_iter().map(|(id, o)| (to(id), o)).collect();
        self.split = self.split.iter().map(|&id| to(id)).collect();
    }

    /// What `map` keeps for `id`, or failing that for its nearest ancestor that
    /// has it; and whether it was `id`'s own.
    fn nearest<'m, T>(map: &'m BTreeMap<CellId, T>, lattice: &Lattice, id: CellId) -> Option<(&'m T, bool)> {
        if map.is_empty() {
            return None;
        }
        if let Some(t) = map.get(&id) {
            return Some((t, true));
        }
        let cell = lattice.cell(id);
        (0..cell.level).rev().find_map(|level| map.get(&lattice.id(cell.ancestor(level)))).map(|t| (t, false))
    }

    /// Forgets what was kept for the first `before` cells split (those before the
    /// test that just ran, which tested their children).
    fn forget_split(&mut self, before: usize) {
        let served: Vec<CellId> = self.split.drain(..before).collect();
        for id in served {
            self.forget(id);
        }
    }

    /// The verdicts on `work` (eligible leaves, by id), from the points' colours at
    /// the depth in force, and for an `auto` step the spread of each leaf's boundary
    /// colours ([`ColorRange::spread`]; empty otherwise). The parts of the inclusion
    /// test each leaf passes or fails are remembered here. An `auto` step keeps no
    /// long candidate lists: its cells may wait long before they are split.
    ///
    /// The work goes in chunks of [`TEST_CHUNK`] leaves, so that what is held for
    /// the leaves under test stays small beside the lattice's arrays. No leaf's
    /// test reads what another leaf's left (only its own and its ancestors'), so
    /// chunks change nothing in the verdicts.
    pub fn test(
        &mut self,
        cx: &Context,
        lattice: &Lattice,
        work: &[CellId],
        params: &WidthParams,
        auto: bool,
        report: &mut RefinementCounts,
    ) -> (Vec<SplitVerdict>, Vec<f32>) {
        let split_before = self.split.len();
        let (mut verdicts, mut spreads) = (Vec::with_capacity(work.len()), Vec::new());
        if auto {
            spreads.reserve_exact(work.len());
        }
        for chunk in work.chunks(TEST_CHUNK) {
            let (v, ranges) = self.verdicts(cx, lattice, chunk, params, auto, report);
            verdicts.extend(v);
            if auto {
                spreads.extend(ranges.iter().map(ColorRange::spread));
            }
        }
        self.forget_split(split_before);
        (verdicts, spreads)
    }

    /// [`Memory::test`] on one chunk, with the ranges of the leaves' boundary
    /// colours (empty at tolerance 0 in a fixed step, which needs none).
    fn verdicts(
        &mut self,
        cx: &Context,
        lattice: &Lattice,
        work: &[CellId],
        params: &WidthParams,
        auto: bool,
        report: &mut RefinementCounts,
    ) -> (Vec<SplitVerdict>, Vec<ColorRange>) {
        let depth = cx.store.computed;
        // A long list serves only the queries of children tested soon: not an `auto`
        // step's, whose cells may wait long, and not those of children that are as
        // small as cells may be.
        let min = params.min_cell.lattice();
        let keep_long = |cell: crescendo_refine::Cell| !auto && splittable(lattice, cell.level + 1, min);
        let needed = parts_needed(params.inclusion, depth);
        let slots = cx.store.slots().expect("cell mode keeps its points in slots");
        let color = cx.store.color_at(cx.params.depth);
        let clear = &self.clear;
        // At tolerance 0 every cell fails the homogeneity test, whatever its colours.
        if params.tolerance <= 0.0 && !auto {
            return (vec![SplitVerdict::SplitColours; work.len()], Vec::new());
        }
        let (mut verdicts, ranges): (Vec<SplitVerdict>, Vec<ColorRange>) = work
            .par_iter()
            .map(|&id| {
                let mut range = ColorRange::EMPTY;
                lattice.boundary(lattice.cell(id), |s| {
                    if slots.used.get(s as usize) {
                        range.add(color(s as usize));
                    }
                });
                let verdict = if !within_tolerance(range.measure(), params.tolerance) {
                    SplitVerdict::SplitColours
                } else if clear[id as usize] & needed != needed {
                    SplitVerdict::SplitObject // to be tested below
                } else {
                    SplitVerdict::Keep
                };
                (verdict, range)
            })
            .unzip();
        // Kept candidates without the eye part passed: it failed, and fails again
        // (geometry alone decides it).
        let asked: Vec<usize> = (0..work.len())
            .filter(|&k| {
                let id = work[k];
                verdicts[k] == SplitVerdict::SplitObject
                    && (clear[id as usize] & part::EYE != 0 || !self.candidates.contains_key(&id))
            })
            .collect();
        if asked.is_empty() {
            return (verdicts, ranges);
        }
        report.inclusion_tests += asked.len() as u64;
        let aggregate: &Aggregate = cx.tracer.aggregate;
        let lighting = cx.lighting.view();
        let (camera, materials) = (cx.camera, &cx.tracer.scene.materials);
        let this = &*self;
        let found: Vec<Tested> = asked
            .par_iter()
            .map_init(
                || (PyramidContents::new(), PyramidContents::new(), Obstacles::default()),
                |(contents, sent, held), &k| {
                    let id = work[k];
                    let cell = lattice.cell(id);
                    let corners = lattice.corners(cell);
                    let directions = corners.map(|s| {
                        let f = lattice.slot_film(s);
                        camera.direction(f.x, f.y)
                    });
                    let pyramid = Pyramid::new(camera.eye(), directions);
                    let hits = corners.map(|s| {
                        let hit = slots.hits[s as usize].unpack();
                        assert!(hit != EyeHit::Unknown, "every traced point's eye hit is recorded");
                        hit.object()
                    });
                    let had = this.clear[id as usize];
                    let mut t =
                        Tested { passed: had & needed, split: None, candidates: None, reached: None, obstacles: None };
                    let covered = if had & part::EYE == 0 {
                        match Memory::nearest(&this.candidates, lattice, id) {
                            Some((outer, _)) => aggregate.query_prims_within(&pyramid, outer, contents),
                            None => aggregate.query_pyramid_unordered(&pyramid, contents),
                        }
                        // The candidates' depths matter only to a covered cell's test,
                        // and to the eye rays that go through a short list.
                        let cover = covering_object(aggregate, &hits);
                        if cover.is_some() || contents.len() <= MAX_EYE_CANDIDATES {
                            aggregate.order(&pyramid, contents);
                        }
                        let verdict = match (cover, contents.candidates().first()) {
                            (_, None) => Inclusion::Empty,
                            (None, Some(c)) => Inclusion::Split { object: c.object },
                            (Some(_), Some(_)) => inclusion_test(aggregate, &pyramid, contents, &hits),
                        };
                        if verdict.splits() {
                            t.split = Some(SplitVerdict::SplitObject);
                            if keep_long(cell) || contents.len() <= MAX_EYE_CANDIDATES {
                                t.candidates = Some(contents.prims().into());
                            }
                            return t;
                        }
                        t.passed |= part::EYE;
                        verdict
                    } else {
                        // Passed before: covered, or nothing there at all.
                        covering_object(aggregate, &hits)
                            .map_or(Inclusion::Empty, |object| Inclusion::Covered { object })
                    };
                    let Inclusion::Covered { .. } = covered else {
                        // Nothing covers the cell: its corners see the background,
                        // and no surface sends rays on.
                        t.passed |= needed;
                        return t;
                    };
                    let hits = hits.map(|h| h.expect("a covered cell's corners hit its object"));
                    let asks = needed & !t.passed & (part::SHADOWS | part::REFLECTIONS);
                    if asks == 0 {
                        return t;
                    }
                    // What an earlier test found in the way holds (for a cell below, as
                    // a bound): only whether it matters to the colours now is asked again.
                    let earlier = Memory::nearest(&this.reached, lattice, id).filter(|(r, _)| r.asks == asks);
                    if let Some((r, own)) = earlier {
                        if !r.reach.splits(ranges[k], params.tolerance) {
                            return t;
                        }
                        if own {
                            t.split = Some(SplitVerdict::SplitSecondary);
                            return t;
                        }
                    }
                    let m = &materials[aggregate.material_of(hits[0].prim) as usize];
                    let bounces = asks & part::REFLECTIONS != 0;
                    let sends = Sends {
                        shadows: asks & part::SHADOWS != 0,
                        reflections: bounces && (m.is_reflective() || m.is_transmitting()),
                        refractions: bounces && m.is_transmitting(),
                        response: m.color * m.kd + Vec3::splat(m.ks),
                        reflectance: m.ks + m.transmittance,
                    };
                    let above = Memory::nearest(&this.obstacles, lattice, id).map(|(o, _)| &**o);
                    let reach =
                        secondary_test(aggregate, &lighting, &pyramid, covered, &hits, sends, above, held, sent);
                    t.reached = Some(Reached { reach, asks });
                    if reach != Reach::Clear {
                        t.obstacles = Some(Arc::new(std::mem::take(held)));
                    }
                    if reach == Reach::Clear {
                        t.passed |= asks;
                    } else if reach.splits(ranges[k], params.tolerance) {
                        t.split = Some(SplitVerdict::SplitSecondary);
                        let short = contents.len() <= MAX_EYE_CANDIDATES;
                        let kept = had & part::EYE == 0 && (keep_long(cell) || short);
                        t.candidates = kept.then(|| contents.prims().into());
                    }
                    t
                },
            )
            .collect();
        for (&k, t) in asked.iter().zip(found) {
            let id = work[k];
            self.clear[id as usize] |= t.passed;
            match t.reached {
                Some(Reached { reach: Reach::Clear, .. }) => {
                    self.reached.remove(&id);
                }
                Some(r) => {
                    self.reached.insert(id, r);
                }
                None => {}
            }
            verdicts[k] = t.split.unwrap_or(SplitVerdict::Keep);
            if let Some(c) = t.candidates {
                self.list_bytes += list_bytes(&c);
                if let Some(old) = self.candidates.insert(id, c) {
                    self.list_bytes -= list_bytes(&old);
                }
            }
            if let Some(o) = t.obstacles {
                self.obstacle_bytes += obstacle_bytes(&o);
                if let Some(old) = self.obstacles.insert(id, o) {
                    self.obstacle_bytes -= obstacle_bytes(&old);
                }
            }
        }
        (verdicts, ranges)
    }
}
