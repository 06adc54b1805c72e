//! The BVH's binary tree, by PLOC (Parallel, Locally Ordered Clustering): obvhs's
//! builder (`obvhs::ploc`, MIT or Apache-2.0, by DGriffin91), single-threaded with
//! `BvhBuildParams::medium_build`'s settings, plus one guard.
//!
//! PLOC sorts the primitives along a Morton curve and, round after round, merges
//! each node with the neighbour (within 14 places) that gives the smallest box,
//! where the two choose each other. On degenerate input the choices tie (boxes that
//! coincide, or unions that all equal the scene's box) or chain (each node prefers
//! its left neighbour), few pairs agree, and a round merges a handful of nodes: 25,000
//! coincident spheres took 28 s, a 30,000-vertex polygon's fan 5 s. So a round that
//! merges fewer than one node in 32 pairs the rest with their next unmerged
//! neighbour, which halves them, once the rounds have visited 32 nodes a primitive:
//! the work stays O(n). No SPD scene reaches the guard (shells' spiral visits 16), and the tree is obvhs's
//! own, node for node (a test checks).
use glam::DVec3;
use obvhs::Boundable;
use obvhs::aabb::Aabb;
use obvhs::bvh2::{Bvh2, node::Bvh2Node};
use obvhs::ploc::morton::morton_encode_u64_unorm;

/// obvhs's `PlocSearchDistance::Medium`.
const SEARCH_DISTANCE: usize = 14;
/// Rounds below this use the nearest neighbours only (`search_depth_threshold`).
const SEARCH_DEPTH_THRESHOLD: usize = 3;
/// The nodes that rounds may visit, per primitive, before a stalled round is
/// forced: SPD's scenes visit 3-5, shells' spiral (whose rounds merge one node
/// in 60 at worst) 16; coincident boxes one more per round.
const WORK_BUDGET: usize = 32;
/// obvhs's `DEFAULT_MAX_STACK_DEPTH`.
const DEFAULT_MAX_STACK_DEPTH: usize = 96;

/// The binary BVH over `primitives`, as `PlocBuilder::build` with obvhs's medium
/// settings makes it, but that never stalls.
pub(crate) fn build<T: Boundable>(primitives: &[T]) -> Bvh2 {
    let prim_count = primitives.len();
    // Zeroed nodes (all-zero is `Bvh2Node::default()`) come from the allocator
    // untouched, so the tree's memory grows as its nodes are written, not all at once.
    let mut bvh = Bvh2::zeroed(prim_count);
    for (i, index) in bvh.primitive_indices.iter_mut().enumerate() {
        *index = i as u32;
    }
    if prim_count == 0 {
        return bvh;
    }
    let mut total = Aabb::empty();
    for p in primitives {
        let aabb = p.aabb();
        total.extend(aabb.min);
        total.extend(aabb.max);
    }
    let scale = 1.0 / total.diagonal().as_dvec3();
    let offset = -total.min.as_dvec3() * scale;
    let mut current = sorted_by_morton(primitives, scale, offset);

    let nodes_count = 2 * prim_count - 1;
    let mut insert_index = nodes_count;
    let mut merge = vec![0i8; prim_count];
    // A pair's first node, kept from where it was read until its partner (at most
    // `i8::MAX` places on) is reached: the round writes its result over `current`.
    let mut waiting = [Bvh2Node::default(); WAITING];
    let mut cache = SearchCache::default();
    let mut depth = 0;
    let mut work = 0;
    let mut count = prim_count;
    while count > 1 {
        let merge = &mut merge[..count];
        if depth < SEARCH_DEPTH_THRESHOLD {
            let mut last_cost = f32::INFINITY;
            for (i, m) in merge[..count - 1].iter_mut().enumerate() {
                let cost = current[i].aabb().union(current[i + 1].aabb()).half_area();
                *m = if last_cost < cost { -1 } else { 1 };
                last_cost = cost;
            }
            merge[count - 1] = -1;
        } else {
            for (index, best) in merge.iter_mut().enumerate() {
                *best = cache.find_best_node(index, &current[..count]);
            }
        }
        let agreed = (0..count).filter(|&i| partner(merge, i).is_some_and(|j| j > i)).count();
        work += count;
        if agreed * 64 < count && work > WORK_BUDGET * prim_count {
            pair_the_rest(merge);
        }

        // Each node read gives at most one result, so result `merged` is written
        // at or before the node being read, over nodes already read.
        let mut merged = 0;
        for index in 0..count {
            let Some(best_index) = partner(merge, index) else {
                current[merged] = current[index];
                merged += 1;
                continue;
            };
            if best_index > index {
                waiting[index % WAITING] = current[index];
                continue;
            }
            let (left, right) = (current[index], waiting[best_index % WAITING]);
            insert_index -= 2;
            bvh.nodes[insert_index] = left;
            bvh.nodes[insert_index + 1] = right;
            current[merged] = Bvh2Node::new(left.aabb().union(right.aabb()), 0, insert_index as u32);
            merged += 1;
        }
        count = merged;
        // Gives back what the round no longer needs while the tree grows.
        current.truncate(count);
        current.shrink_to_fit();
        depth += 1;
    }
    debug_assert_eq!(insert_index, 1);
    bvh.nodes[0] = current[0];
    bvh.max_depth = DEFAULT_MAX_STACK_DEPTH.max(depth + 1);
    bvh.children_are_ordered_after_parents = true;
    bvh
}

