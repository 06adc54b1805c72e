//! Width refinement in the session (the paper's section 3): which cells to split.
//!
//! The session owns the tracing; this module owns the quadtree ([`Cells`]) and the
//! decisions. One *pass* tests a worklist of leaves against the same snapshot of point
//! colours, in parallel, then applies the splits in cell-id order and hands the new
//! points to the session, which traces them (all of a pass at once, in parallel) at
//! the depth already reached. The next pass tests the children and the leaves whose
//! boundary the splits gave new points ([`crescendo_refine::Split::touched`]). The
//! loop ends when a pass splits nothing.
//!
//! The paper walks cells one by one and re-tests neighbours "in reverse order" so a
//! cell judged homogeneous is split after all if later points on its boundary say so.
//! Testing a pass on one snapshot makes the order irrelevant (and the result the same
//! whatever the thread count), and re-testing every touched leaf in the next pass
//! gives the same guarantee: when the loop ends, every eligible leaf was last tested
//! with all the points now on its boundary.
//!
//! A leaf is *eligible* when it is larger than `min-cell` and overlaps the region (and
//! the image: cells reaching past the right or bottom edge are not refined beyond it).
//! Each step starts from every eligible leaf, since a new depth changes the colours
//! and new parameters change the verdicts; cells are never merged.
//!
//! The tests, per leaf:
//! 1. homogeneity ([`crescendo_refine::within_tolerance`]) over the colours of every
//!    point on its boundary ([`Cells::boundary_points`]), at the depth in force; a
//!    cell that fails it is split;
//! 2. if homogeneous and `inclusion=eye` or `all`, the object-inclusion test: the pyramid from
//!    the eye through the four corners' eye-ray directions, queried against the BVH
//!    ([`Aggregate::query_pyramid`]), then [`inclusion_test`] with the corner rays'
//!    first hits; split on [`crescendo_refine::Inclusion::Split`]. The verdict depends
//!    on geometry only, so a cell that passes is remembered and not queried again,
//!    nor are its children if it is split later (their pyramids lie inside its own);
//!    a cell that fails it is remembered too, for `auto` steps that leave it unsplit.
//!    Below a cell that was queried, a leaf's query tests only that cell's candidates
//!    ([`Aggregate::query_pyramid_within`]): the paper's hierarchical ordering.
//!    The corner hits are the points' eye hits, which the tracer reports as it traces
//!    each point ([`CellState::record_hits`]): the test casts no ray of its own.
//! 3. with `inclusion=all`, a cell one object covers is also given the secondary
//!    test ([`crescendo_refine::secondary`]): may an object lie in the shadow rays
//!    its surface sends to the lights, or, at depths from 2, in its reflected rays?
//!    Split if so. Each part is remembered like the eye test's ([`part`]).
//!
//! A pass applies its verdicts and traces the new points in groups of at most
//! [`GROUP_SPLITS`] splits, and a caller may stop the step between two groups: the
//! pass, with its verdicts, is kept, and the next run applies the rest of them, so a
//! step stopped any number of times splits the same cells in the same order.
use crate::Session;
use crate::control::{Flow, PixelRect};
use crate::params::WidthParams;
use crate::params::{InclusionTest, Reconstruction};
use crate::session::Ongoing;
use crate::walk::Walk;
use crescendo_accel::{Aggregate, Pyramid, PyramidContents};
use crescendo_refine::edges::{BACKGROUND, Found, NO_POINT, UNPROBED, is_mixed, label, label_leaf};
use crescendo_refine::{
    CellId, Cells, ColorRange, Inclusion, LATTICE_PER_PIXEL, Label, Labels, Lighting, Reach, Sends, covering_object,
    inclusion_test, secondary_test, within_tolerance,
};
use crescendo_scene::Color;
use crescendo_tracer::{CameraRays, EyeHit, RayCounts, Tracer, Window};
use glam::{Vec3, Vec3A};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::ops::Range;
use std::sync::Arc;

/// Splits a pass applies between two chances to stop, at most: some 130 000 new
/// points, a walk's batch ([`crate::walk`]), so that its tasks still fill the threads.
#[cfg(not(test))]
const GROUP_SPLITS: usize = 32768;
/// Few enough for the unit tests' small images to stop part-way through a pass.
#[cfg(test)]
const GROUP_SPLITS: usize = 16;

/// The longest candidate list an eye ray is intersected with instead of the BVH:
/// a longer one is no faster than the BVH (SPD gears' 16-pixel cells have 183
/// candidates on average, and take the same time either way).
const MAX_EYE_CANDIDATES: usize = 64;

