//! Width refinement: cells split to one pixel at tolerance 0 equal the conventional
//! render, homogeneous cells are not split, the inclusion test keeps small objects,
//! regions bound the work, and sub-pixel cells converge to a supersampled render.
use crescendo_accel::Aggregate;
use crescendo_film::Image;
use crescendo_scene::{Camera, Material, Object, PointLight, Scene, Shape};
use crescendo_session::{Session, parse_steps};
use crescendo_tracer::{CameraRays, TraceOptions, Tracer, trace_grid};
use glam::Vec3;

mod common;
use common::run_with_positions as run;
use common::{conventional, scene};
use crescendo_testkit::rmse;

/// The first pixel where two images differ by more than `margin`, if any.
fn first_difference(a: &Image, b: &Image, margin: f32) -> Option<(u32, u32, Vec3, Vec3)> {
    assert_eq!((a.width, a.height), (b.width, b.height));
    // NaN differs from everything.
    let differs = |d: f32| d > margin || d.is_nan();
    let k = a.pixels.iter().zip(&b.pixels).position(|(p, q)| differs((*p - *q).abs().max_element()))?;
    Some((k as u32 % a.width, k as u32 / a.width, a.pixels[k], b.pixels[k]))
}

/// Pixel for pixel, bit for bit; a failure names the first pixel that differs.
#[track_caller]
fn assert_identical(a: &Image, b: &Image, what: &str) {
    if let Some((x, y, p, q)) = first_difference(a, b, 0.0) {
        panic!("{what}: pixel ({x}, {y}) is {p}, not {q}");
    }
    assert!(a.pixels.iter().zip(&b.pixels).all(|(p, q)| p.to_array() == q.to_array()), "{what}");
}

/// Root corners of `cell`-pixel roots over the image.
fn root_corners(size: (u32, u32), cell: u32) -> u64 {
    ((size.0.div_ceil(cell) + 1) * (size.1.div_ceil(cell) + 1)) as u64
}

/// The points that are not corners of root cells of side `cell` pixels.
fn beyond_roots(positions: &[[f32; 2]], cell: u32) -> impl Iterator<Item = [f32; 2]> + '_ {
    let on_grid = move |v: f32| (v - 0.5) % cell as f32 == 0.0;
    positions.iter().copied().filter(move |&[x, y]| !(on_grid(x) && on_grid(y)))
}

#[test]
fn one_pixel_cells_at_tolerance_zero_give_the_conventional_render_pixel_for_pixel() {
    // 50 x 40: roots reach past both edges.
    let size = (50, 40);
    for name in ["spd/gears.nff.gz", "spd/mount.nff.gz", "paper-27-lights.toml"] {
        let s = scene(name);
        let (images, reports, _) = run(&s, size, "cell=16 min-cell=1 tolerance=0");
        assert_identical(&images[0], &conventional(&s, size, 5), name);
        let r = &reports[0];
        assert!(r.points_traced >= 50 * 40 && r.points_fraction >= 1.0, "{name}: {r:?}");
        assert_eq!(r.rays.eye, r.points_traced, "{name}: one eye ray per point");
        assert!(r.cells >= 50 * 40 && r.refinement.cells_split > 0, "{name}");
        // Depth refinement in cell mode: every step is the conventional render at its depth.
        let (images, _, _) = run(&s, size, "cell=16 tolerance=0 depth=1; depth=3; depth=5");
        for (image, depth) in images.iter().zip([1, 3, 5]) {
            assert_identical(image, &conventional(&s, size, depth), &format!("{name} depth {depth}"));
        }
    }
}

