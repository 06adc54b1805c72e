//! The BVH's nodes as the traversal reads them: eight child boxes in `f32`.
//!
//! obvhs builds a CWBVH, whose child boxes are quantised to eight bits relative to
//! their parent: compact, but every node test must widen and rescale each bound, and
//! the rounding outward makes the boxes looser than the primitives in them. Here the
//! tree keeps obvhs's shape (the same children in the same slots, the same primitive
//! order) but each child box is the exact bounds of the primitives below it, padded
//! outward by a few units in the last place, in plain `f32`. A node test is then a
//! subtraction and a product per plane, eight children at once, and rays visit fewer
//! nodes. Slots keep obvhs's order, in which `slot ^ octant` runs from near to far
//! for a ray of that direction octant, so children are still visited nearest first.
//!
//! Every query that tests a box (the traversal, and the cell pyramids' candidate
//! rays) goes through [`Node::hits`] or [`Node::slot_hit`], which do the same
//! arithmetic in the same order, so they agree bit for bit.
use obvhs::aabb::Aabb;
use obvhs::cwbvh::CwBvh;
use obvhs::ray::Ray;

/// Box spans that end at or before the ray's origin do not count: those behind
/// it, and those it only touches at its start, where no hit (`t > 0`) can be.
/// The smallest positive distance, since no larger one is small at every scale.
pub(crate) const BOX_TMIN: f32 = f32::MIN_POSITIVE;

/// Marks a leaf slot in [`Node::child`]; the other bits are its primitives.
const LEAF: u32 = 1 << 31;

/// How far each bound is moved outward, relative to the largest coordinate on its
/// axis: some eight units in the last place, so that rounding in the slab test
/// cannot lose a primitive that touches its box.
pub(crate) const PAD: f32 = 1.0 / (1 << 20) as f32;

/// One node: up to eight children, each an inner node or a leaf of at most three
/// primitives (CWBVH's limit), with its box.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub(crate) struct Node {
    /// The children's bounds, plane by plane (min x, max x, min y, max y, min z,
    /// max z), slot by slot. An empty slot's box is inverted (`+inf` to `-inf`), so
    /// no ray hits it.
    planes: [[f32; 8]; 6],
    /// Per slot: an inner child's node index, or [`LEAF`] and the bits of a leaf's
    /// primitives, bit `i` standing for primitive `prim_base + i`. An empty slot is a
    /// leaf with no primitives.
    child: [u32; 8],
    /// The first primitive of this node's leaves (in BVH order).
    pub(crate) prim_base: u32,
}

/// A child of a node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Child {
    Empty,
    Inner(u32),
    /// Primitives `first .. first + count` (in BVH order).
    Leaf {
        first: u32,
        count: u32,
    },
}

/// What a node test found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Hits {
    /// Inner children hit, bit `slot ^ order` for `slot`: visited highest bit first.
    pub inner: u32,
    /// Leaf children hit, bit `slot` for `slot`.
    pub leaves: u32,
}

/// A ray prepared for node tests.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BoxRay {
    origin: [f32; 3],
    inv_direction: [f32; 3],
    /// Per axis, 1 when the ray runs towards the axis's minus side: its near plane is
    /// the max plane.
    negative: [usize; 3],
    /// The ray's octant, as obvhs's `oct_inv4` numbers it: `slot ^ order` ranks a
    /// node's children from far (0) to near (7).
    pub(crate) order: u32,
}

/// Per octant `order`, lane `j` of the visit order is slot `j ^ order`.
#[cfg_attr(not(all(target_arch = "x86_64", target_feature = "avx2")), allow(dead_code))]
static VISIT_LANES: [[u32; 8]; 8] = {
    let mut lanes = [[0; 8]; 8];
    let mut order = 0;
    while order < 8 {
        let mut j = 0;
        while j < 8 {
            lanes[order][j] = (j ^ order) as u32;
            j += 1;
        }
        order += 1;
    }
    lanes
};

