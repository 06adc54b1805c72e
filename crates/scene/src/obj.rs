//! Wavefront OBJ meshes (with MTL materials) for the native format.
//!
//! tobj parses; this module turns its output into crescendo's model: triangles in scene
//! space (the mesh's transform applied) and MTL materials mapped onto Whitted's
//! parameters (see [`whitted_material`]). Faces are triangulated as fans, points and
//! lines are ignored, and triangles without area are dropped and counted.
//!
//! tobj reports errors without a position, so the reader hands it the text as a byte
//! slice and sees how far it got: the line it stopped on is where the error is. Index
//! errors are only noticed when tobj assembles a mesh, lines later, so for those the
//! faces are scanned again to find the first bad one.

use crate::error::shorten;
use crate::geometry::{triangle_has_no_area, unit_normals};
use crate::{Material, SceneError, Shape};
use glam::{Affine3A, Mat3A, Vec3};
use std::cell::RefCell;
use std::collections::{HashMap, HashSet};
use std::io::Read;
use std::path::{Path, PathBuf};
use tobj::LoadError;

/// How to place and shade a mesh.
#[derive(Clone, Debug)]
pub struct MeshOptions {
    /// Object-to-scene transform of the vertices; normals get its inverse transpose.
    pub transform: Affine3A,
    /// Use the file's vertex normals (`vn`) for smooth shading where every vertex of a
    /// triangle has one.
    pub smooth: bool,
    /// Read the MTL libraries that `mtllib` names. Off when the scene gives the mesh a
    /// material of its own, so that a missing library does not matter.
    pub materials: bool,
}

impl Default for MeshOptions {
    fn default() -> Self {
        MeshOptions { transform: Affine3A::IDENTITY, smooth: true, materials: true }
    }
}

/// One triangle of a mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshTriangle {
    /// Always a [`Shape::Triangle`].
    pub shape: Shape,
    /// Index into [`Mesh::materials`]: the material its face names with `usemtl`;
    /// `None` for faces before any `usemtl`.
    pub material: Option<usize>,
}

/// A material that a mesh's faces name with `usemtl`.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshMaterial {
    /// The name after `usemtl`.
    pub name: String,
    /// Its MTL definition mapped onto Whitted's parameters and named
    /// `<file stem>.<name>` (`bunny.obj.gz`'s `skin` is `bunny.skin`); `None` when no
    /// library defines it (none named, one missing, or materials not asked for).
    pub mtl: Option<Material>,
}

/// A mesh read from an OBJ file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// The mesh's materials, which its triangles name by index.
    pub materials: Vec<MeshMaterial>,
    /// The mesh's triangles.
    pub triangles: Vec<MeshTriangle>,
    /// Triangles dropped because they have no area.
    pub skipped: usize,
    /// Problems that did not stop the reading, such as an MTL library that is missing.
    pub warnings: Vec<String>,
}

/// Reads an OBJ mesh file (and the MTL libraries it names) as `options` say.
pub fn load(path: &Path, options: &MeshOptions) -> Result<Mesh, SceneError> {
    parse(&crate::read_text(path)?, path, options)
}

