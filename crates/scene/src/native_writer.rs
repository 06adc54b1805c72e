//! A scene written in the native format (`docs/scene-format.md`): what
//! `crescendo convert` writes, and what [`crate::native::parse`] reads back to the
//! same scene (shapes grouped by kind, as the reader keeps them; materials named
//! so that their alphabetical order is their order).
//!
//! Numbers are written in Rust's shortest form that reads back to the same `f32`
//! (the reader takes them as `f64` and rounds), and the full `f64` value of the
//! `f32` in the rare case where that rounding would not land on it.
use crate::{Encoding, Material, Scene, Shape};
use glam::Vec3;
use std::fmt::Write;

/// The scene in the native format; refused when it holds triangles (NFF patches
/// or mesh faces), which the native format reads from OBJ files only.
pub fn to_native(scene: &Scene) -> Result<String, String> {
    let triangles = scene.objects.iter().filter(|o| matches!(o.shape, Shape::Triangle { .. })).count();
    if triangles > 0 {
        return Err(format!(
            "{triangles} triangles (NFF patches or mesh faces): the native format reads triangles from OBJ files only"
        ));
    }
    let names = material_names(&scene.materials);
    let c = &scene.camera;
    let mut out = String::new();
    let w = &mut out;
    let _ = writeln!(w, "[camera]");
    let _ = writeln!(w, "from = {}\nat = {}\nup = {}", v3(c.from), v3(c.at), v3(c.up));
    let _ = writeln!(w, "fov = {}\nhither = {}\nsize = [{}, {}]", num(c.fov_deg), num(c.hither), c.width, c.height);
    let encoding = match scene.encoding {
        Encoding::Linear => "linear",
        Encoding::Srgb => "srgb",
    };
    let _ = writeln!(w, "\n[image]");
    let _ = writeln!(
        w,
        "background = {}\nambient = {}\nencoding = \"{encoding}\"",
        v3(scene.background),
        v3(scene.ambient)
    );
    for (m, name) in scene.materials.iter().zip(&names) {
        let m = &written(m);
        let _ = writeln!(w, "\n[materials.{name}]");
        let _ =
            writeln!(w, "color = {}\nkd = {}\nks = {}\nshine = {}", v3(m.color), num(m.kd), num(m.ks), num(m.shine));
        let _ =
            writeln!(w, "transmittance = {}\nior = {}\ntwo_sided = {}", num(m.transmittance), num(m.ior), m.two_sided);
    }
    for l in &scene.lights {
        let _ = writeln!(w, "\n[[lights]]\nposition = {}\ncolor = {}", v3(l.position), v3(l.color));
    }
    // The reader keeps shapes grouped by kind: written in that order, they read back in it.
    for kind in 0..3 {
        for o in &scene.objects {
            let material = &names[o.material as usize];
            match (&o.shape, kind) {
                (Shape::Sphere { center, radius, inside }, 0) => {
                    let _ = writeln!(w, "\n[[spheres]]\ncenter = {}\nradius = {}", v3(*center), num(*radius));
                    let _ = writeln!(w, "inside = {inside}\nmaterial = {material}");
                }
                (Shape::Cone { base, base_radius, apex, apex_radius, inside }, 1) => {
                    let _ = writeln!(w, "\n[[cones]]\nbase = {}\nbase_radius = {}", v3(*base), num(*base_radius));
                    let _ = writeln!(w, "apex = {}\napex_radius = {}", v3(*apex), num(*apex_radius));
                    let _ = writeln!(w, "inside = {inside}\nmaterial = {material}");
                }
                (Shape::Polygon { vertices }, 2) => {
                    let list: Vec<String> = vertices.iter().map(|v| v3(*v)).collect();
                    let _ = writeln!(w, "\n[[polygons]]\nvertices = [{}]\nmaterial = {material}", list.join(", "));
                }
                _ => {}
            }
        }
    }
    Ok(out)
}

/// A material as written: the index of refraction of one that transmits nothing,
/// which nothing reads, as 1 when it is not positive (NFF writes 0; the native
/// format asks for a positive one).
fn written(m: &Material) -> Material {
    let ior = if m.transmittance == 0.0 && m.ior <= 0.0 { 1.0 } else { m.ior };
    Material { ior, ..m.clone() }
}

/// Each material's name as a quoted TOML key: its own where the names, in id
/// order, are distinct and already alphabetical (the reader numbers materials
/// alphabetically); else `m0`, `m1`, … padded so that they sort in order.
fn material_names(materials: &[Material]) -> Vec<String> {
    let own: Vec<&str> = materials.iter().map(|m| m.name.as_str()).collect();
    let keep = own.windows(2).all(|p| p[0] < p[1]);
    let digits = materials.len().max(1).to_string().len();
    (0..materials.len())
        .map(|k| match keep {
            true => quoted(own[k]),
            false => quoted(&format!("m{k:0digits$}")),
        })
        .collect()
}

