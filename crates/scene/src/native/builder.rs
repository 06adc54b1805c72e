//! The checks that span several values, and the scene they build.
use super::DEFAULT_MATERIAL;
use super::defs::{
    CameraDef, ConeDef, CylinderDef, EncodingDef, ImageDef, LightDef, MaterialDef, MeshDef, PolygonDef, SceneFile,
    SphereDef,
};
use super::source::Source;
use super::values::{V3, count};
use crate::geometry::{self, MAX_REACH, ViewFault, coincide, parallel, polygon_has_no_area};
use crate::obj::{self, MeshOptions};
use crate::{Camera, Encoding, Material, MaterialId, Object, PointLight, Scene, SceneError, Shape};
use glam::Vec3;
use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::Spanned;

pub(super) struct Builder<'a> {
    pub(super) source: Source<'a>,
    pub(super) scene: Scene,
    /// The ids of the materials that `[materials]` defines, by name.
    pub(super) named: HashMap<String, MaterialId>,
}

impl<'a> Builder<'a> {
    pub(super) fn new(source: Source<'a>) -> Self {
        Builder { source, scene: Scene::default(), named: HashMap::new() }
    }

    pub(super) fn build(mut self, file: SceneFile) -> Result<Scene, SceneError> {
        let camera = file.camera.ok_or_else(|| self.source.at(0..0, "expected a [camera] table, found none"))?;
        self.scene.camera = self.camera(camera)?;
        self.image(file.image);
        for (name, def) in file.materials {
            self.material(name, def);
        }
        for light in file.lights {
            self.light(light)?;
        }
        for sphere in file.spheres {
            self.sphere(sphere)?;
        }
        for cylinder in file.cylinders {
            self.cylinder(cylinder)?;
        }
        for cone in file.cones {
            self.cone(cone)?;
        }
        for polygon in file.polygons {
            self.polygon(polygon)?;
        }
        for mesh in file.meshes {
            self.mesh(mesh)?;
        }
        Ok(self.scene)
    }

    fn camera(&self, def: Spanned<CameraDef>) -> Result<Camera, SceneError> {
        let span = def.span();
        let def = def.into_inner();
        let camera = Camera {
            from: def.from.0,
            at: def.at.get_ref().0,
            up: def.up.as_ref().map_or(Vec3::Y, |up| up.get_ref().0),
            fov_deg: def.fov.0,
            hither: def.hither.0,
            width: def.size.0[0],
            height: def.size.0[1],
        };
        match geometry::check_view(&camera) {
            Ok(()) => Ok(camera),
            Err(ViewFault::AtIsFrom) => {
                Err(self.source.at(def.at.span(), "expected `at` to differ from `from`, found the same point"))
            }
            Err(ViewFault::TooFar(far)) => Err(self.source.at(span, geometry::out_of_reach("a camera", far))),
            Err(ViewFault::UpAlongView) => {
                let (span, found) = match &def.up {
                    Some(up) => (up.span(), "a vector along it (or zero)"),
                    None => (span, "the default [0, 1, 0] along it"),
                };
                let message = format!("expected an `up` vector not along the view direction, found {found}");
                Err(self.source.at(span, message))
            }
        }
    }

    fn image(&mut self, def: ImageDef) {
        self.scene.background = def.background.0;
        self.scene.ambient = def.ambient.0;
        self.scene.encoding = match def.encoding {
            EncodingDef::Srgb => Encoding::Srgb,
            EncodingDef::Linear => Encoding::Linear,
        };
    }

    fn material(&mut self, name: String, def: MaterialDef) {
        let default = Material::default();
        let material = Material {
            name: name.clone(),
            color: def.color.map_or(default.color, |c| c.0),
            kd: def.kd.map_or(default.kd, |x| x.0),
            ks: def.ks.map_or(default.ks, |x| x.0),
            shine: def.shine.map_or(default.shine, |x| x.0),
            transmittance: def.transmittance.map_or(default.transmittance, |x| x.0),
            ior: def.ior.map_or(default.ior, |x| x.0),
            two_sided: def.two_sided.unwrap_or(default.two_sided),
        };
        let id = self.scene.add_material(material);
        self.named.insert(name, id);
    }

