//! No small shadow or reflection lost: on the scenes of `scenes/shadows-mirrors.py`
//! (small objects seen only through their shadows on a floor and in mirrors),
//! cells of 16 pixels with `inclusion=all` leave at most 0.2% of the pixels more
//! than 0.1 off the conventional image; the paper's test of the eye rays alone
//! loses shadows it cannot see. Run with `--nocapture` to see the figures.
use crescendo_film::Image;
mod common;
use common::{conventional, run, scene};

/// The fraction of pixels with some channel, clamped to [0, 1], more than 0.1 off.
fn off(a: &Image, b: &Image) -> f64 {
    let far = a.pixels.iter().zip(&b.pixels).filter(|(p, q)| {
        (p.clamp(glam::Vec3::ZERO, glam::Vec3::ONE) - q.clamp(glam::Vec3::ZERO, glam::Vec3::ONE)).abs().max_element()
            > 0.1
    });
    far.count() as f64 / a.pixels.len() as f64
}

#[test]
fn the_secondary_test_finds_the_shadows_and_reflections_the_eye_test_loses() {
    for (name, eye_loses) in [("small-shadows.toml", true), ("small-mirror.toml", false), ("small-soft.toml", false)] {
        let s = scene(name);
        let size = (s.camera.width, s.camera.height);
        let reference = conventional(&s, size, 5);
        let measure = |inclusion: &str| {
            let (images, reports) = run(&s, size, &format!("depth=5 cell=16 inclusion={inclusion}"));
            (off(&images[0], &reference), reports[0].points_fraction, reports[0].refinement.secondary_splits)
        };
        let (all, all_points, secondary) = measure("all");
        let (eye, eye_points, none) = measure("eye");
        println!(
            "{name}: inclusion=all {:.3}% of pixels off with {:.2}% of the points ({secondary} secondary splits); \
             eye {:.3}% off with {:.2}%",
            100.0 * all,
            100.0 * all_points,
            100.0 * eye,
            100.0 * eye_points
        );
        assert!(all <= 0.002, "{name}: {:.3}% off with inclusion=all", 100.0 * all);
        assert!(all < eye, "{name}: the secondary test found what the eye test lost");
        assert!(secondary > 0 && none == 0);
        if eye_loses {
            assert!(eye > 0.002, "{name}: the eye test alone loses the shadows ({:.3}% off)", 100.0 * eye);
            // An `auto` step run to the end leaves every cell passing the same tests.
            let (images, reports) = run(&s, size, "auto");
            let by_priority = off(&images[0], &reference);
            assert!(by_priority <= 0.002, "{name}: {:.3}% off after auto", 100.0 * by_priority);
            assert!(reports[0].refinement.secondary_splits > 0);
        }
    }
}
