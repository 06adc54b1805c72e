//! crescendo's native scene format: TOML, described in `docs/scene-format.md`.
//!
//! The file is deserialized by serde into the `*Def` structs below, which mirror the
//! format table for table and deny unknown keys, so a typo is an error rather than a
//! silently ignored setting. Constraints on single values (finite, positive, three
//! numbers) live in small wrapper types, so that toml reports them at the value itself;
//! constraints that involve several values (a material name that must be defined, a
//! polygon that must have an area) are checked afterwards, using the spans that
//! `toml::Spanned` keeps. Either way the error reads `path:line:col: expected …, found …`.
//!
//! Longer than most files: one `*Def` struct per table of the format and the checks
//! that span several values; splitting them would scatter one format over files.

use crate::geometry::{self, MAX_REACH, ViewFault, coincide, parallel, polygon_has_no_area};
use crate::obj::{self, MeshOptions};
use crate::{Camera, Encoding, Material, MaterialId, Object, PointLight, Scene, SceneError, Shape};
use glam::{Affine3A, Quat, Vec3};
use serde::Deserialize;
use std::collections::{BTreeMap, HashMap};
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::Spanned;

pub fn load(path: &Path) -> Result<Scene, SceneError> {
    parse(&crate::read_text(path)?, path)
}

/// `path` names the file in errors and is the base for relative mesh paths.
pub fn parse(text: &str, path: &Path) -> Result<Scene, SceneError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let source = Source { text, path };
    let file: SceneFile = toml::from_str(text).map_err(|e| source.toml_error(&e))?;
    Builder::new(source).build(file)
}

/// An area light may expand into at most this many point lights: each costs a shadow
/// ray per shading point, and the reader should not be made to allocate without bound.
const MAX_AREA_SAMPLES: u64 = 4096;

/// The material a shape without a `material` key gets, when the file defines it.
const DEFAULT_MATERIAL: &str = "default";

