//! The same scene and parameters give the same image on any thread count.
use crescendo_accel::Aggregate;
use crescendo_tracer::{SampleGrid, TraceOptions, Tracer, render};

fn spd(name: &str) -> crescendo_scene::Scene {
    crescendo_testkit::scene(&format!("spd/{name}.nff.gz"))
}

#[test]
fn one_and_two_threads_give_identical_pixels_and_counts() {
    // gears reflects and refracts through many levels; balls casts many shadow rays.
    for name in ["gears", "balls-s3"] {
        let scene = spd(name);
        let aggregate = Aggregate::build(&scene);
        let tracer = Tracer::new(&scene, &aggregate, TraceOptions::default());
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| render(&tracer, 96, 96, SampleGrid::PixelCentres, &|_| {}))
        };
        let (one, one_counts) = run(1);
        let (two, two_counts) = run(2);
        assert_eq!(one_counts, two_counts, "{name}");
        assert!(one.pixels.iter().zip(&two.pixels).all(|(a, b)| a.to_array() == b.to_array()), "{name}");
        assert!(one_counts.reflected > 0, "{name} should exercise reflection");
    }
}