/// What one step's refinement did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct Refinement {
    pub cells_split: u64,
    /// Splits made only because of the inclusion test of the eye rays.
    pub inclusion_splits: u64,
    /// Splits made only because of the secondary inclusion test (shadows, reflections).
    pub secondary_splits: u64,
    /// Pyramid queries run.
    pub inclusion_tests: u64,
    /// Eye rays intersected with a cell's candidates instead of the BVH.
    pub candidate_eye_rays: u64,
    /// Pixels whose eye ray was followed to its first hit, to place an edge
    /// (`reconstruct=edges`): no shading, no other ray.
    pub edge_probes: u64,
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

    fn eligible(&self, cells: &Cells, id: CellId) -> bool {
        let cell = cells.cell(id);
        if !cell.is_leaf() || cell.size <= self.min {
            return false;
        }
        // Overlap with positive area: a cell that only touches the region's edge does
        // not cover any of its pixels.
        let (lo, hi) = cell.film_rect();
        let [x0, y0, x1, y1] = self.rect;
        lo.x < x1 && hi.x > x0 && lo.y < y1 && hi.y > y0
    }
}

/// Whether a leaf cell is split, and why.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) enum SplitVerdict {
    /// Kept: homogeneous, and clear of the inclusion tests asked for.
    Keep,
    /// Split: its boundary's colours are not homogeneous.
    SplitColours,
    /// Split: homogeneous, but an object may hide inside.
    SplitObject,
    /// Split: homogeneous and no object inside, but one may lie in the rays its
    /// surface sends on (a shadow, a reflection).
    SplitSent,
}

