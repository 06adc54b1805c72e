//! The primitives of each CWBVH node's leaves, eight to a block in
//! structure-of-arrays form, so that one AVX2 pass tests every triangle, and
//! another every sphere, of a node's hit leaves (Embree's leaves are tested four
//! or eight at once too). Cones are tested one at a time, by their own test.
//!
//! Each lane does [`Triangle::intersect`]'s or [`Sphere::intersect`]'s arithmetic
//! operation for operation (the same products, sums, roots, quotients and
//! comparisons, no fused multiply-adds), so every primitive gets the distance the
//! one-at-a-time test gives it, bit for bit; and of equal distances the lane kept
//! is the one the one-at-a-time traversal keeps. Images and ray counts do not
//! change. Without AVX2 the primitives are tested one at a time.
//!
//! [`Triangle::intersect`]: crate::shapes::Triangle::intersect
//! [`Sphere::intersect`]: crate::shapes::Sphere::intersect
use crate::leaf::Leaf;
use crate::nodes::Node;
use crate::shapes::{Prim, Sidedness};
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
use crate::traversal::highest_first;
use crate::traversal::{Group, Leaves};
use obvhs::ray::Ray;

const LANES: usize = 8;

/// Up to eight of a node's leaf primitives, one per lane. Six cache lines.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(64))]
struct Block {
    /// A triangle's first vertex, a sphere's centre.
    v0: [[f32; LANES]; 3],
    /// A triangle's edges.
    e1: [[f32; LANES]; 3],
    e2: [[f32; LANES]; 3],
    radius: [f32; LANES],
    /// The faces a lane's primitive shows: +1 front, -1 back, 0 both.
    side: [f32; LANES],
    /// The lanes holding triangles, as bits.
    triangles: u8,
    /// The lanes holding spheres.
    spheres: u8,
    /// The lanes tested alone, by their primitive's own test.
    alone: u8,
}

/// Fewer hit spheres than this in a block are tested one at a time: one costs
/// less alone than in eight lanes.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
const SPHERES_TOGETHER: u32 = 3;

impl Block {
    /// Whether the eight-lane tests are worth running for `lanes`: some are
    /// triangles, or enough are spheres. Otherwise they are tested one at a time.
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    #[inline(always)]
    fn worth_lanes(&self, lanes: u32) -> bool {
        lanes & self.triangles as u32 != 0 || (lanes & self.spheres as u32).count_ones() >= SPHERES_TOGETHER
    }

    fn set(&mut self, lane: usize, leaf: &Leaf) {
        self.side[lane] = match leaf.sides() {
            Sidedness::Front => 1.0,
            Sidedness::Back => -1.0,
            Sidedness::Both => 0.0,
        };
        match &leaf.prim() {
            Prim::Triangle(t) => {
                for axis in 0..3 {
                    self.v0[axis][lane] = t.v0[axis];
                    self.e1[axis][lane] = t.e1[axis];
                    self.e2[axis][lane] = t.e2[axis];
                }
                self.triangles |= 1 << lane;
            }
            Prim::Sphere(s) => {
                for axis in 0..3 {
                    self.v0[axis][lane] = s.center[axis];
                }
                self.radius[lane] = s.radius;
                self.spheres |= 1 << lane;
            }
            Prim::Cone(_) => self.alone |= 1 << lane,
        }
    }
}

/// Every node's leaf primitives, in blocks.
pub(crate) struct LeafPackets {
    blocks: Vec<Block>,
    /// Per BVH node, the block of its leaf primitives `prim_base + 0..8`;
    /// offsets `8..16` and `16..24` are in the two blocks after it.
    first_block: Vec<u32>,
}

