//! The quadrics' distances against the same intersection in `f64`, for rays from
//! 1 to 100 000 times a primitive's size away.
use super::{Cone, MISS, Sidedness, Sphere};
use glam::{DVec3, Vec3A};
use obvhs::ray::Ray;

/// The largest error in a distance the tests accept, for hits clear of grazing,
/// relative to the distance or to the primitive's size, whichever is larger.
/// 2^-17: some hundred units in the last place.
const BOUND: f64 = 1.0 / 131072.0;

/// How far from grazing (tangent to a silhouette, or at a cone's end) a ray must
/// pass to be checked: a ten-thousandth of the primitive's size, and 2^-20 of its
/// distance, some sixteen units in the last place of the coordinates, within which
/// `f32` positions themselves do not say which side of a silhouette a ray is on.
fn band(size: f64, distance: f64) -> f64 {
    1e-4 * size + distance / 1048576.0
}

/// Whether `a t^2 + 2 b t + c`'s roots (real or not) are so close that the ray
/// passes within `band` of grazing a quadric of radius about `size`: roots a gap
/// `g` apart mean the ray passes some `g^2 / 8 size` inside the silhouette.
fn grazes(a: f64, b: f64, c: f64, size: f64, band: f64) -> bool {
    let gap_squared = 4.0 * (b * b - a * c) / (a * a);
    gap_squared.abs() < 8.0 * size * band
}

