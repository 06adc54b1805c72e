//! Primitives as the intersection kernels see them: compact, precomputed, one enum.
mod cone;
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

    /// Outward (front) geometric unit normal at `p`, and barycentrics for triangles.
    pub(crate) fn normal_at(&self, p: Vec3A) -> (Vec3A, Option<(f32, f32)>) {
        match self {
            Prim::Triangle(t) => (t.normal(), Some(t.barycentric(p))),
            Prim::Sphere(s) => (s.normal_at(p), None),
            Prim::Cone(c) => (c.normal_at(p), None),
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
