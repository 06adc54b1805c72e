//! What the session's test files share: loading the repository's scenes,
//! running a `--steps` sequence, and the conventional render to compare with.
#![allow(dead_code)] // each test file uses its own part

use crescendo_accel::Aggregate;
use crescendo_film::{Encoding, Image, Rgb8Image};
use crescendo_scene::Scene;
use crescendo_session::{Session, StepReport, parse_steps};
use crescendo_tracer::{SampleGrid, TraceOptions, Tracer, render};

#[allow(unused_imports)] // not every test file loads a repository scene
pub use crescendo_testkit::scene;

/// Runs the steps; returns each step's image and report, and the final points' positions.
pub fn run_with_positions(
    scene: &Scene,
    size: (u32, u32),
    steps: &str,
) -> (Vec<Image>, Vec<StepReport>, Vec<[f32; 2]>) {
    run_session(scene, size, None, steps)
}

/// Runs the steps after announcing `plan` to the session ([`Session::plan`]).
pub fn run_planned(scene: &Scene, size: (u32, u32), plan: &str, steps: &str) -> (Vec<Image>, Vec<StepReport>) {
    let (images, reports, _) = run_session(scene, size, Some(plan), steps);
    (images, reports)
}

fn run_session(
    scene: &Scene,
    size: (u32, u32),
    plan: Option<&str>,
    steps: &str,
) -> (Vec<Image>, Vec<StepReport>, Vec<[f32; 2]>) {
    let aggregate = Aggregate::build(scene);
    let tracer = Tracer::new(scene, &aggregate, TraceOptions::default());
    let mut session = Session::new(tracer, size.0, size.1);
    if let Some(plan) = plan {
        session.plan(&parse_steps(plan).unwrap());
    }
    let mut images = Vec::new();
    let mut reports = Vec::new();
    // The 8-bit image a step's PNG holds is made without the float one, and in
    // pixel mode kept from step to step, only the pixels that changed rewritten:
    // the same bytes either way.
    let same_bytes = |session: &mut Session, image: &Image, encoding: Encoding, step: usize| {
        let mut rgb = Rgb8Image::default();
        session.rgb8_into(encoding, &mut rgb);
        assert_eq!((rgb.width, rgb.height), (image.width, image.height));
        assert!(rgb.bytes == image.to_rgb8(encoding), "step {step}: {encoding:?} 8-bit image differs");
    };
    for change in parse_steps(steps).unwrap() {
        reports.push(session.step(&change));
        let image = session.image();
        same_bytes(&mut session, &image, Encoding::Linear, reports.len());
        images.push(image);
    }
    if let Some(last) = images.last() {
        same_bytes(&mut session, last, Encoding::Srgb, reports.len());
    }
    (images, reports, session.positions())
}

/// Runs the steps; returns each step's image and report.
pub fn run(scene: &Scene, size: (u32, u32), steps: &str) -> (Vec<Image>, Vec<StepReport>) {
    let (images, reports, _) = run_with_positions(scene, size, steps);
    (images, reports)
}

/// The conventional render of every pixel centre at `depth`.
pub fn conventional(scene: &Scene, size: (u32, u32), depth: u32) -> Image {
    let aggregate = Aggregate::build(scene);
    let options = TraceOptions { max_depth: depth, ..TraceOptions::default() };
    let tracer = Tracer::new(scene, &aggregate, options);
    render(&tracer, size.0, size.1, SampleGrid::PixelCentres, &|_| {}).0
}