impl SplitVerdict {
    fn splits(self) -> bool {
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
    pub const SENT: u8 = 4;
}

/// The parts `test` asks for at `depth`: reflected rays are traced from depth 2.
fn parts_needed(test: InclusionTest, depth: u32) -> u8 {
    match test {
        InclusionTest::Off => 0,
        InclusionTest::Eye => part::EYE,
        InclusionTest::All if depth >= 2 => part::EYE | part::SHADOWS | part::SENT,
        InclusionTest::All => part::EYE | part::SHADOWS,
    }
}

/// What one leaf's inclusion tests found.
struct Tested {
    /// The parts it passed for good.
    passed: u8,
    split: Option<SplitVerdict>,
    /// The eye pyramid's candidates, when they were queried and the leaf fails.
    candidates: Option<Arc<PyramidContents>>,
    /// What its secondary test found, when it ran.
    reached: Option<Reached>,
}

/// What a cell's secondary test found in the way ([`Reach`]), for the parts it
/// asked, and whether it was the cell's own test or its parent's (then a bound).
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub(crate) struct Reached {
    reach: Reach,
    asks: u8,
    own: bool,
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

/// A fixed step's pass under way: its worklist, the verdicts on it (all from one
/// snapshot of the colours), how many of them are applied, and the next pass's
/// worklist so far.
#[derive(Serialize, Deserialize)]
pub(crate) struct Pass {
    work: Vec<CellId>,
    verdicts: Option<Vec<SplitVerdict>>,
    applied: usize,
    next: Vec<CellId>,
}

impl Pass {
    fn new(work: Vec<CellId>) -> Pass {
        Pass { work, verdicts: None, applied: 0, next: Vec::new() }
    }
}

/// Where the group of verdicts from `from` ends: after `most` splits (at most
/// [`GROUP_SPLITS`]), or at the end.
fn group_end(verdicts: &[SplitVerdict], from: usize, most: usize) -> usize {
    if most == 0 {
        return from;
    }
    let mut splits = 0;
    for (k, v) in verdicts.iter().enumerate().skip(from) {
        splits += v.splits() as usize;
        if splits == most {
            return k + 1;
        }
    }
    verdicts.len()
}

/// The cells of a session in cell mode, and what the inclusion test remembers.
#[derive(Serialize, Deserialize)]
pub(crate) struct CellState {
    #[serde(with = "crate::checkpoint::quadtree")]
    pub cells: Cells,
    /// Per point, what its eye ray met first, once traced.
    #[serde(with = "crate::checkpoint::eye_hits")]
    hits: Vec<EyeHit>,
    /// Per cell, the parts of the inclusion test it passed ([`part`]).
    clear: Vec<u8>,
    /// The cells whose secondary test found something in the way: whether it splits
    /// them depends on their colours, tested again when those change, without a
    /// query. Few cells, so a map.
    reached: BTreeMap<CellId, Reached>,
    /// The candidates of the leaves that failed it, until they are split: the eye
    /// rays of their new points can only hit these ([`Applied::candidates`]); and an
    /// `auto` step that leaves such a leaf unsplit need not query it again.
    #[serde(with = "crate::checkpoint::shared")]
    candidates: Vec<Option<Arc<PyramidContents>>>,
    /// Per leaf below a cell that was queried, the candidates of the nearest such
    /// ancestor: the leaf's own query need only test those.
    #[serde(with = "crate::checkpoint::shared")]
    inherited: Vec<Option<Arc<PyramidContents>>>,
    /// Per pixel, what its centre's eye ray met, for the pixels of mixed leaves that
    /// were labelled ([`crescendo_refine::edges`]); empty until the first probe.
    #[serde(with = "crate::checkpoint::pod")]
    pixel_labels: Vec<Label>,
    /// Per pixel, a bit: whether its label is a probe's, not taken from the corners
    /// of a block around it ([`label_leaf`]); a pixel's probe is made once.
    #[serde(with = "crate::checkpoint::pod")]
    pixel_probed: Vec<u64>,
    /// The cells before this one have had their pixels probed, if they needed it.
    probed: CellId,
}

/// What [`CellState::apply`] did.
pub(crate) struct Applied {
    /// The points the splits made, to be traced.
    pub new_points: Range<usize>,
    /// The next pass's worklist: the children and the touched leaves that are eligible.
    pub next: Vec<CellId>,
    /// For each split the inclusion test asked for, its new points and the candidate
    /// objects of its pyramid: the points lie in the pyramid, so their eye rays can
    /// only hit those (the paper's "hierarchical ordering").
    pub candidates: Vec<(Range<u32>, Arc<PyramidContents>)>,
}

impl CellState {
    pub fn new(cells: Cells) -> CellState {
        CellState {
            clear: vec![0; cells.len()],
            reached: BTreeMap::new(),
            candidates: vec![None; cells.len()],
            inherited: vec![None; cells.len()],
            hits: Vec::new(),
            pixel_labels: Vec::new(),
            pixel_probed: Vec::new(),
            probed: 0,
            cells,
        }
    }

    /// Whether what is kept per cell and per point fits the cells and points
    /// (a checkpoint's state is checked with it before it is used).
    pub fn lengths_agree(&self) -> bool {
        let cells = self.cells.len();
        self.clear.len() == cells
            && self.reached.last_key_value().is_none_or(|(&id, _)| (id as usize) < cells)
            && self.candidates.len() == cells
            && self.inherited.len() == cells
            && self.hits.len() <= self.cells.points_len()
            && (self.pixel_labels.is_empty() || self.pixel_labels.len() == self.pixel_count())
            && self.pixel_probed.len() == self.pixel_labels.len().div_ceil(64)
            && self.probed as usize <= cells
    }

    fn pixel_count(&self) -> usize {
        self.cells.width() as usize * self.cells.height() as usize
    }

    /// Per point, the surface its eye ray met ([`crescendo_refine::edges`]).
    pub fn point_labels(&self, surfaces: &Surfaces) -> Vec<Label> {
        let mut labels: Vec<Label> = self.hits.par_iter().map(|&h| surfaces.of_hit(h)).collect();
        labels.resize(self.cells.points_len(), UNPROBED);
        labels
    }

    /// Per pixel, the point at its centre, if there is one.
    pub fn centres(&self) -> Vec<u32> {
        let (w, h) = (self.cells.width(), self.cells.height());
        let mut centres = vec![NO_POINT; self.pixel_count()];
        for p in 0..self.cells.points_len() as u32 {
            let f = self.cells.film_position(p) - 0.5;
            if f.fract() == glam::Vec2::ZERO && f.x < w as f32 && f.y < h as f32 {
                centres[f.y as usize * w as usize + f.x as usize] = p;
            }
        }
        centres
    }

    /// What the edge-aware reconstruction reads, given [`CellState::point_labels`]
    /// and [`CellState::centres`].
    pub fn labels<'a>(&'a self, points: &'a [Label], centres: &'a [u32]) -> Labels<'a> {
        Labels { points, pixels: &self.pixel_labels, centres }
    }

