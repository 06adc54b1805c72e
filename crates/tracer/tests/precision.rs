//! Small and distant objects keep their shading: the telephoto views that once
//! speckled and faceted, against POV-Ray 3.7's `f64` renders of the same files,
//! and scenes scaled by powers of ten and of two.
use crescendo_accel::Aggregate;
use crescendo_film::compare::pixels_off;
use crescendo_scene::{Encoding, Scene, Shape};
use crescendo_tracer::{SampleGrid, TraceOptions, Tracer, render};

fn load(relative: &str, two_sided: bool) -> Scene {
    let mut scene = crescendo_testkit::scene(relative);
    if two_sided {
        scene.make_two_sided();
    }
    scene
}

/// The scene's own size, traced at pixel centres, as 8-bit linear RGB.
fn rgb8(scene: &Scene, size: Option<u32>) -> Vec<u8> {
    let aggregate = Aggregate::build(scene);
    let tracer = Tracer::new(scene, &aggregate, TraceOptions::default());
    let (w, h) = size.map_or((scene.camera.width, scene.camera.height), |s| (s, s));
    render(&tracer, w, h, SampleGrid::PixelCentres, &|_| {}).0.to_rgb8(Encoding::Linear)
}

/// A pixel of an 8-bit RGB image `width` wide.
fn pixel(rgb: &[u8], width: u32, x: u32, y: u32) -> [u8; 3] {
    let at = 3 * (y * width + x) as usize;
    [rgb[at], rgb[at + 1], rgb[at + 2]]
}

/// Each view against POV-Ray's render of it (`bench/fidelity.sh` makes them the
/// same way, through nff2pov): distance/radius 53 for the glass and opaque
/// spheres seen through a 2.5° lens, 2000 for the far one.
#[test]
fn small_far_spheres_match_povray_pixel_for_pixel() {
    for (name, two_sided) in [("glass-telephoto", false), ("opaque-telephoto", true), ("far-sphere", false)] {
        let scene = load(&format!("precision/{name}.nff"), two_sided);
        let got = rgb8(&scene, None);
        let reference =
            image::open(crescendo_testkit::scene_path(&format!("precision/{name}.povray.png"))).unwrap().to_rgb8();
        assert_eq!(reference.dimensions(), (scene.camera.width, scene.camera.height));
        let off = pixels_off(reference.as_raw(), &got, 8);
        assert!(off <= 2, "{name}: {off} of {} pixels differ from POV-Ray by more than 8", got.len() / 3);
        if name != "far-sphere" {
            // The front surface, and what lies behind it: 126 and the glass's inside, or full Lambert.
            let expected = if two_sided { 252 } else { 133 };
            let [r, g, b] = pixel(&got, 64, 37, 17);
            assert!([r, g, b].iter().all(|&c| c.abs_diff(expected) <= 1), "{name}: pixel (37, 17) is {r} {g} {b}");
        }
    }
}

/// Every length of `scene` times `k`.
fn scaled(scene: &Scene, k: f32) -> Scene {
    let mut scene = scene.clone();
    scene.camera.from *= k;
    scene.camera.at *= k;
    scene.camera.hither *= k;
    for light in &mut scene.lights {
        light.position *= k;
    }
    for object in &mut scene.objects {
        match &mut object.shape {
            Shape::Sphere { center, radius, .. } => {
                *center *= k;
                *radius *= k;
            }
            Shape::Cone { base, base_radius, apex, apex_radius, .. } => {
                *base *= k;
                *apex *= k;
                *base_radius *= k;
                *apex_radius *= k;
            }
            Shape::Polygon { vertices } => vertices.iter_mut().for_each(|v| *v *= k),
            Shape::Triangle { vertices, .. } => vertices.iter_mut().for_each(|v| *v *= k),
        }
    }
    scene
}

/// No length in the tracer is absolute: a scene scaled by a power of two (exact
/// in floating point) renders to the same bytes, and scaled by 1e-3 or 1e4 (each
/// coordinate rounded anew) to the same image but for a few silhouette pixels
/// (at most 0.5%; 17 of 9216 is the most these scenes give).
#[test]
fn a_scaled_scene_renders_the_same_image() {
    // Spheres and a floor polygon; cylinders and spheres; polygons and glass.
    for name in ["balls", "rings", "gears"] {
        let scene = load(&format!("spd/{name}.nff.gz"), false);
        let size = 96usize;
        let original = rgb8(&scene, Some(size as u32));
        for k in [1.0 / 1024.0, 8192.0] {
            assert!(
                rgb8(&scaled(&scene, k), Some(size as u32)) == original,
                "{name} scaled by {k} renders differently"
            );
        }
        for k in [1e-3, 1e4] {
            let off = pixels_off(&original, &rgb8(&scaled(&scene, k), Some(size as u32)), 8);
            assert!(
                off * 200 <= size * size,
                "{name} scaled by {k}: {off} of {} pixels differ by more than 8",
                size * size
            );
        }
    }
}
