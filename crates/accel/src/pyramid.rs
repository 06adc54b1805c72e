//! The object-inclusion query of width refinement (the paper's section 3.2): which
//! primitives may lie inside the *pyramid* that the eye and one image cell span.
//!
//! The homogeneity test only sees colours on a cell's boundary, so an object small
//! enough to sit wholly inside the cell is invisible to it. A cell judged homogeneous
//! is therefore split anyway when an object may lie in its pyramid. The exact
//! object/pyramid test is replaced by the paper's conservative one: an object is
//! *outside* when its bounds lie wholly on the outer side of at least one of the
//! pyramid's planes (four side planes through the eye and consecutive corner rays,
//! plus a near plane through the eye, so that objects behind the viewer do not count).
//! An object outside the pyramid but straddling two side planes (the paper's figure 1,
//! case e) is reported as a candidate: the accepted cost of the simple test.
//!
//! The query walks the CWBVH: each child box is tested against the planes still
//! undecided for its parent (a plane the box lies wholly inside of is dropped for the
//! whole subtree), then each primitive of a surviving leaf is tested with its own,
//! tighter bounds: exact for spheres and triangles, the convex hull of the two end
//! discs for cones. The BVH query returns exactly the primitives that the
//! per-primitive test accepts (the box tests carry a little more slack than the
//! primitive tests, so rounding can never make the BVH lose one).
//!
//! Besides deciding splits, the candidates order the primary rays of the cell: any ray
//! whose direction lies in the pyramid can only hit a candidate, so
//! [`Aggregate::intersect_candidates`] needs no BVH at all (the paper's "hierarchical
//! ordering" of objects speeding up level-1 rays). For that to hold in `f32`, the
//! primitive test allows for the intersection kernels' own rounding: a ray along a
//! cell's edge that the sphere kernel reports grazing a tiny sphere just outside the
//! pyramid still finds it among the candidates.
use crate::Hit;
use crate::aggregate::Aggregate;
use crate::candidates::{Candidate, PyramidContents};
use crate::nodes::{BoxRay, Child};
use crate::shapes::Prim;
use glam::Vec3A;
use obvhs::ray::Ray;
use std::ops::ControlFlow;

/// Relative slack of the primitive test: a primitive is outside a plane only when its
/// support value is below `-PRIM_SLACK * scale` (plus [`graze`] for quadrics),
/// `scale` being the size of the coordinates involved. This is what makes the
/// candidates a *superset of what the intersection routines hit*: a ray along the
/// pyramid's side (a cell's edge) that the `f32` kernels report hitting a primitive
/// must find it among the candidates, or a cell's primary rays would see less than the
/// full BVH does.
const PRIM_SLACK: f32 = 1e-5;
/// Relative slack of the box test: above the primitive slack plus the largest
/// [`graze`] (`sqrt(GRAZE)` = 4.9e-4 of the distance), so a box is never rejected
/// while a primitive in it passes. It widens the pyramid for boxes by about 1e-3 of
/// the distance (some two thirds of a pixel at 512 pixels and 45 degrees); the
/// primitives are then tested tightly.
const NODE_SLACK: f32 = 6e-4;
/// The sphere and cone kernels solve a quadratic in `f32`: near tangency, rounding
/// reports hits on rays that miss by a sliver. Their discriminants, from the ray's
/// moment, are off by about `EPSILON |oc| r`; this allows for rays missing by up to
/// `sqrt(r^2 + GRAZE |oc|^2) - r`, an error of `2 EPSILON |oc|^2`, far more.
const GRAZE: f32 = 4.0 * f32::EPSILON / 2.0;

/// How far outside a quadric of radius `r` at distance `d` from the ray origin a ray
/// may pass and still be reported as hitting it.
#[inline]
fn graze(r: f32, d: f32) -> f32 {
    (r * r + GRAZE * d * d).sqrt() - r
}

/// The pyramid of one image cell: the eye and the four corner rays.
///
/// A point `p` is inside when `dot(n, p - eye) >= offset` for each plane in use:
/// four side planes through the eye (corner order, offset 0), then the near plane,
/// through the eye and perpendicular to the centre direction unless
/// [`Pyramid::with_near`] moved it, then an optional far plane
/// ([`Pyramid::with_far`]). The same type bounds the rays a cell's surface sends on
/// (the secondary inclusion test): a pyramid from a light to the surface patch
/// ([`Pyramid::enclosing`]), or from the mirror image of the eye.
#[derive(Clone, Copy, Debug)]
pub struct Pyramid {
    eye: Vec3A,
    normals: [Vec3A; 6],
    offsets: [f32; 6],
    /// Bit `i`: plane `i` is in use (the far plane only once set).
    planes: u8,
    /// Unit centre direction; depths are measured along it from the eye.
    axis: Vec3A,
    corners: [Vec3A; 4],
    /// `|eye|`'s largest coordinate: subtractions from the eye round relative to it.
    eye_scale: f32,
}

/// The side and near planes.
const FIVE: u8 = 0b1_1111;
/// Index of the near plane and of the far plane.
const NEAR: usize = 4;
const FAR: usize = 5;

impl Pyramid {
    /// The pyramid of a cell whose corner rays leave `eye` along `corners`, given in
    /// order around the cell (either winding). The corners need not be unit vectors.
    ///
    /// Each side plane contains the eye and two consecutive corner directions; its
    /// normal is turned inwards by the centre direction (the sum of the unit corners).
    /// Two equal corners (a degenerate cell) give a zero normal, a plane that
    /// excludes nothing: the test stays conservative.
    pub fn new(eye: Vec3A, corners: [Vec3A; 4]) -> Pyramid {
        let unit = corners.map(|c| c.normalize_or_zero());
        let axis = (unit[0] + unit[1] + unit[2] + unit[3]).normalize_or_zero();
        let mut normals = [axis; 6];
        for i in 0..4 {
            let n = unit[i].cross(unit[(i + 1) % 4]).normalize_or_zero();
            normals[i] = if n.dot(axis) < 0.0 { -n } else { n };
        }
        normals[FAR] = -axis;
        Pyramid { eye, normals, offsets: [0.0; 6], planes: FIVE, axis, corners, eye_scale: eye.abs().max_element() }
    }