    /// The material a shape names, or the `default` one when it names none.
    /// `owner` is the shape's span, where a missing `material` key is reported.
    fn material_of(&self, material: &Option<Spanned<String>>, owner: Range<usize>) -> Result<MaterialId, SceneError> {
        match material {
            Some(name) => self.named_material(name),
            None => self.named.get(DEFAULT_MATERIAL).copied().ok_or_else(|| {
                let message =
                    format!("expected a `material` key or a [materials.{DEFAULT_MATERIAL}] table, found neither");
                self.source.at(owner, message)
            }),
        }
    }

    fn named_material(&self, name: &Spanned<String>) -> Result<MaterialId, SceneError> {
        self.named.get(name.get_ref()).copied().ok_or_else(|| {
            let message = format!("expected a material defined in [materials], found `{}`", name.get_ref());
            self.source.at(name.span(), message)
        })
    }

    /// Adds a shape, refused at `span` when its bounds reach past [`MAX_REACH`].
    fn add_object(
        &mut self,
        shape: Shape,
        material: MaterialId,
        span: Range<usize>,
        what: &str,
    ) -> Result<(), SceneError> {
        let far = geometry::reach(&shape);
        if far.is_nan() || far > MAX_REACH {
            return Err(self.source.at(span, geometry::out_of_reach(what, far)));
        }
        self.scene.objects.push(Object { shape, material });
        Ok(())
    }

    /// A point light, or an area light expanded into its grid of point lights.
    fn light(&mut self, def: Spanned<LightDef>) -> Result<(), SceneError> {
        const KINDS: &str = "`position` (a point light) or `corner`, `edge_u`, `edge_v` and `samples` (an area light)";
        let span = def.span();
        let def = def.into_inner();
        let color = def.color.map_or(Vec3::ONE, |c| c.0);
        let area_keys = [
            ("corner", def.corner.is_some()),
            ("edge_u", def.edge_u.is_some()),
            ("edge_v", def.edge_v.is_some()),
            ("samples", def.samples.is_some()),
        ];
        let source = self.source;
        let error = |message: String| Err(source.at(span.clone(), message));
        match (def.position, def.corner, def.edge_u, def.edge_v, def.samples) {
            (Some(position), None, None, None, None) => {
                self.scene.lights.push(PointLight { position: position.0, color });
            }
            (Some(_), ..) => return error(format!("expected {KINDS}, found keys of both")),
            (None, Some(corner), Some(u), Some(v), Some(samples)) => {
                if parallel(u.0.as_dvec3(), v.0.as_dvec3()) {
                    let message =
                        "expected `edge_u` and `edge_v` spanning a parallelogram, found parallel or zero edges";
                    return error(message.to_owned());
                }
                self.scene.lights.extend(area_light_points(corner.0, u.0, v.0, samples.0, color));
            }
            (None, None, None, None, None) => return error(format!("expected {KINDS}, found neither")),
            _ => {
                let missing = area_keys.iter().find(|(_, present)| !present).map_or("", |(key, _)| key);
                return error(format!("expected `{missing}` in an area light, found none"));
            }
        }
        Ok(())
    }

    fn sphere(&mut self, def: Spanned<SphereDef>) -> Result<(), SceneError> {
        let span = def.span();
        let material = self.material_of(&def.get_ref().material, span.clone())?;
        let def = def.into_inner();
        let shape = Shape::Sphere { center: def.center.0, radius: def.radius.0, inside: def.inside };
        self.add_object(shape, material, span, "a sphere")
    }

    fn cylinder(&mut self, def: Spanned<CylinderDef>) -> Result<(), SceneError> {
        let span = def.span();
        let material = self.material_of(&def.get_ref().material, span.clone())?;
        let def = def.into_inner();
        self.check_axis(def.base.0, &def.apex)?;
        let shape = Shape::Cone {
            base: def.base.0,
            base_radius: def.radius.0,
            apex: def.apex.get_ref().0,
            apex_radius: def.radius.0,
            inside: def.inside,
        };
        self.add_object(shape, material, span, "a cylinder")
    }

