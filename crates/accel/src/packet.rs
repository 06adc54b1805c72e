//! Traversal of the eight-wide BVH by packets of rays that share a direction
//! octant: the coherent path for eye rays, a lattice level's points and the
//! shadow rays of a tile.
//!
//! A packet walks the union of its rays' paths once, depth first, with a bit per
//! ray on every node it visits. Each active ray tests a node's eight children by
//! the single ray's own [`Node::hits`] and its hit leaves by the same leaf kernel,
//! so its distances are the single ray's, bit for bit. Children are ranked by the
//! octant alone (`slot ^ order`), which the packet's rays share, so each ray meets
//! its nodes and leaves in the single ray's order, with the same `tmax` at each:
//! it finds the same primitive, ties included. What the packet saves is the
//! traversal's control (one stack, one branch per node for all its rays) and the
//! node's loads, which its rays share; the tests of different rays do not depend
//! on each other, so the processor overlaps them.
use crate::nodes::{BoxRay, Node};
use crate::traversal::{self, Group, Leaves};
use obvhs::ray::Ray;

/// Rays in a packet, a bit each in a [`Mask`]. Of 8, 16, 32 and 64, 64 traced
/// the most rays a second, eye, shadow and diffuse alike (`docs/performance.md`).
const PACKET: usize = 64;
/// Rays, at most, that walk a subtree each alone rather than as a packet.
const ALONE: u32 = 1;

/// A bit per ray of a packet.
type Mask = u64;

/// How deep the BVH may be for a packet's stack never to fill: each node pushes
/// at most seven children (obvhs keeps its trees under 32 levels).
const STACK: usize = 7 * 32 + 1;

/// Up to [`PACKET`] rays of one octant key ([`BoxRay::key`]), each with its
/// node-test form and its index in the batch.
struct Packet {
    key: u32,
    len: usize,
    rays: [Ray; PACKET],
    boxes: [BoxRay; PACKET],
    indices: [u32; PACKET],
}

impl Packet {
    /// An empty packet for rays like `ray`, whose node-test form is `boxes`.
    fn new(ray: &Ray, boxes: BoxRay) -> Packet {
        Packet { key: boxes.key(), len: 0, rays: [*ray; PACKET], boxes: [boxes; PACKET], indices: [0; PACKET] }
    }

    /// Adds ray `index` of the batch; whether the packet is now full.
    fn push(&mut self, ray: &Ray, boxes: BoxRay, index: usize) -> bool {
        debug_assert_eq!(boxes.key(), self.key);
        (self.rays[self.len], self.boxes[self.len], self.indices[self.len]) = (*ray, boxes, index as u32);
        self.len += 1;
        self.len == PACKET
    }

    fn all(&self) -> Mask {
        Mask::MAX >> (PACKET - self.len)
    }
}

