//! Every SPD scene in `scenes/spd` parses, with the primitive and light counts SPD's
//! generators write.

use crescendo_scene::{ShapeCounts, load};
use std::path::{Path, PathBuf};
use std::time::Instant;

fn spd_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/spd")
}

/// Primitive counts by kind and light counts, for the scenes where they are known.
fn expected(name: &str) -> Option<(ShapeCounts, Option<usize>)> {
    let c = ShapeCounts::default();
    Some(match name {
        "balls" => (ShapeCounts { spheres: 7381, polygons: 1, ..c }, Some(3)),
        "gears" => (ShapeCounts { polygons: 9345, ..c }, Some(5)),
        "mount" => (ShapeCounts { spheres: 4, polygons: 8192, ..c }, Some(1)),
        "rings" => (ShapeCounts { spheres: 4200, cylinders: 4200, polygons: 1, ..c }, None),
        "teapot" => (ShapeCounts { polygons: 36, patches: 2256, ..c }, None),
        "tetra" => (ShapeCounts { polygons: 4096, ..c }, None),
        "tree" => (ShapeCounts { spheres: 4095, cones: 4095, polygons: 1, ..c }, Some(7)),
        "lattice" => (ShapeCounts { spheres: 2197, cylinders: 6084, ..c }, None),
        "shells" => (ShapeCounts { spheres: 5761, ..c }, None),
        "jacks" => (ShapeCounts { spheres: 6, cylinders: 3, ..c }, None),
        _ => return None,
    })
}

#[test]
fn every_spd_scene_parses_with_the_expected_counts() {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(spd_dir())
        .expect("scenes/spd is readable")
        .map(|entry| entry.expect("directory entry").path())
        .filter(|p| p.to_string_lossy().ends_with(".nff.gz"))
        .collect();
    paths.sort();
    assert!(paths.len() >= 10, "found only {} SPD scenes", paths.len());
    let mut checked = 0;
    for path in &paths {
        let started = Instant::now();
        let scene = load(path).unwrap_or_else(|e| panic!("{e}"));
        let name = path.file_name().unwrap().to_string_lossy().replace(".nff.gz", "");
        let counts = scene.shape_counts();
        eprintln!(
            "{name}: {counts:?}, {} lights, {} skipped, {:?}",
            scene.lights.len(),
            scene.skipped,
            started.elapsed()
        );
        assert!(counts.total() > 0, "{name}: no objects");
        assert!(scene.camera.width > 0, "{name}: camera");
        assert_eq!(scene.skipped, 0, "{name}: skipped degenerate primitives");
        if let Some((shapes, lights)) = expected(&name) {
            assert_eq!(counts, shapes, "{name}: shape counts");
            if let Some(lights) = lights {
                assert_eq!(scene.lights.len(), lights, "{name}: lights");
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 10, "all ten scenes with known counts were found");
}