    /// A pyramid from `apex` holding every one of `points` (and so their convex hull
    /// and every segment from the apex to it), ending at the farthest of them: a
    /// rectangle around the points as seen from the apex, on a plane across the
    /// mean direction. `None` when the points spread too wide around the apex for
    /// a pyramid to hold them (over some 80 degrees from the mean direction), or
    /// one of them is the apex.
    pub fn enclosing(apex: Vec3A, points: &[Vec3A]) -> Option<Pyramid> {
        let axis = points.iter().map(|&p| (p - apex).normalize_or_zero()).sum::<Vec3A>().normalize_or_zero();
        if axis == Vec3A::ZERO {
            return None;
        }
        let (u, v) = axis.any_orthonormal_pair();
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for &p in points {
            let r = p - apex;
            let depth = r.dot(axis);
            if depth <= 0.17 * r.length() {
                return None;
            }
            let xy = [r.dot(u) / depth, r.dot(v) / depth];
            for k in 0..2 {
                lo[k] = lo[k].min(xy[k]);
                hi[k] = hi[k].max(xy[k]);
            }
        }
        // Rounding of the projections above, and of the planes made from the
        // corners (cross products of nearly parallel directions, for a narrow
        // pyramid), must not leave a point just outside.
        let pad = 1e-4 * (hi[0] - lo[0]).max(hi[1] - lo[1]) + 2e-5;
        let [x0, y0] = lo.map(|c| c - pad);
        let [x1, y1] = hi.map(|c| c + pad);
        let at = |x: f32, y: f32| axis + u * x + v * y;
        let pyramid = Pyramid::new(apex, [at(x0, y0), at(x1, y0), at(x1, y1), at(x0, y1)]);
        let far = points.iter().map(|&p| pyramid.depth(p)).fold(0.0, f32::max);
        Some(pyramid.with_far(far * (1.0 + 1e-4)))
    }

    /// The pyramid from `apex` through four points in order around a convex planar
    /// quadrilateral (a cell's patch on a plane), ending at the farthest of them:
    /// the segments from the apex to the quadrilateral, exactly.
    pub fn through(apex: Vec3A, quad: [Vec3A; 4]) -> Pyramid {
        let pyramid = Pyramid::new(apex, quad.map(|p| p - apex));
        let far = quad.iter().map(|&p| pyramid.depth(p)).fold(0.0, f32::max);
        pyramid.with_far(far * (1.0 + 1e-4))
    }

    /// The same pyramid holding only points at most `depth` from its apex, along
    /// its axis.
    pub fn with_far(mut self, depth: f32) -> Pyramid {
        self.normals[FAR] = -self.axis;
        self.offsets[FAR] = -depth;
        self.planes |= 1 << FAR;
        self
    }

    /// The same pyramid with its near plane through `point`, keeping the side of
    /// it that the unit `normal` points to: a mirror's plane, so that what lies
    /// behind the mirror is outside.
    pub fn with_near(mut self, normal: Vec3A, point: Vec3A) -> Pyramid {
        self.normals[NEAR] = normal;
        self.offsets[NEAR] = normal.dot(point - self.eye);
        self
    }

    /// The apex: the eye the pyramid's rays start from.
    pub fn eye(&self) -> Vec3A {
        self.eye
    }

    /// The unit centre direction.
    pub fn axis(&self) -> Vec3A {
        self.axis
    }

    /// The corner directions as given to [`Pyramid::new`].
    pub fn corners(&self) -> [Vec3A; 4] {
        self.corners
    }

    /// Distance of `p` from the eye along the centre direction (negative behind the eye).
    pub fn depth(&self, p: Vec3A) -> f32 {
        (p - self.eye).dot(self.axis)
    }

    /// Depth of the point at distance `t` along corner ray `i` (in units of that
    /// corner direction's length, as [`crate::Hit::t`] is for a ray along it).
    pub fn corner_depth(&self, i: usize, t: f32) -> f32 {
        t * self.corners[i].dot(self.axis)
    }

    /// Bounds on the depths of the part of a ball inside the four side planes:
    /// `(nearest, deepest)`, each no tighter than the truth, or `None` when the
    /// ball misses them. A linear function over a ball cut by planes takes its
    /// extremes where no plane bounds it (the ball's own extremes), on one plane
    /// (a disc's), or on two (a corner ray's chord); those that lie inside the
    /// other planes are the candidates, and the chord ends are taken whether or
    /// not they are (more candidates can only loosen the bounds).
    pub fn ball_depths(&self, center: Vec3A, radius: f32) -> Option<(f32, f32)> {
        let c = center - self.eye;
        let scale = c.length() + radius + self.eye_scale;
        let slack = PRIM_SLACK * scale;
        let inside = |p: Vec3A, skip: usize| (0..4).all(|i| i == skip || self.normals[i].dot(p) >= -slack);
        let (mut near, mut deep) = (f32::INFINITY, f32::NEG_INFINITY);
        let mut take = |p: Vec3A| {
            let d = p.dot(self.axis);
            near = near.min(d);
            deep = deep.max(d);
        };
        for sign in [-1.0, 1.0] {
            let p = c + self.axis * (sign * radius);
            if inside(p, 4) {
                take(p);
            }
        }
        for i in 0..4 {
            let n = self.normals[i];
            let dist = n.dot(c);
            if dist.abs() >= radius {
                continue;
            }
            let across = (self.axis - n * self.axis.dot(n)).normalize_or_zero();
            let r = (radius * radius - dist * dist).sqrt();
            for sign in [-1.0, 1.0] {
                let p = c - n * dist + across * (sign * r);
                if inside(p, i) {
                    take(p);
                }
            }
        }
        for corner in self.corners {
            let u = corner.normalize_or_zero();
            let b = u.dot(c);
            let disc = b * b - (c.length_squared() - radius * radius);
            if disc >= 0.0 {
                let h = disc.sqrt();
                take(u * (b - h));
                take(u * (b + h));
            }
        }
        (near <= deep).then_some((near - slack, deep + slack))
    }

    /// Whether the point is inside (on the inner side of all five planes).
    #[cfg(test)]
    pub fn contains_point(&self, p: Vec3A) -> bool {
        let r = p - self.eye;
        (0..6).all(|i| self.planes & (1 << i) == 0 || self.normals[i].dot(r) >= self.offsets[i])
    }