impl LeafPackets {
    /// The packets of the BVH `nodes`, whose leaves index `leaves` (in BVH order); `None` when there are none.
    pub(crate) fn new(nodes: &[Node], leaves: &[Leaf]) -> Option<LeafPackets> {
        if leaves.is_empty() {
            return None;
        }
        let mut blocks = Vec::new();
        let mut first_block = Vec::with_capacity(nodes.len());
        for node in nodes {
            first_block.push(blocks.len() as u32);
            let count = node.leaf_span() as usize;
            let start = blocks.len();
            blocks.resize(start + count.div_ceil(LANES), Block::default());
            for offset in 0..count {
                blocks[start + offset / LANES].set(offset % LANES, &leaves[node.prim_base as usize + offset]);
            }
        }
        Some(LeafPackets { blocks, first_block })
    }

    pub(crate) fn bytes(&self) -> usize {
        std::mem::size_of_val(&self.blocks[..]) + std::mem::size_of_val(&self.first_block[..])
    }

    /// The packets together with the primitives they were made from, which the
    /// lanes tested alone need.
    pub(crate) fn with<'a>(&'a self, leaves: &'a [Leaf]) -> PacketLeaves<'a> {
        PacketLeaves { packets: self, leaves }
    }
}

/// [`LeafPackets`] and their primitives, as the traversal tests them.
pub(crate) struct PacketLeaves<'a> {
    #[cfg_attr(not(all(target_arch = "x86_64", target_feature = "avx2")), allow(dead_code))]
    packets: &'a LeafPackets,
    leaves: &'a [Leaf],
}

#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
impl PacketLeaves<'_> {
    /// The blocks of `group` that hold hit primitives, highest first: (block, its lanes' bits, its first primitive).
    #[inline(always)]
    fn blocks_of(&self, group: Group) -> impl Iterator<Item = (&Block, u32, u32)> {
        let first = self.packets.first_block[group.node as usize] as usize;
        (0..3u32).rev().filter_map(move |k| {
            let lanes = (group.mask >> (8 * k)) & 0xff;
            (lanes != 0).then(|| (&self.packets.blocks[first + k as usize], lanes, group.base + 8 * k))
        })
    }

    /// The accepted lanes of `lanes`, and their distances.
    #[inline(always)]
    fn hits(&self, block: &Block, lanes: u32, base: u32, ray: &Ray) -> avx2::Found {
        let mut alone = lanes & block.alone as u32;
        let (triangles, spheres) = (lanes & block.triangles as u32, lanes & block.spheres as u32);
        // SAFETY: the target has AVX2, checked at compile time.
        unsafe {
            let mut found = avx2::Found::none();
            if triangles != 0 {
                found.add(avx2::triangles(block, ray), triangles);
            }
            if spheres.count_ones() >= SPHERES_TOGETHER {
                found.add(avx2::spheres(block, ray), spheres);
            } else {
                alone |= spheres;
            }
            if alone != 0 {
                let mut t = found.distances();
                for lane in highest_first(alone) {
                    let leaf = &self.leaves[(base + lane) as usize];
                    let d = leaf.prim().intersect(ray, leaf.sides());
                    if d < ray.tmax {
                        t[lane as usize] = d;
                        found.hits |= 1 << lane;
                    }
                }
                found.set_distances(t);
            }
            found
        }
    }
}