/// Visits the nodes the packet's rays hit, each ray in its single-ray order,
/// handing each ray's hit leaves at a node to `leaves` (which may shorten the
/// ray's `tmax`); a ray for which it returns `true` is done.
#[inline(always)]
fn walk(nodes: &[Node], packet: &mut Packet, mut leaves: impl FnMut(usize, Group, &mut Ray) -> bool) {
    let mut stack = [(0u32, 0 as Mask); STACK];
    let mut len = 0;
    let (mut index, mut active) = (0u32, packet.all());
    let mut done: Mask = 0;
    let first = packet.boxes[0];
    loop {
        let node = &nodes[index as usize];
        // Per ray, the inner children it hits, as bits `slot ^ order`.
        let mut inner = [0u8; PACKET];
        let mut any_inner = 0u32;
        let mut rays = active;
        while rays != 0 {
            let r = rays.trailing_zeros() as usize;
            rays &= rays - 1;
            let ray = &mut packet.rays[r];
            let hits = node.hits(&packet.boxes[r], ray.tmax);
            if hits.leaves != 0 {
                let group = Group { node: index, base: node.prim_base, mask: node.leaf_primitives(hits.leaves) };
                if leaves(r, group, ray) {
                    done |= 1 << r;
                    continue;
                }
            }
            inner[r] = hits.inner as u8;
            any_inner |= hits.inner;
        }
        // The children to visit, nearest (highest bit) first, each with its rays;
        // the nearest is visited now, the others pushed farthest first.
        let mut next = None;
        if any_inner != 0 {
            let masks = by_child(&inner);
            let mut bits = any_inner;
            let nearest = 31 - bits.leading_zeros();
            bits &= !(1 << nearest);
            while bits != 0 {
                let bit = bits.trailing_zeros();
                bits &= bits - 1;
                stack[len] = (node.inner_child(bit, &first), masks[bit as usize]);
                len += 1;
            }
            next = Some((node.inner_child(nearest, &first), masks[nearest as usize]));
        }
        loop {
            let (child, rays) = match next.take() {
                Some(n) => n,
                None if len == 0 => return,
                None => {
                    len -= 1;
                    stack[len]
                }
            };
            let rays = rays & !done;
            if rays == 0 {
                continue;
            }
            // A subtree that few of the rays reach is walked by each of them alone:
            // in the same order, without the packet's bookkeeping.
            if rays.count_ones() <= ALONE {
                let mut each = rays;
                while each != 0 {
                    let r = each.trailing_zeros() as usize;
                    each &= each - 1;
                    let mut stopped = false;
                    traversal::walk_below(nodes, child, &mut packet.rays[r], |group, ray| {
                        stopped = leaves(r, group, ray);
                        stopped
                    });
                    if stopped {
                        done |= 1 << r;
                    }
                }
                continue;
            }
            index = child;
            active = rays;
            break;
        }
    }
}

/// The rays of `inner` (a byte of child bits per ray) by child bit: bit `r` of
/// entry `b` is whether ray `r` has bit `b`.
#[inline(always)]
fn by_child(inner: &[u8; PACKET]) -> [Mask; 8] {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        use std::arch::x86_64::*;
        let mut masks = [0 as Mask; 8];
        for (k, chunk) in inner.chunks_exact(32).enumerate() {
            // SAFETY: AVX2 is enabled for this target; the load reads one 32-byte chunk of `inner`.
            unsafe {
                let v = _mm256_loadu_si256(chunk.as_ptr().cast());
                // Shifting each 64-bit lane left by `7 - b` brings bit `b` of every byte to its top bit.
                macro_rules! bit {
                    ($b:literal, $s:literal) => {
                        masks[$b] |= (_mm256_movemask_epi8(_mm256_slli_epi64::<$s>(v)) as u32 as Mask) << (32 * k);
                    };
                }
                bit!(0, 7);
                bit!(1, 6);
                bit!(2, 5);
                bit!(3, 4);
                bit!(4, 3);
                bit!(5, 2);
                bit!(6, 1);
                bit!(7, 0);
            }
        }
        masks
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    {
        let mut masks = [0 as Mask; 8];
        for (r, &bits) in inner.iter().enumerate() {
            for (b, mask) in masks.iter_mut().enumerate() {
                *mask |= ((bits >> b) & 1) as Mask * (1 << r);
            }
        }
        masks
    }
}

/// Each ray's closest primitive and distance, as [`crate::traversal::closest`] finds it.
#[inline(always)]
fn closest<L: Leaves + ?Sized>(nodes: &[Node], leaves: &L, packet: &mut Packet, found: &mut [Option<(f32, u32)>]) {
    walk(nodes, packet, |r, group, ray| {
        if let Some((t, prim)) = leaves.closest(group, ray) {
            ray.tmax = t;
            found[r] = Some((t, prim));
        }
        false
    });
}

