//! Planar polygons to triangles, keeping the winding (and so the front side).
use glam::{DVec2, DVec3, Vec3};

/// Triangulates a planar simple polygon, convex or not, into index triples
/// whose winding matches the polygon's. Returns no triangles for a polygon of
/// zero area. Convex polygons become fans; others are ear-clipped.
pub fn triangulate(vertices: &[Vec3]) -> Vec<[u32; 3]> {
    let Some(flat) = flatten(vertices) else { return Vec::new() };
    if convex(&flat) {
        return (1..vertices.len() as u32 - 1).map(|k| [0, k, k + 1]).collect();
    }
    ear_clip(&flat)
}

/// Whether a planar polygon is convex: no corner turns clockwise about its
/// normal, and the turns add up to one full turn, which rules out self-crossing
/// stars. A polygon of no area counts as convex. The one test for the
/// triangulation and for the inclusion test's covering objects.
pub(crate) fn is_convex(vertices: &[Vec3]) -> bool {
    flatten(vertices).is_none_or(|flat| convex(&flat))
}

/// The polygon projected onto the plane of the two axes its normal is least
/// aligned with, ordered so that counter-clockwise about the normal stays
/// counter-clockwise; `None` for fewer than three vertices or no area.
fn flatten(vertices: &[Vec3]) -> Option<Vec<DVec2>> {
    if vertices.len() < 3 {
        return None;
    }
    let pts: Vec<DVec3> = vertices.iter().map(|v| v.as_dvec3()).collect();
    let normal = newell_normal(&pts);
    if normal.length_squared() == 0.0 {
        return None;
    }
    let drop = normal.abs().max_position();
    let (i, j) = [(1, 2), (2, 0), (0, 1)][drop];
    let flip = normal[drop] < 0.0;
    Some(pts.iter().map(|p| if flip { DVec2::new(p[j], p[i]) } else { DVec2::new(p[i], p[j]) }).collect())
}

/// [`is_convex`] on a counter-clockwise projection.
fn convex(p: &[DVec2]) -> bool {
    let n = p.len();
    if !(0..n).all(|k| cross(p[k], p[(k + 1) % n], p[(k + 2) % n]) >= 0.0) {
        return false;
    }
    // Repeated vertices have no edge between them, and no turn to count.
    let mut q = p.to_vec();
    q.dedup();
    while q.len() > 1 && q.first() == q.last() {
        q.pop();
    }
    let m = q.len();
    let turning: f64 = (0..m)
        .map(|k| {
            let (u, v) = (q[(k + 1) % m] - q[k], q[(k + 2) % m] - q[(k + 1) % m]);
            u.perp_dot(v).atan2(u.dot(v))
        })
        .sum();
    (turning - std::f64::consts::TAU).abs() < 1e-3
}

/// Newell's method: robust for any planar polygon, with its length = 2 * area.
fn newell_normal(p: &[DVec3]) -> DVec3 {
    let mut n = DVec3::ZERO;
    for (k, a) in p.iter().enumerate() {
        let b = p[(k + 1) % p.len()];
        n += DVec3::new((a.y - b.y) * (a.z + b.z), (a.z - b.z) * (a.x + b.x), (a.x - b.x) * (a.y + b.y));
    }
    n
}

fn cross(o: DVec2, a: DVec2, b: DVec2) -> f64 {
    (a - o).perp_dot(b - o)
}

/// Polygons up to this many vertices are clipped first ear first (the
/// triangles SPD's images were measured with); larger ones lap by lap.
const FIRST_EAR_ORDER: usize = 1024;

