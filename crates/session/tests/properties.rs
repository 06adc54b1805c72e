//! Properties over random small scenes and random step sequences (proptest, which
//! shrinks a failure to a small scene and few steps): whatever the session did
//! before, a last step at full settings ends on the conventional render.
mod common;

use common::{conventional, run};
use crescendo_scene::{Camera, Material, Object, PointLight, Scene, Shape};
use glam::Vec3;
use proptest::prelude::*;

const SIZE: (u32, u32) = (24, 18);

fn vec3(lo: f32, hi: f32) -> impl Strategy<Value = Vec3> {
    (lo..hi, lo..hi, lo..hi).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

/// Mirrors, glass and matte: every kind of ray the tree casts.
fn material() -> impl Strategy<Value = Material> {
    (vec3(0.1, 1.0), 0.0f32..1.0, 0.0f32..0.9, prop_oneof![Just(0.0f32), 0.2f32..0.9], 1.0f32..1.8).prop_map(
        |(color, kd, ks, transmittance, ior)| Material {
            color,
            kd,
            ks,
            shine: 20.0,
            transmittance,
            ior,
            ..Material::default()
        },
    )
}

fn object(materials: u32) -> impl Strategy<Value = Object> {
    let sphere = (vec3(-2.0, 2.0), 0.2f32..1.5, 0..materials).prop_map(|(center, radius, material)| Object {
        shape: Shape::Sphere { center, radius, inside: false },
        material,
    });
    let floor = (-2.0f32..-0.5, 0..materials).prop_map(|(y, material)| Object {
        shape: Shape::Polygon {
            vertices: vec![
                Vec3::new(-6.0, y, -6.0),
                Vec3::new(-6.0, y, 6.0),
                Vec3::new(6.0, y, 6.0),
                Vec3::new(6.0, y, -6.0),
            ],
        },
        material,
    });
    prop_oneof![3 => sphere, 1 => floor]
}

fn scene() -> impl Strategy<Value = Scene> {
    (
        prop::collection::vec(material(), 1..4),
        prop::collection::vec(vec3(-6.0, 6.0).prop_map(|position| PointLight { position, color: Vec3::ONE }), 1..3),
        vec3(0.0, 0.3),
    )
        .prop_flat_map(|(materials, lights, background)| {
            let n = materials.len() as u32;
            (Just(materials), Just(lights), Just(background), prop::collection::vec(object(n), 1..6))
        })
        .prop_map(|(materials, lights, background, objects)| Scene {
            camera: Camera { from: Vec3::new(0.0, 1.0, 7.0), width: SIZE.0, height: SIZE.1, ..Camera::default() },
            background,
            ambient: Vec3::splat(0.1),
            lights,
            materials,
            objects,
            ..Scene::default()
        })
}

/// A step of any kind but a sub-pixel one (cells never merge, so a session that
/// went below a pixel cannot end on the conventional image).
fn step() -> impl Strategy<Value = String> {
    prop_oneof![
        (1u32..6).prop_map(|d| format!("depth={d}")),
        (1u32..6, prop_oneof![Just("0"), Just("64KiB")]).prop_map(|(d, r)| format!("reuse={r} depth={d}")),
        (prop_oneof![Just(4u32), Just(8), Just(16)], 0.0f32..0.2, any::<bool>(), 1u32..6).prop_map(|(c, t, i, d)| {
            format!("cell={c} tolerance={t} inclusion={} depth={d}", if i { "on" } else { "off" })
        }),
        (0u32..12, 0u32..9).prop_map(|(x, y)| format!("cell=8 region={x},{y},{},{}", x + 8, y + 6)),
        (1u64..4000).prop_map(|b| format!("cell=8 auto,budget={b}")),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn any_steps_then_full_settings_give_the_conventional_render(
        scene in scene(),
        steps in prop::collection::vec(step(), 0..4),
        cell in prop_oneof![Just(None), Just(Some(8u32))],
    ) {
        // Full settings: every pixel its own cell (or pixel mode), the whole tree.
        let last = match cell {
            Some(c) => format!("cell={c} min-cell=1 tolerance=0 region=all depth=5"),
            None if steps.iter().any(|s| s.contains("cell=")) => {
                "min-cell=1 tolerance=0 region=all depth=5".to_string()
            }
            None => "depth=5".to_string(),
        };
        let all: Vec<&str> = steps.iter().map(String::as_str).chain([last.as_str()]).collect();
        let (images, _) = run(&scene, SIZE, &all.join("; "));
        let expected = conventional(&scene, SIZE, 5);
        prop_assert!(images.last().unwrap().pixels == expected.pixels, "steps `{}`", all.join("; "));
    }
}