impl BoxRay {
    #[inline(always)]
    pub(crate) fn new(ray: &Ray) -> BoxRay {
        let inv = ray.inv_direction;
        // `safe_inverse` keeps the sign of a zero direction, so the sign of the
        // inverse, not of the direction, says which plane is near.
        let negative = [(inv.x < 0.0) as usize, (inv.y < 0.0) as usize, (inv.z < 0.0) as usize];
        // obvhs orders by the direction's sign; `-0.0` counts as positive there.
        let order = if ray.direction.x < 0.0 { 0 } else { 4 }
            | if ray.direction.y < 0.0 { 0 } else { 2 }
            | if ray.direction.z < 0.0 { 0 } else { 1 };
        BoxRay { origin: ray.origin.to_array(), inv_direction: inv.to_array(), negative, order }
    }

    /// What rays must share to walk the BVH as one packet: the near plane on each
    /// axis and the children's visit order.
    #[inline(always)]
    pub(crate) fn key(&self) -> u32 {
        (self.negative[0] | self.negative[1] << 1 | self.negative[2] << 2) as u32 | self.order << 3
    }
}

impl Node {
    /// The nodes of `bvh`, with each child box the bounds of its primitives, whose
    /// own bounds (by BVH primitive index) `prim_bounds` gives.
    pub(crate) fn from_cwbvh(bvh: &CwBvh, prim_bounds: impl Fn(u32) -> Aabb) -> Vec<Node> {
        let inverted = |plane: usize| [if plane.is_multiple_of(2) { f32::INFINITY } else { f32::NEG_INFINITY }; 8];
        let empty = Node { planes: std::array::from_fn(inverted), child: [LEAF; 8], prim_base: 0 };
        let mut nodes = vec![empty; bvh.nodes.len()];
        if !bvh.nodes.is_empty() {
            fill(bvh, 0, &prim_bounds, &mut nodes);
        }
        nodes
    }

    /// Slot `slot`'s child.
    pub(crate) fn child(&self, slot: usize) -> Child {
        match self.child[slot] {
            LEAF => Child::Empty,
            c if c & LEAF != 0 => {
                let bits = c & !LEAF;
                Child::Leaf { first: self.prim_base + bits.trailing_zeros(), count: bits.count_ones() }
            }
            c => Child::Inner(c),
        }
    }

    /// Slot `slot`'s box (inverted when the slot is empty).
    pub(crate) fn child_box(&self, slot: usize) -> Aabb {
        let p = |plane: usize| self.planes[plane][slot];
        Aabb::new([p(0), p(2), p(4)].into(), [p(1), p(3), p(5)].into())
    }

    /// One past the highest primitive offset (from `prim_base`) of the node's leaves.
    pub(crate) fn leaf_span(&self) -> u32 {
        let bits = self.child.iter().filter(|&&c| c & LEAF != 0).fold(0, |all, &c| all | (c & !LEAF));
        32 - bits.leading_zeros()
    }

    /// The primitives of the leaf slots in `leaves` (bits by slot), as bits from `prim_base`.
    #[inline(always)]
    pub(crate) fn leaf_primitives(&self, mut leaves: u32) -> u32 {
        let mut bits = 0;
        while leaves != 0 {
            bits |= self.child[leaves.trailing_zeros() as usize];
            leaves &= leaves - 1;
        }
        bits & !LEAF
    }

    /// The inner child at bit `bit` of [`Hits::inner`].
    #[inline(always)]
    pub(crate) fn inner_child(&self, bit: u32, ray: &BoxRay) -> u32 {
        self.child[((bit ^ ray.order) & 7) as usize]
    }

    /// The near and far distances of slot `slot`'s box along `ray`: the arithmetic of
    /// [`Node::hits`], one lane of it.
    #[inline(always)]
    fn slot_span(&self, ray: &BoxRay, slot: usize, tmax: f32) -> (f32, f32) {
        let t = |axis: usize, far: usize| {
            let plane = 2 * axis + (ray.negative[axis] ^ far);
            (self.planes[plane][slot] - ray.origin[axis]) * ray.inv_direction[axis]
        };
        let near = t(0, 0).max(t(1, 0)).max(t(2, 0).max(BOX_TMIN));
        let far = t(0, 1).min(t(1, 1)).min(t(2, 1).min(tmax));
        (near, far)
    }

