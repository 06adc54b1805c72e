//! The edge-aware reconstruction (`reconstruct=edges`): closer to the conventional
//! image than bilinear interpolation for the same sample points, switched on and off
//! without tracing a sample again, and the same on any thread count. Its probes are
//! eye rays, counted among the step's.
use crescendo_film::compare::compare;
use crescendo_film::{Encoding, Image};

mod common;
use common::{conventional, run, scene};

#[test]
fn placed_edges_come_closer_to_the_conventional_image_with_the_same_points() {
    let size = (128, 96);
    for name in ["spd/gears.nff.gz", "spd/teapot-s12.nff.gz", "spd/mount.nff.gz", "spd/balls.nff.gz"] {
        let s = scene(name);
        let truth = conventional(&s, size, 5);
        let steps = |rule: &str| format!("cell=16 tolerance=0.1 inclusion=off reconstruct={rule}");
        let (edges, e) = run(&s, size, &steps("edges"));
        let (bilinear, b) = run(&s, size, &steps("bilinear"));
        let mut samples = e[0].rays;
        assert_eq!(samples.probes, e[0].refinement.edge_probes);
        samples.eye -= samples.probes;
        samples.probes = 0;
        assert_eq!((e[0].points_traced, samples), (b[0].points_traced, b[0].rays), "{name}: the same points");
        assert!(
            e[0].refinement.edge_probes > 0 && b[0].refinement.edge_probes == 0,
            "{name}: {} probes",
            e[0].refinement.edge_probes
        );
        let flip = |image: &Image| compare(&truth, image, Encoding::Linear).flip;
        let (fe, fb) = (flip(&edges[0]), flip(&bilinear[0]));
        assert!(fe < fb, "{name}: mean FLIP {fe} with edges, {fb} bilinear");
    }
}

#[test]
fn the_reconstruction_changes_without_tracing_a_sample_again() {
    let s = scene("spd/balls.nff.gz");
    let size = (96, 96);
    let first = "cell=16 tolerance=0.3 inclusion=off";
    let (images, reports) =
        run(&s, size, &format!("{first} reconstruct=bilinear; reconstruct=edges; reconstruct=bilinear"));
    let switched = &reports[1];
    assert!(switched.refinement.edge_probes > 0);
    assert_eq!(switched.rays.total(), switched.refinement.edge_probes, "only probes: {switched:?}");
    assert_eq!(reports[2].refinement.edge_probes, 0, "a pixel is probed once");
    assert_ne!(images[0].pixels, images[1].pixels);
    assert_eq!(images[0].pixels, images[2].pixels, "back to bilinear, the same image");
    // The same image as a session that placed edges from the start.
    let (direct, _) = run(&s, size, &format!("{first} reconstruct=edges"));
    assert_eq!(images[1].pixels, direct[0].pixels);
}

#[test]
fn placed_edges_are_the_same_on_any_thread_count() {
    let s = scene("spd/rings.nff.gz");
    let on = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| run(&s, (80, 64), "auto,budget=20k; auto,budget=20k"))
    };
    let ((one, r1), (three, r3)) = (on(1), on(3));
    for k in 0..2 {
        assert_eq!(one[k].pixels, three[k].pixels, "step {}", k + 1);
        assert_eq!(r1[k].refinement.edge_probes, r3[k].refinement.edge_probes);
    }
    assert!(r1[0].refinement.edge_probes > 0);
}