// --- The file, as serde sees it ---------------------------------------------------

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    // Optional here so that its absence gets an error of our wording.
    camera: Option<Spanned<CameraDef>>,
    #[serde(default)]
    image: ImageDef,
    #[serde(default)]
    materials: BTreeMap<String, MaterialDef>,
    #[serde(default)]
    lights: Vec<Spanned<LightDef>>,
    #[serde(default)]
    spheres: Vec<Spanned<SphereDef>>,
    #[serde(default)]
    cylinders: Vec<Spanned<CylinderDef>>,
    #[serde(default)]
    cones: Vec<Spanned<ConeDef>>,
    #[serde(default)]
    polygons: Vec<Spanned<PolygonDef>>,
    #[serde(default)]
    meshes: Vec<MeshDef>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraDef {
    from: V3,
    at: Spanned<V3>,
    up: Option<Spanned<V3>>,
    fov: Fov,
    size: Size,
    #[serde(default)]
    hither: NonNegative,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ImageDef {
    #[serde(default)]
    background: Rgb,
    #[serde(default)]
    ambient: Rgb,
    #[serde(default)]
    encoding: EncodingDef,
}

/// sRGB by default: native scenes are made for today's displays (NFF's default is
/// linear, as SPD's reference images are).
#[derive(Deserialize, Default)]
#[serde(rename_all = "lowercase")]
enum EncodingDef {
    #[default]
    Srgb,
    Linear,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MaterialDef {
    color: Option<Rgb>,
    kd: Option<NonNegative>,
    ks: Option<NonNegative>,
    shine: Option<NonNegative>,
    transmittance: Option<NonNegative>,
    ior: Option<Positive>,
    two_sided: Option<bool>,
}

/// A point light (`position`) or an area light (`corner`, `edge_u`, `edge_v`,
/// `samples`); which one is decided after reading, so that mixing the two is an error
/// of our wording instead of serde's "did not match any variant".
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LightDef {
    position: Option<V3>,
    corner: Option<V3>,
    edge_u: Option<V3>,
    edge_v: Option<V3>,
    samples: Option<Samples>,
    color: Option<Rgb>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SphereDef {
    center: V3,
    radius: Positive,
    material: Option<Spanned<String>>,
    #[serde(default)]
    inside: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CylinderDef {
    base: V3,
    apex: Spanned<V3>,
    radius: Positive,
    material: Option<Spanned<String>>,
    #[serde(default)]
    inside: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ConeDef {
    base: V3,
    base_radius: NonNegative,
    apex: Spanned<V3>,
    apex_radius: NonNegative,
    material: Option<Spanned<String>>,
    #[serde(default)]
    inside: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PolygonDef {
    vertices: Spanned<Vec<V3>>,
    material: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MeshDef {
    file: Spanned<String>,
    material: Option<Spanned<String>>,
    /// Scene materials by `usemtl` name.
    #[serde(default)]
    materials: BTreeMap<String, Spanned<String>>,
    #[serde(default)]
    transform: TransformDef,
    #[serde(default = "yes")]
    smooth: bool,
    #[serde(default)]
    two_sided: bool,
}

fn yes() -> bool {
    true
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct TransformDef {
    translate: Option<V3>,
    scale: Option<Scale>,
    rotate: Option<Rotation>,
}

// --- Values with their constraints ------------------------------------------------
//
// Each converts from a plainer type with `try_from`; its error message becomes the
// toml error, which toml locates at the value.

/// A number that is finite as an `f32` (TOML has `nan` and `inf`, and `1e300` would
/// become infinite).
#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "f64")]
struct Finite(f32);

impl TryFrom<f64> for Finite {
    type Error = String;
    fn try_from(x: f64) -> Result<Self, String> {
        let y = x as f32;
        if y.is_finite() {
            return Ok(Finite(y));
        }
        // A finite `x` here is beyond `f32`: scientific notation keeps it short.
        let found = if x.is_finite() { format!("{x:e}") } else { x.to_string() };
        Err(format!("expected a finite number (within ±3.4e38), found {found}"))
    }
}

#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "Finite")]
struct Positive(f32);

impl TryFrom<Finite> for Positive {
    type Error = String;
    fn try_from(Finite(x): Finite) -> Result<Self, String> {
        if x > 0.0 { Ok(Positive(x)) } else { Err(format!("expected a positive number, found {x}")) }
    }
}

#[derive(Clone, Copy, Default, Deserialize)]
#[serde(try_from = "Finite")]
struct NonNegative(f32);

impl TryFrom<Finite> for NonNegative {
    type Error = String;
    fn try_from(Finite(x): Finite) -> Result<Self, String> {
        if x >= 0.0 { Ok(NonNegative(x)) } else { Err(format!("expected a non-negative number, found {x}")) }
    }
}

/// Vertical field of view in degrees: a pinhole sees less than half the world.
#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "Finite")]
struct Fov(f32);

impl TryFrom<Finite> for Fov {
    type Error = String;
    fn try_from(Finite(x): Finite) -> Result<Self, String> {
        if x > 0.0 && x < 180.0 {
            Ok(Fov(x))
        } else {
            Err(format!("expected a field of view between 0 and 180 degrees, found {x}"))
        }
    }
}

/// A point or direction. serde's own `[f32; 3]` ignores extra elements, so this
/// counts them.
#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "Vec<Finite>")]
struct V3(Vec3);

impl TryFrom<Vec<Finite>> for V3 {
    type Error = String;
    fn try_from(v: Vec<Finite>) -> Result<Self, String> {
        match v[..] {
            [x, y, z] => Ok(V3(Vec3::new(x.0, y.0, z.0))),
            _ => Err(format!("expected 3 numbers [x, y, z], found {}", count(v.len(), "number", "numbers"))),
        }
    }
}

/// A colour: three non-negative numbers (above 1 is allowed, for bright lights).
#[derive(Clone, Copy, Default, Deserialize)]
#[serde(try_from = "Vec<NonNegative>")]
struct Rgb(Vec3);

impl TryFrom<Vec<NonNegative>> for Rgb {
    type Error = String;
    fn try_from(v: Vec<NonNegative>) -> Result<Self, String> {
        match v[..] {
            [r, g, b] => Ok(Rgb(Vec3::new(r.0, g.0, b.0))),
            _ => Err(format!("expected 3 numbers [r, g, b], found {}", count(v.len(), "number", "numbers"))),
        }
    }
}

/// Image size in pixels, `[width, height]`.
#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "Vec<i64>")]
struct Size([u32; 2]);

impl TryFrom<Vec<i64>> for Size {
    type Error = String;
    fn try_from(v: Vec<i64>) -> Result<Self, String> {
        positive_pair(&v, "[width, height] in pixels").map(Size)
    }
}

/// An area light's grid, `[n, m]` points along `edge_u` and `edge_v`.
#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "Vec<i64>")]
struct Samples([u32; 2]);

impl TryFrom<Vec<i64>> for Samples {
    type Error = String;
    fn try_from(v: Vec<i64>) -> Result<Self, String> {
        let [n, m] = positive_pair(&v, "[n, m] samples")?;
        if u64::from(n) * u64::from(m) > MAX_AREA_SAMPLES {
            return Err(format!("expected at most {MAX_AREA_SAMPLES} samples in all, found {n} x {m}"));
        }
        Ok(Samples([n, m]))
    }
}

fn positive_pair(v: &[i64], what: &str) -> Result<[u32; 2], String> {
    let positive = |x: i64| u32::try_from(x).ok().filter(|&x| x > 0);
    match *v {
        [a, b] => match (positive(a), positive(b)) {
            (Some(a), Some(b)) => Ok([a, b]),
            _ => Err(format!("expected two positive whole numbers {what}, found [{a}, {b}]")),
        },
        _ => Err(format!("expected two whole numbers {what}, found {}", count(v.len(), "number", "numbers"))),
    }
}

/// A scale: one factor for all axes or one per axis; none may be zero (that would
/// flatten the mesh and leave its normals undefined).
#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "toml::Value")]
struct Scale(Vec3);

impl TryFrom<toml::Value> for Scale {
    type Error = String;
    fn try_from(value: toml::Value) -> Result<Self, String> {
        const EXPECTED: &str = "a non-zero number or 3 non-zero numbers [x, y, z]";
        let number = |v: &toml::Value| match *v {
            toml::Value::Integer(i) => Some(i as f32),
            toml::Value::Float(f) => Some(f as f32),
            _ => None,
        };
        let factors = match &value {
            toml::Value::Array(a) => match a.iter().map(number).collect::<Option<Vec<f32>>>() {
                Some(f) if f.len() == 3 => Vec3::from_slice(&f),
                _ => return Err(format!("expected {EXPECTED}, found {value}")),
            },
            v => Vec3::splat(number(v).ok_or_else(|| format!("expected {EXPECTED}, found {v}"))?),
        };
        if factors.is_finite() && factors.cmpne(Vec3::ZERO).all() {
            Ok(Scale(factors))
        } else {
            Err(format!("expected {EXPECTED}, found {value}"))
        }
    }
}

/// A rotation `[axis_x, axis_y, axis_z, degrees]`, counter-clockwise about the axis
/// as seen looking back along it (the right-hand rule).
#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "Vec<Finite>")]
struct Rotation(Quat);

impl TryFrom<Vec<Finite>> for Rotation {
    type Error = String;
    fn try_from(v: Vec<Finite>) -> Result<Self, String> {
        const EXPECTED: &str = "[axis_x, axis_y, axis_z, degrees] with a non-zero axis";
        match v[..] {
            [x, y, z, degrees] => match Vec3::new(x.0, y.0, z.0).try_normalize() {
                Some(axis) => Ok(Rotation(Quat::from_axis_angle(axis, degrees.0.to_radians()))),
                None => Err(format!("expected {EXPECTED}, found the axis [{}, {}, {}]", x.0, y.0, z.0)),
            },
            _ => Err(format!("expected {EXPECTED}, found {}", count(v.len(), "number", "numbers"))),
        }
    }
}

fn count(n: usize, one: &str, many: &str) -> String {
    if n == 1 { format!("1 {one}") } else { format!("{n} {many}") }
}

// --- Locations --------------------------------------------------------------------

/// The text being read and its name, to turn byte spans into `path:line:col`.
#[derive(Clone, Copy)]
struct Source<'a> {
    text: &'a str,
    path: &'a Path,
}

impl Source<'_> {
    fn at(&self, span: Range<usize>, message: impl Into<String>) -> SceneError {
        let (line, column) = line_column(self.text, span.start);
        SceneError::at(self.path, line, column, message)
    }

    fn toml_error(&self, e: &toml::de::Error) -> SceneError {
        self.at(e.span().unwrap_or(0..0), expected_found(e.message()))
    }
}

/// 1-based line and column (in characters, as the NFF reader counts) of a byte offset.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    (before.matches('\n').count() + 1, before[line_start..].chars().count() + 1)
}

/// Rewords serde's and toml's messages into the `expected …, found …` form that every
/// scene error has ("invalid type: integer `3`, expected a string" becomes "expected
/// a string, found integer `3`"). Messages of our own types already have it.
fn expected_found(message: &str) -> String {
    let message = message.trim();
    if message.starts_with("expected ") {
        return message.to_owned();
    }
    if let Some(key) = message.strip_prefix("missing field ") {
        return format!("expected key {key} in this table, found none");
    }
    if message == "duplicate key" {
        return "expected each key once, found it again".to_owned();
    }
    let Some((found, expected)) = message.split_once(", expected ") else {
        return format!("expected valid TOML, found {message}");
    };
    let found = ["invalid type: ", "invalid value: ", "unknown variant "]
        .iter()
        .find_map(|prefix| found.strip_prefix(prefix))
        .map(str::to_owned)
        .or_else(|| found.strip_prefix("unknown field ").map(|key| format!("unknown key {key}")))
        .or_else(|| found.strip_prefix("invalid length ").map(|n| format!("{n} elements")))
        .unwrap_or_else(|| found.to_owned());
    format!("expected {}, found {}", plain_type(expected), plain_type(&found))
}

/// serde's names for types, in TOML's words.
fn plain_type(what: &str) -> &str {
    match what {
        "a sequence" | "sequence" => "an array",
        "a map" | "map" => "a table",
        "i64" | "u32" | "usize" => "a whole number",
        "f64" | "f32" => "a number",
        _ if what.starts_with("struct ") => "a table",
        _ => what,
    }
}

// --- Building the scene -----------------------------------------------------------

struct Builder<'a> {
    source: Source<'a>,
    scene: Scene,
    /// The ids of the materials that `[materials]` defines, by name.
    named: HashMap<String, MaterialId>,
}

impl<'a> Builder<'a> {
    fn new(source: Source<'a>) -> Self {
        Builder { source, scene: Scene::default(), named: HashMap::new() }
    }

    fn build(mut self, file: SceneFile) -> Result<Scene, SceneError> {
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
struct MeshChoice {
    /// Scene materials for `usemtl` names, from the mesh's `materials`.
    mapped: HashMap<String, MaterialId>,
    /// The mesh's `material`, for all faces not in `mapped`.
    whole: Option<MaterialId>,
    /// Makes the MTL materials two-sided.
    two_sided: bool,
    file_span: Range<usize>,
    path: PathBuf,
}

impl TransformDef {
    /// Scale first, then rotate, then translate: the usual order, in which `translate`
    /// is where the mesh's origin ends up.
    fn affine(&self) -> Affine3A {
        Affine3A::from_scale_rotation_translation(
            self.scale.map_or(Vec3::ONE, |s| s.0),
            self.rotate.map_or(Quat::IDENTITY, |r| r.0),
            self.translate.map_or(Vec3::ZERO, |t| t.0),
        )
    }
}

/// The id of an identical material already in the list (two meshes from one OBJ file
/// share its materials), or of `material` added.
fn intern(materials: &mut Vec<Material>, material: Material) -> MaterialId {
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
fn area_light_points(corner: Vec3, edge_u: Vec3, edge_v: Vec3, [n, m]: [u32; 2], color: Vec3) -> Vec<PointLight> {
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