    /// Planes of `mask` (bit `i` = plane `i`) that a box may still cross or lie
    /// inside of: `None` when it is wholly outside one of them, else the mask of the
    /// planes it is not wholly inside of (those its children must still be tested on).
    #[inline]
    fn classify_box(&self, min: Vec3A, max: Vec3A, mask: u8) -> Option<u8> {
        let centre = (min + max) * 0.5 - self.eye;
        let half = (max - min) * 0.5;
        let slack = NODE_SLACK * (centre.abs().element_sum() + half.element_sum() + self.eye_scale);
        let mut left = 0;
        for (i, n) in self.normals.iter().enumerate() {
            if mask & (1 << i) == 0 {
                continue;
            }
            let mid = n.dot(centre) - self.offsets[i];
            let reach = n.abs().dot(half);
            let slack = slack + NODE_SLACK * self.offsets[i].abs();
            if mid + reach < -slack {
                return None;
            }
            if mid - reach <= slack {
                left |= 1 << i;
            }
        }
        Some(left)
    }

    /// The paper's test on one primitive, for the planes of `mask`: `false` when the
    /// primitive lies wholly on the outer side of one of them.
    #[inline]
    fn admits(&self, prim: &Prim, mask: u8) -> bool {
        for (i, n) in self.normals.iter().enumerate() {
            if mask & (1 << i) != 0 {
                let (support, slack) = support(prim, *n, self.eye, self.eye_scale);
                if support - self.offsets[i] < -(slack + PRIM_SLACK * self.offsets[i].abs()) {
                    return false;
                }
            }
        }
        true
    }
}

/// `max dot(n, p - eye)` over the primitive, for a unit `n`, and the slack to allow
/// it (rounding of the test and of the intersection kernels, see [`PRIM_SLACK`]).
#[inline]
fn support(prim: &Prim, n: Vec3A, eye: Vec3A, eye_scale: f32) -> (f32, f32) {
    match prim {
        Prim::Sphere(s) => {
            let c = s.center - eye;
            let r = s.radius.abs();
            let d = c.length() + r;
            (n.dot(c) + r, PRIM_SLACK * (d + eye_scale) + graze(r, d))
        }
        Prim::Triangle(t) => {
            let a = t.v0 - eye;
            let (b, c) = (a + t.e1, a + t.e2);
            let s = n.dot(a).max(n.dot(b)).max(n.dot(c));
            (s, PRIM_SLACK * (a.abs().max(b.abs()).max(c.abs()).max_element() + eye_scale))
        }
        Prim::Cone(k) => {
            // An open cone lies in the convex hull of its two end discs; a disc of radius
            // r, centre b and unit normal a reaches r * sqrt(1 - (n.a)^2) past n.b.
            let base = k.base - eye;
            let apex = base + k.axis * k.height;
            let apex_radius = k.base_radius + k.slope * k.height;
            let across = (1.0 - n.dot(k.axis).powi(2)).max(0.0).sqrt();
            let s = (n.dot(base) + k.base_radius.abs() * across).max(n.dot(apex) + apex_radius.abs() * across);
            let r = k.base_radius.abs().max(apex_radius.abs());
            let d = base.length().max(apex.length()) + r;
            let thinnest = k.base_radius.abs().min(apex_radius.abs());
            (s, PRIM_SLACK * (d + eye_scale) + graze(thinnest, d))
        }
    }
}

impl Aggregate {
    /// The primitives that may lie in the pyramid of a cell (see the module docs):
    /// `corners` are the cell's four corner ray directions, in order around the cell.
    pub fn pyramid_objects(&self, eye: Vec3A, corners: [Vec3A; 4]) -> PyramidContents {
        let mut contents = PyramidContents::new();
        self.query_pyramid(&Pyramid::new(eye, corners), &mut contents);
        contents
    }

    /// [`Aggregate::pyramid_objects`] into a reused buffer: the hot form, one call per
    /// cell judged homogeneous.
    pub fn query_pyramid(&self, pyramid: &Pyramid, out: &mut PyramidContents) {
        out.candidates.clear();
        let mut stack = std::mem::take(&mut out.stack);
        self.walk_pyramid(pyramid, &mut stack, |prim, leaf, left| {
            if pyramid.admits(&self.leaves[prim as usize].prim(), left) {
                let mut c = self.candidate(pyramid, prim);
                c.leaf = leaf;
                out.candidates.push(c);
            }
            ControlFlow::<()>::Continue(())
        });
        out.stack = stack;
        out.finish();
    }

    /// [`Aggregate::query_pyramid`] without the candidates' depth bounds or their
    /// order (in the BVH walk's order, `near` unset): enough to know what may lie
    /// in the pyramid, for a list kept for the pyramids inside it; [`Aggregate::order`]
    /// makes it what [`Aggregate::query_pyramid`] gives.
    pub fn query_pyramid_unordered(&self, pyramid: &Pyramid, out: &mut PyramidContents) {
        out.candidates.clear();
        let mut stack = std::mem::take(&mut out.stack);
        self.walk_pyramid(pyramid, &mut stack, |prim, leaf, left| {
            if pyramid.admits(&self.leaves[prim as usize].prim(), left) {
                out.candidates.push(Candidate { prim, object: self.objects[prim as usize], near: f32::NAN, leaf });
            }
            ControlFlow::<()>::Continue(())
        });
        out.stack = stack;
    }

    /// [`Aggregate::query_pyramid_within`], unordered as
    /// [`Aggregate::query_pyramid_unordered`].
    pub fn query_pyramid_within_unordered(
        &self,
        pyramid: &Pyramid,
        within: &PyramidContents,
        out: &mut PyramidContents,
    ) {
        out.candidates.clear();
        for c in &within.candidates {
            if pyramid.admits(&self.leaves[c.prim as usize].prim(), pyramid.planes) {
                out.candidates.push(Candidate { near: f32::NAN, ..*c });
            }
        }
    }

    /// [`Aggregate::query_pyramid_within_unordered`] for a list kept as its
    /// primitives alone ([`PyramidContents::prims`]).
    pub fn query_prims_within(&self, pyramid: &Pyramid, prims: &[u32], out: &mut PyramidContents) {
        let slots = self.leaf_slots();
        out.candidates.clear();
        for &prim in prims {
            if pyramid.admits(&self.leaves[prim as usize].prim(), pyramid.planes) {
                let (object, leaf) = (self.objects[prim as usize], slots[prim as usize]);
                out.candidates.push(Candidate { prim, object, near: f32::NAN, leaf });
            }
        }
    }

    /// Per primitive, the BVH node and child slot of the leaf that holds it.
    fn leaf_slots(&self) -> &[[u32; 2]] {
        self.leaf_slots.get_or_init(|| {
            let mut slots = vec![[u32::MAX, 0]; self.leaves.len()];
            for (index, node) in self.nodes.iter().enumerate() {
                for ch in 0..8 {
                    if let Child::Leaf { first, count } = node.child(ch) {
                        for prim in first..first + count {
                            slots[prim as usize] = [index as u32, ch as u32];
                        }
                    }
                }
            }
            slots
        })
    }

