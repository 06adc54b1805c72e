//! The session's sample points and everything kept per point: their colour so far,
//! their film positions, the contribution of each level (so that lowering the depth
//! needs no tracing), how deep their trees have been shaded, and the rays kept for
//! the next level. The depth refinement, the width refinement, `auto` and the viewer
//! all read and grow the session through this one store; `walk.rs` shades it.
use crate::control::PixelRect;
use crate::kept_rays::KeptRays;
use crescendo_accel::CornerHit;
use crescendo_refine::Bits;
use crescendo_scene::Color;
use crescendo_tracer::{EyeHit, RayCounts};
use half::f16;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// One sample point: its colour so far and which branches of its tree go on
/// below the deepest level computed. 20 bytes (plus 8 for its eye hit in cell mode).
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub(crate) struct Point {
    /// Sum of the contributions of the levels shaded.
    pub sum: Color,
    /// [`crescendo_tracer::SampleWalk::open_paths`] of the last walk.
    pub open_paths: u32,
    /// [`crescendo_tracer::SampleWalk::open_weight`] of the last walk: what the
    /// automatic mode expects of the next level.
    pub open_weight: f32,
}

impl Point {
    pub fn is_open(&self) -> bool {
        self.open_paths & 2 != 0
    }
}

/// One level's contribution to a point: R, G, B as the bits of half floats.
/// Plain integers, so that a new buffer of them comes zeroed from the
/// allocator, its pages first touched by the parallel walk that fills them.
pub(crate) type Record = [u16; 3];

pub(crate) fn encode_level(c: Color) -> Record {
    [f16::from_f32(c.x).to_bits(), f16::from_f32(c.y).to_bits(), f16::from_f32(c.z).to_bits()]
}

fn decode_level(r: &Record) -> Color {
    Color::new(f16::from_bits(r[0]).to_f32(), f16::from_bits(r[1]).to_f32(), f16::from_bits(r[2]).to_f32())
}

/// What shading one level cost, per sample point (re-traced rays included).
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub(crate) struct LevelCost {
    pub rays_per_point: f64,
    /// Shaded on its own: when several levels were shaded in one walk, each is
    /// given an equal share.
    pub alone: bool,
}

/// A deepening stopped between two batches: points `..done` reach level `to`, the
/// others [`PointStore::computed`]. Deepenings walk the points in order, so these two
/// depths are all there is; the next walk from `computed + 1` starts at `done`.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub(crate) struct Frontier {
    pub to: u32,
    /// A multiple of [`crate::walk::CHUNK`]: batches end at chunk boundaries.
    pub done: usize,
    /// What the points before `done` cost, for the level's cost once it is finished.
    pub counts: RayCounts,
}

/// Where the points lie on the film.
#[derive(Serialize, Deserialize)]
pub(crate) enum Layout {
    /// Point `i` is pixel `i`'s centre, in row-major order.
    Pixels { width: u32 },
    /// Cell mode: the points are the slots of the cells' lattice that hold one
    /// ([`crescendo_refine::Lattice`]); the lattice says where each lies.
    Slots(Slots),
}

/// Which of the lattice's slots hold points, and what each point's eye ray met.
#[derive(Serialize, Deserialize)]
pub(crate) struct Slots {
    pub used: Bits,
    /// How many slots are used.
    pub count: usize,
    /// Per slot, what its eye ray met first, once traced: the inclusion test's
    /// corner hits and the edge-aware rule's labels.
    #[serde(with = "crate::checkpoint::pod")]
    pub hits: Vec<PackedHit>,
}

/// [`EyeHit`] in 8 bytes: the primitive, with whether it occludes in the top bit
/// (or [`PackedHit::UNKNOWN`], [`PackedHit::BACKGROUND`]), and the distance.
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub(crate) struct PackedHit {
    code: u32,
    t: f32,
}

impl PackedHit {
    const UNKNOWN: u32 = 0;
    const BACKGROUND: u32 = 1;
    const OCCLUDES: u32 = 1 << 31;
    /// Primitives are numbered from 2, so that zeroed memory is unknown.
    const FIRST_PRIM: u32 = 2;

