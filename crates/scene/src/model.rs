use glam::Vec3;
use serde::Serialize;

/// Linear RGB, nominally in `[0, 1]` per channel.
pub type Color = Vec3;

/// A pinhole camera, as NFF's `v` block describes it. The image's right is
/// `forward × up` (with `forward = at - from`), for NFF scenes as for native ones.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Camera {
    /// The eye.
    pub from: Vec3,
    /// The point looked at, at the image's centre.
    pub at: Vec3,
    /// Roughly up: the image's vertical is its part square to the view direction.
    pub up: Vec3,
    /// Vertical field of view in degrees, measured between the centres of the
    /// top and bottom pixel rows (NFF's definition of `angle`).
    pub fov_deg: f32,
    /// Distance of the near plane from the eye; rays start there.
    pub hither: f32,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl Camera {
    /// Whether the camera has a view direction and an `up` off it (what the scene
    /// readers check; a camera built another way, such as the viewer's, asks here).
    pub fn has_view(&self) -> bool {
        crate::geometry::check_view(self).is_ok()
    }
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            from: Vec3::new(0.0, 0.0, 5.0),
            at: Vec3::ZERO,
            up: Vec3::Y,
            fov_deg: 45.0,
            hither: 0.0,
            width: 512,
            height: 512,
        }
    }
}

/// A point light. Area lights are expanded into grids of these when read.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PointLight {
    /// Where the light is.
    pub position: Vec3,
    /// Its colour and intensity.
    pub color: Color,
}

/// Whitted surface parameters, exactly NFF's `f` line plus two-sidedness.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Material {
    /// The name the scene file gives it.
    pub name: String,
    /// The surface's colour, which the diffuse and ambient terms take.
    pub color: Color,
    /// Weight of the diffuse (Lambert) term.
    pub kd: f32,
    /// Weight of the Phong highlight and of the reflected ray.
    pub ks: f32,
    /// Phong exponent.
    pub shine: f32,
    /// Weight of the transmitted ray; `> 0` makes the surface two-sided.
    pub transmittance: f32,
    /// Index of refraction of what the surface encloses.
    pub ior: f32,
    /// Opaque surfaces are one-sided (their back faces are invisible) unless this is set.
    pub two_sided: bool,
}

impl Material {
    /// Whether the surface sends a reflected ray.
    pub fn is_reflective(&self) -> bool {
        self.ks > 0.0
    }
    /// Whether the surface sends a transmitted ray.
    pub fn is_transmitting(&self) -> bool {
        self.transmittance > 0.0
    }
    /// Back faces are hit when the surface is two-sided or transmits.
    pub fn hits_back_faces(&self) -> bool {
        self.two_sided || self.is_transmitting()
    }
}

impl Default for Material {
    fn default() -> Self {
        Material {
            name: "default".into(),
            color: Vec3::ONE,
            kd: 1.0,
            ks: 0.0,
            shine: 1.0,
            transmittance: 0.0,
            ior: 1.0,
            two_sided: false,
        }
    }
}

/// Index into [`Scene::materials`].
pub type MaterialId = u32;

/// A geometric primitive. Every variant is what NFF can say; meshes arrive as triangles.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum Shape {
    /// `inside` (NFF: negative radius) means only the inside is visible.
    Sphere {
        /// The centre.
        center: Vec3,
        /// The radius.
        radius: f32,
        /// Only the inside is visible.
        inside: bool,
    },
    /// A cylinder (equal radii) or truncated cone, open at both ends.
    Cone {
        /// The centre of one end.
        base: Vec3,
        /// The radius there.
        base_radius: f32,
        /// The centre of the other end.
        apex: Vec3,
        /// The radius there.
        apex_radius: f32,
        /// Only the inside is visible.
        inside: bool,
    },
    /// A planar polygon, convex or not. Front side: counter-clockwise vertices
    /// as seen from the front in a right-handed frame.
    Polygon {
        /// The corners, in order.
        vertices: Vec<Vec3>,
    },
    /// A triangle, with optional per-vertex normals for smooth shading
    /// (NFF `pp` patches and OBJ meshes with `vn`).
    Triangle {
        /// The corners, counter-clockwise seen from the front.
        vertices: [Vec3; 3],
        /// The corners' shading normals, if given.
        normals: Option<[Vec3; 3]>,
    },
}