fn d(v: Vec3A) -> DVec3 {
    DVec3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// A ray from `ratio` times a primitive's size away, and the primitive's centre.
struct Case {
    ratio: f32,
    size: f32,
    center: Vec3A,
    ray: Ray,
}

/// `count` rays from `ratio * size` away (`ratio` log-uniform from 1 to 1e5,
/// `size` from 0.01 to 100) towards a point within 1.3 `size` of a center placed
/// up to as far from the world's origin.
fn cases(seed: u64, count: usize) -> Vec<Case> {
    let mut random = crescendo_testkit::numbers(seed);
    (0..count)
        .map(|_| {
            let ratio = 10f32.powf(5.0 * random()).max(1.05);
            let size = 10f32.powf(random() * 4.0 - 2.0);
            let spread = size * ratio;
            let center = (Vec3A::new(random(), random(), random()) - 0.5) * spread;
            let origin = center + unit(&mut random) * spread;
            let target = center + unit(&mut random) * (size * 1.3 * random());
            let ray = Ray::new(origin, (target - origin).normalize(), 0.0, f32::INFINITY);
            Case { ratio, size, center, ray }
        })
        .collect()
}

fn unit(random: &mut impl FnMut() -> f32) -> Vec3A {
    crescendo_testkit::unit_vector(random).into()
}

/// The roots of `a t^2 + 2 b t + c` in `f64`, nearest first.
fn roots(a: f64, b: f64, c: f64) -> Option<(f64, f64)> {
    let disc = b * b - a * c;
    (disc >= 0.0).then(|| {
        let q = -b - if b > 0.0 { 1.0 } else { -1.0 } * disc.sqrt();
        let (x, y) = (q / a, c / q);
        (x.min(y), x.max(y))
    })
}

/// Checks `got` against `expected` (infinite for a miss), counting hits.
fn check(k: usize, case: &Case, got: f32, expected: f64, hits: &mut usize, worst: &mut f64) {
    if expected.is_infinite() {
        assert_eq!(got, MISS, "case {k}, ratio {}: f64 misses, f32 hits at {got}", case.ratio);
        return;
    }
    let error = (got as f64 - expected).abs() / expected.max(case.size as f64);
    assert!(error <= BOUND, "case {k}, ratio {}: f32 {got}, f64 {expected}, relative error {error:e}", case.ratio);
    *worst = worst.max(error);
    *hits += 1;
}

#[test]
fn sphere_distances_agree_with_f64_at_any_distance() {
    let (mut checked, mut hits, mut worst) = (0, 0, 0.0f64);
    for (k, case) in cases(21, 40_000).iter().enumerate() {
        let sphere = Sphere { center: case.center, radius: case.size };
        let sides = [Sidedness::Front, Sidedness::Both][k % 2];
        let got = sphere.intersect(&case.ray, sides);
        // The same sphere and ray in f64, solved from the ray's closest approach.
        let (o, dir, r) = (d(case.ray.origin), d(case.ray.direction), case.size as f64);
        let a = dir.length_squared();
        let along = (d(case.center) - o).dot(dir) / a;
        let c = (o + dir * along - d(case.center)).length_squared() - r * r;
        if grazes(a, 0.0, c, r, band(r, along.abs())) {
            continue;
        }
        checked += 1;
        let expected = match roots(a, 0.0, c) {
            Some((near, _)) if along + near > 0.0 => along + near,
            Some((_, far)) if sides == Sidedness::Both && along + far > 0.0 => along + far,
            _ => f64::INFINITY,
        };
        check(k, case, got, expected, &mut hits, &mut worst);
    }
    assert!(hits > 10_000 && checked > 30_000, "{hits} hits of {checked} rays checked");
    assert!(worst > 0.0, "every distance exact: the cases test nothing");
}

#[test]
fn cone_distances_agree_with_f64_at_any_distance() {
    let mut random = crescendo_testkit::numbers(22);
    let (mut checked, mut hits, mut worst) = (0, 0, 0.0f64);
    for (k, case) in cases(23, 40_000).iter().enumerate() {
        let axis = unit(&mut random);
        let (base, apex) = (case.center - axis * case.size, case.center + axis * case.size);
        let r1 = if k % 3 == 0 { case.size * random() } else { case.size * 0.5 };
        let cone = Cone::new(base, case.size * (0.2 + 0.8 * random()), apex, r1);
        let sides = [Sidedness::Front, Sidedness::Both][k % 2];
        let got = cone.intersect(&case.ray, sides);

        // The same cone in f64, solved from the ray's point nearest its centre.
        let (o, dir) = (d(case.ray.origin), d(case.ray.direction));
        let (base, axis) = (d(cone.base), d(cone.axis));
        let (h, r0, slope, size) = (cone.height as f64, cone.base_radius as f64, cone.slope as f64, case.size as f64);
        let along = (d(case.center) - o).dot(dir) / dir.length_squared();
        let start = o + dir * along;
        let co = start - base;
        let (oy, dy) = (co.dot(axis), dir.dot(axis));
        let (op, dp) = (co - axis * oy, dir - axis * dy);
        let (rr, rk) = (r0 + slope * oy, slope * dy);
        let a = dp.length_squared() - rk * rk;
        let (b, c) = (op.dot(dp) - rr * rk, op.length_squared() - rr * rr);
        let band = band(size, along.abs());
        // Along a generator line the quadratic has one root, and no gap to measure.
        if a.abs() < 1e-3 || grazes(a, b, c, size, band) {
            continue;
        }
        let mut expected = f64::INFINITY;
        let mut near_an_end = false;
        for t in roots(a, b, c).map_or(vec![], |(near, far)| vec![near, far]) {
            let y = oy + t * dy;
            near_an_end |= y.abs() < band || (y - h).abs() < band || (along + t).abs() < band;
            let radial = (start + dir * t - base - axis * y).normalize();
            let front = dir.dot((radial - axis * slope).normalize()) < 0.0;
            let on_cone = (0.0..=h).contains(&y) && rr + rk * t >= 0.0;
            if expected.is_infinite() && along + t > 0.0 && on_cone && (front || sides == Sidedness::Both) {
                expected = along + t;
            }
        }
        if near_an_end {
            continue;
        }
        checked += 1;
        check(k, case, got, expected, &mut hits, &mut worst);
    }
    assert!(hits > 5_000 && checked > 20_000, "{hits} hits of {checked} rays checked");
    assert!(worst > 0.0, "every distance exact: the cases test nothing");
}