    fn cone(&mut self, def: Spanned<ConeDef>) -> Result<(), SceneError> {
        let span = def.span();
        let material = self.material_of(&def.get_ref().material, span.clone())?;
        let def = def.into_inner();
        self.check_axis(def.base.0, &def.apex)?;
        if def.base_radius.0 == 0.0 && def.apex_radius.0 == 0.0 {
            return Err(self.source.at(span, "expected a non-zero `base_radius` or `apex_radius`, found both 0"));
        }
        let shape = Shape::Cone {
            base: def.base.0,
            base_radius: def.base_radius.0,
            apex: def.apex.get_ref().0,
            apex_radius: def.apex_radius.0,
            inside: def.inside,
        };
        self.add_object(shape, material, span, "a cone")
    }

    /// A cylinder or cone needs an axis to have a direction.
    fn check_axis(&self, base: Vec3, apex: &Spanned<V3>) -> Result<(), SceneError> {
        if coincide(base, apex.get_ref().0) {
            return Err(self.source.at(apex.span(), "expected an `apex` apart from `base`, found the same point"));
        }
        Ok(())
    }

    fn polygon(&mut self, def: Spanned<PolygonDef>) -> Result<(), SceneError> {
        let whole = def.span();
        let material = self.material_of(&def.get_ref().material, whole.clone())?;
        let def = def.into_inner();
        let span = def.vertices.span();
        let vertices: Vec<Vec3> = def.vertices.into_inner().into_iter().map(|v| v.0).collect();
        if vertices.len() < 3 {
            let message =
                format!("expected at least 3 vertices, found {}", count(vertices.len(), "vertex", "vertices"));
            return Err(self.source.at(span, message));
        }
        if polygon_has_no_area(&vertices) {
            return Err(self
                .source
                .at(span, "expected vertices spanning a plane, found collinear or coincident points"));
        }
        self.add_object(Shape::Polygon { vertices }, material, whole, "a polygon")
    }

    fn mesh(&mut self, def: MeshDef) -> Result<(), SceneError> {
        // The scene materials are looked up first, so that a misspelt one is reported
        // even when no face would use it.
        let mut choice = MeshChoice {
            mapped: HashMap::new(),
            whole: def.material.as_ref().map(|m| self.named_material(m)).transpose()?,
            two_sided: def.two_sided,
            file_span: def.file.span(),
            path: self.mesh_path(&def.file)?,
        };
        for (usemtl, material) in &def.materials {
            choice.mapped.insert(usemtl.clone(), self.named_material(material)?);
        }
        let text = crate::read_text(&choice.path).map_err(|e| self.unreadable(e, choice.file_span.clone()))?;
        let options = MeshOptions {
            transform: def.transform.affine(),
            smooth: def.smooth,
            // `material` overrides the MTL, which then need not even be read.
            materials: choice.whole.is_none(),
        };
        let mesh = obj::parse(&text, &choice.path, &options)?;
        self.scene.warnings.extend(mesh.warnings);
        self.scene.skipped += mesh.skipped;

        // Resolved once per `usemtl` name (the last slot: faces without one), when
        // first used, so that MTL materials no face uses stay out of the scene.
        let mut resolved: Vec<Option<MaterialId>> = vec![None; mesh.materials.len() + 1];
        for triangle in mesh.triangles {
            let slot = triangle.material.unwrap_or(mesh.materials.len());
            let id = match resolved[slot] {
                Some(id) => id,
                None => {
                    let id = self.mesh_material(&choice, triangle.material.map(|k| &mesh.materials[k]))?;
                    *resolved[slot].insert(id)
                }
            };
            self.add_object(triangle.shape, id, choice.file_span.clone(), "a mesh (once transformed)")?;
        }
        Ok(())
    }