    /// Labels the pixels of the mixed leaves made since the last call, up to the
    /// first whose corners are not all traced, probing along their edges
    /// ([`label_leaf`]); returns how many probes it made, and the rectangle of the
    /// pixels it labelled.
    pub fn probe(&mut self, surfaces: &Surfaces, camera: &CameraRays) -> (u64, PixelRect) {
        if self.pixel_labels.is_empty() {
            self.pixel_labels = vec![UNPROBED; self.pixel_count()];
            self.pixel_probed = vec![0; self.pixel_count().div_ceil(64)];
        }
        let (width, height) = (self.cells.width(), self.cells.height());
        let mut mixed = Vec::new();
        let mut id = self.probed;
        while (id as usize) < self.cells.len() {
            let cell = self.cells.cell(id);
            if cell.is_leaf() {
                let corners = cell.corners.map(|p| self.hits.get(p as usize).copied().unwrap_or(EyeHit::Unknown));
                if corners.contains(&EyeHit::Unknown) {
                    break;
                }
                let labels = corners.map(|h| surfaces.of_hit(h));
                if is_mixed(labels) && cell.size >= LATTICE_PER_PIXEL {
                    mixed.push((id, labels));
                }
            }
            id += 1;
        }
        self.probed = id;
        // Each leaf reads the probes made before this call, so what it finds does
        // not depend on the order the leaves are done in.
        let found: Vec<(Vec<Found>, u64)> = mixed
            .par_iter()
            .map(|&(id, corners)| {
                let cell = self.cells.cell(id);
                let known = |i: u32, j: u32| {
                    let p = (j * width + i) as usize;
                    self.is_probed(p).then(|| self.pixel_labels[p])
                };
                let (origin, size) =
                    ((cell.x / LATTICE_PER_PIXEL, cell.y / LATTICE_PER_PIXEL), cell.size / LATTICE_PER_PIXEL);
                let mut out = Vec::new();
                let probes = label_leaf(
                    origin,
                    size,
                    (width, height),
                    corners,
                    known,
                    |i, j| surfaces.probe(camera, i, j),
                    &mut out,
                );
                (out, probes)
            })
            .collect();
        let (mut probes, mut rect) = (0, PixelRect::EMPTY);
        for (out, n) in found {
            probes += n;
            for Found { pixel: (x, y), label, probed } in out {
                let p = (y * width + x) as usize;
                // A probe's label stands; one a neighbour's probe found stays too.
                if probed {
                    self.pixel_probed[p / 64] |= 1 << (p % 64);
                } else if self.is_probed(p) {
                    continue;
                }
                self.pixel_labels[p] = label;
                rect = rect.union(PixelRect { x0: x, y0: y, x1: x + 1, y1: y + 1 });
            }
        }
        (probes, rect)
    }

    fn is_probed(&self, p: usize) -> bool {
        self.pixel_probed[p / 64] >> (p % 64) & 1 == 1
    }

    /// For a mixed leaf (its corners met different surfaces), the spread of its
    /// boundary that the edge-aware reconstruction leaves
    /// ([`crescendo_refine::edges::spread_within_surfaces`]); `None` for another leaf,
    /// or when that is not known.
    pub fn spread_within_surfaces(
        &self,
        id: CellId,
        colors: &[Color],
        surfaces: &Surfaces,
        boundary: &mut Vec<u32>,
    ) -> Option<f32> {
        let label = |p: u32| self.hits.get(p as usize).map_or(UNPROBED, |&h| surfaces.of_hit(h));
        if !is_mixed(self.cells.cell(id).corners.map(label)) {
            return None;
        }
        self.cells.boundary_points(id, boundary);
        crescendo_refine::edges::spread_within_surfaces(boundary, colors, label)
    }

    /// The bytes of the pixels' labels.
    pub fn label_bytes(&self) -> u64 {
        (std::mem::size_of_val(&self.pixel_labels[..]) + std::mem::size_of_val(&self.pixel_probed[..])) as u64
    }

    /// Every leaf that may be split, in id order.
    pub fn eligible_leaves(&self, scope: &Scope) -> Vec<CellId> {
        self.cells.leaves().filter(|&id| scope.eligible(&self.cells, id)).collect()
    }