    /// Whether `ray` hits slot `slot`'s box within `(BOX_TMIN, tmax)`, exactly as [`Node::hits`] answers.
    #[inline]
    pub(crate) fn slot_hit(&self, ray: &BoxRay, slot: usize, tmax: f32) -> bool {
        let (near, far) = self.slot_span(ray, slot, tmax);
        near <= far
    }

    /// The children whose boxes `ray` hits within `(BOX_TMIN, tmax)`.
    #[inline(always)]
    pub(crate) fn hits(&self, ray: &BoxRay, tmax: f32) -> Hits {
        #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
        {
            // SAFETY: the target has AVX2, checked at compile time.
            unsafe { avx2::hits(self, ray, tmax) }
        }
        #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
        {
            self.hits_one_at_a_time(ray, tmax)
        }
    }

    /// [`Node::hits`], slot by slot.
    #[cfg_attr(all(target_arch = "x86_64", target_feature = "avx2"), allow(dead_code))]
    fn hits_one_at_a_time(&self, ray: &BoxRay, tmax: f32) -> Hits {
        let mut hits = Hits { inner: 0, leaves: 0 };
        for slot in 0..8 {
            if self.slot_hit(ray, slot, tmax) {
                if self.child[slot] & LEAF != 0 {
                    hits.leaves |= 1 << slot;
                } else {
                    hits.inner |= 1 << (slot as u32 ^ ray.order);
                }
            }
        }
        hits
    }
}

/// Fills `nodes[index]` and the nodes below it from `bvh`; returns the node's bounds.
fn fill(bvh: &CwBvh, index: u32, prim_bounds: &impl Fn(u32) -> Aabb, nodes: &mut [Node]) -> Aabb {
    let source = &bvh.nodes[index as usize];
    let mut node = nodes[index as usize];
    node.prim_base = source.primitive_base_idx;
    let mut all = Aabb::empty();
    for slot in (0..8).filter(|&slot| !source.is_child_empty(slot)) {
        let bounds = if source.is_leaf(slot) {
            let (first, count) = source.child_primitives(slot);
            let offset = first - source.primitive_base_idx;
            node.child[slot] = LEAF | ((1 << count) - 1) << offset;
            (first..first + count).fold(Aabb::empty(), |b, prim| b.union(&prim_bounds(prim)))
        } else {
            let child = source.child_node_index(slot);
            node.child[slot] = child;
            fill(bvh, child, prim_bounds, nodes)
        };
        all = all.union(&bounds);
        let pad = bounds.min.abs().max(bounds.max.abs()) * PAD;
        let (min, max) = (bounds.min - pad, bounds.max + pad);
        for axis in 0..3 {
            node.planes[2 * axis][slot] = min[axis];
            node.planes[2 * axis + 1][slot] = max[axis];
        }
    }
    nodes[index as usize] = node;
    all
}

#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
mod avx2 {
    use super::{BOX_TMIN, BoxRay, Hits, Node, VISIT_LANES};
    use std::arch::x86_64::*;