#[test]
fn cells_refined_across_steps_and_depths_still_end_at_the_conventional_render() {
    // Points added at a shallow depth join chunks of kept rays; deepening then
    // resumes them. With or without kept rays, and with a budget that keeps only
    // some chunks, the end is the conventional image. 96 x 96 makes three chunks.
    let s = scene("spd/gears.nff.gz");
    let size = (96, 96);
    // The eye test alone: with the secondary one, gears at this size is split
    // nearly to every pixel by the first steps, and lowering the tolerance adds nothing.
    let steps = "cell=16 tolerance=0.05 inclusion=eye depth=1; depth=2; tolerance=0.01; depth=3; tolerance=0; depth=5";
    let final_image = conventional(&s, size, 5);
    let (kept, kept_reports, _) = run(&s, size, steps);
    let (paper, paper_reports, _) = run(&s, size, &format!("reuse=0 {steps}"));
    // Two of the three chunks' worth: some chunks kept, some not.
    let budget = kept_reports[0].reuse_held * 2 / 3;
    let (small, small_reports, _) = run(&s, size, &format!("reuse={budget} {steps}"));
    for images in [&kept, &paper, &small] {
        assert_identical(images.last().unwrap(), &final_image, "the last step");
    }
    for k in 0..kept.len() {
        assert_identical(&kept[k], &paper[k], &format!("step {} without kept rays", k + 1));
        assert_identical(&kept[k], &small[k], &format!("step {} with some kept", k + 1));
    }
    assert!(kept_reports.iter().all(|r| r.rays.retraced == 0), "every chunk kept: nothing re-traced");
    assert!(paper_reports[1].rays.retraced > 0);
    assert!(small_reports.iter().all(|r| r.reuse_held <= budget));
    assert!(small_reports.iter().any(|r| r.reuse_held > 0));
    // Lowering the tolerance added points, each traced once.
    assert!(
        kept_reports[2].points_traced > kept_reports[1].points_traced,
        "{} then {}",
        kept_reports[1].points_traced,
        kept_reports[2].points_traced
    );
    assert!(kept_reports[4].points_fraction > 1.0);
}

#[test]
fn a_session_that_names_no_width_parameter_samples_every_pixel_centre() {
    let s = scene("spd/gears.nff.gz");
    let (images, reports, positions) = run(&s, (24, 16), "depth=1; depth=5");
    assert_eq!(positions.len(), 24 * 16);
    for (k, [x, y]) in positions.iter().enumerate() {
        assert_eq!([*x, *y], [(k % 24) as f32 + 0.5, (k / 24) as f32 + 0.5]);
    }
    assert!(reports.iter().all(|r| r.width.is_none() && r.cells == 0 && r.refinement.cells_split == 0));
    assert_identical(&images[1], &conventional(&s, (24, 16), 5), "pixel mode");
}

#[test]
fn homogeneous_cells_are_not_split() {
    // A tolerance above 3 (the measure's largest value) accepts every boundary.
    let s = scene("spd/gears.nff.gz");
    let size = (128, 128);
    let (images, reports, _) = run(&s, size, "cell=16 tolerance=4 inclusion=off");
    let r = &reports[0];
    assert_eq!(r.points_traced, root_corners(size, 16), "only the root corners: 9 x 9");
    assert_eq!(r.points_fraction, 81.0 / (128.0 * 128.0));
    assert_eq!((r.cells, r.refinement.cells_split), (64, 0));
    assert_eq!(r.rays.eye, 81);
    // With the inclusion test, only it splits (nothing is inhomogeneous).
    let (_, reports, _) = run(&s, size, "cell=16 tolerance=4");
    let r = &reports[0];
    assert!(r.refinement.inclusion_splits > 0 && r.refinement.cells_split == r.refinement.inclusion_splits, "{r:?}");
    assert!(r.refinement.inclusion_tests >= r.refinement.inclusion_splits);
    // A flat image at a positive tolerance: nothing but the corners.
    let flat = Scene { objects: Vec::new(), ..s.clone() };
    let (flat_images, flat_reports, _) = run(&flat, size, "cell=16 tolerance=0.001");
    assert_eq!(flat_reports[0].points_traced, 81);
    assert_eq!(flat_reports[0].refinement.inclusion_tests, 64, "each root tested once: nothing in its pyramid");
    assert!(flat_images[0].pixels.iter().all(|p| (*p - flat.background).abs().max_element() < 1e-5));
    assert_ne!(images[0].pixels, flat_images[0].pixels);
}