/// Ear clipping on a counter-clockwise polygon. The vertices sit in a grid of
/// about one a cell, so an ear test looks at the vertices near the ear only.
/// Up to [`FIRST_EAR_ORDER`] vertices, the first ear in the vertices' order is
/// clipped, then the search goes on from the ear's neighbour before it: for a
/// simple polygon no corner before that neighbour can have become an ear (a
/// triangle that held a vertex still holds a reflex one), so this clips what
/// scanning from the first vertex every time would. That order fans a convex
/// run from one vertex, triangles that grow to span the polygon; so larger
/// polygons go on past the ear's neighbour after it, clipping every other
/// corner of a lap, and the triangles of a lap stay apart: about n log n steps
/// in all. A polygon with no ear is not simple
/// (self-touching): its most convex corner is clipped, so that every input still
/// yields triangles; one that keeps the search going past `n log n` steps
/// (a tangle of crossings) has its remaining corners fanned from its first.
fn ear_clip(p: &[DVec2]) -> Vec<[u32; 3]> {
    ear_clip_counted(p).0
}

/// [`ear_clip`], and the steps it took of its budget.
fn ear_clip_counted(p: &[DVec2]) -> (Vec<[u32; 3]>, u64) {
    let n = p.len();
    let mut next: Vec<u32> = (0..n).map(|k| ((k + 1) % n) as u32).collect();
    let mut prev: Vec<u32> = (0..n).map(|k| ((k + n - 1) % n) as u32).collect();
    let grid = Grid::new(p);
    let mut removed = vec![false; n];
    let mut out = Vec::with_capacity(n - 2);
    // A small polygon's ear test looks at every vertex.
    let allowed = if n <= FIRST_EAR_ORDER { 64 * (n * n) as u64 } else { 16 * n as u64 * (1 + n.ilog2() as u64) };
    let mut budget = allowed;
    let (mut head, mut cur, mut remaining, mut scanned) = (0u32, 0u32, n, 0);
    let corner = |k: u32, prev: &[u32], next: &[u32]| (prev[k as usize], k, next[k as usize]);
    while remaining > 3 {
        let clip = if budget == 0 {
            break;
        } else if scanned >= remaining {
            // A lap without an ear: the most convex corner, the last of equals.
            let mut best = (f64::NEG_INFINITY, head);
            let mut k = head;
            for _ in 0..remaining {
                let (a, b, c) = corner(k, &prev, &next);
                let turn = cross(p[a as usize], p[b as usize], p[c as usize]);
                if turn >= best.0 {
                    best = (turn, k);
                }
                k = next[k as usize];
            }
            budget = budget.saturating_sub(remaining as u64);
            best.1
        } else {
            let (a, b, c) = corner(cur, &prev, &next);
            let (pa, pb, pc) = (p[a as usize], p[b as usize], p[c as usize]);
            let ear = cross(pa, pb, pc) > 0.0
                && grid.none_in([pa, pb, pc], &mut budget, |o| {
                    !removed[o as usize] && o != a && o != b && o != c && in_triangle(p[o as usize], pa, pb, pc)
                });
            if !ear {
                cur = next[cur as usize];
                scanned += 1;
                continue;
            }
            cur
        };
        let (a, b, c) = corner(clip, &prev, &next);
        out.push([a, b, c]);
        removed[b as usize] = true;
        next[a as usize] = c;
        prev[c as usize] = a;
        remaining -= 1;
        cur = if n > FIRST_EAR_ORDER {
            next[c as usize]
        } else if b == head {
            // Clipping the first vertex makes the next one first.
            c
        } else {
            a
        };
        if b == head {
            head = c;
        }
        scanned = 0;
    }
    // The last triangle, or the fan of a tangle.
    let first = head;
    let mut k = next[first as usize];
    for _ in 0..remaining - 2 {
        let after = next[k as usize];
        out.push([first, k, after]);
        k = after;
    }
    (out, allowed - budget)
}

/// The polygon's vertices bucketed by a uniform grid over their bounds, about
/// one a cell.
struct Grid {
    min: DVec2,
    /// Cells per unit length, along x and y.
    scale: DVec2,
    size: [usize; 2],
    /// Cell `i`'s vertices are `vertices[starts[i]..starts[i + 1]]`.
    starts: Vec<u32>,
    vertices: Vec<u32>,
}