/// `path` names the file in errors and is the base for `mtllib` paths.
pub fn parse(text: &str, path: &Path, options: &MeshOptions) -> Result<Mesh, SceneError> {
    // `..Default::default()` covers the fields that only some of tobj's features add.
    #[allow(clippy::needless_update)]
    let load_options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ignore_points: true,
        ignore_lines: true,
        ..Default::default()
    };
    // tobj forgets a `usemtl` name that no library defines, but the scene may give such
    // names materials of its own. So a first library, read before the file's own,
    // defines every name as a placeholder; real definitions replace them.
    // tobj turns a negative index reaching before the first element into a huge one
    // (and overflows on it): faces are checked first.
    if let Some(line) = first_bad_face(text) {
        return Err(obj_error(path, text, line, LoadError::FaceVertexOutOfBounds));
    }
    let placeholders = usemtl_names(text);
    let libraries = RefCell::new(Libraries::new(path, options.materials, placeholders.len()));
    let first_line = format!("mtllib {PLACEHOLDER_LIBRARY}\n");
    let mut reader = first_line.as_bytes().chain(text.as_bytes());
    let result = tobj::load_obj_buf(&mut reader, &load_options, |name| {
        if name == Path::new(PLACEHOLDER_LIBRARY) {
            placeholder_library(&placeholders)
        } else {
            libraries.borrow_mut().load(name)
        }
    });
    let libraries = libraries.into_inner();
    if let Some(error) = libraries.error {
        return Err(error);
    }
    let (models, tobj_materials) = result.map_err(|e| {
        let stopped_at = line_of(text, text.len() - reader.get_ref().1.len());
        obj_error(path, text, stopped_at, e)
    })?;
    // An `Err` would mean no library could be read; the placeholders always can.
    let tobj_materials = tobj_materials.unwrap_or_default();

    let (materials, index_of) = libraries.mesh_materials(&tobj_materials, &mesh_stem(path))?;
    let mut mesh = Mesh { materials, warnings: libraries.warnings, ..Mesh::default() };
    let placement = Placement::new(options.transform);
    for model in &models {
        let material = model.mesh.material_id.map(|i| index_of[i]);
        add_triangles(&mut mesh, &model.mesh, material, &placement, options.smooth);
    }
    Ok(mesh)
}

/// Not a file name anyone writes: a NUL cannot be in a path.
const PLACEHOLDER_LIBRARY: &str = "\0placeholders";

/// The names after `usemtl`, each once, read as tobj reads them.
fn usemtl_names(text: &str) -> Vec<String> {
    let mut seen = HashSet::new();
    let mut names = Vec::new();
    for line in text.lines() {
        if line.split_whitespace().next() == Some("usemtl") {
            let name = line.split_once(' ').unwrap_or_default().1.trim();
            if !name.is_empty() && seen.insert(name) {
                names.push(name.to_owned());
            }
        }
    }
    names
}

fn placeholder_library(names: &[String]) -> tobj::MTLLoadResult {
    let materials = names.iter().map(|name| tobj::Material { name: name.clone(), ..Default::default() });
    let map = names.iter().enumerate().map(|(i, name)| (name.clone(), i));
    Ok((materials.collect(), map.collect()))
}

/// A mesh's name for its materials: the file name without `.gz` and `.obj`.
fn mesh_stem(path: &Path) -> String {
    let name = path.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let name = strip_suffix_ignore_case(&name, ".gz");
    strip_suffix_ignore_case(name, ".obj").to_owned()
}

fn strip_suffix_ignore_case<'a>(name: &'a str, suffix: &str) -> &'a str {
    let cut = name.len().saturating_sub(suffix.len());
    match name.get(cut..) {
        Some(end) if end.eq_ignore_ascii_case(suffix) => &name[..cut],
        _ => name,
    }
}

// --- MTL libraries ------------------------------------------------------------------

/// The MTL libraries an OBJ file names, as tobj asks for them while it reads.
struct Libraries {
    obj_path: PathBuf,
    enabled: bool,
    /// Each library read, with the index of its first material in tobj's list
    /// (tobj appends each library's materials in turn, after the placeholders).
    sources: Vec<Library>,
    placeholder_count: usize,
    material_count: usize,
    warnings: Vec<String>,
    /// A library that exists but cannot be parsed stops the whole mesh; tobj would
    /// only drop its materials, so the error is kept here until tobj returns.
    error: Option<SceneError>,
}

/// An MTL library read, kept to locate errors in its materials.
struct Library {
    path: PathBuf,
    text: String,
    first_material: usize,
}

impl Libraries {
    fn new(obj_path: &Path, enabled: bool, placeholder_count: usize) -> Self {
        Libraries {
            obj_path: obj_path.to_owned(),
            enabled,
            sources: Vec::new(),
            placeholder_count,
            material_count: placeholder_count,
            warnings: Vec::new(),
            error: None,
        }
    }