/// Each ray's first blocker, as [`crate::traversal::any`] finds it.
#[inline(always)]
fn any<L: Leaves + ?Sized>(nodes: &[Node], leaves: &L, packet: &mut Packet, found: &mut [Option<u32>]) {
    walk(nodes, packet, |r, group, ray| {
        found[r] = leaves.any(group, ray);
        found[r].is_some()
    });
}

/// Splits `rays` into packets of one octant key each, in the order given within a
/// key, and hands each to `trace` when it is full or the rays run out.
#[inline(always)]
fn packets(rays: &[Ray], mut trace: impl FnMut(&mut Packet)) {
    // Most batches are of one key: its packet is kept apart, the others (a
    // packet a key, in the order met) only made when a batch mixes keys.
    let mut first: Option<Packet> = None;
    let mut others: Vec<Packet> = Vec::new();
    for (i, ray) in rays.iter().enumerate() {
        let boxes = BoxRay::new(ray);
        let key = boxes.key();
        let packet = match &mut first {
            Some(p) if p.key == key => p,
            None => first.insert(Packet::new(ray, boxes)),
            Some(_) => match others.iter().position(|p| p.key == key) {
                Some(k) => &mut others[k],
                None => {
                    others.push(Packet::new(ray, boxes));
                    others.last_mut().expect("just pushed")
                }
            },
        };
        if packet.push(ray, boxes, i) {
            trace(packet);
            packet.len = 0;
        }
    }
    for packet in first.iter_mut().chain(&mut others) {
        if packet.len > 0 {
            trace(packet);
        }
    }
}

/// [`crate::traversal::closest`] for every ray of `rays`, by packets: `store(i,
/// found)` takes ray `i`'s distance and primitive.
#[inline]
pub(crate) fn closest_all<L: Leaves + ?Sized>(
    nodes: &[Node],
    leaves: &L,
    rays: &[Ray],
    mut store: impl FnMut(usize, Option<(f32, u32)>),
) {
    packets(rays, |packet| {
        let mut found = [None; PACKET];
        closest(nodes, leaves, packet, &mut found);
        for (&i, f) in packet.indices[..packet.len].iter().zip(found) {
            store(i as usize, f);
        }
    });
}

/// [`crate::traversal::any`] for every ray of `rays`, by packets: `store(i,
/// found)` takes ray `i`'s blocker.
#[inline]
pub(crate) fn any_all<L: Leaves + ?Sized>(
    nodes: &[Node],
    leaves: &L,
    rays: &[Ray],
    mut store: impl FnMut(usize, Option<u32>),
) {
    packets(rays, |packet| {
        let mut found = [None; PACKET];
        any(nodes, leaves, packet, &mut found);
        for (&i, f) in packet.indices[..packet.len].iter().zip(found) {
            store(i as usize, f);
        }
    });
}

#[cfg(test)]
mod tests {
    use crate::Aggregate;
    use crescendo_scene::{Material, Object, Scene, Shape};
    use glam::{Vec3, Vec3A};
    use obvhs::ray::Ray;

    /// The aggregate's mixed scene, with every tenth object twice, for ties.
    fn crowd() -> Scene {
        let mut scene = crate::aggregate::tests::mixed_scene();
        let twice: Vec<Object> = scene.objects.iter().step_by(10).cloned().collect();
        scene.objects.extend(twice);
        scene
    }

