//! The shading tree level by level, for depth refinement (the paper's section 2).
//!
//! To shade levels `from..=to` of a sample whose levels `1..from` are already in
//! its colour, the ancestors are traced again only to find where they go: they
//! are counted as [`RayKind::Retraced`], not shaded, and cast no shadow rays.
//! Or, when the rays left pending at level `from` were kept, the walk resumes
//! from them and nothing is re-traced.
//!
//! Tree nodes are numbered as in a binary heap: the eye ray is 1, and node `i`'s
//! reflected and transmitted rays are `2i` and `2i + 1`. A walk records in a
//! 32-bit map which of the first five levels' nodes still have open branches
//! below them, so the next walk re-traces only the ancestors of open branches.
use crate::counts::{RayCounts, RayKind};
use crate::shade::ShadingPoint;
use crate::shadow_cache::ShadowCache;
use crate::tracer::Tracer;
use crescendo_accel::{CornerHit, Hit, Ray};
use crescendo_scene::Color;
use glam::Vec3;

/// A ray spawned at the deepest level shaded, not yet traced: what depth
/// refinement keeps between steps instead of re-tracing. 36 bytes.
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct PendingRay {
    /// Where the ray starts.
    pub origin: Vec3,
    /// Its direction (unit length).
    pub direction: Vec3,
    /// Product of the reflection/transmission weights from the eye down to this ray.
    pub weight: f32,
    /// The sample (pixel or point) whose tree it belongs to.
    pub sample: u32,
    /// The ray's node number in its tree (odd: transmitted).
    pub node: u32,
}

/// The deepest level a tree is traced to: node numbers must fit in 32 bits.
pub const MAX_DEPTH: u32 = 32;

/// Levels whose nodes have a bit in [`LevelWalk::open_paths`]: nodes 1 to 31.
pub const TRACKED_LEVELS: u32 = 5;

impl PendingRay {
    /// Reflected or transmitted, as its node number says.
    pub fn kind(&self) -> RayKind {
        if self.node & 1 == 1 { RayKind::Transmitted } else { RayKind::Reflected }
    }
    fn ray(&self) -> Ray {
        // Rebuilt exactly as `spawn` built it, so resuming equals re-tracing bit for bit.
        Ray::new(self.origin.into(), self.direction.into(), 0.0, f32::INFINITY)
    }
}

/// One sample's walk over levels `from..=to`, and what it found.
pub struct LevelWalk<'w> {
    /// The first level walked (1: the eye ray).
    pub from: u32,
    /// The last level walked.
    pub to: u32,
    /// The sample walked, as [`PendingRay::sample`] records it.
    pub sample: u32,
    /// Contribution of each level `from..=to` (index 0 is level `from`).
    pub levels: &'w mut [Color],
    /// The rays the walk casts, added in.
    pub counts: &'w mut RayCounts,
    /// Shared by the samples a thread traces in a row (see [`ShadowCache`]).
    pub shadows: &'w mut ShadowCache,
    /// Where rays spawned below `to` go when they are to be kept.
    pub pending: Option<&'w mut Vec<PendingRay>>,
    /// Open branches found by the previous walk (bit `i`: node `i`); a
    /// re-traced node's child whose bit is clear had ended, and is not traced.
    /// All ones when nothing is known.
    pub known_open: u32,
    /// Nodes with a ray spawned below level `to` somewhere under them; bit 1
    /// (the eye ray) says whether the sample's tree goes on at all.
    pub open_paths: u32,
    /// Sum of the weights of the rays spawned below level `to`: how much light
    /// the next level may add, as a fraction of what those rays will find.
    pub open_weight: f32,
    /// What the eye ray met first, for the inclusion test: a cell's corners are
    /// sample points already traced.
    pub eye_hit: EyeHit,
}

impl<'w> LevelWalk<'w> {
    /// A walk of `sample` over levels `from..=to` (`levels` holds one colour a
    /// level) that keeps no ray and knows nothing of earlier walks.
    pub fn new(
        (from, to): (u32, u32),
        sample: u32,
        levels: &'w mut [Color],
        counts: &'w mut RayCounts,
        shadows: &'w mut ShadowCache,
    ) -> Self {
        LevelWalk {
            from,
            to,
            sample,
            levels,
            counts,
            shadows,
            pending: None,
            known_open: u32::MAX,
            open_paths: 0,
            open_weight: 0.0,
            eye_hit: EyeHit::Unknown,
        }
    }
}

/// What a sample's eye ray met first.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum EyeHit {
    /// Not known: the walk did not start at the eye.
    #[default]
    Unknown,
    /// Nothing: the background.
    Background,
    /// An object: where the eye ray met it.
    Object(CornerHit),
}

impl EyeHit {
    /// The object met, if the ray met one.
    pub fn object(self) -> Option<CornerHit> {
        match self {
            EyeHit::Object(hit) => Some(hit),
            EyeHit::Unknown | EyeHit::Background => None,
        }
    }
}