/// A grey background and one small white ball, about 3 pixels across, in the middle of
/// root cell (1, 1) of a 64 x 64 image with 16-pixel cells: no corner sees it.
fn small_ball() -> Scene {
    let (w, h) = (64, 64);
    let camera = Camera {
        from: Vec3::new(0.0, 0.0, 5.0),
        at: Vec3::ZERO,
        up: Vec3::Y,
        fov_deg: 45.0,
        width: w,
        height: h,
        ..Camera::default()
    };
    // The film position (24.5, 24.5), the centre of the cell, at the depth of the origin.
    let rays = CameraRays::new(&camera, w, h);
    let d = rays.direction(24.5, 24.5);
    let centre = Vec3::from(rays.eye() + d * (5.0 / -d.z));
    Scene {
        camera,
        background: Vec3::new(0.2, 0.3, 0.4),
        lights: vec![PointLight { position: Vec3::new(0.0, 0.0, 10.0), color: Vec3::ONE }],
        materials: vec![Material::default()],
        objects: vec![Object { shape: Shape::Sphere { center: centre, radius: 0.1, inside: false }, material: 0 }],
        ..Scene::default()
    }
}

#[test]
fn the_inclusion_test_finds_a_ball_inside_one_cell_and_without_it_the_ball_is_lost() {
    let s = small_ball();
    let size = (64, 64);
    let reference = conventional(&s, size, 5);
    // Bilinear interpolation of four equal colours rounds: compare with a margin.
    let ball_pixels =
        |image: &Image| image.pixels.iter().filter(|p| (**p - s.background).abs().max_element() > 1e-4).count();
    let seen = ball_pixels(&reference);
    assert!((4..40).contains(&seen), "the ball covers a few pixels: {seen}");
    assert_ne!(reference.get(24, 24), s.background);

    // Off: every corner sees the background, every cell is homogeneous, the ball is lost.
    let (images, reports, _) = run(&s, size, "cell=16 tolerance=0.001 inclusion=off");
    assert_eq!(ball_pixels(&images[0]), 0);
    assert_eq!(reports[0].points_traced, root_corners(size, 16));

    // On: the cell holding the ball splits, and the ball comes out as in the final image.
    let (images, reports, positions) = run(&s, size, "cell=16 tolerance=0.001");
    let r = &reports[0];
    assert!(r.refinement.inclusion_splits >= 1 && r.refinement.inclusion_tests >= 16, "{r:?}");
    // Every pixel the ball touches was sampled; elsewhere, the background (rounded).
    assert_eq!(first_difference(&images[0], &reference, 1e-6), None);
    // Only near the ball: every point beyond the roots' corners is inside cell (1, 1).
    for [x, y] in beyond_roots(&positions, 16) {
        assert!((16.5..=32.5).contains(&x) && (16.5..=32.5).contains(&y), "point at ({x}, {y})");
    }
    assert!((r.points_fraction as f32) < 0.1, "{}", r.points_fraction);
}

#[test]
fn a_region_bounds_the_refinement() {
    let s = scene("spd/gears.nff.gz");
    let size = (128, 128);
    let (images, reports, positions) = run(&s, size, "cell=16 tolerance=0 region=40,40,72,72");
    assert!(reports[0].points_traced > root_corners(size, 16));
    // New points lie in the root cells that overlap the region (pixels 40..72).
    for [x, y] in beyond_roots(&positions, 16) {
        assert!((32.5..=80.5).contains(&x) && (32.5..=80.5).contains(&y), "point at ({x}, {y})");
    }
    // Inside the region the image is final; root cells away from it are untouched.
    let reference = conventional(&s, size, 5);
    let (coarse, _, _) = run(&s, size, "cell=16 tolerance=4 inclusion=off");
    for j in 0..128 {
        for i in 0..128 {
            let p = (j * 128 + i) as usize;
            if (40..72).contains(&i) && (40..72).contains(&j) {
                assert_eq!(images[0].pixels[p], reference.pixels[p], "pixel ({i}, {j}) in the region");
            }
            if !(32..81).contains(&i) || !(32..81).contains(&j) {
                assert_eq!(images[0].pixels[p], coarse[0].pixels[p], "pixel ({i}, {j}) far from it");
            }
        }
    }
    // Widening the region to all carries on from there, to the final image.
    let (images, _, _) = run(&s, size, "cell=16 tolerance=0 region=40,40,72,72; region=all");
    assert_identical(&images[1], &reference, "region=all");
}