    #[inline(always)]
    pub(super) unsafe fn hits(node: &Node, ray: &BoxRay, tmax: f32) -> Hits {
        // SAFETY: AVX2 is enabled for this target; every load reads one of the
        // node's or the ray's own eight-lane arrays.
        unsafe {
            let t = |axis: usize, far: usize| {
                let plane = 2 * axis + (ray.negative[axis] ^ far);
                let bound = _mm256_load_ps(node.planes[plane].as_ptr());
                let origin = _mm256_set1_ps(ray.origin[axis]);
                _mm256_mul_ps(_mm256_sub_ps(bound, origin), _mm256_set1_ps(ray.inv_direction[axis]))
            };
            // The same order as `Node::slot_span`, so both round alike.
            let near = _mm256_max_ps(_mm256_max_ps(t(0, 0), t(1, 0)), _mm256_max_ps(t(2, 0), _mm256_set1_ps(BOX_TMIN)));
            let far = _mm256_min_ps(_mm256_min_ps(t(0, 1), t(1, 1)), _mm256_min_ps(t(2, 1), _mm256_set1_ps(tmax)));
            let hit = _mm256_cmp_ps::<_CMP_LE_OQ>(near, far);
            // A leaf slot's child word has its sign bit set.
            let child = _mm256_castsi256_ps(_mm256_load_si256(node.child.as_ptr().cast()));
            let leaves = _mm256_movemask_ps(_mm256_and_ps(hit, child)) as u32;
            let inner = _mm256_andnot_ps(child, hit);
            let lanes = _mm256_loadu_si256(VISIT_LANES[(ray.order & 7) as usize].as_ptr().cast());
            let inner = _mm256_movemask_ps(_mm256_permutevar8x32_ps(inner, lanes)) as u32;
            Hits { inner, leaves }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Aggregate;
    use crescendo_scene::{Material, Object, Scene, Shape};
    use glam::Vec3A;
    use obvhs::Boundable;

    fn spheres(count: usize) -> Scene {
        let mut random = crescendo_testkit::numbers(7);
        let objects = (0..count)
            .map(|_| Object {
                shape: Shape::Sphere {
                    center: glam::Vec3::new(random(), random(), random()) * 20.0 - 10.0,
                    radius: 0.05 + random(),
                    inside: false,
                },
                material: 0,
            })
            .collect();
        Scene { materials: vec![Material::default()], objects, ..Scene::default() }
    }

    #[test]
    fn each_child_box_holds_the_primitives_below_it() {
        let aggregate = Aggregate::build(&spheres(500));
        let nodes = &aggregate.nodes;
        assert!(nodes.len() > 20);
        // Each node's primitives, gathered from its subtree, lie in its box in the parent.
        fn prims(nodes: &[Node], index: u32, out: &mut Vec<u32>) {
            for slot in 0..8 {
                match nodes[index as usize].child(slot) {
                    Child::Empty => {}
                    Child::Inner(c) => prims(nodes, c, out),
                    Child::Leaf { first, count } => out.extend(first..first + count),
                }
            }
        }
        let mut seen = 0;
        for node in nodes {
            for slot in 0..8 {
                let mut below = Vec::new();
                match node.child(slot) {
                    Child::Empty => continue,
                    Child::Inner(c) => prims(nodes, c, &mut below),
                    Child::Leaf { first, count } => below.extend(first..first + count),
                }
                let bounds = node.child_box(slot);
                let mut union = Aabb::empty();
                for prim in below {
                    let b = aggregate.leaves[prim as usize].prim().aabb();
                    assert!(bounds.min.cmple(b.min).all() && b.max.cmple(bounds.max).all());
                    union = union.union(&b);
                    seen += 1;
                }
                // Tight: no more than the padding beyond the primitives.
                let pad = union.min.abs().max(union.max.abs()) * (2.0 * PAD);
                assert!((union.min - bounds.min).cmple(pad).all() && (bounds.max - union.max).cmple(pad).all());
            }
        }
        assert!(seen >= 500);
    }

    #[test]
    fn the_eight_lane_test_answers_as_each_slot_does() {
        let aggregate = Aggregate::build(&spheres(500));
        let mut random = crescendo_testkit::numbers(8);
        let mut hits = 0;
        for k in 0..4000 {
            let origin = Vec3A::new(random(), random(), random()) * 30.0 - 15.0;
            let mut direction = Vec3A::new(random(), random(), random()) * 2.0 - 1.0;
            // Some rays along the axes, with zero (and minus zero) components.
            if k % 5 == 0 {
                direction = Vec3A::splat(if k % 3 == 0 { -0.0 } else { 0.0 });
                direction[k / 5 % 3] = if k % 2 == 0 { 1.0 } else { -1.0 };
            }
            let tmax = if k % 3 == 0 { 4.0 } else { f32::INFINITY };
            let ray = Ray::new(origin, direction.normalize(), 0.0, tmax);
            let boxes = BoxRay::new(&ray);
            for node in &aggregate.nodes {
                let found = node.hits(&boxes, tmax);
                assert_eq!(found, node.hits_one_at_a_time(&boxes, tmax), "ray {k}");
                hits += (found.inner | found.leaves != 0) as u32;
            }
        }
        assert!(hits > 2_000, "only {hits} node tests hit a child");
    }
}
