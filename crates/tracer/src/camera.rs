use crescendo_scene::Camera;
use glam::Vec3A;
use obvhs::ray::Ray;

/// Turns film positions into eye rays for one camera and image size.
///
/// Film coordinates are continuous pixels: `(0, 0)` is the top-left corner of
/// the image, pixel `(i, j)` covers `[i, i+1] x [j, j+1]`, and its centre is
/// `(i + 0.5, j + 0.5)`. The field of view spans the centres of the top and
/// bottom rows, as NFF defines `angle`; pixels are square.
#[derive(Clone, Copy, Debug)]
pub struct CameraRays {
    eye: Vec3A,
    forward: Vec3A,
    right: Vec3A,
    up: Vec3A,
    /// World units on the unit-distance image plane per pixel.
    pixel: f32,
    half_w: f32,
    half_h: f32,
    hither: f32,
}

impl CameraRays {
    pub fn new(camera: &Camera, width: u32, height: u32) -> Self {
        let forward = Vec3A::from(camera.at - camera.from).normalize_or(Vec3A::NEG_Z);
        let up_hint = Vec3A::from(camera.up);
        // SPD's left-handed frame puts "right" on the other side.
        let right = if camera.left_handed { up_hint.cross(forward) } else { forward.cross(up_hint) };
        let right = right.normalize_or(forward.any_orthonormal_vector());
        let up = if camera.left_handed { forward.cross(right) } else { right.cross(forward) };
        let span = (height.max(2) - 1) as f32;
        let pixel = 2.0 * (camera.fov_deg.to_radians() * 0.5).tan() / span;
        CameraRays {
            eye: camera.from.into(),
            forward,
            right,
            up,
            pixel,
            half_w: width as f32 * 0.5,
            half_h: height as f32 * 0.5,
            hither: camera.hither.max(0.0),
        }
    }

    /// The unit direction through film position `(x, y)`.
    #[inline]
    pub fn direction(&self, x: f32, y: f32) -> Vec3A {
        let u = (x - self.half_w) * self.pixel;
        let v = (self.half_h - y) * self.pixel;
        (self.forward + self.right * u + self.up * v).normalize()
    }

    /// The eye ray through film position `(x, y)`, starting at the hither plane.
    #[inline]
    pub fn ray(&self, x: f32, y: f32) -> Ray {
        let d = self.direction(x, y);
        Ray::new(self.eye, d, self.hither / d.dot(self.forward), f32::INFINITY)
    }

    pub fn eye(&self) -> Vec3A {
        self.eye
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn camera(left_handed: bool) -> Camera {
        Camera { from: Vec3::ZERO, at: Vec3::NEG_Z, up: Vec3::Y, fov_deg: 90.0, width: 3, height: 3, left_handed, ..Camera::default() }
    }

    #[test]
    fn centre_pixel_looks_forward_and_rows_span_the_angle() {
        let c = CameraRays::new(&camera(false), 3, 3);
        assert!((c.direction(1.5, 1.5) - Vec3A::NEG_Z).length() < 1e-6);
        // Top-row centre is 45 degrees up for a 90 degree field of view.
        let top = c.direction(1.5, 0.5);
        assert!((top.angle_between(Vec3A::NEG_Z).to_degrees() - 45.0).abs() < 1e-4);
        assert!(top.y > 0.0);
    }

    #[test]
    fn handedness_mirrors_left_and_right() {
        let r = CameraRays::new(&camera(false), 3, 3).direction(2.5, 1.5);
        let l = CameraRays::new(&camera(true), 3, 3).direction(2.5, 1.5);
        assert!(r.x > 0.0 && l.x < 0.0);
        assert!((r.x + l.x).abs() < 1e-6 && (r.z - l.z).abs() < 1e-6);
    }
}
