//! The triangles of each CWBVH node's leaves, eight to a block in
//! structure-of-arrays form, so that one AVX2 pass tests every triangle of a
//! node's hit leaves (Embree's leaves are tested four or eight at once too).
//!
//! Each lane does [`Triangle::intersect`]'s arithmetic operation for operation
//! (the same products, sums and comparisons, no fused multiply-adds), so every
//! triangle gets the distance the one-at-a-time test gives it, bit for bit; and
//! of equal distances the lane kept is the one the one-at-a-time traversal keeps.
//! Images and ray counts do not change. Without AVX2 the lanes are tested one at
//! a time, by [`Triangle::intersect`] itself.
use crate::aggregate::Leaf;
use crate::shapes::{Prim, Sidedness, Triangle};
#[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
use crate::traversal::highest_first;
use crate::traversal::{Group, Leaves};
use obvhs::cwbvh::CwBvh;
use obvhs::ray::Ray;

const LANES: usize = 8;

/// Up to eight triangles, one per lane. Five cache lines.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(64))]
struct Block {
    v0: [[f32; LANES]; 3],
    e1: [[f32; LANES]; 3],
    e2: [[f32; LANES]; 3],
    /// The faces a lane's triangle shows: +1 front, -1 back, 0 both. An empty
    /// lane is front-only with zero edges, so its determinant (0) never faces.
    side: [f32; LANES],
}

impl Block {
    fn set(&mut self, lane: usize, triangle: &Triangle, sides: Sidedness) {
        for axis in 0..3 {
            self.v0[axis][lane] = triangle.v0[axis];
            self.e1[axis][lane] = triangle.e1[axis];
            self.e2[axis][lane] = triangle.e2[axis];
        }
        self.side[lane] = match sides {
            Sidedness::Front => 1.0,
            Sidedness::Back => -1.0,
            Sidedness::Both => 0.0,
        };
    }

    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    fn triangle(&self, lane: usize) -> (Triangle, Sidedness) {
        let v = |m: &[[f32; LANES]; 3]| glam::Vec3A::new(m[0][lane], m[1][lane], m[2][lane]);
        let sides = match self.side[lane] {
            s if s > 0.0 => Sidedness::Front,
            s if s < 0.0 => Sidedness::Back,
            _ => Sidedness::Both,
        };
        (Triangle { v0: v(&self.v0), e1: v(&self.e1), e2: v(&self.e2) }, sides)
    }
}

/// Every node's leaf triangles, in blocks; for aggregates of triangles only.
pub(crate) struct TrianglePackets {
    blocks: Vec<Block>,
    /// Per BVH node, the block of its leaf primitives `primitive_base_idx + 0..8`;
    /// offsets `8..16` and `16..24` are in the two blocks after it.
    first_block: Vec<u32>,
}

impl TrianglePackets {
    /// The packets of `bvh`, whose leaves index `leaves`; `None` unless there are leaves and all are triangles.
    pub(crate) fn new(bvh: &CwBvh, leaves: &[Leaf]) -> Option<TrianglePackets> {
        if leaves.is_empty() {
            return None;
        }
        let mut blocks = Vec::new();
        let mut first_block = Vec::with_capacity(bvh.nodes.len());
        for node in &bvh.nodes {
            first_block.push(blocks.len() as u32);
            // A leaf child's meta: its first primitive's offset in the low 5 bits,
            // its primitive count in unary in the high 3.
            let count = (0..8)
                .filter(|&slot| node.imask & (1 << slot) == 0 && node.child_meta[slot] != 0)
                .map(|slot| {
                    let meta = node.child_meta[slot];
                    (meta & 0x1f) as usize + (meta >> 5).count_ones() as usize
                })
                .max()
                .unwrap_or(0);
            let start = blocks.len();
            blocks.resize(start + count.div_ceil(LANES), Block { side: [1.0; LANES], ..Block::default() });
            for offset in 0..count {
                let leaf = &leaves[node.primitive_base_idx as usize + offset];
                let Prim::Triangle(triangle) = &leaf.prim else { return None };
                blocks[start + offset / LANES].set(offset % LANES, triangle, leaf.sides);
            }
        }
        Some(TrianglePackets { blocks, first_block })
    }

