use crescendo_film::Window;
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
    /// The window's origin in the frame: film positions are the window's.
    origin_x: f32,
    origin_y: f32,
    hither: f32,
}

impl CameraRays {
    /// The eye rays of a `width` by `height` image of `camera`.
    pub fn new(camera: &Camera, width: u32, height: u32) -> Self {
        Self::window(camera, &Window::whole(width, height))
    }

    /// Eye rays for the pixels of a window of the frame, film positions being the
    /// window's own (`(0, 0)` its top-left corner).
    pub fn window(camera: &Camera, window: &Window) -> Self {
        let (width, height) = window.frame;
        let forward = Vec3A::from(camera.at - camera.from).normalize_or(Vec3A::NEG_Z);
        // Right is `forward x up`, for NFF scenes too. SPD's readme calls its library
        // left-handed, but its NFF output seen with this right vector matches SPD's
        // reference images (not mirrored), and SPD's own POV-Ray export writes exactly
        // this `right` vector.
        let right = forward.cross(Vec3A::from(camera.up)).normalize_or(forward.any_orthonormal_vector());
        let up = right.cross(forward);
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
            origin_x: window.origin.0 as f32,
            origin_y: window.origin.1 as f32,
            hither: camera.hither.max(0.0),
        }
    }

    /// The unit direction through film position `(x, y)`.
    #[inline]
    pub fn direction(&self, x: f32, y: f32) -> Vec3A {
        // Whole pixels and eighths of one add exactly: a window's pixel gets the
        // frame's ray (and the whole frame adds zero).
        let u = (x + self.origin_x - self.half_w) * self.pixel;
        let v = (self.half_h - (y + self.origin_y)) * self.pixel;
        (self.forward + self.right * u + self.up * v).normalize()
    }

    /// The eye ray through film position `(x, y)`, starting at the hither plane.
    #[inline]
    pub fn ray(&self, x: f32, y: f32) -> Ray {
        let d = self.direction(x, y);
        Ray::new(self.eye, d, self.hither / d.dot(self.forward), f32::INFINITY)
    }

    /// The eye's position: where every eye ray starts from.
    pub fn eye(&self) -> Vec3A {
        self.eye
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn camera() -> Camera {
        Camera {
            from: Vec3::ZERO,
            at: Vec3::NEG_Z,
            up: Vec3::Y,
            fov_deg: 90.0,
            width: 3,
            height: 3,
            ..Camera::default()
        }
    }

    #[test]
    fn centre_pixel_looks_forward_and_rows_span_the_angle() {
        let c = CameraRays::new(&camera(), 3, 3);
        assert!((c.direction(1.5, 1.5) - Vec3A::NEG_Z).length() < 1e-6);
        // Top-row centre is 45 degrees up for a 90 degree field of view.
        let top = c.direction(1.5, 0.5);
        assert!((top.angle_between(Vec3A::NEG_Z).to_degrees() - 45.0).abs() < 1e-4);
        assert!(top.y > 0.0);
    }

    #[test]
    fn a_windows_pixels_get_the_frames_rays() {
        let mut camera = camera();
        camera.fov_deg = 37.0;
        let frame = CameraRays::new(&camera, 640, 480);
        let window = Window::tile((640, 480), (192, 64), (128, 256)).unwrap();
        let tile = CameraRays::window(&camera, &window);
        for (x, y) in [(0.5, 0.5), (17.625, 100.5), (127.5, 255.5), (64.0, 128.0)] {
            let whole = frame.direction(x + 192.0, y + 64.0);
            assert_eq!(tile.direction(x, y).to_array(), whole.to_array(), "at ({x}, {y})");
        }
    }

    #[test]
    fn film_x_goes_right_and_film_y_goes_down() {
        // Looking down -z with +y up, right is forward x up = +x.
        let c = CameraRays::new(&camera(), 3, 3);
        let (centre, right, down) = (c.direction(1.5, 1.5), c.direction(2.5, 1.5), c.direction(1.5, 2.5));
        assert!(right.x > centre.x && right.x > 0.0, "film x increasing: {right}");
        assert!(right.y.abs() < 1e-6, "film x increasing stays level: {right}");
        assert!(down.y < centre.y && down.y < 0.0, "film y increasing: {down}");
        assert!(down.x.abs() < 1e-6, "film y increasing stays centred: {down}");
    }
}