impl Grid {
    /// One cell holding every vertex for polygons of up to [`FIRST_EAR_ORDER`]
    /// vertices, so that their ear tests see every vertex, as they always did.
    fn new(p: &[DVec2]) -> Grid {
        let (min, max) = p.iter().fold((p[0], p[0]), |(lo, hi), &q| (lo.min(q), hi.max(q)));
        let extent = (max - min).max(DVec2::splat(f64::MIN_POSITIVE));
        let side = (extent.x * extent.y / p.len() as f64).sqrt();
        let cells = |e: f64| ((e / side).ceil() as usize).clamp(1, p.len());
        let size = if p.len() <= FIRST_EAR_ORDER { [1, 1] } else { [cells(extent.x), cells(extent.y)] };
        let scale = DVec2::new(size[0] as f64, size[1] as f64) / extent;
        let mut grid = Grid { min, scale, size, starts: vec![0; size[0] * size[1] + 1], vertices: vec![0; p.len()] };
        let cell: Vec<usize> = p.iter().map(|&q| grid.cell_of(q)).collect();
        for &c in &cell {
            grid.starts[c + 1] += 1;
        }
        for i in 1..grid.starts.len() {
            grid.starts[i] += grid.starts[i - 1];
        }
        let mut fill = grid.starts.clone();
        for (k, &c) in cell.iter().enumerate() {
            grid.vertices[fill[c] as usize] = k as u32;
            fill[c] += 1;
        }
        grid
    }

    fn coordinates(&self, q: DVec2) -> [usize; 2] {
        let f = (q - self.min) * self.scale;
        [(f.x.max(0.0) as usize).min(self.size[0] - 1), (f.y.max(0.0) as usize).min(self.size[1] - 1)]
    }

    fn cell_of(&self, q: DVec2) -> usize {
        let [x, y] = self.coordinates(q);
        y * self.size[0] + x
    }

    /// Whether no vertex in the cells the triangle `t` overlaps passes `inside`
    /// (with a margin for the rounding); each vertex
    /// looked at costs a unit of `budget`.
    fn none_in(&self, t: [DVec2; 3], budget: &mut u64, mut inside: impl FnMut(u32) -> bool) -> bool {
        let (lo, hi) = (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]));
        let ([_, y0], [_, y1]) = (self.coordinates(lo), self.coordinates(hi));
        for y in y0..=y1 {
            // The triangle's span across the row: its corners in the row and its
            // edges' crossings of the row's bounds.
            let band = [self.min.y + y as f64 / self.scale.y, self.min.y + (y + 1) as f64 / self.scale.y];
            let (mut left, mut right) = (f64::INFINITY, f64::NEG_INFINITY);
            for (k, &a) in t.iter().enumerate() {
                if a.y >= band[0] && a.y <= band[1] {
                    (left, right) = (left.min(a.x), right.max(a.x));
                }
                let b = t[(k + 1) % 3];
                for edge in band {
                    if (a.y - edge) * (b.y - edge) < 0.0 {
                        let x = a.x + (b.x - a.x) * (edge - a.y) / (b.y - a.y);
                        (left, right) = (left.min(x), right.max(x));
                    }
                }
            }
            if left > right {
                (left, right) = (lo.x, hi.x);
            }
            let margin = 1e-9 * (hi.x - lo.x).max(hi.y - lo.y);
            let x0 = self.coordinates(DVec2::new(left - margin, lo.y))[0];
            let x1 = self.coordinates(DVec2::new(right + margin, lo.y))[0];
            let row = y * self.size[0];
            let span = &self.vertices[self.starts[row + x0] as usize..self.starts[row + x1 + 1] as usize];
            *budget = budget.saturating_sub(span.len() as u64 + 1);
            if span.iter().any(|&o| inside(o)) {
                return false;
            }
        }
        true
    }
}