    /// tobj's material loader: `name` is as written after `mtllib`, relative to the OBJ.
    fn load(&mut self, name: &Path) -> tobj::MTLLoadResult {
        if !self.enabled || self.error.is_some() {
            return Ok((Vec::new(), Default::default()));
        }
        let dir = self.obj_path.parent().unwrap_or(Path::new(""));
        let path = dir.join(name);
        let text = match read_library(&path) {
            Ok(text) => text,
            Err(e) => {
                let obj = self.obj_path.display();
                self.warnings.push(format!("{obj}: material library not read: {e}"));
                return Err(LoadError::OpenFileFailed);
            }
        };
        let mut rest = text.as_bytes();
        match tobj::load_mtl_buf(&mut rest) {
            Ok((materials, names)) => {
                let first_material = self.material_count;
                self.material_count += materials.len();
                self.sources.push(Library { path, text, first_material });
                Ok((materials, names))
            }
            Err(e) => {
                let line = line_of(&text, text.len() - rest.len());
                let found = shorten(line_text(&text, line));
                let message = format!("expected a valid MTL statement, found `{found}` ({e})");
                self.error = Some(SceneError::at(path, line, 1, message));
                Err(e)
            }
        }
    }

    /// tobj's materials (placeholders, then each library's) as one [`MeshMaterial`] per
    /// name, and for each of tobj's indices the index of its name's.
    fn mesh_materials(
        &self,
        all: &[tobj::Material],
        stem: &str,
    ) -> Result<(Vec<MeshMaterial>, Vec<usize>), SceneError> {
        let mut materials: Vec<MeshMaterial> = Vec::new();
        let mut by_name: HashMap<&str, usize> = HashMap::new();
        let mut index_of = Vec::with_capacity(all.len());
        for (i, m) in all.iter().enumerate() {
            let k = *by_name.entry(&m.name).or_insert_with(|| {
                materials.push(MeshMaterial { name: m.name.clone(), mtl: None });
                materials.len() - 1
            });
            // A later definition of a name replaces an earlier one, as in tobj.
            if i >= self.placeholder_count {
                materials[k].mtl = Some(self.whitted(i, m, stem)?);
            }
            index_of.push(k);
        }
        Ok((materials, index_of))
    }

    /// Material `index` of tobj's list, mapped onto Whitted's parameters.
    fn whitted(&self, index: usize, m: &tobj::Material, stem: &str) -> Result<Material, SceneError> {
        let Some(found) = non_finite_value(m) else {
            return Ok(whitted_material(m, format!("{stem}.{}", m.name)));
        };
        let message = format!("expected finite numbers in material `{}`, found `{found}`", m.name);
        // Libraries are appended in order, so the last one starting at or before
        // `index` holds it.
        match self.sources.iter().rev().find(|s| s.first_material <= index) {
            Some(source) => {
                let line = newmtl_line(&source.text, &m.name).unwrap_or(1);
                Err(SceneError::at(&source.path, line, 1, message))
            }
            None => Err(SceneError::file(&self.obj_path, message)),
        }
    }
}

/// Reads `path`, or `path.gz` when only a compressed copy exists (a gzipped OBJ's
/// library may have been compressed along with it).
fn read_library(path: &Path) -> Result<String, SceneError> {
    let mut gz = path.as_os_str().to_owned();
    gz.push(".gz");
    let gz = PathBuf::from(gz);
    if !path.exists() && gz.exists() { crate::read_text(&gz) } else { crate::read_text(path) }
}

fn newmtl_line(text: &str, name: &str) -> Option<usize> {
    text.lines()
        .position(|l| {
            let mut words = l.split_whitespace();
            words.next() == Some("newmtl") && l.trim_start()["newmtl".len()..].trim() == name
        })
        .map(|i| i + 1)
}

