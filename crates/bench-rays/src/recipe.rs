//! embree-bench's ray recipes: its pinhole camera, its random numbers and its
//! basis, in its order of operations, so that the rays match its own bit for bit.
//! `glam::Vec3` is scalar `f32`, component by component, in that order.
use crescendo_accel::Ray;
use glam::{Vec3, Vec3A};
use std::f32::consts::PI;

/// A vector scaled by the reciprocal of its length, as embree-bench normalizes
/// (a zero vector stays as it is).
pub(crate) fn normalize(v: Vec3) -> Vec3 {
    let l = v.length();
    if l > 0.0 { v * (1.0 / l) } else { v }
}

/// embree-bench's pinhole camera.
pub(crate) struct Cam {
    pub eye: Vec3A,
    fwd: Vec3,
    right: Vec3,
    up: Vec3,
    tanx: f32,
    tany: f32,
    w: f32,
    h: f32,
}

impl Cam {
    pub fn new(eye: Vec3, at: Vec3, up_in: Vec3, fov_deg: f32, width: u32, height: u32) -> Cam {
        let fwd = normalize(at - eye);
        let right = normalize(fwd.cross(up_in));
        let up = right.cross(fwd);
        let tany = (0.5 * fov_deg * PI / 180.0).tan();
        let tanx = tany * width as f32 / height as f32;
        Cam { eye: eye.into(), fwd, right, up, tanx, tany, w: width as f32, h: height as f32 }
    }

    pub fn is_valid(&self) -> bool {
        [self.fwd, self.right, self.up].iter().all(|&v| v.is_finite() && v.length() > 0.5) && self.tanx.is_finite()
    }

    /// The unit direction through the centre of pixel (x, y), y = 0 the top row.
    #[inline(always)]
    pub fn dir(&self, x: u32, y: u32) -> Vec3 {
        let sx = (2.0 * (x as f32 + 0.5) / self.w - 1.0) * self.tanx;
        let sy = (1.0 - 2.0 * (y as f32 + 0.5) / self.h) * self.tany;
        normalize(self.fwd + ((self.right * sx) + (self.up * sy)))
    }
}

pub(crate) fn splitmix64(s: &mut u64) -> u64 {
    *s = s.wrapping_add(0x9E3779B97F4A7C15);
    let mut z = *s;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
    z ^ (z >> 31)
}

pub(crate) fn rnd01(s: &mut u64) -> f32 {
    (splitmix64(s) >> 40) as f32 * (1.0 / 16777216.0)
}

/// Orthonormal basis around unit `n` (Duff et al. 2017).
pub(crate) fn onb(n: Vec3) -> (Vec3, Vec3) {
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x), Vec3::new(b, sign + n.y * n.y * a, -n.y))
}

/// A precomputed ray as embree-bench stores it (32 bytes).
#[derive(Clone, Copy)]
#[repr(C)]
pub(crate) struct RayIn {
    org: [f32; 3],
    tnear: f32,
    dir: [f32; 3],
    tfar: f32,
}

impl RayIn {
    pub fn new(o: Vec3, d: Vec3, tfar: f32) -> RayIn {
        RayIn { org: o.to_array(), tnear: 0.0, dir: d.to_array(), tfar }
    }

    #[inline(always)]
    pub fn ray(&self) -> Ray {
        Ray::new(Vec3A::from_array(self.org), Vec3A::from_array(self.dir), self.tnear, self.tfar)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_and_basis() {
        let mut s = 0u64;
        assert_eq!(splitmix64(&mut s), 0xE220A8397B1DCDAF);
        for n in [Vec3::Z, Vec3::NEG_Z, Vec3::new(0.6, 0.0, 0.8), Vec3::new(0.0, -0.6, -0.8)] {
            let (t, b) = onb(n);
            assert!(t.dot(n).abs() < 1e-6 && b.dot(n).abs() < 1e-6 && t.dot(b).abs() < 1e-6);
            assert!((t.length() - 1.0).abs() < 1e-6 && (b.length() - 1.0).abs() < 1e-6);
        }
    }
}