    /// The verdicts on `work` (eligible leaves), from the points' colours at `depth`
    /// (the level computed), with the range of each leaf's boundary colours. The
    /// parts of the inclusion test each leaf passes or fails are remembered here.
    #[allow(clippy::too_many_arguments)]
    pub fn test(
        &mut self,
        work: &[CellId],
        colors: &[Color],
        params: &WidthParams,
        depth: u32,
        tracer: &Tracer,
        lighting: &SceneLighting,
        camera: &CameraRays,
        report: &mut Refinement,
    ) -> (Vec<SplitVerdict>, Vec<ColorRange>) {
        let needed = parts_needed(params.inclusion, depth);
        let cells = &self.cells;
        let (mut verdicts, ranges): (Vec<SplitVerdict>, Vec<ColorRange>) = work
            .par_iter()
            .map_init(Vec::new, |boundary, &id| {
                cells.boundary_points(id, boundary);
                let mut range = ColorRange::EMPTY;
                for &p in boundary.iter() {
                    range.add(colors[p as usize]);
                }
                let verdict = if !within_tolerance(range.measure(), params.tolerance) {
                    SplitVerdict::SplitColours
                } else if self.clear[id as usize] & needed != needed {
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
                let id = work[k] as usize;
                verdicts[k] == SplitVerdict::SplitObject
                    && (self.clear[id] & part::EYE != 0 || self.candidates[id].is_none())
            })
            .collect();
        if asked.is_empty() {
            return (verdicts, ranges);
        }
        report.inclusion_tests += asked.len() as u64;
        let (cells, hits, inherited, clear, reached) =
            (&self.cells, &self.hits, &self.inherited, &self.clear, &self.reached);
        let aggregate: &Aggregate = tracer.aggregate;
        let lighting = lighting.view();
        let found: Vec<Tested> = asked
            .par_iter()
            .map_init(
                || (PyramidContents::new(), PyramidContents::new()),
                |(contents, sent), &k| {
                    let id = work[k];
                    let cell = cells.cell(id);
                    let directions = cell.corners.map(|p| {
                        let f = cells.film_position(p);
                        camera.direction(f.x, f.y)
                    });
                    let pyramid = Pyramid::new(camera.eye(), directions);
                    let corners = cell.corners.map(|p| {
                        let hit = hits[p as usize];
                        assert!(hit != EyeHit::Unknown, "every traced point's eye hit is recorded");
                        hit.object()
                    });
                    let had = clear[id as usize];
                    let mut t = Tested { passed: had & needed, split: None, candidates: None, reached: None };
                    let covered = if had & part::EYE == 0 {
                        match &inherited[id as usize] {
                            Some(outer) => aggregate.query_pyramid_within(&pyramid, outer, contents),
                            None => aggregate.query_pyramid(&pyramid, contents),
                        }
                        let verdict = inclusion_test(aggregate, &pyramid, contents, &corners);
                        if verdict.splits() {
                            t.split = Some(SplitVerdict::SplitObject);
                            t.candidates = Some(Arc::new(contents.clone()));
                            return t;
                        }
                        t.passed |= part::EYE;
                        verdict
                    } else {
                        // Passed before: covered, or nothing there at all.
                        covering_object(aggregate, &corners)
                            .map_or(Inclusion::Empty, |object| Inclusion::Covered { object })
                    };
                    let Inclusion::Covered { .. } = covered else {
                        // Nothing covers the cell: its corners see the background,
                        // and no surface sends rays on.
                        t.passed |= needed;
                        return t;
                    };
                    let hits = corners.map(|h| h.expect("a covered cell's corners hit its object"));
                    let asks = needed & !t.passed & (part::SHADOWS | part::SENT);
                    if asks == 0 {
                        return t;
                    }
                    // What an earlier test found in the way holds (for a child, as a
                    // bound): only whether it matters to the colours now is asked again.
                    if let Some(r) = reached.get(&id).filter(|r| r.asks == asks) {
                        if !r.reach.splits(ranges[k], params.tolerance) {
                            return t;
                        }
                        if r.own {
                            t.split = Some(SplitVerdict::SplitSent);
                            return t;
                        }
                    }
                    let m = &tracer.scene.materials[aggregate.material_of(hits[0].prim) as usize];
                    let sent_on = asks & part::SENT != 0;
                    let sends = Sends {
                        shadows: asks & part::SHADOWS != 0,
                        reflections: sent_on && (m.is_reflective() || m.is_transmitting()),
                        refractions: sent_on && m.is_transmitting(),
                        response: m.color * m.kd + Vec3::splat(m.ks),
                        reflectance: m.ks + m.transmittance,
                    };
                    let reach = secondary_test(aggregate, &lighting, &pyramid, covered, &hits, sends, sent);
                    t.reached = Some(Reached { reach, asks, own: true });
                    if reach == Reach::Clear {
                        t.passed |= asks;
                    } else if reach.splits(ranges[k], params.tolerance) {
                        t.split = Some(SplitVerdict::SplitSent);
                        t.candidates = (had & part::EYE == 0).then(|| Arc::new(contents.clone()));
                    }
                    t
                },
            )
            .collect();
        for (&k, t) in asked.iter().zip(found) {
            let id = work[k] as usize;
            self.clear[id] |= t.passed;
            match t.reached {
                Some(Reached { reach: Reach::Clear, .. }) => {
                    self.reached.remove(&work[k]);
                }
                Some(r) => {
                    self.reached.insert(work[k], r);
                }
                None => {}
            }
            verdicts[k] = t.split.unwrap_or(SplitVerdict::Keep);
            if let Some(c) = t.candidates {
                self.candidates[id] = Some(c);
            }
        }
        (verdicts, ranges)
    }

    /// The memory of what secondary tests found in the way (a map entry each).
    pub fn reached_bytes(&self) -> u64 {
        self.reached.len() as u64 * 64
    }

    /// Keeps the eye hits the tracer met for points `first..`.
    pub fn record_hits(&mut self, first: usize, hits: Vec<EyeHit>) {
        self.hits.resize(self.hits.len().max(first + hits.len()), EyeHit::Unknown);
        self.hits[first..first + hits.len()].copy_from_slice(&hits);
    }

    /// Splits the cells the verdicts condemn, in `work` order (cell ids ascending).
    pub fn apply(
        &mut self,
        work: &[CellId],
        verdicts: &[SplitVerdict],
        scope: &Scope,
        report: &mut Refinement,
    ) -> Applied {
        let first = self.cells.points_len();
        let mut split_ids = Vec::new();
        for (&id, &verdict) in work.iter().zip(verdicts) {
            if verdict.splits() {
                split_ids.push(id);
            }
        }
        let splits = self.cells.split_all(&split_ids);
        self.clear.resize(self.cells.len(), 0);
        self.candidates.resize(self.cells.len(), None);
        self.inherited.resize(self.cells.len(), None);
        let mut next = Vec::with_capacity(splits.len() * 6);
        let mut candidates = Vec::new();
        let condemned = work.iter().zip(verdicts).filter(|(_, v)| v.splits());
        for (split, (&id, &verdict)) in splits.iter().zip(condemned) {
            report.cells_split += 1;
            report.inclusion_splits += (verdict == SplitVerdict::SplitObject) as u64;
            report.secondary_splits += (verdict == SplitVerdict::SplitSent) as u64;
            // A child's pyramid lies inside its parent's: if nothing could hide
            // in the parent (no candidate, or one convex cover with the rest
            // behind it, which then covers every child too), nothing can in it.
            // So with the rays its surface sends on.
            let parent_clear = self.clear[id as usize];
            if let Some(r) = self.reached.remove(&id) {
                for child in split.children {
                    self.reached.insert(child, Reached { own: false, ..r });
                }
            }
            for child in split.children {
                self.clear[child as usize] = parent_clear;
            }
            next.extend(split.children);
            next.extend_from_slice(split.touched());
            let own = self.candidates[id as usize].take();
            let outer = self.inherited[id as usize].take();
            if let Some(c) = &own {
                candidates.push((split.new_points.clone(), c.clone()));
            }
            // The children's pyramids lie in this one: their queries need only
            // test its candidates (or its nearest queried ancestor's).
            if let Some(c) = own.or(outer).filter(|_| parent_clear & part::EYE == 0) {
                for child in split.children {
                    self.inherited[child as usize] = Some(c.clone());
                }
            }
        }
        // A touched leaf may have been split in the same group: no longer a leaf.
        next.retain(|&id| scope.eligible(&self.cells, id));
        next.sort_unstable();
        next.dedup();
        Applied { new_points: first..self.cells.points_len(), next, candidates }
    }
}

impl Session<'_> {
    /// A fixed step's width refinement: splits cells until every one in the region is
    /// homogeneous (and passes the inclusion test) or as small as allowed, tracing
    /// the new points as it goes.
    pub(crate) fn refine(
        &mut self,
        params: &WidthParams,
        o: &mut Ongoing,
        after_batch: &mut dyn FnMut(&crate::Progress) -> Flow,
    ) -> Flow {
        let scope = Scope::new(params, self.width, self.height);
        let mut colors = self.point_colors(0..self.store.len());
        let mut pass = match o.pass.take() {
            None => Some(Pass::new(self.cells.as_ref().expect("cell mode has cells").eligible_leaves(&scope))),
            Some(pass) => pass,
        };
        while let Some(mut p) = pass.take().filter(|p| !p.work.is_empty()) {
            if p.verdicts.is_none() {
                let cells = self.cells.as_mut().expect("cell mode has cells");
                let depth = self.store.computed;
                let (verdicts, _) = cells.test(
                    &p.work,
                    &colors,
                    params,
                    depth,
                    &self.tracer,
                    &self.lighting,
                    &self.camera,
                    &mut o.refinement,
                );
                p.verdicts = Some(verdicts);
            }
            let verdicts = p.verdicts.take().expect("just tested");
            while p.applied < p.work.len() {
                // No split past the memory limit: the step makes what fits, and ends.
                let fit = self.splits_that_fit();
                let end = group_end(&verdicts, p.applied, GROUP_SPLITS.min(fit));
                let limited = fit <= GROUP_SPLITS && verdicts[end..].iter().any(|v| v.splits());
                let group = p.applied..end;
                let cells = self.cells.as_mut().expect("cell mode has cells");
                let applied = cells.apply(&p.work[group.clone()], &verdicts[group], &scope, &mut o.refinement);
                p.applied = end;
                p.next.extend_from_slice(&applied.next);
                self.trace_applied(&applied, &mut o.rays, &mut colors, &mut o.refinement);
                let flow = self.progress(applied.new_points, o.rays, after_batch);
                if limited {
                    o.memory_limited = true;
                    o.pass = Some(None);
                    return flow;
                }
                if flow == Flow::Stop {
                    p.verdicts = Some(verdicts);
                    o.pass = Some(Some(p));
                    return Flow::Stop;
                }
            }
            // A touched leaf may have been split by a later group.
            let cells = &self.cells.as_ref().expect("cell mode has cells").cells;
            p.next.retain(|&id| scope.eligible(cells, id));
            p.next.sort_unstable();
            p.next.dedup();
            pass = Some(Pass::new(p.next));
        }
        o.pass = Some(None);
        Flow::Continue
    }