    pub fn pack(hit: EyeHit) -> PackedHit {
        match hit {
            EyeHit::Unknown => PackedHit { code: Self::UNKNOWN, t: 0.0 },
            EyeHit::Background => PackedHit { code: Self::BACKGROUND, t: 0.0 },
            EyeHit::Object(h) => {
                debug_assert!(h.prim < Self::OCCLUDES - Self::FIRST_PRIM, "primitive ids fit in 31 bits");
                let occludes = if h.occludes { Self::OCCLUDES } else { 0 };
                PackedHit { code: (h.prim + Self::FIRST_PRIM) | occludes, t: h.t }
            }
        }
    }

    pub fn unpack(self) -> EyeHit {
        match self.code {
            Self::UNKNOWN => EyeHit::Unknown,
            Self::BACKGROUND => EyeHit::Background,
            code => EyeHit::Object(CornerHit {
                prim: (code & !Self::OCCLUDES) - Self::FIRST_PRIM,
                t: self.t,
                occludes: code & Self::OCCLUDES != 0,
            }),
        }
    }

    /// The primitive met, if any.
    pub fn prim(self) -> Option<u32> {
        (self.code > Self::BACKGROUND).then(|| (self.code & !Self::OCCLUDES) - Self::FIRST_PRIM)
    }

    pub fn is_known(self) -> bool {
        self.code != Self::UNKNOWN
    }
}

#[derive(Serialize, Deserialize)]
pub(crate) struct PointStore {
    #[serde(with = "crate::checkpoint::pod")]
    pub points: Vec<Point>,
    pub layout: Layout,
    /// Per point, the contributions of levels `2..`, `stride` records a point, so
    /// lowering the depth needs no tracing (level 1 is the sum minus the rest).
    /// Empty when `keep_levels` is off.
    #[serde(with = "crate::checkpoint::pod")]
    pub levels: Vec<Record>,
    /// Whether `levels` are kept: off only for sessions whose announced steps never
    /// lower the depth and are not `auto` ([`crate::Session::plan`]).
    pub keep_levels: bool,
    /// Deepest level the announced steps reach: the level records are laid out for
    /// it from the start, and no rays are kept below it.
    pub planned_depth: u32,
    /// Deepest level in every point's sum; 0 before the first walk.
    pub computed: u32,
    /// Points already deeper than `computed`, when a deepening stopped part-way.
    pub frontier: Option<Frontier>,
    /// What each level `1..=computed` cost, for the automatic mode's estimates.
    pub level_costs: Vec<LevelCost>,
    pub kept: KeptRays,
}

impl PointStore {
    pub fn new(points: Vec<Point>, layout: Layout) -> Self {
        PointStore {
            points,
            layout,
            levels: Vec::new(),
            keep_levels: true,
            planned_depth: 0,
            computed: 0,
            frontier: None,
            level_costs: Vec::new(),
            kept: KeptRays::default(),
        }
    }

    /// The points' indices: pixels, or the lattice's slots (used or not).
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// How many points there are: every pixel, or the slots used.
    pub fn count(&self) -> usize {
        match &self.layout {
            Layout::Pixels { .. } => self.points.len(),
            Layout::Slots(s) => s.count,
        }
    }

    /// The slots, in cell mode.
    pub fn slots(&self) -> Option<&Slots> {
        match &self.layout {
            Layout::Slots(s) => Some(s),
            Layout::Pixels { .. } => None,
        }
    }

    /// Whether point `p` is one (in cell mode, a slot may hold none).
    pub fn holds(&self, p: usize) -> bool {
        self.slots().is_none_or(|s| s.used.get(p))
    }

    /// How many points have been traced: all of them once every point has a level;
    /// before, those a stopped first walk reached (the points before its frontier).
    pub fn traced(&self) -> usize {
        match (self.frontier, &self.layout) {
            _ if self.computed > 0 => self.count(),
            (Some(f), Layout::Pixels { .. }) => f.done,
            (Some(f), Layout::Slots(s)) => s.used.count_in(0..f.done),
            (None, _) => 0,
        }
    }

    /// Whether point `p` has been traced (to the depth computed, or past a frontier).
    pub fn is_traced(&self, p: usize) -> bool {
        self.holds(p) && (self.computed > 0 || self.frontier.is_some_and(|f| p < f.done))
    }