    /// The material of faces that name `usemtl` (or nothing), by the mesh's
    /// precedence: its `materials` map, its `material`, the MTL, `[materials.default]`.
    fn mesh_material(
        &mut self,
        choice: &MeshChoice,
        usemtl: Option<&obj::MeshMaterial>,
    ) -> Result<MaterialId, SceneError> {
        if let Some(&id) = usemtl.and_then(|m| choice.mapped.get(&m.name)) {
            return Ok(id);
        }
        if let Some(id) = choice.whole {
            return Ok(id);
        }
        if let Some(mtl) = usemtl.and_then(|m| m.mtl.as_ref()) {
            let mut material = mtl.clone();
            material.two_sided |= choice.two_sided;
            return Ok(intern(&mut self.scene.materials, material));
        }
        if let Some(&id) = self.named.get(DEFAULT_MATERIAL) {
            return Ok(id);
        }
        let which = match usemtl {
            Some(m) => format!("that use `{}`, which no MTL library defines", m.name),
            None => "before any `usemtl`".to_owned(),
        };
        let message = format!(
            "expected a material for the faces of `{}` {which}, found none \
             (give the mesh `material` or `materials`, or define [materials.{DEFAULT_MATERIAL}])",
            choice.path.display()
        );
        Err(self.source.at(choice.file_span.clone(), message))
    }

    /// The mesh file relative to the scene file, which must be OBJ.
    fn mesh_path(&self, file: &Spanned<String>) -> Result<PathBuf, SceneError> {
        let name = file.get_ref().to_ascii_lowercase();
        if !(name.ends_with(".obj") || name.ends_with(".obj.gz")) {
            let message = format!("expected an `.obj` or `.obj.gz` file, found `{}`", file.get_ref());
            return Err(self.source.at(file.span(), message));
        }
        let dir = self.source.path.parent().unwrap_or(Path::new(""));
        Ok(dir.join(file.get_ref()))
    }

    /// A mesh file that cannot be read is reported at the scene's `file` key; errors
    /// with a place of their own (bad UTF-8 in the OBJ) keep it.
    fn unreadable(&self, e: SceneError, file_span: Range<usize>) -> SceneError {
        match e.location {
            Some(_) => e,
            None => self.source.at(file_span, format!("expected a readable mesh file, found {}", e.message)),
        }
    }
}

/// Where a mesh's faces get their materials.
pub(super) struct MeshChoice {
    /// Scene materials for `usemtl` names, from the mesh's `materials`.
    pub(super) mapped: HashMap<String, MaterialId>,
    /// The mesh's `material`, for all faces not in `mapped`.
    pub(super) whole: Option<MaterialId>,
    /// Makes the MTL materials two-sided.
    pub(super) two_sided: bool,
    pub(super) file_span: Range<usize>,
    pub(super) path: PathBuf,
}

/// The id of an identical material already in the list (two meshes from one OBJ file
/// share its materials), or of `material` added.
pub(super) fn intern(materials: &mut Vec<Material>, material: Material) -> MaterialId {
    let index = materials.iter().position(|m| *m == material).unwrap_or_else(|| {
        materials.push(material);
        materials.len() - 1
    });
    index as MaterialId
}

/// An area light as an `n x m` grid of point lights, one at the centre of each cell of
/// the parallelogram `corner + s edge_u + t edge_v` (`0 <= s, t <= 1`), each with
/// `1 / (n m)` of the colour, so that the total does not change with the grid. The
/// points run along `edge_u` first.
pub(super) fn area_light_points(
    corner: Vec3,
    edge_u: Vec3,
    edge_v: Vec3,
    [n, m]: [u32; 2],
    color: Vec3,
) -> Vec<PointLight> {
    let color = color / (n as f32 * m as f32);
    let mut points = Vec::with_capacity((n * m) as usize);
    for j in 0..m {
        for i in 0..n {
            let s = (i as f32 + 0.5) / n as f32;
            let t = (j as f32 + 0.5) / m as f32;
            points.push(PointLight { position: corner + s * edge_u + t * edge_v, color });
        }
    }
    points
}