impl Leaves for PacketLeaves<'_> {
    #[inline(always)]
    fn closest(&self, group: Group, ray: &Ray) -> Option<(f32, u32)> {
        #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
        {
            let mut ray = *ray;
            let mut found = None;
            for (block, lanes, base) in self.blocks_of(group) {
                let hit = if block.worth_lanes(lanes) {
                    let found = self.hits(block, lanes, base, &ray);
                    // SAFETY: the target has AVX2, checked at compile time.
                    (found.hits != 0).then(|| unsafe { found.nearest() }).map(|(t, lane)| (t, base + lane))
                } else {
                    self.leaves.closest(Group { base, mask: lanes, ..group }, &ray)
                };
                if let Some((t, prim)) = hit {
                    ray.tmax = t;
                    found = Some((t, prim));
                }
            }
            found
        }
        #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
        {
            self.leaves.closest(group, ray)
        }
    }

    #[inline(always)]
    fn any(&self, group: Group, ray: &Ray) -> Option<u32> {
        #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
        {
            self.blocks_of(group).find_map(|(block, lanes, base)| {
                if block.worth_lanes(lanes) {
                    let hits = self.hits(block, lanes, base, ray).hits;
                    (hits != 0).then(|| base + 31 - hits.leading_zeros())
                } else {
                    self.leaves.any(Group { base, mask: lanes, ..group }, ray)
                }
            })
        }
        #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
        {
            self.leaves.any(group, ray)
        }
    }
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

    #[inline(always)]
    unsafe fn rows(m: &[[f32; LANES]; 3]) -> [__m256; 3] {
        unsafe { [load(&m[0]), load(&m[1]), load(&m[2])] }
    }

    #[inline(always)]
    unsafe fn splat(v: glam::Vec3A) -> [__m256; 3] {
        unsafe { [_mm256_set1_ps(v.x), _mm256_set1_ps(v.y), _mm256_set1_ps(v.z)] }
    }

    #[inline(always)]
    unsafe fn sub(a: [__m256; 3], b: [__m256; 3]) -> [__m256; 3] {
        unsafe { [_mm256_sub_ps(a[0], b[0]), _mm256_sub_ps(a[1], b[1]), _mm256_sub_ps(a[2], b[2])] }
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

    /// `t > ray.tmin && t < ray.tmax`.
    #[inline(always)]
    unsafe fn within(t: __m256, ray: &Ray) -> __m256 {
        unsafe {
            _mm256_and_ps(
                _mm256_cmp_ps::<_CMP_GT_OQ>(t, _mm256_set1_ps(ray.tmin)),
                _mm256_cmp_ps::<_CMP_LT_OQ>(t, _mm256_set1_ps(ray.tmax)),
            )
        }
    }

    /// Accepted lanes as bits, and their distances (anything in the others).
    pub(super) struct Found {
        pub(super) hits: u32,
        pub(super) t: __m256,
    }

    impl Found {
        #[inline(always)]
        pub(super) unsafe fn none() -> Found {
            unsafe { Found { hits: 0, t: _mm256_setzero_ps() } }
        }

        /// Takes one test's `(accepted, distances)` in the lanes of `mine`.
        #[inline(always)]
        pub(super) unsafe fn add(&mut self, (accepted, distance): (u32, __m256), mine: u32) {
            let take = accepted & mine;
            if self.hits == 0 {
                // The first test to accept a lane: no lanes to keep.
                self.t = distance;
            } else {
                self.t = unsafe { _mm256_blendv_ps(self.t, distance, lane_mask(take)) };
            }
            self.hits |= take;
        }

        #[inline(always)]
        pub(super) unsafe fn distances(&self) -> [f32; LANES] {
            let mut t = [0.0; LANES];
            unsafe { _mm256_storeu_ps(t.as_mut_ptr(), self.t) };
            t
        }

        #[inline(always)]
        pub(super) unsafe fn set_distances(&mut self, t: [f32; LANES]) {
            self.t = unsafe { _mm256_loadu_ps(t.as_ptr()) };
        }

        /// The nearest accepted lane's distance, and the lane; of equal distances the highest lane.
        #[inline(always)]
        pub(super) unsafe fn nearest(&self) -> (f32, u32) {
            let (t, hits) = (self.t, self.hits);
            unsafe {
                if hits.is_power_of_two() {
                    let lane = hits.trailing_zeros();
                    return (_mm256_cvtss_f32(_mm256_permutevar8x32_ps(t, _mm256_set1_epi32(lane as i32))), lane);
                }
                let t = _mm256_blendv_ps(_mm256_set1_ps(f32::INFINITY), t, lane_mask(hits));
                let half = _mm_min_ps(_mm256_castps256_ps128(t), _mm256_extractf128_ps::<1>(t));
                let pair = _mm_min_ps(half, _mm_movehl_ps(half, half));
                let nearest = _mm_cvtss_f32(_mm_min_ss(pair, _mm_shuffle_ps::<0b01>(pair, pair)));
                let equal = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(t, _mm256_set1_ps(nearest))) as u32 & hits;
                (nearest, 31 - equal.leading_zeros())
            }
        }
    }

    /// All ones in the lanes whose bits `lanes` sets.
    #[inline(always)]
    unsafe fn lane_mask(lanes: u32) -> __m256 {
        unsafe {
            let bits = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
            _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(lanes as i32), bits), bits))
        }
    }

    /// `Triangle::intersect` in eight lanes: the accepted lanes as bits, and the distances.
    #[inline(always)]
    pub(super) unsafe fn triangles(block: &Block, ray: &Ray) -> (u32, __m256) {
        unsafe {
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
            let s = sub(o, v0);
            let u = _mm256_mul_ps(dot(s, p), inv);
            let q = cross(s, e1);
            let v = _mm256_mul_ps(dot(d, q), inv);
            let distance = _mm256_mul_ps(dot(e2, q), inv);
            let beyond = _mm256_or_ps(
                _mm256_cmp_ps::<_CMP_LT_OQ>(v, zero),
                _mm256_cmp_ps::<_CMP_GT_OQ>(_mm256_add_ps(u, v), one),
            );
            let inside_u = _mm256_and_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(u, zero), _mm256_cmp_ps::<_CMP_LE_OQ>(u, one));
            let accepted =
                _mm256_andnot_ps(beyond, _mm256_and_ps(_mm256_and_ps(facing, inside_u), within(distance, ray)));
            (_mm256_movemask_ps(accepted) as u32, distance)
        }
    }

    /// `Sphere::intersect` in eight lanes: the accepted lanes as bits, and the distances.
    #[inline(always)]
    pub(super) unsafe fn spheres(block: &Block, ray: &Ray) -> (u32, __m256) {
        unsafe {
            let (d, o) = (splat(ray.direction), splat(ray.origin));
            let zero = _mm256_setzero_ps();
            let oc = sub(o, rows(&block.v0));
            let b = dot(oc, d);
            let a = dot(d, d);
            let r = load(&block.radius);
            let rr = _mm256_mul_ps(r, r);
            let c = _mm256_sub_ps(dot(oc, oc), rr);
            // From the ray's moment about the centre, as `Sphere::intersect`.
            let m = cross(oc, d);
            let disc = _mm256_sub_ps(_mm256_mul_ps(a, rr), dot(m, m));
            // `disc < 0` misses; a NaN goes on, and its roots fail `within`.
            let real = _mm256_cmp_ps::<_CMP_NLT_UQ>(disc, zero);
            let sq = _mm256_sqrt_ps(disc);
            let minus_b = _mm256_xor_ps(b, _mm256_set1_ps(-0.0));
            let q = _mm256_blendv_ps(
                _mm256_add_ps(minus_b, sq),
                _mm256_sub_ps(minus_b, sq),
                _mm256_cmp_ps::<_CMP_GT_OQ>(b, zero),
            );
            let (t0, t1) = (_mm256_div_ps(q, a), _mm256_div_ps(c, q));
            let swap = _mm256_cmp_ps::<_CMP_GT_OQ>(t0, t1);
            let (near, far) = (_mm256_blendv_ps(t0, t1, swap), _mm256_blendv_ps(t1, t0, swap));
            let side = load(&block.side);
            // Front faces unless back only (-1), back faces unless front only (+1).
            let take_near = _mm256_and_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(side, zero), within(near, ray));
            let take_far = _mm256_and_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(side, zero), within(far, ray));
            let accepted = _mm256_and_ps(real, _mm256_or_ps(take_near, take_far));
            let distance = _mm256_blendv_ps(far, near, take_near);
            (_mm256_movemask_ps(accepted) as u32, distance)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::{Cone, Sphere, Triangle};
    use crate::traversal::Leaves;
    use glam::Vec3A;

    /// Triangles, spheres and cones of every sidedness, some repeated (equal
    /// distances) and some sharing an edge, against rays through vertices, edges,
    /// centres and from inside spheres: each group's answer must be the
    /// one-at-a-time answer.
    #[test]
    fn a_block_answers_as_one_primitive_at_a_time_does() {
        let mut random = crescendo_testkit::numbers(11);
        let mut tested = 0;
        let mut hit = [0u32; 3];
        for round in 0..600 {
            let count = 1 + round % 24;
            let mut leaves: Vec<Leaf> = Vec::new();
            for k in 0..count {
                let sides = [Sidedness::Front, Sidedness::Back, Sidedness::Both][(k + round) % 3];
                let mut v = || Vec3A::new(random() * 2.0 - 1.0, random() * 2.0 - 1.0, random() * 0.5);
                let (a, b, c) = (v(), v(), v());
                // Every other round only spheres, or spheres and cones, so that blocks
                // have enough spheres to be tested eight at once.
                let kind = match round % 4 {
                    0 => 2,
                    1 => [2, 3][k % 2],
                    _ => (k + round / 3) % 4,
                };
                let prim = match (kind, leaves.last().map(Leaf::prim)) {
                    // A repeat of the last one (equal distances).
                    (0, Some(last)) if k % 3 == 0 => last,
                    // A triangle sharing the last triangle's first edge.
                    (_, Some(Prim::Triangle(t))) if k % 5 == 0 => Prim::Triangle(Triangle::new(t.v0, t.v0 + t.e1, c)),
                    (0 | 1, _) => Prim::Triangle(Triangle::new(a, b, c)),
                    (2, _) => Prim::Sphere(Sphere { center: a, radius: 0.05 + random() * 0.5 }),
                    _ => Prim::Cone(Cone::new(a, 0.05 + random() * 0.3, b, random() * 0.3)),
                };
                leaves.push(Leaf::new(prim, sides));
            }
            let mut blocks = [Block::default(); 3];
            for (i, leaf) in leaves.iter().enumerate() {
                blocks[i / LANES].set(i % LANES, leaf);
            }
            let packets = LeafPackets { blocks: blocks.to_vec(), first_block: vec![0] };
            let packed = packets.with(&leaves);
            for r in 0..40 {
                let mut origin = Vec3A::new(random() - 0.5, random() - 0.5, if r % 2 == 0 { 3.0 } else { -3.0 });
                // Rays aim at a vertex, an edge's midpoint or a centre, or start at a centre.
                let target = match (&leaves[r % count].prim(), r % 4) {
                    (Prim::Triangle(t), 0) => t.v0,
                    (Prim::Triangle(t), 1) => t.v0 + t.e1 * 0.5,
                    (Prim::Sphere(s), 0) => s.center,
                    (Prim::Sphere(s), 1) => {
                        origin = s.center;
                        s.center + Vec3A::new(random() - 0.5, random() - 0.5, 1.0)
                    }
                    _ => Vec3A::new(random() * 2.0 - 1.0, random() * 2.0 - 1.0, random() * 0.5),
                };
                let tmax = if r % 7 == 0 { 2.9 } else { f32::INFINITY };
                let ray = Ray::new(origin, (target - origin).normalize(), 0.0, tmax);
                let mask = (((1u64 << count) - 1) as u32) & if r % 3 == 0 { 0x00ff_f0f5 } else { u32::MAX };
                let group = Group { node: 0, base: 0, mask };
                let found = packed.closest(group, &ray);
                assert_eq!(found, leaves[..].closest(group, &ray), "round {round}, ray {r}");
                assert_eq!(packed.any(group, &ray), leaves[..].any(group, &ray), "round {round}, ray {r}");
                tested += 1;
                if let Some((_, prim)) = found {
                    hit[match leaves[prim as usize].prim() {
                        Prim::Triangle(_) => 0,
                        Prim::Sphere(_) => 1,
                        Prim::Cone(_) => 2,
                    }] += 1;
                }
            }
        }
        assert!(hit.iter().all(|&h| h > tested / 50), "hits by kind {hit:?} of {tested} rays");
    }
}