fn quoted(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

fn v3(v: Vec3) -> String {
    format!("[{}, {}, {}]", num(v.x), num(v.y), num(v.z))
}

fn num(x: f32) -> String {
    let short = format!("{x:?}");
    match short.parse::<f64>() {
        Ok(back) if back as f32 == x => short,
        _ => format!("{:?}", x as f64),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::native::parse;
    use crate::{Camera, Object, PointLight};
    use proptest::prelude::*;
    use std::path::Path;

    /// `scene` with its shapes grouped by kind, as the reader groups them, and
    /// its materials named as the writer names them.
    fn as_read(scene: &Scene) -> Scene {
        let kind = |o: &Object| match o.shape {
            Shape::Sphere { .. } => 0,
            Shape::Cone { .. } => 1,
            _ => 2,
        };
        let mut s = scene.clone();
        s.objects.sort_by_key(kind);
        (s.skipped, s.warnings) = (0, Vec::new());
        for (m, name) in s.materials.iter_mut().zip(material_names(&scene.materials)) {
            *m = Material { name: name.trim_matches('"').to_string(), ..written(m) };
        }
        s
    }

    fn round_trip(scene: &Scene) -> Scene {
        let text = to_native(scene).unwrap();
        parse(&text, Path::new("written.toml")).unwrap_or_else(|e| panic!("{e}\n{text}"))
    }

    fn f() -> impl Strategy<Value = f32> {
        prop_oneof![-1e6f32..1e6, -1.0f32..1.0, Just(0.0), 1e-30f32..1e-3]
    }

    fn v() -> impl Strategy<Value = Vec3> {
        (f(), f(), f()).prop_map(|(x, y, z)| Vec3::new(x, y, z))
    }

    fn shape() -> impl Strategy<Value = Shape> {
        prop_oneof![
            (v(), 1e-3f32..1e4, any::<bool>()).prop_map(|(center, radius, inside)| Shape::Sphere {
                center,
                radius,
                inside
            }),
            (v(), 0.0f32..10.0, 0.1f32..10.0, any::<bool>()).prop_map(|(base, r0, r1, inside)| Shape::Cone {
                base,
                base_radius: r0,
                apex: base + Vec3::new(0.0, 1.0, 0.5),
                apex_radius: r1,
                inside
            }),
            (-100.0f32..100.0, -100.0f32..100.0, 3usize..7).prop_map(|(x, y, n)| Shape::Polygon {
                vertices: (0..n)
                    .map(|k| {
                        let a = k as f32 / n as f32 * std::f32::consts::TAU;
                        Vec3::new(x + a.cos(), y + a.sin(), 1.5)
                    })
                    .collect()
            }),
        ]
    }

    fn scene() -> impl Strategy<Value = Scene> {
        let material = (v(), 0.0f32..2.0, 0.0f32..1.0, 0.0f32..100.0, 0.0f32..1.0, 0.5f32..2.5, any::<bool>());
        (
            prop::collection::vec(material, 1..4),
            prop::collection::vec((v(), v()), 0..4),
            prop::collection::vec((shape(), 0u32..4), 0..8),
            any::<bool>(),
            any::<bool>(),
        )
            .prop_map(|(materials, lights, shapes, srgb, sorted)| {
                let n = materials.len() as u32;
                Scene {
                    camera: Camera { from: Vec3::new(0.1, 2.0, 7.0), fov_deg: 33.3, hither: 0.01, ..Camera::default() },
                    background: Vec3::new(0.1, 0.2, 0.3),
                    ambient: Vec3::splat(0.1),
                    lights: lights
                        .into_iter()
                        .map(|(position, color)| PointLight { position, color: color.abs() })
                        .collect(),
                    materials: materials
                        .into_iter()
                        .enumerate()
                        .map(|(k, (color, kd, ks, shine, transmittance, ior, two_sided))| Material {
                            // Names in order are kept; others are renamed.
                            name: if sorted { format!("glass {k}") } else { format!("m{}", 9 - k) },
                            color: color.abs(),
                            kd,
                            ks,
                            shine,
                            transmittance,
                            ior,
                            two_sided,
                        })
                        .collect(),
                    objects: shapes.into_iter().map(|(shape, m)| Object { shape, material: m % n }).collect(),
                    encoding: if srgb { Encoding::Srgb } else { Encoding::Linear },
                    ..Scene::default()
                }
            })
    }

    proptest! {
        #[test]
        fn what_the_writer_writes_reads_back_to_the_same_scene(scene in scene()) {
            prop_assert_eq!(round_trip(&scene), as_read(&scene));
        }
    }

    #[test]
    fn every_shipped_nff_scene_without_triangles_reads_back_the_same() {
        let mut converted = 0;
        for entry in std::fs::read_dir(crescendo_testkit::scene_path("spd")).unwrap() {
            let path = entry.unwrap().path();
            if !path.to_string_lossy().ends_with(".nff.gz") {
                continue;
            }
            let scene = crate::load(&path).unwrap();
            match to_native(&scene) {
                Ok(_) => {
                    assert_eq!(round_trip(&scene), as_read(&scene), "{}", path.display());
                    converted += 1;
                }
                Err(e) => assert!(e.contains("triangles"), "{}: {e}", path.display()),
            }
        }
        assert!(converted >= 10, "only {converted} converted");
    }
}