/// Slots for pairs' first nodes: more than the farthest partner (`i8::MAX` places).
const WAITING: usize = 128;

/// The node `i` merges with this round: the one it chose, if that one chose it.
fn partner(merge: &[i8], i: usize) -> Option<usize> {
    let j = (i as i64 + merge[i] as i64) as usize;
    (j != i && j < merge.len() && (j as i64 + merge[j] as i64) as usize == i).then_some(j)
}

/// Keeps the pairs that agreed and pairs every other node with the next node that
/// is not in a pair, left to right, so that the round merges about half.
fn pair_the_rest(merge: &mut [i8]) {
    let count = merge.len();
    let agreed: Vec<bool> = (0..count).map(|i| partner(merge, i).is_some()).collect();
    let mut waiting: Option<usize> = None;
    for i in 0..count {
        if agreed[i] {
            continue;
        }
        match waiting.take() {
            // Offsets are kept within an `i8`: a node further than that waits for the next.
            Some(w) if i - w <= i8::MAX as usize => {
                merge[w] = (i - w) as i8;
                merge[i] = -((i - w) as i8);
            }
            _ => {
                merge[i] = 0;
                waiting = Some(i);
            }
        }
    }
}

/// The primitives' leaf nodes in the order of obvhs's `sort_nodes_by_morton` for
/// 64-bit codes on one thread: the same codes, the same sorts, so the same order
/// (ties included). The nodes are made in that order, not made and then moved.
fn sorted_by_morton<T: Boundable>(primitives: &[T], scale: DVec3, offset: DVec3) -> Vec<Bvh2Node> {
    let mut mortons: Vec<Morton64> = primitives
        .iter()
        .enumerate()
        .map(|(index, p)| {
            let center = p.aabb().center().as_dvec3() * scale + offset;
            Morton64 { code: morton_encode_u64_unorm(center), index: index as u64 }
        })
        .collect();
    if primitives.len() <= 250_000 {
        mortons.sort_unstable_by_key(|m| m.code);
    } else {
        rdst::RadixSort::radix_sort_unstable(&mut mortons);
    }
    mortons.iter().map(|m| Bvh2Node::new(primitives[m.index as usize].aabb(), 1, m.index as u32)).collect()
}

#[derive(Clone, Copy)]
struct Morton64 {
    code: u64,
    index: u64,
}

impl rdst::RadixKey for Morton64 {
    const LEVELS: usize = 8;

    #[inline(always)]
    fn get_level(&self, level: usize) -> u8 {
        self.code.get_level(level)
    }
}

/// The costs of a node's window that its neighbours computed before it.
struct SearchCache([[f32; SEARCH_DISTANCE]; SEARCH_DISTANCE]);

impl Default for SearchCache {
    fn default() -> Self {
        SearchCache([[0.0; SEARCH_DISTANCE]; SEARCH_DISTANCE])
    }
}

impl SearchCache {
    fn back(&self, index: usize, other: usize) -> f32 {
        self.0[other % SEARCH_DISTANCE][index % SEARCH_DISTANCE]
    }

    fn front(&mut self, index: usize, other: usize) -> &mut f32 {
        &mut self.0[index % SEARCH_DISTANCE][other % SEARCH_DISTANCE]
    }