    pub(crate) fn bytes(&self) -> usize {
        std::mem::size_of_val(&self.blocks[..]) + std::mem::size_of_val(&self.first_block[..])
    }

    /// The blocks of `group` that hold hit primitives, highest first: (block, its lanes' bits, its first primitive).
    #[inline(always)]
    fn blocks_of(&self, group: Group) -> impl Iterator<Item = (&Block, u32, u32)> {
        let first = self.first_block[group.node as usize] as usize;
        (0..3u32).rev().filter_map(move |k| {
            let lanes = (group.mask >> (8 * k)) & 0xff;
            (lanes != 0).then(|| (&self.blocks[first + k as usize], lanes, group.base + 8 * k))
        })
    }
}

impl Leaves for TrianglePackets {
    #[inline(always)]
    fn closest(&self, group: Group, ray: &Ray) -> Option<(f32, u32)> {
        let mut found = None;
        let mut tmax = ray.tmax;
        for (block, lanes, base) in self.blocks_of(group) {
            if let Some((t, lane)) = block_closest(block, lanes, ray, tmax) {
                tmax = t;
                found = Some((t, base + lane));
            }
        }
        found
    }

    #[inline(always)]
    fn any(&self, group: Group, ray: &Ray) -> Option<u32> {
        self.blocks_of(group).find_map(|(block, lanes, base)| block_any(block, lanes, ray).map(|lane| base + lane))
    }
}

#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
#[inline(always)]
fn block_closest(block: &Block, lanes: u32, ray: &Ray, tmax: f32) -> Option<(f32, u32)> {
    // SAFETY: the target has AVX2, checked at compile time.
    unsafe { avx2::closest(block, lanes, ray, tmax) }
}

#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
#[inline(always)]
fn block_any(block: &Block, lanes: u32, ray: &Ray) -> Option<u32> {
    // SAFETY: the target has AVX2, checked at compile time.
    let hits = unsafe { avx2::hits(block, lanes, ray) }.0;
    (hits != 0).then(|| 31 - hits.leading_zeros())
}

/// The nearest accepted lane below `tmax`; the highest lane of equal distances.
#[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
fn block_closest(block: &Block, lanes: u32, ray: &Ray, tmax: f32) -> Option<(f32, u32)> {
    let mut ray = Ray { tmax, ..*ray };
    let mut found = None;
    for lane in highest_first(lanes) {
        let (triangle, sides) = block.triangle(lane as usize);
        let t = triangle.intersect(&ray, sides);
        if t < ray.tmax {
            ray.tmax = t;
            found = Some((t, lane));
        }
    }
    found
}

#[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
fn block_any(block: &Block, lanes: u32, ray: &Ray) -> Option<u32> {
    highest_first(lanes).find(|&lane| {
        let (triangle, sides) = block.triangle(lane as usize);
        triangle.intersect(ray, sides) < ray.tmax
    })
}

#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
mod avx2 {
    use super::{Block, LANES};
    use obvhs::ray::Ray;
    use std::arch::x86_64::*;

    #[inline(always)]
    unsafe fn load(row: &[f32; LANES]) -> __m256 {
        // SAFETY: reads exactly the eight floats of `row`; `Block` keeps rows 32-byte aligned.
        unsafe { _mm256_load_ps(row.as_ptr()) }
    }

    /// `(a.x * b.x + a.y * b.y) + a.z * b.z`, glam's order.
    #[inline(always)]
    unsafe fn dot(a: [__m256; 3], b: [__m256; 3]) -> __m256 {
        unsafe {
            _mm256_add_ps(
                _mm256_add_ps(_mm256_mul_ps(a[0], b[0]), _mm256_mul_ps(a[1], b[1])),
                _mm256_mul_ps(a[2], b[2]),
            )
        }
    }