impl LevelWalk<'_> {
    /// Whether the walk spawned a ray below level `to`: the sample's tree goes on, and a deeper step must walk it.
    pub fn is_open(&self) -> bool {
        self.open_paths & 2 != 0
    }

    /// Marks node `i` and its ancestors as leading to an open branch.
    fn mark_open(&mut self, mut node: u32) {
        while node >= 32 {
            node >>= 1;
        }
        while node >= 1 {
            self.open_paths |= 1 << node;
            node >>= 1;
        }
    }
}

impl Tracer<'_> {
    /// The colour of an eye ray's whole shading tree, up to `max_depth`: the
    /// sum of its levels, in level order, exactly as depth refinement adds them.
    /// `shadows` carries over from the samples traced before it in the same run.
    pub fn trace_eye(&self, ray: &Ray, counts: &mut RayCounts, shadows: &mut ShadowCache) -> Color {
        let depth = self.options.max_depth.clamp(1, MAX_DEPTH);
        let mut levels = [Color::ZERO; MAX_DEPTH as usize];
        let mut walk = LevelWalk::new((1, depth), 0, &mut levels[..depth as usize], counts, shadows);
        self.walk_from_eye(ray, &mut walk);
        levels[..depth as usize].iter().fold(Color::ZERO, |sum, level| sum + *level)
    }

    /// Walks a sample's tree from its eye ray.
    pub fn walk_from_eye(&self, eye: &Ray, walk: &mut LevelWalk) {
        self.walk(eye, RayKind::Eye, 1, 1, 1.0, walk);
    }

    /// Walks a sample's tree from its eye ray, whose first hit was found by the caller
    /// (among a cell's candidate objects: [`crescendo_accel::Aggregate::intersect_candidates`]).
    pub fn walk_from_eye_hit(&self, eye: &Ray, hit: Option<Hit>, walk: &mut LevelWalk) {
        self.walk_hit(eye, hit, RayKind::Eye, 1, 1, 1.0, walk);
    }

    /// Walks the subtree of a ray kept pending at level `walk.from`.
    pub fn walk_from_pending(&self, pending: &PendingRay, walk: &mut LevelWalk) {
        self.walk(&pending.ray(), pending.kind(), pending.node, walk.from, pending.weight, walk);
    }

    fn walk(&self, ray: &Ray, kind: RayKind, node_id: u32, level: u32, weight: f32, walk: &mut LevelWalk) {
        self.walk_hit(ray, self.aggregate.intersect(ray), kind, node_id, level, weight, walk);
    }

    #[allow(clippy::too_many_arguments)] // the recursion's state, kept off the heap
    fn walk_hit(
        &self,
        ray: &Ray,
        hit: Option<Hit>,
        kind: RayKind,
        node_id: u32,
        level: u32,
        weight: f32,
        walk: &mut LevelWalk,
    ) {
        let shaded = level >= walk.from;
        walk.counts.add(if shaded { kind } else { RayKind::Retraced });
        let Some(hit) = hit else {
            if level == 1 {
                walk.eye_hit = EyeHit::Background;
            }
            if shaded {
                walk.levels[(level - walk.from) as usize] += weight * self.scene.background;
            }
            return;
        };
        if shaded && kind == RayKind::Eye {
            walk.counts.eye_hit += 1;
        }
        let node = ShadingPoint::new(ray, &self.aggregate.surface(ray, hit));
        if shaded {
            let local = self.local(&node, level, walk.counts, walk.shadows);
            walk.levels[(level - walk.from) as usize] += weight * local;
        }
        let m = &self.scene.materials[node.material as usize];
        if level == 1 {
            let occludes = node.entering && !m.is_transmitting();
            walk.eye_hit = EyeHit::Object(CornerHit { prim: hit.prim, t: hit.t, occludes });
        }
        for (slot, child) in self.children(&node, m).into_iter().enumerate() {
            let Some(child) = child else { continue };
            let w = weight * child.weight;
            if !self.options.spawns(w) {
                continue;
            }
            // Levels are at most 32, so node numbers fit in 32 bits.
            let child_id = node_id.wrapping_mul(2) + slot as u32;
            if level + 1 < walk.from && child_id < 32 && walk.known_open & (1 << child_id) == 0 {
                continue; // this branch ended before the levels now shaded
            }
            if level < walk.to {
                self.walk(&child.ray, child.kind, child_id, level + 1, w, walk);
            } else {
                walk.mark_open(node_id);
                walk.open_weight += w;
                if let Some(pending) = walk.pending.as_deref_mut() {
                    pending.push(PendingRay {
                        origin: Vec3::from(child.ray.origin),
                        direction: Vec3::from(child.ray.direction),
                        weight: w,
                        sample: walk.sample,
                        node: child_id,
                    });
                }
            }
        }
    }
}
