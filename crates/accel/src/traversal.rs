//! Single-ray traversal of the eight-wide BVH.
//!
//! The loop is shaped like obvhs's `traverse!`: its state stays in registers, the
//! stack holds groups of siblings still to visit (a parent and a bit per child)
//! rather than single nodes, children are taken nearest first for the ray's octant,
//! and the primitives of a node's hit leaves are handed over together, as one group,
//! so that a leaf kernel may test them all at once.
use crate::nodes::{BoxRay, Node};
use glam::{UVec2, uvec2};
use obvhs::ray::Ray;
use std::mem::MaybeUninit;

/// obvhs's traversal stack depth; its validation keeps BVHs shallower than this.
const STACK: usize = 32;

/// Node groups still to visit. Never zeroed: only the pushed slots are read.
struct Stack {
    items: [MaybeUninit<UVec2>; STACK],
    len: usize,
}

impl Stack {
    #[inline(always)]
    fn push(&mut self, v: UVec2) {
        // Overflow overwrites the top slot, as obvhs's `StackStack` does.
        self.items[self.len] = MaybeUninit::new(v);
        self.len = (self.len + 1).min(STACK - 1);
    }

    #[inline(always)]
    fn pop(&mut self) -> Option<UVec2> {
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        // SAFETY: every slot below the length before this pop was pushed.
        Some(unsafe { self.items[self.len].assume_init() })
    }
}

/// The primitives of one node's hit leaves: bit `i` of `mask` is primitive
/// `base + i` (BVH order), as obvhs encodes a node's leaf hits.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Group {
    /// Index of the node whose leaves these are (the packets' blocks are per node).
    #[cfg_attr(not(all(target_arch = "x86_64", target_feature = "avx2")), allow(dead_code))]
    pub node: u32,
    pub base: u32,
    pub mask: u32,
}

/// What the traversal asks of the primitives BVH leaves point to.
pub(crate) trait Leaves {
    /// The nearest hit among `group` in `(ray.tmin, ray.tmax)`, and its primitive.
    /// Among equal distances the highest primitive wins, as when obvhs offers the
    /// group's primitives one at a time, highest first, and keeps only nearer hits.
    fn closest(&self, group: Group, ray: &Ray) -> Option<(f32, u32)>;

    /// A primitive of `group` that blocks `ray`: the highest, as obvhs finds first.
    fn any(&self, group: Group, ray: &Ray) -> Option<u32>;
}

/// The set bits of `mask`, highest first: the order obvhs offers a group's primitives in.
#[inline(always)]
pub(crate) fn highest_first(mut mask: u32) -> impl Iterator<Item = u32> {
    std::iter::from_fn(move || {
        (mask != 0).then(|| {
            let bit = 31 - mask.leading_zeros();
            mask &= !(1 << bit);
            bit
        })
    })
}

/// A primitive tested alone: what the one-at-a-time [`Leaves`] need.
pub(crate) trait Kernel {
    /// Distance to the nearest accepted hit in `(ray.tmin, ray.tmax)`, or `MISS`.
    fn distance(&self, ray: &Ray) -> f32;
}

/// Primitives indexed by BVH primitive id, tested one at a time in obvhs's order.
impl<K: Kernel> Leaves for [K] {
    #[inline(always)]
    fn closest(&self, group: Group, ray: &Ray) -> Option<(f32, u32)> {
        let mut ray = *ray;
        let mut found = None;
        for offset in highest_first(group.mask) {
            let prim = group.base + offset;
            let t = self[prim as usize].distance(&ray);
            if t < ray.tmax {
                ray.tmax = t;
                found = Some((t, prim));
            }
        }
        found
    }

    #[inline(always)]
    fn any(&self, group: Group, ray: &Ray) -> Option<u32> {
        highest_first(group.mask)
            .map(|offset| group.base + offset)
            .find(|&prim| self[prim as usize].distance(ray) < ray.tmax)
    }
}

/// Visits the nodes `ray` hits, nearest child first, handing each node's hit leaves
/// to `leaves`, which may shorten `ray.tmax`; stops when it returns `true`.
#[inline(always)]
fn walk(nodes: &[Node], ray: &mut Ray, leaves: impl FnMut(Group, &mut Ray) -> bool) {
    walk_below(nodes, 0, ray, leaves);
}

/// [`walk`] over the subtree of node `start` (which the ray is known to reach).
#[inline(always)]
pub(crate) fn walk_below(nodes: &[Node], start: u32, ray: &mut Ray, mut leaves: impl FnMut(Group, &mut Ray) -> bool) {
    let boxes = BoxRay::new(ray);
    let mut stack = Stack { items: [MaybeUninit::uninit(); STACK], len: 0 };
    let mut index = start;
    loop {
        let node = &nodes[index as usize];
        let hits = node.hits(&boxes, ray.tmax);
        if hits.leaves != 0 {
            let group = Group { node: index, base: node.prim_base, mask: node.leaf_primitives(hits.leaves) };
            if leaves(group, ray) {
                return;
            }
        }
        // The next node: this one's nearest inner child hit, or the nearest left in
        // the group on top of the stack. A group is (parent index, children not yet visited).
        let (parent, children) = if hits.inner != 0 {
            (index, hits.inner)
        } else {
            match stack.pop() {
                Some(group) => (group.x, group.y),
                None => return,
            }
        };
        let bit = 31 - children.leading_zeros();
        let rest = children & !(1 << bit);
        if rest != 0 {
            stack.push(uvec2(parent, rest));
        }
        index = nodes[parent as usize].inner_child(bit, &boxes);
    }
}

/// The closest primitive `ray` hits, and its distance.
#[inline(always)]
pub(crate) fn closest<L: Leaves + ?Sized>(nodes: &[Node], leaves: &L, ray: &Ray) -> Option<(f32, u32)> {
    let mut ray = *ray;
    let mut found = None;
    walk(nodes, &mut ray, |group, ray| {
        if let Some((t, prim)) = leaves.closest(group, ray) {
            ray.tmax = t;
            found = Some(prim);
        }
        false
    });
    found.map(|prim| (ray.tmax, prim))
}

/// A primitive that blocks `ray`, if any: the first found.
#[inline(always)]
pub(crate) fn any<L: Leaves + ?Sized>(nodes: &[Node], leaves: &L, ray: &Ray) -> Option<u32> {
    let mut ray = *ray;
    let mut found = None;
    walk(nodes, &mut ray, |group, ray| {
        found = leaves.any(group, ray);
        found.is_some()
    });
    found
}