    /// Traces the points a pass's splits made and appends their colours.
    pub(crate) fn trace_applied(
        &mut self,
        applied: &Applied,
        rays: &mut RayCounts,
        colors: &mut Vec<Color>,
        report: &mut Refinement,
    ) {
        if applied.new_points.is_empty() {
            return;
        }
        let candidates: Vec<_> = match self.candidate_eye_rays {
            true => applied.candidates.iter().filter(|(_, c)| c.len() <= MAX_EYE_CANDIDATES).cloned().collect(),
            false => Vec::new(),
        };
        report.candidate_eye_rays += candidates.iter().map(|(points, _)| points.len() as u64).sum::<u64>();
        *rays += self.trace_new(applied.new_points.clone(), &candidates);
        self.store.append_colors_at(self.params.depth, applied.new_points.clone(), colors);
    }

    /// Probes the pixels of the mixed leaves not probed yet, when the reconstruction
    /// places edges: when a step is begun or finishes, and when a caller draws a step
    /// stopped part-way ([`Session::place_edges`]). Not at every batch: most mixed
    /// leaves are split again before anyone looks, and a pixel's probe is made once.
    /// Returns the pixels it changed.
    pub(crate) fn probe_edges(&mut self, report: &mut Refinement) -> PixelRect {
        let edges = self.width_params.as_ref().is_some_and(|w| w.reconstruct == Reconstruction::Edges);
        let (true, Some(state)) = (edges, self.cells.as_mut()) else { return PixelRect::EMPTY };
        let surfaces = Surfaces::of(&self.tracer, &self.surfaces);
        let (probes, changed) = state.probe(&surfaces, &self.camera);
        report.edge_probes += probes;
        changed
    }

