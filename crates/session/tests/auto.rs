//! `auto` steps: they keep to their budget, grow depth and width together, end where a
//! fixed step would, give the same image on any thread count, and spend rays better
//! than a fixed step.
use crescendo_session::{StepReport, Stop};

mod common;
use common::{conventional, run, scene};
use crescendo_testkit::rmse;

/// Rays a step spent against its budget: every kind.
fn spent(r: &StepReport) -> u64 {
    r.rays.total()
}

#[test]
fn auto_steps_keep_to_their_budget_and_grow_depth_with_width() {
    let s = scene("spd/mount.nff.gz");
    let (_, reports) = run(&s, (128, 128), "auto,budget=4000; auto; auto,budget=none");
    let (first, second, last) = (&reports[0], &reports[1], &reports[2]);
    for r in [first, second] {
        let auto = r.auto.expect("an auto step");
        assert_eq!(auto.stopped, Stop::Budget, "{r:?}");
        // The last batch is sized from an estimate: it may pass the budget, by little.
        assert!(spent(r) <= 4400 && spent(r) >= 3000, "spent {} of 4000", spent(r));
        assert!(r.refinement.cells_split > 0);
    }
    // Mount's glass balls show mostly what their transmitted rays find: depth is worth
    // more than splitting the last cells, so levels are added while cells still wait.
    let levels = first.auto.unwrap().levels_added + second.auto.unwrap().levels_added;
    assert!(levels >= 3, "levels added: {levels}");
    assert_eq!(last.auto.unwrap().stopped, Stop::Done);
    assert!(last.points_fraction > second.points_fraction);
}

#[test]
fn depth_grows_under_a_budget_smaller_than_a_level() {
    let s = scene("spd/gears.nff.gz");
    let budget = 150;
    let steps = vec![format!("auto,budget={budget}"); 10].join("; ");
    let (_, reports) = run(&s, (256, 256), &steps);
    let levels: u32 = reports.iter().map(|r| r.auto.unwrap().levels_added).sum();
    assert!(levels >= 3, "levels added: {levels}");
    // The first image (the root corners) is never cut short; after it, only a level,
    // taken as a step's first action, passes the budget by much (a batch is sized by
    // an estimate of the points its splits make, and may pass it by some).
    let over: Vec<_> = reports[1..].iter().filter(|r| spent(r) > budget * 2).collect();
    assert!(!over.is_empty(), "a level costs more than the budget here");
    for r in over {
        let auto = r.auto.unwrap();
        assert_eq!((auto.levels_added, auto.batches), (1, 0), "{r:?}");
    }
}

#[test]
fn an_auto_step_run_to_the_end_leaves_nothing_for_a_fixed_step() {
    let s = scene("spd/teapot-s12.nff.gz");
    let (_, reports) = run(&s, (96, 96), "auto; cell=16");
    assert_eq!(reports[0].auto.unwrap().stopped, Stop::Done);
    assert_eq!(reports[0].params.depth, 5);
    let fixed = &reports[1];
    assert_eq!((fixed.refinement.cells_split, fixed.rays.total()), (0, 0), "{fixed:?}");
}

#[test]
fn auto_steps_are_the_same_whatever_the_thread_count() {
    let s = scene("spd/balls.nff.gz");
    let steps = "auto,budget=3000; auto,budget=6000";
    let go = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| run(&s, (96, 96), steps))
    };
    let (one, one_reports) = go(1);
    let (two, two_reports) = go(2);
    for k in 0..2 {
        assert!(one[k].pixels.iter().zip(&two[k].pixels).all(|(p, q)| p.to_array() == q.to_array()), "step {k}");
        assert_eq!(one_reports[k].rays, two_reports[k].rays);
        assert_eq!(one_reports[k].cells, two_reports[k].cells);
    }
}

#[test]
fn for_the_same_rays_auto_comes_closer_to_the_final_image_than_a_fixed_step() {
    let s = scene("spd/teapot-s12.nff.gz");
    let size = (128, 128);
    let reference = conventional(&s, size, 5);
    // The eye test alone: with the secondary one the fixed step splits nearly every
    // cell of this small image, leaving auto nothing to choose.
    let (fixed, fixed_reports) = run(&s, size, "cell=16 tolerance=0.1 inclusion=eye");
    let budget = spent(&fixed_reports[0]);
    let (auto, auto_reports) = run(&s, size, &format!("auto,budget={budget},inclusion=eye"));
    assert!(spent(&auto_reports[0]) <= budget * 11 / 10);
    let (a, f) = (rmse(&auto[0].pixels, &reference.pixels), rmse(&fixed[0].pixels, &reference.pixels));
    assert!(a < f, "rmse with {budget} rays: auto {a}, fixed {f}");
}

#[test]
fn a_time_limit_still_gives_a_first_image() {
    let s = scene("spd/gears.nff.gz");
    let (images, reports) = run(&s, (128, 128), "auto,time=1");
    let r = &reports[0];
    assert!(matches!(r.auto.unwrap().stopped, Stop::Time | Stop::Done), "{r:?}");
    assert!(r.rays.eye > 0 && r.params.depth == 5);
    assert!(images[0].pixels.iter().any(|p| *p != images[0].pixels[0]), "an image, not a flat colour");
}

#[test]
fn the_estimated_error_falls_as_auto_refines_and_is_none_without_a_queue() {
    use crescendo_accel::Aggregate;
    use crescendo_session::{Session, parse_steps};
    use crescendo_tracer::{TraceOptions, Tracer};
    let s = scene("spd/mount.nff.gz");
    let aggregate = Aggregate::build(&s);
    let mut session = Session::new(Tracer::new(&s, &aggregate, TraceOptions::default()), 128, 128);
    assert_eq!(session.estimated_error(), None, "no auto step yet");
    let mut estimates = Vec::new();
    for step in parse_steps("auto,budget=3000; auto,budget=6000; auto,budget=12000").unwrap() {
        session.step(&step);
        estimates.push(session.estimated_error().expect("a queue after an auto step"));
    }
    assert!(estimates.windows(2).all(|w| w[1] < w[0]), "{estimates:?}");
    assert!(estimates[0] > 0.0 && estimates[0] < 1.0, "{estimates:?}");
    let last = session.step(&parse_steps("auto,budget=none").unwrap()[0]);
    assert_eq!(last.auto.unwrap().stopped, Stop::Done);
    assert_eq!(session.estimated_error(), Some(0.0), "nothing left to do");
    session.step(&parse_steps("tolerance=0.001").unwrap()[0]);
    assert_eq!(session.estimated_error(), None, "a fixed step made the queue stale");
}
