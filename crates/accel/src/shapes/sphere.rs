use super::{MISS, Sidedness};
use glam::Vec3A;
use obvhs::{aabb::Aabb, ray::Ray};

#[derive(Clone, Copy, Debug)]
pub(crate) struct Sphere {
    pub center: Vec3A,
    pub radius: f32,
}

impl Sphere {
    /// The near root is where the ray enters (front face), the far root where it
    /// leaves (back face), so sidedness picks a root without computing normals.
    #[inline(always)]
    pub fn intersect(&self, ray: &Ray, sides: Sidedness) -> f32 {
        let oc = ray.origin - self.center;
        let b = oc.dot(ray.direction);
        let a = ray.direction.length_squared();
        let c = oc.length_squared() - self.radius * self.radius;
        let disc = b * b - a * c;
        if disc < 0.0 {
            return MISS;
        }
        let sq = disc.sqrt();
        // Numerically stable roots (no cancellation when b ~ sq).
        let q = if b > 0.0 { -b - sq } else { -b + sq };
        let (mut t0, mut t1) = (q / a, c / q);
        if t0 > t1 {
            std::mem::swap(&mut t0, &mut t1);
        }
        let inside = |t: f32| t > ray.tmin && t < ray.tmax;
        if sides != Sidedness::Back && inside(t0) {
            return t0;
        }
        if sides != Sidedness::Front && inside(t1) {
            return t1;
        }
        MISS
    }

    pub fn normal_at(&self, p: Vec3A) -> Vec3A {
        (p - self.center) / self.radius
    }

    pub fn aabb(&self) -> Aabb {
        let r = Vec3A::splat(self.radius);
        Aabb::new(self.center - r, self.center + r)
    }
}
