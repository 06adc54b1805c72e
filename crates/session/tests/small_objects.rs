//! No small object lost: on `scenes/small-objects.toml` (400 beads 1 to 3 pixels wide),
//! cells of 16 pixels with the inclusion test sample every bead the final image shows;
//! so does an `auto` step run to the end; without it, most are lost. Run with `--nocapture` to see the counts.
use crescendo_accel::Aggregate;
use crescendo_session::{Session, parse_steps};
use crescendo_tracer::{CameraRays, TraceOptions, Tracer};
use std::collections::BTreeSet;

mod common;

/// The objects whose surface is the first hit of an eye ray through one of `positions`.
fn objects_seen(
    aggregate: &Aggregate,
    camera: &CameraRays,
    positions: impl Iterator<Item = [f32; 2]>,
) -> BTreeSet<u32> {
    positions
        .filter_map(|[x, y]| aggregate.intersect(&camera.ray(x, y)).map(|hit| aggregate.object_of(hit.prim)))
        .collect()
}

#[test]
fn cells_with_the_inclusion_test_sample_every_small_object_the_final_image_shows() {
    let scene = common::scene("small-objects.toml");
    let (w, h) = (scene.camera.width, scene.camera.height);
    let aggregate = Aggregate::build(&scene);
    let camera = CameraRays::new(&scene.camera, w, h);
    let pixel_centres = (0..h).flat_map(|y| (0..w).map(move |x| [x as f32 + 0.5, y as f32 + 0.5]));
    let shown = objects_seen(&aggregate, &camera, pixel_centres);
    // The wall and most of the 400 beads (a few hide behind others).
    assert!(shown.len() > 300, "{} objects in the final image", shown.len());

    let found = |steps: &str| {
        let mut session = Session::new(Tracer::new(&scene, &aggregate, TraceOptions::default()), w, h);
        let mut fraction = 0.0;
        for change in parse_steps(steps).unwrap() {
            fraction = session.step(&change).points_fraction;
        }
        (objects_seen(&aggregate, &camera, session.positions().into_iter()), fraction)
    };
    let (with, with_fraction) = found("cell=16");
    let lost: Vec<_> = shown.difference(&with).collect();
    assert!(lost.is_empty(), "lost with the inclusion test: objects {lost:?}");
    assert!(with_fraction < 0.2, "found them with {:.1}% of the points", 100.0 * with_fraction);

    // An `auto` step run to the end leaves every cell passing the same tests.
    let (by_priority, _) = found("auto");
    assert!(shown.is_subset(&by_priority), "auto lost {:?}", shown.difference(&by_priority).collect::<Vec<_>>());

    let (without, without_fraction) = found("cell=16 inclusion=off");
    let lost_without = shown.difference(&without).count();
    assert!(lost_without > shown.len() / 2, "without the inclusion test only {lost_without} lost");
    println!(
        "{} objects shown; cell=16: 0 lost with the inclusion test ({:.2}% of the points), \
         {lost_without} lost without it ({:.2}%)",
        shown.len(),
        100.0 * with_fraction,
        100.0 * without_fraction
    );
}