    /// `a x b`, each component `a.i * b.j - a.j * b.i`, as glam computes it.
    #[inline(always)]
    unsafe fn cross(a: [__m256; 3], b: [__m256; 3]) -> [__m256; 3] {
        unsafe {
            let term = |i: usize, j: usize| _mm256_sub_ps(_mm256_mul_ps(a[i], b[j]), _mm256_mul_ps(a[j], b[i]));
            [term(1, 2), term(2, 0), term(0, 1)]
        }
    }

    /// The accepted lanes' bits, and every lane's distance (`+inf` where not accepted):
    /// `Triangle::intersect` in eight lanes, with `ray.tmax` replaced by `tmax`.
    #[inline(always)]
    pub(super) unsafe fn hits_below(block: &Block, lanes: u32, ray: &Ray, tmax: f32) -> (u32, __m256) {
        unsafe {
            let splat = |v: glam::Vec3A| [_mm256_set1_ps(v.x), _mm256_set1_ps(v.y), _mm256_set1_ps(v.z)];
            let rows = |m: &[[f32; LANES]; 3]| [load(&m[0]), load(&m[1]), load(&m[2])];
            let (d, o) = (splat(ray.direction), splat(ray.origin));
            let (v0, e1, e2) = (rows(&block.v0), rows(&block.e1), rows(&block.e2));
            let zero = _mm256_setzero_ps();
            let one = _mm256_set1_ps(1.0);

            let p = cross(d, e2);
            let det = dot(e1, p);
            let side = load(&block.side);
            let faces_one_way = _mm256_cmp_ps::<_CMP_GT_OQ>(_mm256_mul_ps(side, det), zero);
            let faces_both =
                _mm256_and_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(side, zero), _mm256_cmp_ps::<_CMP_NEQ_UQ>(det, zero));
            let facing = _mm256_or_ps(faces_one_way, faces_both);
            let inv = _mm256_div_ps(one, det);
            let s = [_mm256_sub_ps(o[0], v0[0]), _mm256_sub_ps(o[1], v0[1]), _mm256_sub_ps(o[2], v0[2])];
            let u = _mm256_mul_ps(dot(s, p), inv);
            let q = cross(s, e1);
            let v = _mm256_mul_ps(dot(d, q), inv);
            let t = _mm256_mul_ps(dot(e2, q), inv);
            let beyond = _mm256_or_ps(
                _mm256_cmp_ps::<_CMP_LT_OQ>(v, zero),
                _mm256_cmp_ps::<_CMP_GT_OQ>(_mm256_add_ps(u, v), one),
            );
            let inside_u = _mm256_and_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(u, zero), _mm256_cmp_ps::<_CMP_LE_OQ>(u, one));
            let within = _mm256_and_ps(
                _mm256_cmp_ps::<_CMP_GT_OQ>(t, _mm256_set1_ps(ray.tmin)),
                _mm256_cmp_ps::<_CMP_LT_OQ>(t, _mm256_set1_ps(tmax)),
            );
            let accepted = _mm256_andnot_ps(beyond, _mm256_and_ps(_mm256_and_ps(facing, inside_u), within));
            let hits = _mm256_movemask_ps(accepted) as u32 & lanes;
            (hits, t)
        }
    }

    /// The accepted lanes' bits (with `ray.tmax`).
    #[inline(always)]
    pub(super) unsafe fn hits(block: &Block, lanes: u32, ray: &Ray) -> (u32, __m256) {
        unsafe { hits_below(block, lanes, ray, ray.tmax) }
    }

    #[inline(always)]
    pub(super) unsafe fn closest(block: &Block, lanes: u32, ray: &Ray, tmax: f32) -> Option<(f32, u32)> {
        unsafe {
            let (hits, t) = hits_below(block, lanes, ray, tmax);
            if hits == 0 {
                return None;
            }
            if hits.is_power_of_two() {
                let lane = hits.trailing_zeros();
                let mut all = [0.0f32; LANES];
                _mm256_storeu_ps(all.as_mut_ptr(), t);
                return Some((all[lane as usize], lane));
            }
            // The nearest of the accepted lanes; the others count as +inf.
            let mask = _mm256_castsi256_ps(_mm256_cmpeq_epi32(
                _mm256_and_si256(_mm256_set1_epi32(hits as i32), _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128)),
                _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128),
            ));
            let t = _mm256_blendv_ps(_mm256_set1_ps(f32::INFINITY), t, mask);
            let half = _mm_min_ps(_mm256_castps256_ps128(t), _mm256_extractf128_ps::<1>(t));
            let pair = _mm_min_ps(half, _mm_movehl_ps(half, half));
            let one = _mm_min_ss(pair, _mm_shuffle_ps::<0b01>(pair, pair));
            let nearest = _mm_cvtss_f32(one);
            let equal = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(t, _mm256_set1_ps(nearest))) as u32 & hits;
            Some((nearest, 31 - equal.leading_zeros()))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::traversal::Leaves;
    use glam::Vec3A;

    /// Triangles of every sidedness, some sharing edges and some at the same
    /// distance, against rays through their edges and corners: each group's
    /// answer must be the one-at-a-time answer.
    #[test]
    fn a_block_answers_as_one_triangle_at_a_time_does() {
        let mut seed = 11u64;
        let mut random = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut tested = 0;
        let mut hit = 0;
        for round in 0..400 {
            let count = 1 + round % 24;
            let mut leaves = Vec::new();
            for k in 0..count {
                let sides = [Sidedness::Front, Sidedness::Back, Sidedness::Both][(k + round) % 3];
                let v = |r: &mut dyn FnMut() -> f32| Vec3A::new(r() * 2.0 - 1.0, r() * 2.0 - 1.0, r() * 0.5);
                let (a, b, c) = (v(&mut random), v(&mut random), v(&mut random));
                // Every third triangle repeats the last one (equal distances), every
                // fifth shares its first edge (hits on the edge).
                let triangle = match (k % 3, k % 5, leaves.last()) {
                    (0, _, Some(Leaf { prim: Prim::Triangle(t), .. })) if k > 0 => *t,
                    (_, 0, Some(Leaf { prim: Prim::Triangle(t), .. })) if k > 0 => Triangle::new(t.v0, t.v0 + t.e1, c),
                    _ => Triangle::new(a, b, c),
                };
                leaves.push(Leaf { prim: Prim::Triangle(triangle), sides });
            }
            let mut block = [Block { side: [1.0; LANES], ..Block::default() }; 3];
            for (i, leaf) in leaves.iter().enumerate() {
                let Prim::Triangle(t) = &leaf.prim else { unreachable!() };
                block[i / LANES].set(i % LANES, t, leaf.sides);
            }
            let packets = TrianglePackets { blocks: block.to_vec(), first_block: vec![0] };
            for r in 0..40 {
                let origin = Vec3A::new(random() - 0.5, random() - 0.5, if r % 2 == 0 { 3.0 } else { -3.0 });
                // Some rays aim at a vertex or an edge's midpoint.
                let Prim::Triangle(t) = &leaves[r % count].prim else { unreachable!() };
                let target = match r % 4 {
                    0 => t.v0,
                    1 => t.v0 + t.e1 * 0.5,
                    _ => Vec3A::new(random() * 2.0 - 1.0, random() * 2.0 - 1.0, random() * 0.5),
                };
                let tmax = if r % 7 == 0 { 2.9 } else { f32::INFINITY };
                let ray = Ray::new(origin, (target - origin).normalize(), 0.0, tmax);
                let mask = (((1u64 << count) - 1) as u32) & if r % 3 == 0 { 0x00ff_f0f5 } else { u32::MAX };
                let group = Group { node: 0, base: 0, mask };
                let found = packets.closest(group, &ray);
                assert_eq!(found, leaves[..].closest(group, &ray), "round {round}, ray {r}");
                assert_eq!(packets.any(group, &ray), leaves[..].any(group, &ray), "round {round}, ray {r}");
                tested += 1;
                hit += found.is_some() as u32;
            }
        }
        assert!(hit > tested / 4, "only {hit} of {tested} rays hit");
    }
}
