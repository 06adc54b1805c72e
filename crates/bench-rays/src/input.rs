//! What `bench-rays` measures on: an OBJ mesh read as embree-bench reads it, or a
//! scene file loaded as `render` loads it, then made two-sided.
use crescendo_scene::{Material, Object, Scene, Shape};
use glam::Vec3;
use std::path::Path;

pub(crate) struct Input {
    pub scene: Scene,
    /// The used vertices' AABB for an OBJ; `None` for a scene file (the BVH's bounds).
    pub bounds: Option<(Vec3, Vec3)>,
    /// Triangles of an OBJ mesh (degenerate ones included, as Embree gets them).
    pub triangles: Option<usize>,
    pub skipped: usize,
    pub camera: Option<CamSpec>,
    pub light: Option<Vec3>,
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
        let text = crescendo_scene::read_text(path).map_err(|e| e.to_string())?;
        let mesh = parse_obj(&text).map_err(|e| format!("{}: {e}", path.display()))?;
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
        let material = Material { name: "bench".into(), two_sided: true, ..Material::default() };
        let objects = mesh
            .triangles
            .iter()
            .map(|t| Object {
                shape: Shape::Triangle { vertices: t.map(|k| Vec3::from(mesh.vertices[k as usize])), normals: None },
                material: 0,
            })
            .collect();
        let scene = Scene { materials: vec![material], objects, ..Scene::default() };
        Ok(Input {
            scene,
            bounds: Some((lo, hi)),
            triangles: Some(mesh.triangles.len()),
            skipped: mesh.skipped,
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
        Ok(Input { scene, bounds: None, triangles: None, skipped, camera, light })
    }
}

struct ObjMesh {
    vertices: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
    skipped: usize,
}

/// embree-bench's reader: `v x y z` and `f a b c ...` (each `i`, `i/t`, `i//n` or `i/t/n`,
/// 1-based, negative counting back from the last vertex read), fan-triangulated.
/// Faces with fewer than three vertices or bad indices are skipped and counted;
/// everything else in the file is ignored.
fn parse_obj(text: &str) -> Result<ObjMesh, String> {
    let mut m = ObjMesh { vertices: Vec::new(), triangles: Vec::new(), skipped: 0 };
    let mut poly: Vec<i64> = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let mut c = [0.0f32; 3];
                for x in &mut c {
                    *x = words.next().and_then(|w| w.parse::<f32>().ok()).filter(|x| x.is_finite()).ok_or_else(
                        || {
                            format!(
                                "line {}: expected `v x y z` with finite numbers, found `{}`",
                                line_no + 1,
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
        let m = parse_obj(text).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 2]]);
        assert_eq!(m.skipped, 3);
        assert!(parse_obj("v 1 x 2\n").is_err());
    }
}
