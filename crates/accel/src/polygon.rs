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

/// Ear clipping on a counter-clockwise polygon: O(n^2), fine for NFF's polygons
/// (the largest in SPD has 144 vertices).
fn ear_clip(p: &[DVec2]) -> Vec<[u32; 3]> {
    let mut idx: Vec<u32> = (0..p.len() as u32).collect();
    let mut out = Vec::with_capacity(p.len() - 2);
    let mut guard = 0;
    while idx.len() > 3 && guard < 2 * p.len() * p.len() {
        guard += 1;
        let m = idx.len();
        let ear = (0..m).find(|&k| {
            let (a, b, c) = (idx[(k + m - 1) % m], idx[k], idx[(k + 1) % m]);
            let (pa, pb, pc) = (p[a as usize], p[b as usize], p[c as usize]);
            cross(pa, pb, pc) > 0.0
                && idx.iter().all(|&o| o == a || o == b || o == c || !in_triangle(p[o as usize], pa, pb, pc))
        });
        // A polygon with no ear is not simple (self-touching); clip its most
        // convex corner so every input still yields triangles.
        let k = ear.unwrap_or_else(|| {
            (0..m)
                .max_by(|&x, &y| {
                    let cx = cross(p[idx[(x + m - 1) % m] as usize], p[idx[x] as usize], p[idx[(x + 1) % m] as usize]);
                    let cy = cross(p[idx[(y + m - 1) % m] as usize], p[idx[y] as usize], p[idx[(y + 1) % m] as usize]);
                    cx.total_cmp(&cy)
                })
                .unwrap_or(0)
        });
        out.push([idx[(k + m - 1) % m], idx[k], idx[(k + 1) % m]]);
        idx.remove(k);
    }
    if idx.len() == 3 {
        out.push([idx[0], idx[1], idx[2]]);
    }
    out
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

    #[test]
    fn degenerate_polygon_gives_nothing() {
        assert!(triangulate(&[Vec3::ZERO, Vec3::X, Vec3::X * 2.0]).is_empty());
        assert!(triangulate(&[Vec3::ZERO, Vec3::X]).is_empty());
    }
}
