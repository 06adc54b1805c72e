//! Degeneracy tests shared by the readers: when a camera, axis, polygon or triangle has
//! no direction or plane that a tracer could compute reliably in `f32`.
//!
//! NFF and OBJ drop (and count) what fails them; the native reader reports an error.
//! The tests work in `f64`, so that far-apart finite points cannot overflow to infinity.

use crate::{Camera, Shape};
use glam::{DVec3, Vec3};

/// How far from the origin a primitive's bounds may reach: the tracer squares
/// distances in `f32` (at most 3.4e38) and the BVH multiplies extents into
/// areas, so a sphere of radius 1e19 overflows both (and panicked in the BVH's
/// build).
pub const MAX_REACH: f64 = 1e18;

/// The largest coordinate, in magnitude, of a shape's bounding box, in `f64` so
/// that `centre + radius` cannot overflow.
pub(crate) fn reach(shape: &Shape) -> f64 {
    let far = |p: Vec3, r: f32| p.as_dvec3().abs().max_element() + r.abs() as f64;
    match shape {
        Shape::Sphere { center, radius, .. } => far(*center, *radius),
        Shape::Cone { base, base_radius, apex, apex_radius, .. } => {
            far(*base, *base_radius).max(far(*apex, *apex_radius))
        }
        Shape::Polygon { vertices } => vertices.iter().map(|v| far(*v, 0.0)).fold(0.0, f64::max),
        Shape::Triangle { vertices, .. } => vertices.iter().map(|v| far(*v, 0.0)).fold(0.0, f64::max),
    }
}

/// What a reader says of a shape past [`MAX_REACH`] (or not finite at all).
pub(crate) fn out_of_reach(what: &str, reach: f64) -> String {
    format!(
        "expected {what} within {MAX_REACH:e} of the origin (crescendo traces in f32), found one reaching {reach:.1e}"
    )
}

/// Relative size below which a length or area counts as zero: two points closer than
/// this fraction of their magnitude, or a polygon whose height is this fraction of its
/// extent, have no direction or plane.
pub(crate) const DEGENERATE: f64 = 1e-6;

/// Whether two points are too close to give a direction (a view, a cone's axis).
pub(crate) fn coincide(a: Vec3, b: Vec3) -> bool {
    let extent = a.abs().max(b.abs()).max_element() as f64;
    (b.as_dvec3() - a.as_dvec3()).length() <= DEGENERATE * extent
}

/// Whether two vectors span no plane: parallel, or one of them zero.
pub(crate) fn parallel(u: DVec3, v: DVec3) -> bool {
    u.cross(v).length() <= DEGENERATE * u.length() * v.length()
}

/// What keeps a camera from having an image plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum ViewFault {
    /// `at` is (nearly) `from`: there is no view direction.
    AtIsFrom,
    /// `up` is along the view direction, or zero.
    UpAlongView,
    /// `from` or `at` lies past [`MAX_REACH`]: the view direction overflows
    /// `f32` (3e38 to -3e38), the rays are NaN, and a session of them split
    /// every cell, its inclusion tests keeping every object (750 MB at 128 x 128).
    TooFar(f64),
}

/// Checks that a camera has a view direction and an `up` vector not along it.
pub(crate) fn check_view(camera: &Camera) -> Result<(), ViewFault> {
    let far = camera.from.as_dvec3().abs().max(camera.at.as_dvec3().abs()).max_element();
    if far > MAX_REACH {
        return Err(ViewFault::TooFar(far));
    }
    if coincide(camera.from, camera.at) {
        return Err(ViewFault::AtIsFrom);
    }
    let forward = camera.at.as_dvec3() - camera.from.as_dvec3();
    if parallel(camera.up.as_dvec3(), forward) {
        return Err(ViewFault::UpAlongView);
    }
    Ok(())
}

/// Whether a polygon has no plane: its area vector (Newell's sum, taken about the
/// first vertex to limit cancellation) is negligible next to the square of its extent
/// from that vertex. Collinear and coincident vertices both give this.
pub(crate) fn polygon_has_no_area(vertices: &[Vec3]) -> bool {
    let origin = vertices[0].as_dvec3();
    let relative = || vertices[1..].iter().map(move |v| v.as_dvec3() - origin);
    let mut twice_area = DVec3::ZERO;
    for (a, b) in relative().zip(relative().skip(1)) {
        twice_area += a.cross(b);
    }
    let extent_squared = relative().map(DVec3::length_squared).fold(0.0, f64::max);
    twice_area.length() <= DEGENERATE * extent_squared
}

/// Whether a triangle has no plane: its height is negligible next to its longest edge
/// (all three edges count, unlike [`polygon_has_no_area`]'s extent from the first
/// vertex). Non-finite vertices count as no area too.
pub(crate) fn triangle_has_no_area(vertices: [Vec3; 3]) -> bool {
    if !vertices.iter().all(|v| v.is_finite()) {
        return true;
    }
    let [a, b, c] = vertices.map(Vec3::as_dvec3);
    let twice_area = (b - a).cross(c - a).length();
    let longest_squared = [b - a, c - b, a - c].map(DVec3::length_squared).into_iter().fold(0.0, f64::max);
    twice_area <= DEGENERATE * longest_squared
}

/// A triangle's vertex normals made unit length, or `None` when one of them has no
/// direction: the triangle is then shaded flat.
pub(crate) fn unit_normals(n: [Vec3; 3]) -> Option<[Vec3; 3]> {
    Some([n[0].try_normalize()?, n[1].try_normalize()?, n[2].try_normalize()?])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coincident_points_and_parallel_vectors_are_relative_to_their_size() {
        assert!(coincide(Vec3::splat(1e6), Vec3::new(1e6, 1e6, 1e6 + 0.5)));
        assert!(!coincide(Vec3::ZERO, Vec3::splat(1e-20)));
        assert!(parallel(DVec3::Z, DVec3::new(0.0, 0.0, -3.0)));
        assert!(parallel(DVec3::ZERO, DVec3::X));
        assert!(!parallel(DVec3::X, DVec3::new(1.0, 1e-3, 0.0)));
    }

    #[test]
    fn a_camera_needs_a_direction_and_an_up_off_it() {
        let camera = Camera::default();
        assert_eq!(check_view(&camera), Ok(()));
        assert_eq!(check_view(&Camera { at: camera.from, ..camera.clone() }), Err(ViewFault::AtIsFrom));
        assert_eq!(check_view(&Camera { up: Vec3::Z, ..camera.clone() }), Err(ViewFault::UpAlongView));
        assert_eq!(check_view(&Camera { up: Vec3::ZERO, ..camera }), Err(ViewFault::UpAlongView));
    }

    #[test]
    fn polygons_and_triangles_without_area() {
        let (o, x, y) = (Vec3::ZERO, Vec3::X, Vec3::Y);
        assert!(!polygon_has_no_area(&[o, x, x + y, y]));
        assert!(polygon_has_no_area(&[o, x, 2.0 * x, 3.0 * x]));
        assert!(!triangle_has_no_area([o, x, y]));
        assert!(triangle_has_no_area([o, x, o]));
        assert!(triangle_has_no_area([o, x, Vec3::new(f32::INFINITY, 0.0, 0.0)]));
        assert_eq!(unit_normals([2.0 * x, y, -y]), Some([x, y, -y]));
        assert_eq!(unit_normals([x, Vec3::ZERO, y]), None);
    }
}