    /// Appends points `range` (just made by splits) and traces them to the depth
    /// reached, levels `1..=computed`, like every older point. The eye rays of the
    /// points in `candidates` are intersected with their cell's candidate objects only.
    fn trace_new(&mut self, range: Range<usize>, candidates: &[(Range<u32>, Arc<PyramidContents>)]) -> RayCounts {
        debug_assert_eq!(range.start, self.store.len());
        debug_assert!(self.store.frontier.is_none(), "points are made at one depth");
        let state = self.cells.as_mut().expect("cell mode has cells");
        self.store.append(range.clone().map(|p| state.cells.film_position(p as u32).to_array()));
        let within = (!candidates.is_empty()).then(|| eye_candidates(range.clone(), candidates));
        let mut eye_hits = Vec::with_capacity(range.len());
        let walk = Walk {
            range: range.clone(),
            from: 1,
            to: self.store.computed,
            budget: self.params.reuse,
            within: within.as_deref(),
            eye_hits: Some(&mut eye_hits),
            display: None,
        };
        let rays = self.store.walk(&self.tracer, &self.camera, walk, &mut |_, _, _| Flow::Continue).counts;
        state.record_hits(range.start, eye_hits);
        rays
    }
}

/// The scene's surfaces ([`crescendo_accel::surfaces`]), as the edge-aware
/// reconstruction labels the hits on them.
pub(crate) struct Surfaces<'a> {
    pub aggregate: &'a Aggregate,
    /// Per scene object, its surface.
    pub of_object: &'a [u32],
}

