//! What `bench-rays` measures on: an OBJ mesh read as embree-bench reads it, or a
//! scene file loaded as `render` loads it, then made two-sided.
use crescendo_accel::Aggregate;
use crescendo_scene::{Material, Object, Scene, Shape};
use glam::Vec3;
use std::path::Path;

pub(crate) struct Input {
    geometry: Geometry,
    /// The used vertices' AABB for an OBJ; `None` for a scene file (the BVH's bounds).
    pub bounds: Option<(Vec3, Vec3)>,
    /// Triangles of an OBJ mesh (degenerate ones included, as Embree gets them).
    pub triangles: Option<usize>,
    pub skipped: usize,
    pub camera: Option<CamSpec>,
    pub light: Option<Vec3>,
}

/// What the BVH is built over: an OBJ's triangles are made into scene objects
/// only as the BVH takes them, so that a big mesh is not held twice.
enum Geometry {
    Mesh(ObjMesh),
    Scene(Scene),
}

impl Input {
    /// The BVH; `last`: no other will be built, so a mesh is given up to it and
    /// freed as soon as its triangles are taken.
    pub fn build(&mut self, last: bool) -> Aggregate {
        let materials = [Material { name: "bench".into(), two_sided: true, ..Material::default() }];
        match &mut self.geometry {
            Geometry::Scene(scene) => Aggregate::build(scene),
            Geometry::Mesh(mesh) if last => {
                let ObjMesh { vertices, triangles, .. } = std::mem::take(mesh);
                Aggregate::build_from(&materials, triangles.into_iter().map(move |t| triangle(&vertices, t)))
            }
            Geometry::Mesh(mesh) => {
                Aggregate::build_from(&materials, mesh.triangles.iter().map(|&t| triangle(&mesh.vertices, t)))
            }
        }
    }
}

fn triangle(vertices: &[[f32; 3]], t: [u32; 3]) -> Object {
    Object {
        shape: Shape::Triangle { vertices: t.map(|k| Vec3::from(vertices[k as usize])), normals: None },
        material: 0,
    }
}

pub(crate) struct CamSpec {
    pub eye: Vec3,
    pub at: Vec3,
    pub up: Vec3,
    pub fov: f32,
}

pub(crate) fn load_input(path: &Path) -> Result<Input, String> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("").to_ascii_lowercase();
    let stem = name.strip_suffix(".gz").unwrap_or(&name);
    if stem.ends_with(".obj") {
        let mut lines = crescendo_scene::read_lines(path).map_err(|e| e.to_string())?;
        let mesh = parse_obj(&mut lines)?;
        if mesh.triangles.is_empty() {
            return Err(format!("{}: the mesh has no triangles", path.display()));
        }
        let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for t in &mesh.triangles {
            for &k in t {
                let p = Vec3::from(mesh.vertices[k as usize]);
                lo = lo.min(p);
                hi = hi.max(p);
            }
        }
        Ok(Input {
            bounds: Some((lo, hi)),
            triangles: Some(mesh.triangles.len()),
            skipped: mesh.skipped,
            geometry: Geometry::Mesh(mesh),
            camera: None,
            light: None,
        })
    } else {
        let mut scene = crescendo_scene::load(path).map_err(|e| e.to_string())?;
        if scene.objects.is_empty() {
            return Err(format!("{}: the scene has no primitives", path.display()));
        }
        scene.make_two_sided();
        let c = &scene.camera;
        let camera = Some(CamSpec { eye: c.from, at: c.at, up: c.up, fov: c.fov_deg });
        let light = scene.lights.first().map(|l| l.position);
        let skipped = scene.skipped;
        Ok(Input { geometry: Geometry::Scene(scene), bounds: None, triangles: None, skipped, camera, light })
    }
}

/// Where [`parse_obj`] reads its lines from.
trait Lines {
    /// The next line and its number (from 1); `None` after the last.
    fn next_line(&mut self) -> Result<Option<(usize, &str)>, String>;
    /// The file, as errors name it.
    fn name(&self) -> String;
}

impl Lines for crescendo_scene::TextLines {
    fn next_line(&mut self) -> Result<Option<(usize, &str)>, String> {
        crescendo_scene::TextLines::next_line(self).map_err(|e| e.to_string())
    }

    fn name(&self) -> String {
        self.path().display().to_string()
    }
}

#[derive(Default)]
struct ObjMesh {
    vertices: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
    skipped: usize,
}

/// embree-bench's reader: `v x y z` and `f a b c ...` (each `i`, `i/t`, `i//n` or `i/t/n`,
/// 1-based, negative counting back from the last vertex read), fan-triangulated.
/// Faces with fewer than three vertices or bad indices are skipped and counted;
/// everything else in the file is ignored. The file is read as it is parsed.
fn parse_obj(lines: &mut impl Lines) -> Result<ObjMesh, String> {
    let mut m = ObjMesh::default();
    let mut poly: Vec<i64> = Vec::new();
    let name = lines.name();
    while let Some((line_no, line)) = lines.next_line()? {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let mut c = [0.0f32; 3];
                for x in &mut c {
                    *x = words.next().and_then(|w| w.parse::<f32>().ok()).filter(|x| x.is_finite()).ok_or_else(
                        || {
                            format!(
                                "{}:{line_no}: expected `v x y z` with finite numbers, found `{}`",
                                name,
                                line.trim()
                            )
                        },
                    )?;
                }
                m.vertices.push(c);
            }
            Some("f") => {
                poly.clear();
                let nv = m.vertices.len() as i64;
                let mut bad = false;
                for w in words {
                    if w.starts_with('#') {
                        break;
                    }
                    match w.split('/').next().unwrap_or("").parse::<i64>() {
                        Ok(i) if i > 0 && i <= u32::MAX as i64 => poly.push(i - 1),
                        Ok(i) if i < 0 && nv + i >= 0 => poly.push(nv + i),
                        _ => {
                            bad = true;
                            break;
                        }
                    }
                }
                if bad || poly.len() < 3 {
                    m.skipped += 1;
                    continue;
                }
                for j in 1..poly.len() - 1 {
                    m.triangles.push([poly[0] as u32, poly[j] as u32, poly[j + 1] as u32]);
                }
            }
            _ => {}
        }
    }
    // Positive indices may point forward; drop triangles beyond the last vertex.
    let nv = m.vertices.len() as u32;
    let before = m.triangles.len();
    m.triangles.retain(|t| t.iter().all(|&k| k < nv));
    m.skipped += before - m.triangles.len();
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obj_reader_matches_embree_bench() {
        let text = "# c\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1/1/1 2//1 3 4\nf -4 -3 -2\nf 1 2\nf 1 2 9\nf 1 0 2\n";
        let m = parse_obj(&mut Text(text.lines().enumerate())).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 2]]);
        assert_eq!(m.skipped, 3);
        let e = parse_obj(&mut Text("# c\nv 1 x 2\n".lines().enumerate())).err().unwrap();
        assert_eq!(e, "text:2: expected `v x y z` with finite numbers, found `v 1 x 2`");
    }

    struct Text<'a>(std::iter::Enumerate<std::str::Lines<'a>>);

    impl Lines for Text<'_> {
        fn next_line(&mut self) -> Result<Option<(usize, &str)>, String> {
            Ok(self.0.next().map(|(i, line)| (i + 1, line)))
        }

        fn name(&self) -> String {
            "text".into()
        }
    }
}