#[test]
fn half_pixel_cells_take_four_times_the_points_and_converge_to_a_supersampled_render() {
    let s = scene("spd/gears.nff.gz");
    let (w, h) = (64, 48);
    let (images, reports, _) = run(&s, (w, h), "cell=16 tolerance=0; min-cell=1/2");
    let ratio = reports[1].points_traced as f64 / reports[0].points_traced as f64;
    assert!((3.8..4.2).contains(&ratio), "{ratio}");
    assert!(reports[1].points_fraction > 3.9);
    assert_eq!(reports[1].rays.eye, reports[1].points_traced - reports[0].points_traced, "old points kept");

    // Exactly: each pixel is the mean of its four half-pixel cells, a 3 x 3 grid of
    // samples at half-pixel steps with weights 1, 2, 4 (the first row and column
    // have no cells on their outer half: skipped).
    let aggregate = Aggregate::build(&s);
    let tracer = Tracer::new(&s, &aggregate, TraceOptions::default());
    let camera = CameraRays::new(&s.camera, w, h);
    let (grid, _) =
        trace_grid(&tracer, &camera, 2 * w + 1, 2 * h + 1, |i, j| (i as f32 * 0.5, j as f32 * 0.5), &|_| {});
    let at = |i: u32, j: u32| grid[(j * (2 * w + 1) + i) as usize];
    for j in 1..h {
        for i in 1..w {
            let mut expected = Vec3::ZERO;
            for (b, wy) in [(0, 1.0), (1, 2.0), (2, 1.0)] {
                for (a, wx) in [(0, 1.0), (1, 2.0), (2, 1.0)] {
                    expected += at(2 * i + a, 2 * j + b) * (wx * wy / 16.0);
                }
            }
            let got = images[1].get(i, j);
            assert!(
                (got - expected).abs().max_element() <= 1e-5 * expected.max_element().max(1.0),
                "pixel ({i}, {j}): {got} vs {expected}"
            );
        }
    }
    // And closer to a 2 x 2 supersampled render than the one-sample-per-pixel image.
    let (quads, _) =
        trace_grid(&tracer, &camera, 2 * w, 2 * h, |i, j| (i as f32 * 0.5 + 0.25, j as f32 * 0.5 + 0.25), &|_| {});
    let mut supersampled = Image::new(w, h);
    for j in 0..h {
        for i in 0..w {
            let q = |a: u32, b: u32| quads[((2 * j + b) * 2 * w + 2 * i + a) as usize];
            supersampled.pixels[(j * w + i) as usize] = (q(0, 0) + q(1, 0) + q(0, 1) + q(1, 1)) * 0.25;
        }
    }
    let crop = |image: &Image| Image {
        width: w - 1,
        height: h - 1,
        pixels: (1..h).flat_map(|j| (1..w).map(move |i| (i, j))).map(|(i, j)| image.get(i, j)).collect(),
    };
    let (sub, centre, ss) = (crop(&images[1]), crop(&images[0]), crop(&supersampled));
    let (sub, centre) = (rmse(&sub.pixels, &ss.pixels), rmse(&centre.pixels, &ss.pixels));
    assert!(sub < 0.75 * centre, "{sub} vs {centre}");
}