    /// The depth bounds of the candidates of `pyramid` (from a query of it), and
    /// their order by them: what [`Aggregate::query_pyramid`] would have given.
    pub fn order(&self, pyramid: &Pyramid, contents: &mut PyramidContents) {
        for c in &mut contents.candidates {
            c.near = self.candidate(pyramid, c.prim).near;
        }
        contents.finish();
    }

    /// Some primitive `keep` accepts whose part in the pyramid is not provably empty
    /// ([`Aggregate::depth_in_pyramid`]), the first the BVH walk meets (the same one
    /// every run), or `None`: a yes-or-no query that stops at the first, for the
    /// secondary inclusion test. `stack` is a reused buffer.
    pub fn any_in_pyramid(
        &self,
        pyramid: &Pyramid,
        mut keep: impl FnMut(u32) -> bool,
        stack: &mut Vec<(u32, u8)>,
    ) -> Option<u32> {
        self.walk_pyramid(pyramid, stack, |prim, _, left| {
            let found = keep(prim)
                && pyramid.admits(&self.leaves[prim as usize].prim(), left)
                && self.depth_in_pyramid(prim, pyramid).is_some();
            if found { ControlFlow::Break(prim) } else { ControlFlow::Continue(()) }
        })
    }

    /// The primitives `keep` accepts whose part in the pyramid is not provably empty
    /// ([`Aggregate::depth_in_pyramid`]), into `out` in the order the BVH walk meets
    /// them, if there are at most `most`; `false` (and `out` cut at `most + 1`)
    /// when there are more: a bounded [`Aggregate::query_pyramid`], for lists worth
    /// keeping.
    pub fn gather_in_pyramid(
        &self,
        pyramid: &Pyramid,
        mut keep: impl FnMut(u32) -> bool,
        most: usize,
        out: &mut PyramidContents,
    ) -> bool {
        out.candidates.clear();
        let mut stack = std::mem::take(&mut out.stack);
        let more = self.walk_pyramid(pyramid, &mut stack, |prim, leaf, left| {
            if keep(prim)
                && pyramid.admits(&self.leaves[prim as usize].prim(), left)
                && self.depth_in_pyramid(prim, pyramid).is_some()
            {
                let mut c = self.candidate(pyramid, prim);
                c.leaf = leaf;
                out.candidates.push(c);
                if out.candidates.len() > most {
                    return ControlFlow::Break(());
                }
            }
            ControlFlow::Continue(())
        });
        out.stack = stack;
        out.finish();
        more.is_none()
    }

    /// Walks the BVH's boxes that may meet the pyramid, each tested on the planes
    /// its parent's box was not wholly inside of, and calls `visit` with every
    /// primitive of a leaf box that may (with its node and slot, and those planes),
    /// until it breaks.
    fn walk_pyramid<B>(
        &self,
        pyramid: &Pyramid,
        stack: &mut Vec<(u32, u8)>,
        mut visit: impl FnMut(u32, [u32; 2], u8) -> ControlFlow<B>,
    ) -> Option<B> {
        stack.clear();
        if self.leaves.is_empty() {
            return None;
        }
        stack.push((0, pyramid.planes));
        while let Some((index, mask)) = stack.pop() {
            let node = &self.nodes[index as usize];
            for ch in 0..8 {
                let child = node.child(ch);
                if child == Child::Empty {
                    continue;
                }
                let bounds = node.child_box(ch);
                let Some(left) = pyramid.classify_box(bounds.min, bounds.max, mask) else { continue };
                if let Child::Leaf { first, count } = child {
                    for prim in first..first + count {
                        if let ControlFlow::Break(b) = visit(prim, [index, ch as u32], left) {
                            return Some(b);
                        }
                    }
                } else if let Child::Inner(inner) = child {
                    stack.push((inner, left));
                }
            }
        }
        None
    }

    /// [`Aggregate::query_pyramid`] for a pyramid inside another whose candidates are
    /// known, `within` (a cell's child inside the cell): every primitive in it is
    /// among those, so they are tested alone, with no BVH walk (the paper's
    /// hierarchical ordering of the objects, cell by cell). Sorted by the inner
    /// pyramid's depth bounds, like the BVH query's answer, and a subset of it: what
    /// meets the inner pyramid meets the outer one, whose test is conservative, so
    /// nothing that can be hit is missed; but a primitive behind the eye that the
    /// outer pyramid's near plane rejected stays out, even where the inner pyramid's
    /// own near plane (perpendicular to another axis) would let it through.
    pub fn query_pyramid_within(&self, pyramid: &Pyramid, within: &PyramidContents, out: &mut PyramidContents) {
        out.candidates.clear();
        for c in &within.candidates {
            if pyramid.admits(&self.leaves[c.prim as usize].prim(), pyramid.planes) {
                out.candidates.push(Candidate { near: self.candidate(pyramid, c.prim).near, ..*c });
            }
        }
        out.finish();
    }

    /// The same answer as [`Aggregate::query_pyramid`], testing every primitive in
    /// turn: the reference the BVH query is checked against, and a baseline for timing.
    pub fn query_pyramid_brute_force(&self, pyramid: &Pyramid, out: &mut PyramidContents) {
        out.candidates.clear();
        for (prim, leaf) in self.leaves.iter().enumerate() {
            if pyramid.admits(&leaf.prim(), pyramid.planes) {
                out.candidates.push(self.candidate(pyramid, prim as u32));
            }
        }
        out.finish();
    }

    fn candidate(&self, pyramid: &Pyramid, prim: u32) -> Candidate {
        let leaf = &self.leaves[prim as usize];
        let (s, slack) = support(&leaf.prim(), -pyramid.axis, pyramid.eye, pyramid.eye_scale);
        let near = -s - slack;
        Candidate { prim, object: self.objects[prim as usize], near, leaf: [u32::MAX, 0] }
    }

