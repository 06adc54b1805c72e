//! Single-ray CWBVH traversal, in obvhs's order.
//!
//! The loop is obvhs's `traverse!` (same child order, same box tests, so the same
//! nodes are visited and the same hits found, bit for bit), written out so that its
//! state stays in registers and the primitives a node's hit leaves hold are handed
//! over together, as one group: a leaf kernel may then test them all at once.
use crate::node_test::intersect_node;
use glam::{UVec2, uvec2};
use obvhs::cwbvh::CwBvh;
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

/// Visits the nodes `ray` hits in obvhs's order, handing each node's hit leaves to
/// `leaves`, which may shorten `ray.tmax`; stops when it returns `true`.
#[inline(always)]
fn walk(bvh: &CwBvh, ray: &mut Ray, mut leaves: impl FnMut(Group, &mut Ray) -> bool) {
    // Children are visited nearest-first for the ray's octant, as in obvhs.
    let oct_inv4 = if ray.direction.x < 0.0 { 0 } else { 0x04040404 }
        | if ray.direction.y < 0.0 { 0 } else { 0x02020202 }
        | if ray.direction.z < 0.0 { 0 } else { 0x01010101 };
    let mut stack = Stack { items: [MaybeUninit::uninit(); STACK], len: 0 };
    // A node group: (first child's index, hit children in the high byte | internal-child mask).
    let mut nodes = uvec2(0, 0x8000_0000);
    let mut prims = Group { node: 0, base: 0, mask: 0 };
    loop {
        if prims.mask != 0 {
            if leaves(prims, ray) {
                return;
            }
            prims.mask = 0;
        }
        if nodes.y & 0xff00_0000 != 0 {
            let hits = nodes.y;
            let offset = 31 - hits.leading_zeros();
            nodes.y &= !(1 << offset);
            if nodes.y & 0xff00_0000 != 0 {
                stack.push(nodes);
            }
            let slot = (offset - 24) ^ (oct_inv4 & 0xff);
            let index = nodes.x + (hits & !(u32::MAX << slot)).count_ones();
            let node = &bvh.nodes[index as usize];
            let hitmask = intersect_node(node, ray, oct_inv4);
            nodes = uvec2(node.child_base_idx, (hitmask & 0xff00_0000) | node.imask as u32);
            prims = Group { node: index, base: node.primitive_base_idx, mask: hitmask & 0x00ff_ffff };
        } else {
            nodes = UVec2::ZERO;
        }
        if prims.mask == 0 && nodes.y & 0xff00_0000 == 0 {
            match stack.pop() {
                Some(next) => nodes = next,
                None => return,
            }
        }
    }
}

/// The closest primitive `ray` hits, and its distance.
#[inline(always)]
pub(crate) fn closest<L: Leaves + ?Sized>(bvh: &CwBvh, leaves: &L, ray: &Ray) -> Option<(f32, u32)> {
    let mut ray = *ray;
    let mut found = None;
    walk(bvh, &mut ray, |group, ray| {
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
pub(crate) fn any<L: Leaves + ?Sized>(bvh: &CwBvh, leaves: &L, ray: &Ray) -> Option<u32> {
    let mut ray = *ray;
    let mut found = None;
    walk(bvh, &mut ray, |group, ray| {
        found = leaves.any(group, ray);
        found.is_some()
    });
    found
}