#[test]
fn refinement_is_the_same_whatever_the_thread_count() {
    let s = scene("spd/mount.nff.gz");
    let steps = "cell=8 tolerance=0.02 depth=2; min-cell=1/4 depth=4";
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(|| run(&s, (80, 60), steps));
    let four = rayon::ThreadPoolBuilder::new().num_threads(4).build().unwrap().install(|| run(&s, (80, 60), steps));
    assert_eq!(one.2, four.2, "the same points in the same order");
    for (a, b) in one.0.iter().zip(&four.0) {
        assert_identical(a, b, "one thread and four");
    }
    for (a, b) in one.1.iter().zip(&four.1) {
        assert_eq!(
            (a.rays, a.cells, a.refinement.cells_split, a.refinement.inclusion_splits),
            (b.rays, b.cells, b.refinement.cells_split, b.refinement.inclusion_splits)
        );
    }
}

#[test]
fn changing_the_cell_size_restarts_and_lowering_the_depth_traces_nothing() {
    let s = scene("spd/gears.nff.gz");
    let size = (64, 64);
    // At tolerance 0 the cells are all one pixel already: a new depth splits nothing.
    let (images, reports, _) = run(&s, size, "cell=16 tolerance=0; depth=2; depth=5; cell=8 tolerance=4 inclusion=off");
    assert_eq!(reports[1].rays.total(), 0, "lowering the depth is free in cell mode too");
    assert_identical(&images[2], &images[0], "back at depth 5");
    assert_eq!(reports[3].points_traced, root_corners(size, 8), "a new root size starts afresh");
    assert_eq!(reports[3].rays.eye, root_corners(size, 8));
}

#[test]
fn eye_rays_among_a_cells_candidates_find_what_the_bvh_finds() {
    let s = scene("spd/mount.nff.gz");
    let aggregate = Aggregate::build(&s);
    let go = |candidates: bool| {
        let mut session = Session::new(Tracer::new(&s, &aggregate, TraceOptions::default()), 128, 128);
        session.set_candidate_eye_rays(candidates);
        let reports: Vec<_> = parse_steps("cell=16 depth=2; auto,budget=20k; min-cell=1/2")
            .unwrap()
            .iter()
            .map(|c| session.step(c))
            .collect();
        (session.image(), reports)
    };
    let (with, with_reports) = go(true);
    let (without, without_reports) = go(false);
    assert_identical(&with, &without, "candidates against the BVH");
    for (a, b) in with_reports.iter().zip(&without_reports) {
        assert_eq!((a.rays, a.cells), (b.rays, b.cells));
    }
    // The inclusion test split cells, so candidates were used.
    assert!(with_reports[0].refinement.inclusion_splits > 100, "{:?}", with_reports[0]);
    assert!(with_reports[0].refinement.candidate_eye_rays > 300, "{:?}", with_reports[0]);
    assert!(without_reports.iter().all(|r| r.refinement.candidate_eye_rays == 0));
}

#[test]
fn width_refinement_stops_at_the_memory_limit_and_says_so() {
    let s = scene("spd/mount.nff.gz");
    let aggregate = Aggregate::build(&s);
    for step in ["min-cell=1/8 tolerance=0", "auto min-cell=1/8 tolerance=0"] {
        let mut session = Session::new(Tracer::new(&s, &aggregate, TraceOptions::default()), 64, 48);
        let first = session.step(&parse_steps("cell=8 depth=2").unwrap()[0]);
        assert!(!first.memory_limited);
        let limit = session.memory() + 200_000;
        session.set_memory_limit(Some(limit));
        let report = session.step(&parse_steps(step).unwrap()[0]);
        assert!(report.memory_limited, "`{step}`");
        assert!(session.memory() <= limit, "`{step}`: {} > {limit}", session.memory());
        assert!(report.refinement.cells_split > 0, "`{step}`: it split what fitted");
        if step.starts_with("auto") {
            assert_eq!(report.auto.map(|a| a.stopped), Some(crescendo_session::Stop::Memory));
        }
        // Without the limit the same step goes on from there.
        session.set_memory_limit(None);
        let rest = session.step(&parse_steps(step).unwrap()[0]);
        assert!(!rest.memory_limited && rest.refinement.cells_split > 0, "`{step}`");
    }
}