    /// The closest accepted hit of `ray` among the candidates of a pyramid that
    /// contains the ray's direction (the ray leaving the pyramid's eye): what
    /// [`Aggregate::intersect`] finds, without walking the BVH. Stops once the remaining
    /// candidates' depth bounds lie beyond the best hit (a point at distance `t` along
    /// a unit direction has depth at most `t`).
    ///
    /// The sphere and cone kernels report grazing hits a little outside the surface
    /// (the `GRAZE` allowance of the pyramid test); the BVH culls many of those by the primitive's leaf box. So a
    /// candidate's hit is kept only if the ray passes its leaf's box, by the BVH's own
    /// arithmetic. What remains different is the BVH's order dependence: it tests a
    /// leaf box against the best hit *so far*, so a grazing false hit nearer than its
    /// box's entry counts or not depending on traversal order. On the 13 SPD scenes at
    /// 512 x 512 that changes the hit of 2 rays of 262144 on `tree` and 2 on `shells`
    /// (tiny spheres seen from afar), and none elsewhere; exact ties of distance aside,
    /// nothing else can differ. Contents from [`Aggregate::query_pyramid_brute_force`]
    /// have no leaf boxes and skip that check.
    pub fn intersect_candidates(&self, ray: &Ray, contents: &PyramidContents) -> Option<Hit> {
        let mut r = *ray;
        let mut hit = None;
        let length = ray.direction.length();
        let boxes = BoxRay::new(ray);
        for c in &contents.candidates {
            // The margin keeps rounding in `near` from skipping a near-tie.
            if c.near > r.tmax * length * (1.0 + 1e-5) {
                break;
            }
            if c.leaf[0] != u32::MAX && !self.nodes[c.leaf[0] as usize].slot_hit(&boxes, c.leaf[1] as usize, ray.tmax) {
                continue;
            }
            let leaf = &self.leaves[c.prim as usize];
            let t = leaf.prim().intersect(&r, leaf.sides());
            if t < r.tmax {
                r.tmax = t;
                hit = Some(Hit { t, prim: c.prim });
            }
        }
        hit
    }