impl<'a> Surfaces<'a> {
    /// The surfaces of `tracer`'s scene, made into `made` the first time.
    pub fn of(tracer: &'a Tracer, made: &'a std::sync::OnceLock<Vec<u32>>) -> Surfaces<'a> {
        let of_object = made.get_or_init(|| crescendo_accel::surfaces(tracer.scene));
        Surfaces { aggregate: tracer.aggregate, of_object }
    }

    /// The surface that pixel (`x`, `y`)'s eye ray meets first: no shading, no other ray.
    fn probe(&self, camera: &CameraRays, x: u32, y: u32) -> Label {
        let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5);
        self.aggregate.intersect(&ray).map_or(BACKGROUND, |hit| self.of_prim(hit.prim))
    }

    fn of_prim(&self, prim: u32) -> Label {
        label(self.of_object[self.aggregate.object_of(prim) as usize])
    }

    fn of_hit(&self, hit: EyeHit) -> Label {
        match hit {
            EyeHit::Unknown => UNPROBED,
            EyeHit::Background => BACKGROUND,
            EyeHit::Object(h) => self.of_prim(h.prim),
        }
    }
}

/// Per pixel of `window` (row-major), the surface its centre's eye ray meets, as
/// the edge-aware reconstruction tells them apart ([`BACKGROUND`] or [`label`]):
/// every probe `reconstruct=edges` could make, made at once. What `crescendo
/// surfaces` draws, and what a study of the rule needs to know of the scene.
pub fn surface_labels(tracer: &Tracer, window: Window) -> Vec<Label> {
    label_pixels(tracer, window, |surfaces, camera, x, y| surfaces.probe(camera, x, y))
}

/// What [`bounce_labels`] tells apart besides the eye ray's surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BounceParts {
    /// The lights the hit sees: shadows are edges.
    pub lights: bool,
    /// The surfaces its reflected and transmitted rays meet: reflections are edges.
    pub secondary: bool,
}

/// Per pixel of `window`, like [`surface_labels`], but telling apart also what the
/// hit sends on meets ([`crescendo_tracer::Bounce`]), the `parts` of it asked for.
/// A study of edges that are shadows and reflections (`crescendo surfaces
/// --bounce`); labels are hashes, so two of them may, rarely, be one.
pub fn bounce_labels(tracer: &Tracer, window: Window, parts: BounceParts) -> Vec<Label> {
    label_pixels(tracer, window, |surfaces, camera, x, y| {
        let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5);
        let Some(hit) = tracer.aggregate.intersect(&ray) else { return BACKGROUND };
        let bounce = tracer.bounce(&ray, hit);
        // No ray, and a ray that met nothing, are told apart.
        let of = |ray: Option<Option<u32>>| match parts.secondary {
            true => ray.map_or(u64::MAX, |h| h.map_or(0, |p| surfaces.of_prim(p) as u64)),
            false => 0,
        };
        let lights = if parts.lights { bounce.lights } else { 0 };
        let key = [surfaces.of_prim(hit.prim) as u64, lights, of(bounce.reflected), of(bounce.transmitted)];
        (xxhash_rust::xxh3::xxh3_64(bytemuck::cast_slice(&key)) as u32).clamp(1, UNPROBED - 1)
    })
}

/// Per pixel of `window` (row-major), `label` of it, the rows in parallel.
fn label_pixels(
    tracer: &Tracer,
    window: Window,
    label: impl Fn(&Surfaces, &CameraRays, u32, u32) -> Label + Sync,
) -> Vec<Label> {
    let of_object = crescendo_accel::surfaces(tracer.scene);
    let surfaces = Surfaces { aggregate: tracer.aggregate, of_object: &of_object };
    let camera = CameraRays::window(&tracer.scene.camera, &window);
    let (width, height) = window.size;
    (0..height)
        .into_par_iter()
        .flat_map_iter(|y| {
            let (surfaces, camera, label) = (&surfaces, &camera, &label);
            (0..width).map(move |x| label(surfaces, camera, x, y))
        })
        .collect()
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