fn in_triangle(q: DVec2, a: DVec2, b: DVec2, c: DVec2) -> bool {
    cross(a, b, q) >= 0.0 && cross(b, c, q) >= 0.0 && cross(c, a, q) >= 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area(v: &[Vec3], tris: &[[u32; 3]]) -> f32 {
        tris.iter()
            .map(|t| {
                let (a, b, c) = (v[t[0] as usize], v[t[1] as usize], v[t[2] as usize]);
                (b - a).cross(c - a).z * 0.5
            })
            .sum()
    }

    #[test]
    fn convex_quad_is_a_fan_with_its_winding() {
        let v = [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
        let t = triangulate(&v);
        assert_eq!(t, vec![[0, 1, 2], [0, 2, 3]]);
        assert!((area(&v, &t) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn clockwise_polygon_keeps_clockwise_triangles() {
        let v = [Vec3::ZERO, Vec3::Y, Vec3::new(1.0, 1.0, 0.0), Vec3::X];
        assert!((area(&v, &triangulate(&v)) + 1.0).abs() < 1e-6);
    }

    #[test]
    fn non_convex_polygon_is_covered_exactly() {
        // An L shape of area 3, and a 12-point star-like gear outline.
        let l = [(0., 0.), (2., 0.), (2., 1.), (1., 1.), (1., 2.), (0., 2.)].map(|(x, y)| Vec3::new(x, y, 0.0));
        let t = triangulate(&l);
        assert_eq!(t.len(), 4);
        assert!((area(&l, &t) - 3.0).abs() < 1e-6);
        let gear: Vec<Vec3> = (0..12)
            .map(|k| {
                let a = k as f32 * std::f32::consts::TAU / 12.0;
                let r = if k % 2 == 0 { 1.0 } else { 0.6 };
                Vec3::new(r * a.cos(), r * a.sin(), 0.0)
            })
            .collect();
        let t = triangulate(&gear);
        assert_eq!(t.len(), 10);
        let exact: f32 = (0..12)
            .map(|k| {
                let (a, b) = (gear[k], gear[(k + 1) % 12]);
                0.5 * (a.x * b.y - b.x * a.y)
            })
            .sum();
        assert!((area(&gear, &t) - exact).abs() < 1e-5);
    }

    #[test]
    fn a_star_is_not_convex_and_is_ear_clipped() {
        // A pentagram: every corner turns left, twice round in all.
        let star: Vec<Vec3> = (0..5)
            .map(|k| {
                let a = (2 * k) as f32 * std::f32::consts::TAU / 5.0;
                Vec3::new(a.cos(), a.sin(), 0.0)
            })
            .collect();
        assert!(!is_convex(&star));
        assert_ne!(triangulate(&star), vec![[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
        let pentagon: Vec<Vec3> = (0..5)
            .map(|k| {
                let a = k as f32 * std::f32::consts::TAU / 5.0;
                Vec3::new(a.cos(), a.sin(), 0.0)
            })
            .collect();
        assert!(is_convex(&pentagon));
        // A collinear vertex keeps a square convex.
        assert!(is_convex(&[Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::new(0.5, 1.0, 0.0), Vec3::Y]));
    }

    /// The ear clipping before the grid: the first ear from the first vertex,
    /// every time, testing every vertex.
    fn quadratic_ear_clip(p: &[DVec2]) -> Vec<[u32; 3]> {
        let mut idx: Vec<u32> = (0..p.len() as u32).collect();
        let mut out = Vec::new();
        while idx.len() > 3 {
            let m = idx.len();
            let corner = |k: usize| (idx[(k + m - 1) % m], idx[k], idx[(k + 1) % m]);
            let turn = |k: usize| {
                let (a, b, c) = corner(k);
                cross(p[a as usize], p[b as usize], p[c as usize])
            };
            let ear = (0..m).find(|&k| {
                let (a, b, c) = corner(k);
                let (pa, pb, pc) = (p[a as usize], p[b as usize], p[c as usize]);
                turn(k) > 0.0
                    && idx.iter().all(|&o| o == a || o == b || o == c || !in_triangle(p[o as usize], pa, pb, pc))
            });
            let k = ear.unwrap_or_else(|| (0..m).max_by(|&x, &y| turn(x).total_cmp(&turn(y))).unwrap());
            let (a, b, c) = corner(k);
            out.push([a, b, c]);
            idx.remove(k);
        }
        out.push([idx[0], idx[1], idx[2]]);
        out
    }

    /// `n` points round the origin, at radii alternately 1 and `inner` (`seed`
    /// 0), or at random between `inner` and 1.
    fn star(n: usize, inner: f64, seed: u64) -> Vec<DVec2> {
        let mut random = crescendo_testkit::numbers(seed);
        (0..n)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / n as f64;
                let r = if seed == 0 { [1.0, inner][k % 2] } else { inner + (1.0 - inner) * random() as f64 };
                DVec2::new(r * a.cos(), r * a.sin())
            })
            .collect()
    }

    #[test]
    fn the_grid_clips_the_ears_that_testing_every_vertex_clips() {
        for seed in 1..200 {
            let p = star(3 + seed as usize % 90, 0.2, seed);
            assert_eq!(ear_clip(&p), quadratic_ear_clip(&p), "seed {seed}");
        }
        // SPD's non-convex polygons (gears' teeth), as the aggregate flattens them.
        let scene = crescendo_testkit::scene("spd/gears.nff.gz");
        let mut non_convex = 0;
        for object in &scene.objects {
            if let crescendo_scene::Shape::Polygon { vertices } = &object.shape {
                let flat = flatten(vertices).unwrap();
                if !convex(&flat) {
                    non_convex += 1;
                    assert_eq!(ear_clip(&flat), quadratic_ear_clip(&flat));
                }
            }
        }
        assert!(non_convex > 0);
    }

    #[test]
    fn large_polygons_clip_in_about_n_log_n_steps() {
        // Gears of 100,000 teeth, a circle whose rounding makes some corners turn
        // right, random radii: each covered exactly, in 5-9 n log2 n steps (the
        // quadratic clipping took some n^2 / 2). A hedgehog of long spikes takes
        // 11 (a spike's ear test crosses sqrt(n) cells): still within the budget.
        let circle: Vec<DVec2> = (0..200_000)
            .map(|k| {
                let a = (k as f32 * std::f32::consts::TAU / 200_000.0) as f64;
                DVec2::new(a.cos() as f32 as f64, a.sin() as f32 as f64)
            })
            .collect();
        let polygons = [
            ("gears", star(200_000, 0.9, 0), 10),
            ("circle", circle, 10),
            ("random", star(200_000, 0.9, 7), 10),
            ("hedgehog", star(200_000, 0.6, 0), 16),
        ];
        for (name, p, most) in polygons {
            let (triangles, steps) = ear_clip_counted(&p);
            assert_eq!(triangles.len(), p.len() - 2, "{name}");
            let n = p.len() as u64;
            assert!(steps < most * n * n.ilog2() as u64, "{name}: {steps} steps");
            let area = |t: &[u32; 3]| 0.5 * cross(p[t[0] as usize], p[t[1] as usize], p[t[2] as usize]);
            let exact: f64 = (0..p.len()).map(|k| 0.5 * p[k].perp_dot(p[(k + 1) % p.len()])).sum();
            let total: f64 = triangles.iter().map(area).sum();
            assert!((total - exact).abs() < 1e-9 * exact.abs(), "{name}: {total} against {exact}");
            assert!(triangles.iter().all(|t| area(t) >= 0.0), "{name}: a triangle turned over");
        }
    }

    #[test]
    fn degenerate_polygon_gives_nothing() {
        assert!(triangulate(&[Vec3::ZERO, Vec3::X, Vec3::X * 2.0]).is_empty());
        assert!(triangulate(&[Vec3::ZERO, Vec3::X]).is_empty());
    }
}
