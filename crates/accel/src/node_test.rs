//! The ray test of a CWBVH node's eight child boxes, eight at once.
//!
//! obvhs tests the eight boxes as two groups of four, widening each quantised
//! bound from `u8` to `f32` one lane at a time; with AVX2 one load and two
//! conversions widen eight. The arithmetic is obvhs's, operation for operation
//! and operand for operand (the same products, sums, and `min`/`max` order,
//! whose NaN rules depend on it), so the same boxes are hit, bit for bit, and
//! traversal visits the same nodes in the same order. Without AVX2 it is
//! obvhs's own test.
use obvhs::cwbvh::node::CwBvhNode;
use obvhs::ray::Ray;

/// obvhs's `cwbvh::node::EPSILON`: box hits nearer than this do not count.
pub(crate) const BOX_TMIN: f32 = 0.0001;

/// Bit mask of the children `ray` hits, encoded as obvhs's `intersect_ray` encodes it.
#[inline(always)]
pub(crate) fn intersect_node(node: &CwBvhNode, ray: &Ray, oct_inv4: u32) -> u32 {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        // SAFETY: the target has AVX2, checked at compile time.
        unsafe { avx2::intersect(node, ray, oct_inv4) }
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    {
        node.intersect_ray(ray, oct_inv4)
    }
}

#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
mod avx2 {
    use super::BOX_TMIN;
    use glam::Vec3A;
    use obvhs::cwbvh::node::CwBvhNode;
    use obvhs::ray::Ray;
    use std::arch::x86_64::*;

    /// The eight `u8` bounds of one plane, as `f32`.
    #[inline(always)]
    unsafe fn widen(bytes: &[u8; 8]) -> __m256 {
        // SAFETY: reads exactly the eight bytes of `bytes`.
        unsafe { _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(_mm_loadl_epi64(bytes.as_ptr().cast()))) }
    }

    #[inline(always)]
    pub(super) unsafe fn intersect(node: &CwBvhNode, ray: &Ray, oct_inv4: u32) -> u32 {
        let dir_inv = node.compute_extent() * ray.inv_direction;
        let origin = (Vec3A::from(node.p) - ray.origin) * ray.inv_direction;
        // Near and far planes of each axis, as the ray's direction orders them.
        let (x0, x1) = if ray.direction.x < 0.0 {
            (&node.child_max_x, &node.child_min_x)
        } else {
            (&node.child_min_x, &node.child_max_x)
        };
        let (y0, y1) = if ray.direction.y < 0.0 {
            (&node.child_max_y, &node.child_min_y)
        } else {
            (&node.child_min_y, &node.child_max_y)
        };
        let (z0, z1) = if ray.direction.z < 0.0 {
            (&node.child_max_z, &node.child_min_z)
        } else {
            (&node.child_min_z, &node.child_max_z)
        };
        let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
        // SAFETY: AVX2 is enabled for this target; `widen` reads only its array.
        unsafe {
            let slab =
                |q: __m256, inv: f32, o: f32| _mm256_add_ps(_mm256_mul_ps(q, _mm256_set1_ps(inv)), _mm256_set1_ps(o));
            let tmin_x = slab(widen(x0), dir_inv.x, origin.x);
            let tmax_x = slab(widen(x1), dir_inv.x, origin.x);
            let tmin_y = slab(widen(y0), dir_inv.y, origin.y);
            let tmax_y = slab(widen(y1), dir_inv.y, origin.y);
            let tmin_z = slab(widen(z0), dir_inv.z, origin.z);
            let tmax_z = slab(widen(z1), dir_inv.z, origin.z);
            let tmin = _mm256_max_ps(tmin_x, _mm256_max_ps(tmin_y, tmin_z));
            let tmax = _mm256_min_ps(tmax_x, _mm256_min_ps(tmax_y, tmax_z));
            let tmin = _mm256_max_ps(tmin, _mm256_set1_ps(BOX_TMIN));
            let tmax = _mm256_min_ps(tmax, _mm256_set1_ps(ray.tmax));
            let hit = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LE_OS>(tmin, tmax));
            // Each hit child's bits, shifted to its place in the mask, and ORed together.
            let lanes = |x: u64| _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(x as i64));
            let bits = _mm256_and_si256(_mm256_sllv_epi32(lanes(child_bits8), lanes(bit_index8)), hit);
            let half = _mm_or_si128(_mm256_castsi256_si128(bits), _mm256_extracti128_si256::<1>(bits));
            let pair = _mm_or_si128(half, _mm_unpackhi_epi64(half, half));
            let one = _mm_or_si128(pair, _mm_shuffle_epi32::<0b01>(pair));
            _mm_cvtsi128_si32(one) as u32
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Aggregate;
    use crescendo_scene::{Material, Object, Scene, Shape};
    use glam::{Vec3, Vec3A};

    #[test]
    fn every_node_answers_as_obvhs_does() {
        // Spheres of many sizes, so that nodes of every depth have boxes to test.
        let mut random = crate::test_numbers(7);
        let objects = (0..500)
            .map(|_| Object {
                shape: Shape::Sphere {
                    center: Vec3::new(random(), random(), random()) * 20.0 - 10.0,
                    radius: 0.05 + random(),
                    inside: false,
                },
                material: 0,
            })
            .collect();
        let scene = Scene { materials: vec![Material::default()], objects, ..Scene::default() };
        let aggregate = Aggregate::build(&scene);
        let nodes = &aggregate.bvh.nodes;
        assert!(nodes.len() > 20);
        let mut hits = 0;
        for k in 0..4000 {
            let origin = Vec3A::new(random(), random(), random()) * 30.0 - 15.0;
            let mut direction = Vec3A::new(random(), random(), random()) * 2.0 - 1.0;
            // Some rays along the axes, where the slab products are infinite or NaN.
            if k % 5 == 0 {
                direction = Vec3A::ZERO;
                direction[k / 5 % 3] = if k % 2 == 0 { 1.0 } else { -1.0 };
            }
            let tmax = if k % 3 == 0 { 4.0 } else { f32::INFINITY };
            let ray = Ray::new(origin, direction.normalize(), 0.0, tmax);
            let oct_inv4 = if ray.direction.x < 0.0 { 0 } else { 0x04040404 }
                | if ray.direction.y < 0.0 { 0 } else { 0x02020202 }
                | if ray.direction.z < 0.0 { 0 } else { 0x01010101 };
            for node in nodes {
                let mask = intersect_node(node, &ray, oct_inv4);
                assert_eq!(mask, node.intersect_ray(&ray, oct_inv4), "ray {k}");
                hits += (mask != 0) as u32;
            }
        }
        assert!(hits > 2_000, "only {hits} node tests hit a child");
    }
}
