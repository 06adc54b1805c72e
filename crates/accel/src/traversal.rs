//! Single-ray CWBVH traversal, built on obvhs's `traverse!` macro.
//!
//! obvhs's own `ray_traverse` entry points are generic functions the optimiser
//! declines to inline, and they zero a 256-byte stack for every ray. Here the
//! same traversal (same order, same box tests, so the same hits bit for bit)
//! runs inlined into the caller, with an uninitialised stack.
use crate::node_test::intersect_node;
use glam::{UVec2, Vec3A, uvec2};
use obvhs::cwbvh::CwBvh;
use obvhs::faststack::FastStack;
use obvhs::ray::Ray;
use std::mem::MaybeUninit;

/// obvhs's traversal stack depth; its validation keeps BVHs shallower than this.
const STACK: usize = 32;

/// Node groups still to visit. Never zeroed: only the pushed slots are read.
struct Stack {
    items: [MaybeUninit<UVec2>; STACK],
    len: usize,
}

impl FastStack<UVec2> for Stack {
    #[inline(always)]
    fn push(&mut self, v: UVec2) {
        // Overflow overwrites the top slot, as obvhs's `StackStack` does.
        self.items[self.len] = MaybeUninit::new(v);
        self.len = (self.len + 1).min(STACK - 1);
    }
    #[inline(always)]
    fn pop_fast(&mut self) -> UVec2 {
        self.pop().unwrap_or(UVec2::ZERO)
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
    #[inline(always)]
    fn len(&self) -> usize {
        self.len
    }
    #[inline(always)]
    fn is_empty(&self) -> bool {
        self.len == 0
    }
    #[inline(always)]
    fn clear(&mut self) {
        self.len = 0;
    }
}

/// The state `traverse!` reads and writes, by field name.
struct State {
    stack: Stack,
    current_group: UVec2,
    primitive_group: UVec2,
    oct_inv4: u32,
    primitive_id: u32,
    hitmask: u32,
}

impl State {
    #[inline(always)]
    fn new(direction: Vec3A) -> State {
        // Children are visited nearest-first for the ray's octant, as in obvhs.
        let oct_inv4 = if direction.x < 0.0 { 0 } else { 0x04040404 }
            | if direction.y < 0.0 { 0 } else { 0x02020202 }
            | if direction.z < 0.0 { 0 } else { 0x01010101 };
        State {
            stack: Stack { items: [MaybeUninit::uninit(); STACK], len: 0 },
            current_group: uvec2(0, 0x80000000),
            primitive_group: UVec2::ZERO,
            oct_inv4,
            primitive_id: 0,
            hitmask: 0,
        }
    }
}

/// What the traversal asks of the primitive a BVH leaf points to.
pub(crate) trait Kernel {
    /// Distance to the nearest accepted hit in `(ray.tmin, ray.tmax)`, or `MISS`.
    fn distance(&self, ray: &Ray) -> f32;
}

/// The closest of `prims` (indexed by BVH primitive id) that `ray` hits, and its
/// distance; primitives are offered in obvhs's order, and the first of equal
/// distances wins, as in obvhs's `ray_traverse`.
#[inline(always)]
pub(crate) fn closest<K: Kernel>(bvh: &CwBvh, prims: &[K], ray: &Ray) -> Option<(f32, u32)> {
    let mut ray = *ray;
    let mut state = State::new(ray.direction);
    let mut node;
    let mut found = None;
    obvhs::traverse!(bvh, node, state, intersect_node(node, &ray, state.oct_inv4), {
        let t = prims[state.primitive_id as usize].distance(&ray);
        if t < ray.tmax {
            found = Some(state.primitive_id);
            ray.tmax = t;
        }
    });
    found.map(|prim| (ray.tmax, prim))
}

/// One of `prims` that blocks `ray`, if any: the first found.
#[inline(always)]
pub(crate) fn any<K: Kernel>(bvh: &CwBvh, prims: &[K], ray: &Ray) -> Option<u32> {
    let mut state = State::new(ray.direction);
    let mut node;
    'found: {
        obvhs::traverse!(bvh, node, state, intersect_node(node, ray, state.oct_inv4), {
            if prims[state.primitive_id as usize].distance(ray) < ray.tmax {
                break 'found Some(state.primitive_id);
            }
        });
        None
    }
}
