use super::{MISS, Sidedness, gamma};
use glam::Vec3A;
use obvhs::{aabb::Aabb, ray::Ray};

/// An open truncated cone (a cylinder when both radii are equal), NFF's `c`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Cone {
    pub base: Vec3A,
    /// Unit axis from base to apex.
    pub axis: Vec3A,
    pub height: f32,
    pub base_radius: f32,
    /// Radius change per unit of height.
    pub slope: f32,
}

impl Cone {
    pub fn new(base: Vec3A, base_radius: f32, apex: Vec3A, apex_radius: f32) -> Self {
        let d = apex - base;
        let height = d.length();
        Cone { base, axis: d / height, height, base_radius, slope: (apex_radius - base_radius) / height }
    }

    #[inline(always)]
    pub fn intersect(&self, ray: &Ray, sides: Sidedness) -> f32 {
        // Points at height y from the base have radius r0 + slope*y; split the ray
        // into its components along and across the axis and solve the quadratic.
        let co = ray.origin - self.base;
        let oy = co.dot(self.axis);
        let dy = ray.direction.dot(self.axis);
        let op = co - oy * self.axis;
        let dp = ray.direction - dy * self.axis;
        let rr = self.base_radius + self.slope * oy;
        let rk = self.slope * dy;
        let a = dp.length_squared() - rk * rk;
        let b = op.dot(dp) - rr * rk;
        let c = op.length_squared() - rr * rr;
        // The discriminant `b * b - a * c` is `|r0 dp + slope (m x axis)|^2 -
        // (m . axis)^2`, with `m = co x direction` the ray's moment about the base.
        // From far away `b * b` and `a * c` are large and nearly equal, and their
        // difference keeps none of the digits that say where the ray meets a small
        // cone; `m` is no larger than the cone where the ray meets it, and keeps
        // them (as the sphere's closest approach does, Ray Tracing Gems, ch. 7).
        // A cylinder's first term is `r0^2 a`.
        let m = co.cross(ray.direction);
        let along = m.dot(self.axis);
        let across = if self.slope == 0.0 {
            self.base_radius * self.base_radius * a
        } else {
            (self.base_radius * dp + self.slope * m.cross(self.axis)).length_squared()
        };
        // Each root with the quadric's slope along the ray there, `a t + b`. On the
        // surface the quadric's gradient is 2r times the outward normal, so that
        // slope has the sign of `dot(direction, normal)`: sidedness needs no
        // normal. At the roots it is -sq and +sq, taken so rather than recomputed,
        // so that its sign holds however close the two roots are.
        let roots = if a.abs() < 1e-12 {
            if b == 0.0 {
                return MISS;
            }
            let t = -c / (2.0 * b);
            [(t, b), (t, b)]
        } else {
            let disc = across - along * along;
            if disc < 0.0 {
                return MISS;
            }
            let sq = disc.sqrt();
            let q = if b > 0.0 { -b - sq } else { -b + sq };
            let (x, y) = (q / a, if q != 0.0 { c / q } else { q / a });
            let slope = sq * a.signum();
            if x < y { [(x, -slope), (y, slope)] } else { [(y, -slope), (x, slope)] }
        };
        for (t, slope) in roots {
            if !(t > ray.tmin && t < ray.tmax) {
                continue;
            }
            let y = oy + t * dy;
            if !(0.0..=self.height).contains(&y) || self.base_radius + self.slope * y < 0.0 {
                continue;
            }
            if sides.accepts(slope) {
                return t;
            }
        }
        MISS
    }

    /// A point on the cone near `p` (across the axis from it), and a bound on each
    /// coordinate's distance from the true surface.
    pub fn refine(&self, p: Vec3A) -> (Vec3A, Vec3A) {
        let d = p - self.base;
        let y = d.dot(self.axis);
        let along = self.axis * y;
        let radial = d - along;
        let (length, r) = (radial.length(), self.base_radius + self.slope * y);
        let on = if length > 0.0 && r >= 0.0 { self.base + (along + radial * (r / length)) } else { p };
        (on, (self.base.abs() + along.abs() + Vec3A::splat(r.abs())) * gamma(7))
    }

    /// Outward normal: the gradient of `|radial| - r(y)`.
    pub fn normal_at(&self, p: Vec3A) -> Vec3A {
        let d = p - self.base;
        let radial = (d - d.dot(self.axis) * self.axis).normalize_or_zero();
        (radial - self.slope * self.axis).normalize()
    }

    pub fn aabb(&self) -> Aabb {
        // Bound each end disc exactly: a disc of radius r with unit normal a
        // extends r * sqrt(1 - a_i^2) along axis i.
        let ext = (Vec3A::ONE - self.axis * self.axis).max(Vec3A::ZERO).powf(0.5);
        let apex = self.base + self.axis * self.height;
        let r1 = self.base_radius + self.slope * self.height;
        let lo = (self.base - ext * self.base_radius).min(apex - ext * r1);
        let hi = (self.base + ext * self.base_radius).max(apex + ext * r1);
        Aabb::new(lo, hi)
    }
}