#[derive(Clone, Debug, PartialEq, Serialize)]
/// A shape and what it is made of.
pub struct Object {
    /// The shape.
    pub shape: Shape,
    /// Its material.
    pub material: MaterialId,
}

/// How shading values become 8-bit PNG values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
pub enum Encoding {
    /// Values written straight, as SPD's reference images and the NFF era displayed them.
    #[default]
    Linear,
    /// The sRGB transfer curve.
    Srgb,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
/// A scene as read: its camera, lights, materials and objects.
pub struct Scene {
    /// The view.
    pub camera: Camera,
    /// The colour of rays that meet nothing.
    pub background: Color,
    /// Ambient light, multiplied by each surface's `kd * color`.
    pub ambient: Color,
    /// The lights.
    pub lights: Vec<PointLight>,
    /// The materials, which objects name by index.
    pub materials: Vec<Material>,
    /// The objects.
    pub objects: Vec<Object>,
    /// The PNG encoding the scene asks for; the command line may override it.
    pub encoding: Encoding,
    /// Degenerate primitives the reader skipped (the command line warns once with the count).
    pub skipped: usize,
    /// Problems that did not stop the reading, such as a missing MTL library, for the
    /// caller to show; the readers print nothing.
    pub warnings: Vec<String>,
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            camera: Camera::default(),
            background: Vec3::ZERO,
            ambient: Vec3::ZERO,
            lights: Vec::new(),
            materials: Vec::new(),
            objects: Vec::new(),
            encoding: Encoding::Linear,
            skipped: 0,
            warnings: Vec::new(),
        }
    }
}

impl Scene {
    /// Appends a material, returning its id.
    pub(crate) fn add_material(&mut self, material: Material) -> MaterialId {
        self.materials.push(material);
        (self.materials.len() - 1) as MaterialId
    }

    /// Counts of objects by kind, for `info`.
    pub fn shape_counts(&self) -> ShapeCounts {
        let mut c = ShapeCounts::default();
        for o in &self.objects {
            match &o.shape {
                Shape::Sphere { .. } => c.spheres += 1,
                Shape::Cone { base_radius, apex_radius, .. } if base_radius == apex_radius => c.cylinders += 1,
                Shape::Cone { .. } => c.cones += 1,
                Shape::Polygon { .. } => c.polygons += 1,
                Shape::Triangle { normals: Some(_), .. } => c.patches += 1,
                Shape::Triangle { normals: None, .. } => c.triangles += 1,
            }
        }
        c
    }

    /// Sets `two_sided` on every material (SPD's rule for the teapot).
    pub fn make_two_sided(&mut self) {
        for m in &mut self.materials {
            m.two_sided = true;
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
/// How many shapes of each kind a scene holds: `crescendo info` prints them.
pub struct ShapeCounts {
    /// Spheres.
    pub spheres: usize,
    /// Cylinders (cones with equal radii).
    pub cylinders: usize,
    /// Cones.
    pub cones: usize,
    /// Polygons.
    pub polygons: usize,
    /// Triangles with vertex normals.
    pub patches: usize,
    /// Triangles without vertex normals.
    pub triangles: usize,
}

impl ShapeCounts {
    /// Shapes of every kind.
    pub fn total(&self) -> usize {
        self.spheres + self.cylinders + self.cones + self.polygons + self.patches + self.triangles
    }
}

/// NFF lights have no intensity: each of `n` lights gets `1 / sqrt(n)`, what SPD's
/// generators write when they export to POV-Ray and other renderers (and so what
/// SPD's reference images were lit with), keeping a scene's brightness steady as
/// its light count grows.
pub fn nff_light_intensity(n: usize) -> f32 {
    1.0 / (n.max(1) as f32).sqrt()
}

/// NFF has no ambient term, but SPD asks for one on every object; this small one
/// keeps unlit faces visible without washing out the image.
pub const NFF_AMBIENT: f32 = 0.1;