/// The first MTL statement that [`whitted_material`] uses whose number is NaN or
/// infinite (tobj reads `nan` and `inf` as numbers), or that does not parse (`Tr`,
/// which tobj leaves as text).
fn non_finite_value(m: &tobj::Material) -> Option<String> {
    let colors = [("Kd", m.diffuse), ("Ks", m.specular)];
    let bad_color = colors.into_iter().find_map(|(key, c)| {
        let c = c?;
        (!c.iter().all(|x| x.is_finite())).then(|| format!("{key} {} {} {}", c[0], c[1], c[2]))
    });
    let numbers = [("Ns", m.shininess), ("d", m.dissolve), ("Ni", m.optical_density)];
    let bad_number =
        || numbers.into_iter().find_map(|(key, x)| x.filter(|x| !x.is_finite()).map(|x| format!("{key} {x}")));
    let bad_tr = || {
        let tr = m.unknown_param.get("Tr").filter(|_| m.dissolve.is_none())?;
        (!tr.trim().parse::<f32>().is_ok_and(f32::is_finite)).then(|| format!("Tr {}", tr.trim()))
    };
    bad_color.or_else(bad_number).or_else(bad_tr)
}

/// Maps an MTL material onto Whitted's parameters:
///
/// - `Kd` is the colour, with `kd = 1` (Whitted's diffuse term is `kd * color`);
/// - `Ks`, reduced to its largest channel, is `ks`: Whitted uses one weight for both the
///   highlight and the mirror reflection, so a specular MTL material is also a mirror;
/// - `Ns` is the Phong exponent `shine`;
/// - `d` (dissolve, opacity) gives `transmittance = 1 - d`, or else `Tr` is it directly;
/// - `Ni` is the index of refraction; 0 (a common "unset") means 1.
///
/// What is missing takes [`Material::default`]'s value. Weights are clamped to
/// `[0, 1]` and the exponent to `>= 0`. `Ka`, `Ke`, `illum` and textures are ignored.
/// Non-finite values are not checked here (the reader rejects them before).
pub fn whitted_material(m: &tobj::Material, name: String) -> Material {
    let default = Material::default();
    let weight = |x: f32| x.clamp(0.0, 1.0);
    let transmittance = match (m.dissolve, m.unknown_param.get("Tr")) {
        (Some(d), _) => 1.0 - d,
        (None, Some(tr)) => tr.trim().parse().unwrap_or(default.transmittance),
        (None, None) => default.transmittance,
    };
    Material {
        name,
        color: m.diffuse.map_or(default.color, |kd| Vec3::from(kd).max(Vec3::ZERO)),
        kd: 1.0,
        ks: m.specular.map_or(default.ks, |ks| weight(Vec3::from(ks).max_element())),
        shine: m.shininess.map_or(default.shine, |ns| ns.max(0.0)),
        transmittance: weight(transmittance),
        ior: match m.optical_density {
            Some(ni) if ni > 0.0 => ni,
            _ => default.ior,
        },
        two_sided: false,
    }
}

// --- Triangles ----------------------------------------------------------------------

/// A transform ready for vertices and normals.
struct Placement {
    transform: Affine3A,
    /// Inverse transpose of the linear part, for normals; `None` when singular.
    normal_matrix: Option<Mat3A>,
    /// A mirroring transform turns counter-clockwise faces clockwise; swapping two
    /// vertices keeps the front faces in front.
    mirrors: bool,
}

impl Placement {
    fn new(transform: Affine3A) -> Self {
        let det = transform.matrix3.determinant();
        let normal_matrix = (det != 0.0 && det.is_finite()).then(|| transform.matrix3.inverse().transpose());
        Placement { transform, normal_matrix, mirrors: det < 0.0 }
    }
}

