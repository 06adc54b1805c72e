use super::{MISS, Sidedness, gamma};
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
        // `b * b - a * c` is `a r^2 - |m|^2`, with `m = oc x direction` the ray's
        // moment about the centre, as long as the ray passes near it (the closest
        // approach of Ray Tracing Gems, ch. 7). From far away `b * b` and `a * c`
        // are large and nearly equal, and their difference keeps none of the
        // digits that say where the ray meets a small sphere; `m` keeps them.
        let m = oc.cross(ray.direction);
        let disc = a * (self.radius * self.radius) - m.length_squared();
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

    /// A point on the sphere near `p` (along the radius through it), and a bound
    /// on each coordinate's distance from the true surface.
    pub fn refine(&self, p: Vec3A) -> (Vec3A, Vec3A) {
        let v = p - self.center;
        let length = v.length();
        let on = if length > 0.0 { self.center + v * (self.radius / length) } else { p };
        (on, (self.center.abs() + Vec3A::splat(self.radius)) * gamma(5))
    }

    pub fn normal_at(&self, p: Vec3A) -> Vec3A {
        (p - self.center) / self.radius
    }

    pub fn aabb(&self) -> Aabb {
        let r = Vec3A::splat(self.radius);
        Aabb::new(self.center - r, self.center + r)
    }
}
