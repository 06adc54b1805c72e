//! Primitives as the intersection kernels see them: compact, precomputed, one enum.
mod cone;
#[cfg(test)]
mod precision;
mod sphere;
mod triangle;

pub(crate) use cone::Cone;
pub(crate) use sphere::Sphere;
pub(crate) use triangle::Triangle;

use glam::Vec3A;
use obvhs::{Boundable, aabb::Aabb, ray::Ray};

/// Which faces of a surface a ray can hit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sidedness {
    /// Only where the ray arrives against the outward (front) normal.
    Front,
    /// Only from inside (NFF's negative radius).
    Back,
    /// Both faces (two-sided and transmitting surfaces).
    Both,
}

impl Sidedness {
    /// Whether a hit whose outward normal makes `cos = dot(dir, n)` with the ray is kept.
    #[inline(always)]
    pub(crate) fn accepts(self, cos: f32) -> bool {
        match self {
            Sidedness::Front => cos < 0.0,
            Sidedness::Back => cos > 0.0,
            Sidedness::Both => true,
        }
    }
}

#[derive(Clone, Copy, Debug)]
pub(crate) enum Prim {
    Triangle(Triangle),
    Sphere(Sphere),
    Cone(Cone),
}

/// The distance kernels report for no hit.
pub(crate) const MISS: f32 = f32::INFINITY;

/// Higham's bound on the relative rounding error of `n` chained `f32`
/// operations, `n u / (1 - n u)` with `u` the unit roundoff (as pbrt's `gamma`).
#[inline(always)]
pub(crate) const fn gamma(n: u32) -> f32 {
    let nu = n as f32 * (f32::EPSILON * 0.5);
    nu / (1.0 - nu)
}

impl Prim {
    /// Distance to the nearest accepted hit in `(ray.tmin, ray.tmax)`, or `MISS`.
    #[inline(always)]
    pub(crate) fn intersect(&self, ray: &Ray, sides: Sidedness) -> f32 {
        match self {
            Prim::Triangle(t) => t.intersect(ray, sides),
            Prim::Sphere(s) => s.intersect(ray, sides),
            Prim::Cone(c) => c.intersect(ray, sides),
        }
    }

    /// The surface at `p`, a point the ray's distance puts near it: `p` moved onto
    /// the surface, a bound on each of its coordinates' rounding error, the
    /// outward (front) geometric unit normal, and barycentrics for triangles.
    ///
    /// `origin + t * direction` is off the surface by the rounding of `t`, which
    /// grows with the distance travelled; the point recomputed from the surface's
    /// own description is off only by the rounding of its coordinates, which is
    /// what lets rays leave it by an offset that no distance makes too small.
    pub(crate) fn surface_at(&self, p: Vec3A) -> (Vec3A, Vec3A, Vec3A, Option<(f32, f32)>) {
        match self {
            Prim::Triangle(t) => {
                let uv = t.barycentric(p);
                let (p, error) = t.point_at(uv);
                (p, error, t.normal(), Some(uv))
            }
            Prim::Sphere(s) => {
                let (p, error) = s.refine(p);
                (p, error, s.normal_at(p), None)
            }
            Prim::Cone(c) => {
                let (p, error) = c.refine(p);
                (p, error, c.normal_at(p), None)
            }
        }
    }
}

impl Boundable for Prim {
    fn aabb(&self) -> Aabb {
        match self {
            Prim::Triangle(t) => t.aabb(),
            Prim::Sphere(s) => s.aabb(),
            Prim::Cone(c) => c.aabb(),
        }
    }
}
