use super::{MISS, Sidedness, gamma};
use glam::Vec3A;
use obvhs::{aabb::Aabb, ray::Ray};

/// A triangle stored as one vertex and two edges (Möller–Trumbore's layout).
/// Its front face is the side `e1 x e2` points to.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Triangle {
    pub v0: Vec3A,
    pub e1: Vec3A,
    pub e2: Vec3A,
}

impl Triangle {
    pub fn new(a: Vec3A, b: Vec3A, c: Vec3A) -> Self {
        Triangle { v0: a, e1: b - a, e2: c - a }
    }

    /// Distance to an accepted hit in `(ray.tmin, ray.tmax)`, or `MISS`.
    ///
    /// Branch-free: which of a leaf's triangles a ray misses, and by which test,
    /// follows no pattern a predictor can learn, so every test is evaluated and
    /// the verdicts are combined.
    #[inline(always)]
    pub fn intersect(&self, ray: &Ray, sides: Sidedness) -> f32 {
        let p = ray.direction.cross(self.e2);
        // det = -dot(dir, e1 x e2): positive when the ray meets the front face.
        let det = self.e1.dot(p);
        let facing = match sides {
            Sidedness::Front => det > 0.0,
            Sidedness::Back => det < 0.0,
            Sidedness::Both => det != 0.0,
        };
        let inv = 1.0 / det;
        let s = ray.origin - self.v0;
        let u = s.dot(p) * inv;
        let q = s.cross(self.e1);
        let v = ray.direction.dot(q) * inv;
        let t = self.e2.dot(q) * inv;
        let beyond = (v < 0.0) | (u + v > 1.0);
        if facing & (0.0..=1.0).contains(&u) & !beyond & (t > ray.tmin) & (t < ray.tmax) { t } else { MISS }
    }

    /// Weights `(u, v)` of the second and third vertex at a point on the triangle.
    pub fn barycentric(&self, p: Vec3A) -> (f32, f32) {
        let d = p - self.v0;
        let (d11, d12, d22) = (self.e1.dot(self.e1), self.e1.dot(self.e2), self.e2.dot(self.e2));
        let (d1, d2) = (d.dot(self.e1), d.dot(self.e2));
        let inv = 1.0 / (d11 * d22 - d12 * d12);
        ((d22 * d1 - d12 * d2) * inv, (d11 * d2 - d12 * d1) * inv)
    }

    /// The point of the triangle's plane at weights `(u, v)`, and a bound on each
    /// coordinate's distance from the true plane.
    pub fn point_at(&self, (u, v): (f32, f32)) -> (Vec3A, Vec3A) {
        let (a, b) = (self.e1 * u, self.e2 * v);
        (self.v0 + (a + b), (self.v0.abs() + a.abs() + b.abs()) * gamma(5))
    }

    pub fn normal(&self) -> Vec3A {
        self.e1.cross(self.e2).normalize()
    }

    pub fn aabb(&self) -> Aabb {
        let (b, c) = (self.v0 + self.e1, self.v0 + self.e2);
        Aabb::new(self.v0.min(b).min(c), self.v0.max(b).max(c))
    }
}