    /// Rays of three kinds, interleaved so that packets mix octants: a pinhole's,
    /// rays from scattered points (some along an axis, with zero and minus-zero
    /// components) and rays toward one point, with finite ends.
    fn rays(count: usize) -> Vec<Ray> {
        let mut random = crescendo_testkit::numbers(22);
        let mut rays = Vec::with_capacity(count);
        for k in 0..count {
            let ray = match k % 3 {
                0 => {
                    let (x, y) = ((k / 3 % 64) as f32 / 32.0 - 1.0, (k / 192 % 64) as f32 / 32.0 - 1.0);
                    Ray::new(
                        Vec3A::new(0.0, 0.0, 30.0),
                        Vec3A::new(x * 0.4, y * 0.4, -1.0).normalize(),
                        0.0,
                        f32::INFINITY,
                    )
                }
                1 => {
                    let origin = Vec3A::new(random(), random(), random()) * 30.0 - 15.0;
                    let mut direction = Vec3A::new(random(), random(), random()) * 2.0 - 1.0;
                    if k % 7 == 1 {
                        direction = Vec3A::splat(if k % 2 == 0 { -0.0 } else { 0.0 });
                        direction[k % 3] = if k % 4 == 1 { 1.0 } else { -1.0 };
                    }
                    let tmax = if k % 5 == 0 { 2.0 + 10.0 * random() } else { f32::INFINITY };
                    Ray::new(origin, direction.normalize(), 1e-3, tmax)
                }
                _ => {
                    let origin = Vec3A::new(random(), random(), random()) * 20.0 - 10.0;
                    let light = Vec3A::new(3.0, 25.0, 4.0);
                    let d = light - origin;
                    Ray::new(origin, d.normalize(), 1e-3, d.length() * 0.9999)
                }
            };
            rays.push(ray);
        }
        rays
    }

    #[test]
    fn packets_find_what_single_rays_find_bit_for_bit() {
        let aggregate = Aggregate::build(&crowd());
        let rays = rays(6000);
        let mut hits = vec![None; rays.len()];
        aggregate.intersect_all(&rays, &mut hits);
        let mut blockers = vec![None; rays.len()];
        aggregate.occluder_all(&rays, &mut blockers);
        let (mut found, mut blocked) = (0, 0);
        for (k, ray) in rays.iter().enumerate() {
            let single = aggregate.intersect(ray);
            assert_eq!(hits[k].map(|h| (h.t.to_bits(), h.prim)), single.map(|h| (h.t.to_bits(), h.prim)), "ray {k}");
            assert_eq!(blockers[k], aggregate.occluder(ray), "ray {k}");
            found += single.is_some() as u32;
            blocked += blockers[k].is_some() as u32;
        }
        assert!(found > 1500 && blocked > 1000, "{found} hits, {blocked} blocked");
        // Every batch size, from a lone ray to more than one packet, and any order.
        for len in [1, 2, 63, 64, 65, 200] {
            let mut some: Vec<Ray> = rays.iter().rev().step_by(7).take(len).copied().collect();
            some.rotate_left(len / 3);
            let mut hits = vec![None; some.len()];
            aggregate.intersect_all(&some, &mut hits);
            for (ray, hit) in some.iter().zip(&hits) {
                assert_eq!(*hit, aggregate.intersect(ray));
            }
        }
    }

    #[test]
    fn ties_go_where_single_rays_send_them() {
        // Rays through coincident triangles meet both at the same distance.
        let triangle = Shape::Triangle {
            vertices: [Vec3::new(-5.0, -5.0, 0.0), Vec3::new(5.0, -5.0, 0.0), Vec3::new(0.0, 5.0, 0.0)],
            normals: None,
        };
        let objects = (0..40).map(|_| Object { shape: triangle.clone(), material: 0 }).collect();
        let scene = Scene { materials: vec![Material::default()], objects, ..Scene::default() };
        let aggregate = Aggregate::build(&scene);
        let rays: Vec<Ray> = (0..256)
            .map(|k| {
                let (x, y) = ((k % 16) as f32 * 0.3 - 2.4, (k / 16) as f32 * 0.3 - 2.4);
                Ray::new(Vec3A::new(x, y, 10.0), Vec3A::new(0.01 * x, 0.01 * y, -1.0).normalize(), 0.0, f32::INFINITY)
            })
            .collect();
        let mut hits = vec![None; rays.len()];
        aggregate.intersect_all(&rays, &mut hits);
        for (ray, hit) in rays.iter().zip(&hits) {
            assert_eq!(*hit, aggregate.intersect(ray));
        }
        assert!(hits.iter().flatten().count() > 150);
    }
}