    /// A lower bound on the depth of the primitive's part inside the pyramid, `None`
    /// when that part is provably empty. For triangles it is exact: the triangle is
    /// clipped to the pyramid (which also drops figure 1.e's false candidates); for
    /// spheres and cones it is the bound of [`Candidate::near`]. Costlier than the
    /// query's test, so meant for the few candidates of a covered cell, to tell
    /// whether they lie behind the covering object.
    pub fn depth_in_pyramid(&self, prim: u32, pyramid: &Pyramid) -> Option<f32> {
        let leaf = &self.leaves[prim as usize];
        let Prim::Triangle(t) = leaf.prim() else {
            return pyramid.admits(&leaf.prim(), pyramid.planes).then(|| self.candidate(pyramid, prim).near);
        };
        let a = t.v0 - pyramid.eye;
        // Each plane adds at most one vertex to a convex polygon: 3 + 6 fit in 9; the
        // room beyond absorbs rounding on near-degenerate input.
        let mut poly = [Vec3A::ZERO; 16];
        let mut next = [Vec3A::ZERO; 16];
        poly[..3].copy_from_slice(&[a, a + t.e1, a + t.e2]);
        let mut n = 3;
        let scale = a.abs().max((a + t.e1).abs()).max((a + t.e2).abs()).max_element() + pyramid.eye_scale;
        let slack = PRIM_SLACK * scale;
        for (i, (plane, offset)) in pyramid.normals.iter().zip(pyramid.offsets).enumerate() {
            if pyramid.planes & (1 << i) == 0 {
                continue;
            }
            // Sutherland-Hodgman against one plane, keeping its inner side (with slack).
            let mut m = 0;
            for k in 0..n {
                let (p, q) = (poly[k], poly[(k + 1) % n]);
                let (dp, dq) = (plane.dot(p) - offset + slack, plane.dot(q) - offset + slack);
                if dp >= 0.0 && m < 16 {
                    next[m] = p;
                    m += 1;
                }
                if (dp >= 0.0) != (dq >= 0.0) && m < 16 {
                    next[m] = p + (q - p) * (dp / (dp - dq));
                    m += 1;
                }
            }
            if m == 0 {
                return None;
            }
            std::mem::swap(&mut poly, &mut next);
            n = m;
        }
        Some(poly[..n].iter().map(|p| p.dot(pyramid.axis)).fold(f32::INFINITY, f32::min))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crescendo_scene::{Material, Object, Scene, Shape};
    use glam::{Vec3, vec3a};

    fn scene(shapes: Vec<Shape>) -> Scene {
        Scene {
            materials: vec![Material::default()],
            objects: shapes.into_iter().map(|shape| Object { shape, material: 0 }).collect(),
            ..Scene::default()
        }
    }

    fn sphere(x: f32, y: f32, z: f32, r: f32) -> Shape {
        Shape::Sphere { center: Vec3::new(x, y, z), radius: r, inside: false }
    }

    /// Eye at the origin looking down -z; the cell spans x, y in [-1, 1] at z = -10.
    fn cell() -> (Vec3A, [Vec3A; 4]) {
        (Vec3A::ZERO, [vec3a(-0.1, 0.1, -1.0), vec3a(0.1, 0.1, -1.0), vec3a(0.1, -0.1, -1.0), vec3a(-0.1, -0.1, -1.0)])
    }

    fn objects_in(shapes: Vec<Shape>) -> Vec<u32> {
        let aggregate = Aggregate::build(&scene(shapes));
        let (eye, corners) = cell();
        aggregate.pyramid_objects(eye, corners).objects()
    }

    #[test]
    fn figure_1a_object_wholly_inside_is_a_candidate() {
        assert_eq!(objects_in(vec![sphere(0.2, -0.3, -10.0, 0.1), sphere(30.0, 0.0, -10.0, 1.0)]), vec![0]);
    }

    #[test]
    fn figure_1b_object_partly_inside_is_a_candidate() {
        // Centre outside the x = 1 side, radius reaching across it.
        assert_eq!(objects_in(vec![sphere(1.3, 0.0, -10.0, 0.5)]), vec![0]);
        let tri = Shape::Triangle {
            vertices: [Vec3::new(0.5, 0.0, -10.0), Vec3::new(5.0, 0.0, -10.0), Vec3::new(5.0, 3.0, -10.0)],
            normals: None,
        };
        assert_eq!(objects_in(vec![tri]), vec![0]);
    }

    #[test]
    fn figure_1c_object_clearly_outside_is_not() {
        let cone = Shape::Cone {
            base: Vec3::new(-5.0, -5.0, -10.0),
            base_radius: 1.0,
            apex: Vec3::new(-5.0, 5.0, -10.0),
            apex_radius: 1.0,
            inside: false,
        };
        let tri = Shape::Triangle {
            vertices: [Vec3::new(2.0, 0.0, -10.0), Vec3::new(5.0, 0.0, -10.0), Vec3::new(5.0, 3.0, -10.0)],
            normals: None,
        };
        // Beside the pyramid, and straight behind the eye (outside only the near plane).
        assert!(objects_in(vec![sphere(5.0, 0.0, -10.0, 0.5), cone, tri, sphere(0.0, 0.0, 10.0, 2.0)]).is_empty());
    }

    #[test]
    fn figure_1d_object_filling_the_cell_is_a_candidate_and_all_corners_hit_it() {
        let aggregate = Aggregate::build(&scene(vec![sphere(0.0, 0.0, -10.0, 5.0)]));
        let (eye, corners) = cell();
        assert_eq!(aggregate.pyramid_objects(eye, corners).objects(), vec![0]);
        for d in corners {
            let hit = aggregate.intersect(&Ray::new(eye, d.normalize(), 0.0, f32::INFINITY)).unwrap();
            assert_eq!(aggregate.object_of(hit.prim), 0);
            assert!(aggregate.is_convex(hit.prim));
        }
    }

    #[test]
    fn figure_1e_object_outside_straddling_two_planes_is_reported_inside() {
        // Off the (1, 1) edge: within 0.6 of the x = 1 and y = 1 sides (radius 0.6
        // crosses both) but 0.71 from their common edge: truly outside, yet reported.
        let (x, r) = (1.5, 0.6);
        assert!(((x - 1.0f32) * 2f32.sqrt()) > r);
        assert_eq!(objects_in(vec![sphere(x, x, -10.0, r)]), vec![0]);
        // Nudged beyond one side alone it is rejected.
        assert!(objects_in(vec![sphere(1.8, 0.0, -10.0, 0.6)]).is_empty());
    }

    #[test]
    fn objects_and_convexity_follow_the_scene() {
        let square = Shape::Polygon {
            vertices: vec![
                Vec3::new(-1., -1., -5.),
                Vec3::new(1., -1., -5.),
                Vec3::new(1., 1., -5.),
                Vec3::new(-1., 1., -5.),
            ],
        };
        let l_shape = Shape::Polygon {
            vertices: [(0., 0.), (2., 0.), (2., 1.), (1., 1.), (1., 2.), (0., 2.)]
                .iter()
                .map(|&(x, y)| Vec3::new(x, y, -6.0))
                .collect(),
        };
        let cylinder = Shape::Cone {
            base: Vec3::new(0., -1., -7.),
            base_radius: 0.5,
            apex: Vec3::new(0., 1., -7.),
            apex_radius: 0.5,
            inside: false,
        };
        let a = Aggregate::build(&scene(vec![sphere(0., 0., -3., 0.1), square, l_shape, cylinder]));
        assert_eq!(a.prim_count(), 1 + 2 + 4 + 1);
        let mut by_object = vec![Vec::new(); 4];
        for p in 0..a.prim_count() as u32 {
            by_object[a.object_of(p) as usize].push(a.is_convex(p));
        }
        assert_eq!(by_object, vec![vec![true], vec![true, true], vec![false; 4], vec![false]]);
        let star: Vec<Vec3> = (0..5)
            .map(|k| {
                let t = (k * 2) as f32 * std::f32::consts::TAU / 5.0;
                Vec3::new(t.cos(), t.sin(), 0.0)
            })
            .collect();
        assert!(!crate::polygon::is_convex(&star), "a pentagram turns twice");
        assert!(crate::polygon::is_convex(&[Vec3::ZERO, Vec3::X, Vec3::X, Vec3::new(1., 1., 0.), Vec3::Y, Vec3::ZERO]));
    }

    #[test]
    fn depth_in_pyramid_clips_triangles() {
        let (eye, corners) = cell();
        let pyramid = Pyramid::new(eye, corners);
        // A floor-like triangle from near the eye to far away, crossing the cell low.
        let floor = Shape::Triangle {
            vertices: [Vec3::new(-50.0, -2.0, 0.0), Vec3::new(50.0, -2.0, 0.0), Vec3::new(0.0, -2.0, -200.0)],
            normals: None,
        };
        let a = Aggregate::build(&scene(vec![floor, sphere(1.5, 1.5, -10.0, 0.6)]));
        let contents = a.pyramid_objects(eye, corners);
        assert_eq!(contents.objects(), vec![0, 1]);
        for c in contents.candidates() {
            let depth = a.depth_in_pyramid(c.prim, &pyramid);
            if c.object == 0 {
                // The floor y = -2 enters the cell's lower side (y = -0.1 z) at z = -20.
                let d = depth.unwrap();
                assert!(c.near < 1.0 && d <= 20.0 && d > 19.9, "near {} depth {d}", c.near);
            } else {
                assert_eq!(depth, Some(c.near), "spheres keep the cheap bound");
            }
        }
        let outside = Shape::Triangle {
            vertices: [Vec3::new(1.2, 0.9, -10.0), Vec3::new(0.9, 1.2, -10.0), Vec3::new(3.0, 3.0, -10.0)],
            normals: None,
        };
        let a = Aggregate::build(&scene(vec![outside]));
        assert_eq!(a.pyramid_objects(eye, corners).len(), 1, "figure 1.e for a triangle");
        assert_eq!(a.depth_in_pyramid(0, &pyramid), None, "clipping sees it is outside");
    }

    use crescendo_testkit::Rng;

    fn random_scene(rng: &mut Rng, n: usize) -> Scene {
        let mut shapes = Vec::new();
        for k in 0..n {
            let c = rng.vec3(-20.0, 20.0);
            let size = rng.range(0.05, 2.0);
            shapes.push(match k % 4 {
                0 => sphere(c.x, c.y, c.z, size),
                1 => Shape::Triangle {
                    vertices: [c, c + rng.vec3(-size, size), c + rng.vec3(-size, size)],
                    normals: None,
                },
                2 => Shape::Cone {
                    base: c,
                    base_radius: size * 0.3,
                    apex: c + rng.vec3(-size, size) + Vec3::X * 0.1,
                    apex_radius: rng.range(0.0, size * 0.3),
                    inside: false,
                },
                _ => {
                    let (u, v) = (rng.vec3(-size, size), rng.vec3(-size, size));
                    Shape::Polygon { vertices: vec![c, c + u, c + u + v, c + v] }
                }
            });
        }
        scene(shapes)
    }

    fn random_pyramid(rng: &mut Rng) -> Pyramid {
        let eye = Vec3A::from(rng.vec3(-5.0, 5.0));
        let axis = Vec3A::from(rng.vec3(-1.0, 1.0)).normalize_or(Vec3A::Z);
        let right = axis.any_orthonormal_vector();
        let up = axis.cross(right);
        let (w, h) = (rng.range(0.001, 0.5), rng.range(0.001, 0.5));
        let (x, y) = (rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
        let at = |u: f32, v: f32| (axis + right * (x + u) + up * (y + v)).normalize();
        Pyramid::new(eye, [at(0.0, 0.0), at(w, 0.0), at(w, h), at(0.0, h)])
    }

    #[test]
    fn bvh_query_equals_the_per_primitive_test_on_random_scenes() {
        let mut rng = Rng::new(0x9E37_79B9_7F4A_7C15);
        let (mut bvh, mut brute) = (PyramidContents::new(), PyramidContents::new());
        let mut found = 0;
        for round in 0..20 {
            let aggregate = Aggregate::build(&random_scene(&mut rng, 50 + round * 40));
            for _ in 0..50 {
                let pyramid = random_pyramid(&mut rng);
                aggregate.query_pyramid(&pyramid, &mut bvh);
                aggregate.query_pyramid_brute_force(&pyramid, &mut brute);
                assert_eq!(bvh.sorted_prims(), brute.sorted_prims());
                let keys = |c: &PyramidContents| c.candidates().iter().map(Candidate::key).collect::<Vec<_>>();
                assert_eq!(keys(&bvh), keys(&brute), "same candidates, same order");
                found += bvh.len();
            }
        }
        assert!(found > 100, "the random pyramids should contain something: {found}");
    }

    /// The four quarters of a pyramid, as a cell's children split it.
    fn quarters(p: &Pyramid) -> [Pyramid; 4] {
        let [a, b, c, d] = p.corners();
        let mid = |u: Vec3A, v: Vec3A| ((u + v) * 0.5).normalize();
        let centre = mid(mid(a, b), mid(d, c));
        let (top, right, bottom, left) = (mid(a, b), mid(b, c), mid(d, c), mid(a, d));
        [[a, top, centre, left], [top, b, right, centre], [left, centre, bottom, d], [centre, right, c, bottom]]
            .map(|corners| Pyramid::new(p.eye(), corners))
    }

    #[test]
    fn a_query_within_the_parent_pyramid_keeps_what_can_be_hit() {
        let mut rng = Rng::new(0xC0FFEE);
        let (mut parent, mut bvh, mut within) =
            (PyramidContents::new(), PyramidContents::new(), PyramidContents::new());
        let (mut found, mut hits) = (0, 0);
        for round in 0..10 {
            let aggregate = Aggregate::build(&random_scene(&mut rng, 100 + round * 60));
            for _ in 0..30 {
                // Three levels down: each child's query from its parent's candidates.
                let mut level = vec![(random_pyramid(&mut rng), None::<PyramidContents>)];
                for _ in 0..3 {
                    let mut next = Vec::new();
                    for (pyramid, known) in level {
                        match known {
                            Some(c) => parent = c,
                            None => aggregate.query_pyramid(&pyramid, &mut parent),
                        }
                        for q in quarters(&pyramid) {
                            aggregate.query_pyramid(&q, &mut bvh);
                            aggregate.query_pyramid_within(&q, &parent, &mut within);
                            let keys =
                                |c: &PyramidContents| c.candidates().iter().map(Candidate::key).collect::<Vec<_>>();
                            let from_bvh = keys(&bvh);
                            assert!(keys(&within).iter().all(|k| from_bvh.contains(k)), "a subset of the BVH's");
                            assert!(within.candidates().is_sorted_by(|a, b| a.near <= b.near));
                            // Whatever a ray through the inner pyramid hits is a candidate.
                            let c = q.corners();
                            for _ in 0..20 {
                                let (u, v) = (rng.uniform(), rng.uniform());
                                let d = ((c[0] * (1.0 - u) + c[1] * u) * (1.0 - v) + (c[3] * (1.0 - u) + c[2] * u) * v)
                                    .normalize();
                                let ray = Ray::new(q.eye(), d, 0.0, f32::INFINITY);
                                if let Some(h) = aggregate.intersect(&ray) {
                                    assert!(
                                        within.candidates().iter().any(|c| c.prim == h.prim),
                                        "hit not a candidate"
                                    );
                                    hits += 1;
                                }
                            }
                            found += within.len();
                            next.push((q, Some(within.clone())));
                        }
                    }
                    level = next;
                }
            }
        }
        assert!(found > 1000 && hits > 1000, "the pyramids should contain something: {found}, {hits}");
    }

    #[test]
    fn rays_through_the_cell_hit_only_candidates() {
        let mut rng = Rng::new(12345);
        let mut contents = PyramidContents::new();
        let mut hits = 0;
        for _ in 0..10 {
            let aggregate = Aggregate::build(&random_scene(&mut rng, 400));
            for _ in 0..40 {
                let pyramid = random_pyramid(&mut rng);
                aggregate.query_pyramid(&pyramid, &mut contents);
                let c = pyramid.corners();
                for k in 0..30 {
                    // Corners and edges included: those rays graze the side planes.
                    let (u, v) = match k {
                        0..4 => ([0.0, 1.0, 1.0, 0.0][k], [0.0, 0.0, 1.0, 1.0][k]),
                        4..8 => (rng.uniform(), [0.0, 1.0][k % 2]),
                        _ => (rng.uniform(), rng.uniform()),
                    };
                    let d = ((c[0] * (1.0 - u) + c[1] * u) * (1.0 - v) + (c[3] * (1.0 - u) + c[2] * u) * v).normalize();
                    let ray = Ray::new(pyramid.eye(), d, 0.0, f32::INFINITY);
                    let full = aggregate.intersect(&ray);
                    if let Some(h) = full {
                        hits += 1;
                        assert!(contents.candidates().iter().any(|c| c.prim == h.prim), "hit outside the candidates");
                    }
                    assert_eq!(aggregate.intersect_candidates(&ray, &contents).map(|h| h.t), full.map(|h| h.t));
                }
            }
        }
        assert!(hits > 100, "the random rays should hit something: {hits}");
    }

    #[test]
    fn grazing_hits_on_tiny_spheres_outside_a_side_are_candidates() {
        // Spheres of SPD balls' smallest radius just outside the left side of a 16-pixel
        // cell, each shot at by a ray along that side: the f32 kernel reports some of
        // these mathematical misses as hits, and the query must list what it hits.
        let eye = vec3a(2.1, 1.3, 1.7);
        let axis = (Vec3A::ZERO - eye).normalize();
        let right = axis.cross(Vec3A::Z).normalize();
        let up = right.cross(axis);
        let half = 0.015;
        let corner = |u: f32, v: f32| (axis + right * u + up * v).normalize();
        let corners = [corner(-half, half), corner(half, half), corner(half, -half), corner(-half, -half)];
        let pyramid = Pyramid::new(eye, corners);
        let left = pyramid.normals[3];
        let mut rng = Rng::new(77);
        let (mut shapes, mut rays) = (Vec::new(), Vec::new());
        for k in 0..400 {
            let v = rng.range(-half, half);
            let d = (axis + right * -half + up * v).normalize();
            let r = 0.006_17;
            let dist = rng.range(2.0, 5.0);
            let off = r + (k as f32 / 400.0) * 2e-4 - 2e-5;
            let c = eye + d * dist - left * off;
            shapes.push(sphere(c.x, c.y, c.z, r));
            rays.push((Ray::new(eye, d, 0.0, f32::INFINITY), off > r));
        }
        let aggregate = Aggregate::build(&scene(shapes));
        let mut contents = PyramidContents::new();
        aggregate.query_pyramid(&pyramid, &mut contents);
        let mut false_hits = 0;
        for (ray, misses) in rays {
            if let Some(h) = aggregate.intersect(&ray) {
                false_hits += misses as usize;
                assert!(contents.candidates().iter().any(|c| c.prim == h.prim), "hit {h:?} is not a candidate");
                assert_eq!(aggregate.intersect_candidates(&ray, &contents), Some(h));
            }
        }
        assert!(false_hits > 0, "the kernel should report some grazing misses as hits");
    }

    #[test]
    fn pyramid_geometry() {
        let (eye, corners) = cell();
        for order in [corners, [corners[3], corners[2], corners[1], corners[0]]] {
            let p = Pyramid::new(eye, order);
            assert!((p.axis() - Vec3A::NEG_Z).length() < 1e-6);
            assert!(p.contains_point(vec3a(0.9, -0.9, -10.0)));
            assert!(!p.contains_point(vec3a(1.1, 0.0, -10.0)));
            assert!(!p.contains_point(vec3a(0.0, 0.0, 1.0)));
            assert!((p.depth(vec3a(3.0, 1.0, -10.0)) - 10.0).abs() < 1e-5);
            assert!((p.corner_depth(1, 2.0) - p.depth(eye + order[1] * 2.0)).abs() < 1e-5);
        }
    }

    /// Random pyramids and points: what the secondary test builds its volumes from.
    #[test]
    fn enclosing_through_and_far_planes_hold_what_they_promise() {
        let mut rng = Rng::new(4242);
        for _ in 0..2000 {
            let apex = Vec3A::from(rng.vec3(-10.0, 10.0));
            let centre = apex + Vec3A::from(rng.vec3(-20.0, 20.0));
            let spread = rng.range(0.01, 3.0);
            let points: Vec<Vec3A> = (0..8).map(|_| centre + Vec3A::from(rng.vec3(-spread, spread))).collect();
            let Some(p) = Pyramid::enclosing(apex, &points) else {
                // Only when the points spread wide around the apex.
                assert!(points.iter().any(|&q| (q - apex).length() < 3.0 * spread));
                continue;
            };
            for &q in &points {
                assert!(p.contains_point(q), "{q} outside the enclosing pyramid");
                // The segment from the apex to the point too, and nothing beyond it.
                assert!(p.contains_point(apex + (q - apex) * 0.5));
            }
            let far = points.iter().map(|&q| p.depth(q)).fold(0.0, f32::max);
            assert!(!p.contains_point(apex + p.axis() * (far * 1.01 + 1e-3)));
        }
        // A planar quadrilateral: exactly its segments from the apex.
        let quad = [vec3a(-1.0, 0.0, -1.0), vec3a(1.0, 0.0, -1.0), vec3a(1.0, 0.0, 1.0), vec3a(-1.0, 0.0, 1.0)];
        let p = Pyramid::through(vec3a(0.3, 5.0, 0.2), quad);
        assert!(p.contains_point(vec3a(0.9, 0.0, 0.9)) && p.contains_point(vec3a(0.5, 2.0, 0.5)));
        assert!(!p.contains_point(vec3a(1.2, 0.0, 0.0)), "beside the quadrilateral");
        assert!(!p.contains_point(vec3a(0.0, -0.1, 0.0)), "beyond it");
        // A near plane moved off the apex: a mirror's.
        let (eye, corners) = cell();
        let m = Pyramid::new(eye, corners).with_near(Vec3A::NEG_Z, vec3a(0.0, 0.0, -5.0));
        assert!(!m.contains_point(vec3a(0.0, 0.0, -4.0)) && m.contains_point(vec3a(0.0, 0.0, -6.0)));
    }

    #[test]
    fn ball_depths_bound_the_ball_inside_the_pyramid() {
        let mut rng = Rng::new(99);
        let mut tight = 0;
        for _ in 0..500 {
            let p = random_pyramid(&mut rng);
            let centre = p.eye() + p.axis() * rng.range(2.0, 30.0) + Vec3A::from(rng.vec3(-2.0, 2.0));
            let radius = rng.range(0.1, 4.0);
            let bounds = p.ball_depths(centre, radius);
            // Sample the ball and keep the points inside the side planes.
            let (mut near, mut deep) = (f32::INFINITY, f32::NEG_INFINITY);
            for _ in 0..4000 {
                let q = centre + Vec3A::from(rng.vec3(-1.0, 1.0)).clamp_length_max(1.0) * radius;
                let r = q - p.eye();
                if (0..4).all(|i| p.normals[i].dot(r) >= 0.0) {
                    near = near.min(p.depth(q));
                    deep = deep.max(p.depth(q));
                }
            }
            if near <= deep {
                let (lo, hi) = bounds.expect("the ball meets the pyramid");
                assert!(lo <= near && hi >= deep, "{lo}..{hi} against {near}..{deep}");
                tight += ((near - lo) < 0.1 * radius) as u32;
            }
        }
        assert!(tight > 20, "the bounds are tight where sampling reaches the extremes ({tight})");
    }
}