fn add_triangles(mesh: &mut Mesh, data: &tobj::Mesh, material: Option<usize>, placement: &Placement, smooth: bool) {
    let has_normals = smooth && data.normals.len() == data.positions.len();
    let at = |array: &[f32], i: u32| {
        let i = i as usize * 3;
        array.get(i..i + 3).map(Vec3::from_slice)
    };
    for face in data.indices.chunks_exact(3) {
        let mut corners = [0, 1, 2].map(|k| at(&data.positions, face[k]));
        let mut normals = [0, 1, 2].map(|k| at(&data.normals, face[k]).filter(|_| has_normals));
        if placement.mirrors {
            corners.swap(1, 2);
            normals.swap(1, 2);
        }
        let [Some(a), Some(b), Some(c)] = corners else {
            mesh.skipped += 1;
            continue;
        };
        let vertices = [a, b, c].map(|p| placement.transform.transform_point3(p));
        if triangle_has_no_area(vertices) {
            mesh.skipped += 1;
            continue;
        }
        let normals = match (placement.normal_matrix, normals) {
            (Some(m), [Some(a), Some(b), Some(c)]) => unit_normals([a, b, c].map(|n| m * n)),
            _ => None,
        };
        mesh.triangles.push(MeshTriangle { shape: Shape::Triangle { vertices, normals }, material });
    }
}

// --- Errors -------------------------------------------------------------------------

/// The 1-based line holding byte `offset`, where `offset` is just past what tobj has
/// consumed: that is past the newline of the line it stopped on.
fn line_of(text: &str, offset: usize) -> usize {
    let consumed = &text.as_bytes()[..offset.saturating_sub(1).min(text.len())];
    consumed.iter().filter(|&&b| b == b'\n').count() + 1
}

fn line_text(text: &str, line: usize) -> &str {
    text.lines().nth(line - 1).unwrap_or("").trim()
}

fn obj_error(path: &Path, text: &str, stopped_at: usize, e: LoadError) -> SceneError {
    use LoadError::*;
    let out_of_bounds =
        matches!(e, FaceVertexOutOfBounds | FaceTexCoordOutOfBounds | FaceNormalOutOfBounds | FaceColorOutOfBounds);
    let line = if out_of_bounds { first_bad_face(text).unwrap_or(stopped_at) } else { stopped_at };
    let expected = match e {
        PositionParseError => "`v x y z` with numbers",
        ColorParseError => "`v` with 3, 4 or 6 numbers",
        ScalingByZeroError => "a non-zero `w` in `v x y z w`",
        NormalParseError => "`vn x y z` with numbers",
        TexcoordParseError => "`vt u v` with numbers",
        FaceParseError => "`f` with vertex references (`v`, `v/vt`, `v//vn` or `v/vt/vn`)",
        InvalidObjectName => "a name after `o` or `g`",
        InvalidPolygon => "a face of at least three vertices",
        MaterialParseError => "a material name after `usemtl`",
        _ if out_of_bounds => "faces that refer to vertices, texture coordinates and normals defined before them",
        _ => "a valid OBJ statement",
    };
    let found = shorten(line_text(text, line));
    SceneError::at(path, line, 1, format!("expected {expected}, found `{found}`"))
}

/// The line of the first face that refers to a vertex, texture coordinate or normal
/// that no line before it defines.
fn first_bad_face(text: &str) -> Option<usize> {
    let mut defined = [0usize; 3]; // v, vt, vn
    for (i, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => defined[0] += 1,
            Some("vt") => defined[1] += 1,
            Some("vn") => defined[2] += 1,
            Some("f") if !words.all(|w| face_vertex_is_defined(w, defined)) => return Some(i + 1),
            _ => {}
        }
    }
    None
}

/// Whether `v/vt/vn` (parts optional) refers only to defined elements; OBJ indices
/// count from 1, and negative ones back from the last defined. A part that is not
/// a number is tobj's to refuse, as a face it cannot parse.
fn face_vertex_is_defined(word: &str, defined: [usize; 3]) -> bool {
    word.split('/').zip(defined).all(|(index, count)| {
        let count = count as i64;
        index.parse::<i64>().map_or(true, |i| (1..=count).contains(&i) || (-count..0).contains(&i))
    })
}