    /// The deepest level any point reaches.
    pub fn deepest(&self) -> u32 {
        self.frontier.map_or(self.computed, |f| f.to)
    }

    /// Level records per point: levels `2..=deepest`, or up to the planned depth,
    /// and at least one slot; none when they are not kept.
    pub fn stride(&self) -> usize {
        self.stride_for(self.deepest().max(self.planned_depth))
    }

    pub fn stride_for(&self, depth: u32) -> usize {
        if self.keep_levels { depth.saturating_sub(1).max(1) as usize } else { 0 }
    }

    /// Lays the level records out for `depth`, spreading those kept.
    pub fn widen_for(&mut self, depth: u32) {
        let (old, new) = (self.stride(), self.stride_for(depth.max(self.planned_depth)));
        if self.levels.is_empty() || new != old {
            widen(&mut self.levels, self.points.len(), old, new);
        }
    }

    /// Records that levels `from..=to` of every point are shaded, at `counts` rays.
    pub fn finish_levels(&mut self, from: u32, to: u32, counts: RayCounts) {
        self.computed = to;
        self.frontier = None;
        let levels = (to - from + 1) as usize;
        let per_level = counts.total() as f64 / self.count().max(1) as f64 / levels as f64;
        self.level_costs.truncate(from as usize - 1);
        self.level_costs.resize(to as usize, LevelCost { rays_per_point: per_level, alone: levels == 1 });
    }

    /// Forgets every point's colour, to trace the points again from their eye rays
    /// with level records from now on: how a session without them lowers the depth
    /// (or runs an `auto` step, which reads level 1).
    pub fn start_over_with_levels(&mut self) {
        self.keep_levels = true;
        self.forget_levels();
        self.points.par_iter_mut().for_each(|p| *p = Point::default());
    }

    /// Forgets what was shaded: levels, costs, kept rays.
    pub fn forget_levels(&mut self) {
        self.computed = 0;
        self.frontier = None;
        self.level_costs.clear();
        self.levels = Vec::new();
        self.kept = KeptRays::default();
    }

    /// Point id -> its colour at depth `shown` (at most what it reaches): its sum
    /// with the deeper levels taken off.
    pub fn color_at(&self, shown: u32) -> impl Fn(usize) -> Color + Sync + '_ {
        let stride = self.stride();
        // Record k holds level k + 2; the levels deeper than shown are taken off.
        let drop = |reached: u32| (shown.max(1) - 1) as usize..reached.saturating_sub(1) as usize;
        let (below, above) = (drop(self.computed), drop(self.deepest()));
        let done = self.frontier.map_or(0, |f| f.done);
        debug_assert!(above.is_empty() || self.keep_levels, "levels {above:?} taken off, but none were kept");
        move |p| {
            let mut c = self.points[p].sum;
            let drop = if p < done { &above } else { &below };
            if !drop.is_empty() {
                for level in &self.levels[p * stride..][drop.clone()] {
                    c -= decode_level(level);
                }
            }
            c
        }
    }

    /// The colours of the points in `range` at depth `shown`, appended to `colors`.
    pub fn append_colors_at(&self, shown: u32, range: Range<usize>, colors: &mut Vec<Color>) {
        colors.par_extend(range.into_par_iter().map(self.color_at(shown)));
    }

    /// The pixels the pixel-mode points of `range` are.
    pub fn changed_pixels(range: Range<usize>, width: u32) -> PixelRect {
        if range.is_empty() {
            return PixelRect::EMPTY;
        }
        let w = width as usize;
        let (y0, y1) = (range.start / w, (range.end - 1) / w + 1);
        let (x0, x1) = if y1 == y0 + 1 { (range.start % w, (range.end - 1) % w + 1) } else { (0, w) };
        PixelRect { x0: x0 as u32, y0: y0 as u32, x1: x1 as u32, y1: y1 as u32 }
    }
}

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

/// A pixel-mode point's film position: its pixel's centre.
pub(crate) fn pixel_centre(point: usize, width: u32) -> [f32; 2] {
    let w = width as usize;
    [(point % w) as f32 + 0.5, (point / w) as f32 + 0.5]
}