    fn find_best_node(&mut self, index: usize, nodes: &[Bvh2Node]) -> i8 {
        let mut best_node = index;
        let mut best_cost = f32::INFINITY;
        let begin = index - SEARCH_DISTANCE.min(index);
        let end = (index + SEARCH_DISTANCE + 1).min(nodes.len());
        for other in begin..index {
            let area = self.back(index, other);
            if area <= best_cost {
                best_node = other;
                best_cost = area;
            }
        }
        let our_aabb = nodes[index].aabb();
        for (other, node) in nodes.iter().enumerate().take(end).skip(index + 1) {
            let cost = our_aabb.union(node.aabb()).half_area();
            *self.front(index, other) = cost;
            if cost <= best_cost {
                best_node = other;
                best_cost = cost;
            }
        }
        (best_node as i64 - index as i64) as i8
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use obvhs::BvhBuildParams;
    use obvhs::ploc::{PlocBuilder, PlocSearchDistance, SortPrecision};

    fn boxes(centres: impl Iterator<Item = (f32, f32, f32, f32)>) -> Vec<Aabb> {
        centres.map(|(x, y, z, r)| Aabb::new([x - r, y - r, z - r].into(), [x + r, y + r, z + r].into())).collect()
    }

    fn rounds(bvh: &Bvh2) -> usize {
        bvh.max_depth
    }

    #[test]
    fn on_ordinary_scenes_the_tree_is_obvhs_own() {
        let params = BvhBuildParams::medium_build();
        for name in ["balls", "gears", "mount", "rings", "teapot", "tetra", "tree", "lattice", "shells", "jacks"] {
            let scene = crescendo_testkit::scene(&format!("spd/{name}.nff.gz"));
            let aggregate = crate::Aggregate::build(&scene);
            let aabbs: Vec<Aabb> = aggregate.leaves.iter().map(|l| l.prim().aabb()).collect();
            let ours = build(&aabbs);
            let theirs = PlocBuilder::with_capacity(aabbs.len()).build(
                PlocSearchDistance::Medium,
                &aabbs,
                (0..aabbs.len() as u32).collect(),
                SortPrecision::U64,
                params.search_depth_threshold,
            );
            assert_eq!(ours.primitive_indices, theirs.primitive_indices, "{name}");
            assert_eq!(ours.nodes.len(), theirs.nodes.len(), "{name}");
            for (a, b) in ours.nodes.iter().zip(&theirs.nodes) {
                assert_eq!((a.aabb(), a.prim_count, a.first_index), (b.aabb(), b.prim_count, b.first_index), "{name}");
            }
            assert_eq!(ours.max_depth, theirs.max_depth, "{name}");
        }
    }

    #[test]
    fn coincident_and_nested_boxes_take_a_logarithmic_number_of_rounds() {
        // 25,000 coincident spheres; boxes growing along the curve (each prefers its
        // left neighbour); a fan's long triangles, whose unions all tie at the top.
        let same = boxes((0..25_000).map(|_| (0.0, 0.0, 0.0, 1.0)));
        let nested = boxes((0..25_000).map(|i| (i as f32 * 1e-3, 0.0, 0.0, 1.0 + i as f32 * 1e-3)));
        let fan: Vec<Aabb> = (0..30_000)
            .map(|i| {
                let angle = |k: i32| std::f32::consts::TAU * k as f32 / 30_000.0;
                let (a, b) = (angle(i), angle(i + 1));
                let p =
                    [glam::Vec3A::X, glam::Vec3A::new(a.cos(), a.sin(), 0.0), glam::Vec3A::new(b.cos(), b.sin(), 0.0)];
                Aabb::new(p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]))
            })
            .collect();
        for (name, aabbs) in [("coincident", &same), ("nested", &nested), ("fan", &fan)] {
            let bvh = build(aabbs);
            assert_eq!(bvh.nodes.len(), 2 * aabbs.len() - 1, "{name}");
            let mut leaves: Vec<u32> = bvh.nodes.iter().filter(|n| n.is_leaf()).map(|n| n.first_index).collect();
            leaves.sort_unstable();
            assert_eq!(leaves, (0..aabbs.len() as u32).collect::<Vec<_>>(), "{name}: every primitive once");
            // Without the guard: thousands of rounds (one per pair merged).
            assert!(rounds(&bvh) <= 800, "{name}: {} rounds", rounds(&bvh));
        }
    }
}
