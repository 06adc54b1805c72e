//! Steps stopped between batches: the session stays consistent, the pixels that
//! change are the ones it says, and finishing gives what one uninterrupted step gives.
use crate::{Flow, ParamChange, PixelRect, Session, StepReport, parse_steps};
use crescendo_accel::Aggregate;
use crescendo_film::{Encoding, Image, Rgb8Image};
use crescendo_scene::Scene;
use crescendo_testkit::{Rng, scene};
use crescendo_tracer::{TraceOptions, Tracer};

const SIZE: (u32, u32) = (160, 128);

fn session<'a>(scene: &'a Scene, aggregate: &'a Aggregate) -> Session<'a> {
    Session::new(Tracer::new(scene, aggregate, TraceOptions::default()), SIZE.0, SIZE.1)
}

/// The pixels where two images differ lie in `rect`.
fn differs_only_within(before: &Image, after: &Image, rect: PixelRect) -> bool {
    let w = before.width as usize;
    before.pixels.iter().zip(&after.pixels).enumerate().all(|(i, (a, b))| {
        let (x, y) = ((i % w) as u32, (i / w) as u32);
        a == b || (rect.x0 <= x && x < rect.x1 && rect.y0 <= y && y < rect.y1)
    })
}

/// Runs `change`, stopping after a random number of batches each time, until it ends.
/// Checks after every run that only the pixels reported changed did (by `begin`,
/// then by the batches). Returns the report and how many times the step was stopped.
fn run_stopped(session: &mut Session, change: &ParamChange, rng: &mut Rng) -> (StepReport, usize) {
    let mut before = session.image();
    let mut changed = session.begin(change);
    let mut stops = 0;
    loop {
        let mut left = 1 + rng.below(3);
        let done = session.run(&mut |progress| {
            changed = changed.union(progress.changed);
            left -= 1;
            if left == 0 { Flow::Stop } else { Flow::Continue }
        });
        let after = session.image();
        assert!(differs_only_within(&before, &after, changed), "pixels changed outside {changed:?}");
        before = after;
        changed = PixelRect::EMPTY;
        match done {
            Some(report) => return (report, stops),
            None => {
                assert!(session.in_step());
                stops += 1;
            }
        }
    }
}

/// Every step of `steps` run at once, then stopped at random batches: the same images.
fn same_images_when_stopped(scene_file: &str, steps: &str, seed: u64) {
    let s = scene(scene_file);
    let aggregate = Aggregate::build(&s);
    let changes = parse_steps(steps).unwrap();
    let mut whole = session(&s, &aggregate);
    let mut stopped = session(&s, &aggregate);
    let mut rng = Rng::new(seed);
    let mut stops = 0;
    for (k, change) in changes.iter().enumerate() {
        let expected = whole.step(change);
        let (report, n) = run_stopped(&mut stopped, change, &mut rng);
        stops += n;
        assert!(whole.image() == stopped.image(), "{scene_file}, step {}: the images differ", k + 1);
        let (a, b) = (expected.rays, report.rays);
        assert_eq!(
            (a.eye, a.eye_hit, a.reflected, a.transmitted, a.shadow),
            (b.eye, b.eye_hit, b.reflected, b.transmitted, b.shadow),
            "step {}",
            k + 1
        );
        assert_eq!((expected.cells, expected.refinement.cells_split), (report.cells, report.refinement.cells_split));
        assert_eq!(
            expected.auto.map(|a| (a.levels_added, a.batches)),
            report.auto.map(|a| (a.levels_added, a.batches))
        );
    }
    assert!(stops >= changes.len(), "{scene_file}: stopped only {stops} times");
}

#[test]
fn depth_steps_stopped_at_random_batches_end_with_the_same_image() {
    same_images_when_stopped("spd/mount.nff.gz", "depth=1; depth=3, reuse=0; depth=5; depth=2; depth=4", 1);
}

#[test]
fn cell_steps_stopped_at_random_batches_end_with_the_same_image() {
    same_images_when_stopped("spd/gears.nff.gz", "cell=16 tolerance=0.02 depth=2; min-cell=1/2 depth=4; depth=3", 2);
    same_images_when_stopped("spd/mount.nff.gz", "depth=2; cell=8 min-cell=1 tolerance=0; depth=4", 3);
}

#[test]
fn auto_steps_stopped_at_random_batches_end_with_the_same_image() {
    same_images_when_stopped("spd/mount.nff.gz", "auto,budget=20k; auto,budget=60k,depth=4; auto", 4);
}

#[test]
fn a_step_begun_over_a_stopped_one_goes_on_from_what_was_done() {
    let s = scene("spd/mount.nff.gz");
    let aggregate = Aggregate::build(&s);
    let steps = parse_steps("depth=5; depth=2").unwrap();
    let mut whole = session(&s, &aggregate);
    for change in &steps {
        whole.step(change);
    }
    let mut session = session(&s, &aggregate);
    session.begin(&steps[0]);
    assert!(session.run(&mut |_| Flow::Stop).is_none(), "one batch is not the whole image");
    // The lower depth is shown at once where the points reach it: no tracing needed.
    session.begin(&steps[1]);
    let report = session.run(&mut |_| Flow::Continue).expect("runs to the end");
    assert!(report.rays.total() > 0, "the stopped deepening was finished");
    assert!(session.image() == whole.image());
    assert!(!session.in_step());
    assert!(session.run(&mut |_| Flow::Continue).is_none(), "no step begun");
}

/// The image drawn again block by block, as steps stopped at random batches change
/// it, is the image drawn anew from the points and cells.
fn drawn_by_blocks_as_drawn_anew(scene_file: &str, steps: &str, seed: u64) {
    let s = scene(scene_file);
    let aggregate = Aggregate::build(&s);
    let mut session = session(&s, &aggregate);
    let mut rng = Rng::new(seed);
    for change in parse_steps(steps).unwrap() {
        session.begin(&change);
        loop {
            let mut left = 1 + rng.below(4);
            let done = session.run(&mut |_| {
                left -= 1;
                if left == 0 { Flow::Stop } else { Flow::Continue }
            });
            session.place_edges();
            let mut drawn = Rgb8Image::default();
            session.rgb8_into(Encoding::Srgb, &mut drawn);
            let mut anew = Rgb8Image::default();
            session.image().to_rgb8_into(Encoding::Srgb, &mut anew.bytes);
            assert!(drawn.bytes == anew.bytes, "{scene_file}: the blocks drawn again are not the image");
            if done.is_some() {
                break;
            }
        }
    }
}

#[test]
fn the_image_drawn_again_where_it_changed_is_the_image_drawn_anew() {
    drawn_by_blocks_as_drawn_anew(
        "spd/balls.nff.gz",
        "auto,budget=30k; auto,budget=60k; min-cell=1/2 tolerance=0.05",
        5,
    );
    drawn_by_blocks_as_drawn_anew(
        "small-objects.toml",
        "cell=16 tolerance=0.02; auto,budget=40k,reconstruct=bilinear",
        6,
    );
}
