//! Depth refinement: levels added one at a time equal the conventional render,
//! reuse changes nothing but the rays re-traced, and the paper's counts hold.
use crescendo_accel::Aggregate;
use crescendo_film::Image;
use crescendo_session::{ParamChange, Session, StepReport};
use crescendo_tracer::{RayCounts, TraceOptions, Tracer};

mod common;
use common::{conventional, run, run_planned, scene};

fn max_difference(a: &Image, b: &Image) -> f32 {
    a.pixels.iter().zip(&b.pixels).map(|(p, q)| (*p - *q).abs().max_element()).fold(0.0, f32::max)
}

const ONE_BY_ONE: &str = "depth=1; depth=2; depth=3; depth=4; depth=5";

/// The same steps with the paper's method: nothing kept, ancestors re-traced.
fn paper(steps: &str) -> String {
    format!("reuse=0 {steps}")
}

#[test]
fn levels_one_to_five_give_the_conventional_depth_five_render_pixel_for_pixel() {
    for name in ["spd/gears.nff.gz", "spd/mount.nff.gz", "paper-27-lights.toml"] {
        let s = scene(name);
        let size = (48, 48);
        for steps in [ONE_BY_ONE, "depth=1; depth=3; depth=5", &paper(ONE_BY_ONE)] {
            let (images, _) = run(&s, size, steps);
            assert_eq!(images.last().unwrap().pixels, conventional(&s, size, 5).pixels, "{name} `{steps}`");
        }
        // Every intermediate image is the conventional render at its depth, pixel for pixel.
        let (images, _) = run(&s, size, ONE_BY_ONE);
        for (k, image) in images.iter().enumerate() {
            assert_eq!(image.pixels, conventional(&s, size, k as u32 + 1).pixels, "{name} depth {}", k + 1);
        }
    }
}

#[test]
fn reuse_gives_identical_images_with_no_retraced_rays() {
    let s = scene("spd/gears.nff.gz");
    let (with, with_reports) = run(&s, (40, 40), ONE_BY_ONE);
    let (without, without_reports) = run(&s, (40, 40), &paper(ONE_BY_ONE));
    for (a, b) in with.iter().zip(&without) {
        assert!(a.pixels.iter().zip(&b.pixels).all(|(p, q)| p.to_array() == q.to_array()));
    }
    assert!(with_reports.iter().all(|r| r.rays.retraced == 0));
    assert!(without_reports[1..].iter().all(|r| r.rays.retraced > 0));
    assert_eq!(without_reports[0].rays.retraced, 0);
    // Apart from re-tracing, both cast exactly the same rays.
    for (a, b) in with_reports.iter().zip(&without_reports) {
        let (mut x, mut y) = (a.rays, b.rays);
        x.retraced = 0;
        y.retraced = 0;
        assert_eq!(x, y);
        // Walking only the points with kept rays skips exactly the finished ones.
        assert_eq!(a.finished_skipped, b.finished_skipped);
    }
    assert!(with_reports[2].reuse_held > 0);
    assert!(without_reports.iter().all(|r| r.reuse_held == 0));
}

#[test]
fn a_small_reuse_budget_is_never_exceeded_and_still_gives_the_same_image() {
    let s = scene("spd/gears.nff.gz");
    // Rays are kept a chunk of 4096 points at a time: half of what the first
    // step would hold keeps some of the three chunks' rays, not all.
    let (_, unlimited) = run(&s, (128, 96), ONE_BY_ONE);
    let budget = unlimited[0].reuse_held / 2;
    let (small, reports) = run(&s, (128, 96), &format!("reuse={budget} {ONE_BY_ONE}"));
    let (none, none_reports) = run(&s, (128, 96), &paper(ONE_BY_ONE));
    assert!(reports.iter().all(|r| r.reuse_held <= budget));
    assert!(reports.iter().any(|r| r.reuse_held > 0));
    let retraced: Vec<(u64, u64)> = (1..5).map(|k| (reports[k].rays.retraced, none_reports[k].rays.retraced)).collect();
    assert!(retraced.iter().all(|(kept, all)| kept <= all), "{retraced:?}");
    assert!(retraced.iter().any(|&(kept, all)| kept > 0 && kept < all), "{retraced:?}");
    assert_eq!(small.last().unwrap().pixels, none.last().unwrap().pixels);
}

#[test]
fn planning_the_steps_changes_no_image_and_keeps_no_rays_past_the_plan() {
    let s = scene("spd/gears.nff.gz");
    let lowering = "depth=5; depth=2; depth=4; depth=5";
    let cases = [(ONE_BY_ONE, ONE_BY_ONE, 5), (lowering, lowering, 5), ("depth=1; depth=3", ONE_BY_ONE, 3)];
    for (plan, steps, planned_depth) in cases {
        for steps in [steps.to_string(), paper(steps)] {
            let (images, reports) = run(&s, (40, 40), &steps);
            let (planned, planned_reports) = run_planned(&s, (40, 40), plan, &steps);
            let case = format!("plan `{plan}`, steps `{steps}`");
            assert_eq!(images, planned, "{case}");
            // The step that reaches the planned depth keeps no rays, as no announced
            // step goes deeper: a step past the plan re-traces them, and casts the
            // same rays otherwise.
            let reached = reports.iter().position(|r| r.params.depth >= planned_depth).unwrap();
            let untraced = |r: &StepReport| RayCounts { retraced: 0, ..r.rays };
            for (k, (a, b)) in reports.iter().zip(&planned_reports).enumerate() {
                assert_eq!(untraced(a), untraced(b), "{case}, step {k}");
                if k <= reached {
                    assert_eq!(a.rays, b.rays, "{case}, step {k}");
                } else {
                    assert!(b.rays.retraced >= a.rays.retraced, "{case}, step {k}");
                }
                if k < reached {
                    assert_eq!(a.reuse_held, b.reuse_held, "{case}, step {k}");
                } else {
                    assert_eq!(b.reuse_held, 0, "{case}, step {k}");
                }
            }
            if plan != ONE_BY_ONE && plan != lowering && !steps.contains("reuse=0") {
                assert!(planned_reports[reached + 1].rays.retraced > 0, "{case}: past the plan, rays are re-traced");
            }
        }
    }
}

#[test]
fn a_plan_that_never_lowers_the_depth_keeps_no_level_records() {
    let s = scene("spd/gears.nff.gz");
    let aggregate = Aggregate::build(&s);
    let size = (40, 40);
    let session = |plan: Option<&str>| {
        let mut session = Session::new(Tracer::new(&s, &aggregate, TraceOptions::default()), size.0, size.1);
        if let Some(plan) = plan {
            session.plan(&crescendo_session::parse_steps(plan).unwrap());
        }
        session
    };
    let steps = crescendo_session::parse_steps(ONE_BY_ONE).unwrap();
    let (mut planned, mut unplanned, mut lowering) =
        (session(Some(ONE_BY_ONE)), session(None), session(Some("depth=5; depth=2")));
    for change in &steps {
        for s in [&mut planned, &mut unplanned, &mut lowering] {
            s.step(change);
        }
    }
    // Four level records of 6 bytes a point (levels 2 to 5) are what lowering needs.
    assert_eq!(unplanned.bytes_per_point(), planned.bytes_per_point() + 4 * 6);
    assert_eq!(lowering.bytes_per_point(), unplanned.bytes_per_point());
    assert_eq!(planned.image().pixels, unplanned.image().pixels);
    // Lowering the depth all the same traces the points again, up to that depth;
    // the image is the conventional one at it, and the session now keeps records.
    let retraced = planned.step(&ParamChange { depth: Some(2), ..ParamChange::default() });
    assert_eq!(retraced.rays.eye, (size.0 * size.1) as u64);
    assert_eq!(planned.image().pixels, conventional(&s, size, 2).pixels);
    assert_eq!(planned.bytes_per_point(), unplanned.bytes_per_point());
    let lowered = unplanned.step(&ParamChange { depth: Some(2), ..ParamChange::default() });
    assert_eq!(lowered.rays.total(), 0);
    // Deeper again: level 3 on top of the re-traced points.
    planned.step(&ParamChange { depth: Some(3), ..ParamChange::default() });
    assert_eq!(planned.image().pixels, conventional(&s, size, 3).pixels);
    // An `auto` step the plan did not announce reads level 1 apart: it starts over too.
    let mut unannounced = session(Some("cell=8 depth=1; depth=2"));
    let mut reports = Vec::new();
    for change in crescendo_session::parse_steps("cell=8 depth=1; depth=2; auto,budget=5k").unwrap() {
        reports.push(unannounced.step(&change));
    }
    assert!(
        reports[2].rays.eye >= reports[0].rays.eye,
        "the points were traced again: {:?} then {:?}",
        reports[0].rays,
        reports[2].rays
    );
    assert!(unannounced.image().pixels.iter().any(|c| c.max_element() > 0.0));
}

#[test]
fn jumping_levels_retraces_less_than_going_one_at_a_time() {
    let s = scene("spd/gears.nff.gz");
    let retraced = |steps: &str| run(&s, (32, 32), steps).1.iter().map(|r| r.rays.retraced).sum::<u64>();
    assert!(retraced(&paper("depth=1; depth=3")) < retraced(&paper("depth=1; depth=2; depth=3")));
}

#[test]
fn lowering_the_depth_casts_no_ray_and_shows_the_shallower_image() {
    let s = scene("spd/gears.nff.gz");
    let (images, reports) = run(&s, (40, 40), "depth=5; depth=2; depth=4; depth=5");
    let shallow = conventional(&s, (40, 40), 2);
    // Half-float level records: within 1/1024 of the direct render.
    assert!(max_difference(&images[1], &shallow) <= 1.0 / 1024.0);
    assert!(max_difference(&images[2], &conventional(&s, (40, 40), 4)) <= 1.0 / 1024.0);
    assert_eq!(images[3].pixels, images[0].pixels);
    assert!(reports[1..].iter().all(|r| r.rays.total() == 0));
}

#[test]
fn finished_trees_cost_nothing_when_the_depth_grows() {
    // tetra has no reflective or transmitting surface: every tree ends at level 1.
    let s = scene("spd/tetra.nff.gz");
    let (_, reports) = run(&s, (32, 32), &paper("depth=1; depth=2; depth=5"));
    assert!(reports[0].rays.total() > 0);
    for r in &reports[1..] {
        assert_eq!(r.rays.total(), 0);
        assert_eq!(r.finished_skipped, 32 * 32);
    }
}

/// The paper's Table 1: in the limit case (every ray hits and spawns a reflected
/// and a transmitted ray), going from depth n-1 to n casts H.L.2^(n-1) new rays,
/// NS shadow rays for each, and re-traces H.L.(2^(n-1) - 1) ancestors.
#[test]
fn the_limit_case_reproduces_table_1_exactly() {
    for (file, ns) in [("limit-case/ns2.toml", 2u64), ("limit-case/ns6.toml", 6), ("limit-case/ns20.toml", 20)] {
        let s = scene(file);
        let hl = 32 * 32u64;
        let (_, reports) = run(&s, (32, 32), &paper("depth=1; depth=2; depth=3; depth=4; depth=5; depth=6"));
        for (n, r) in (1u32..=6).zip(&reports) {
            let new_rays = hl << (n - 1);
            let rays = r.rays;
            assert_eq!(rays.eye + rays.reflected + rays.transmitted, new_rays, "{file} step {n}");
            assert_eq!(rays.retraced, hl * ((1 << (n - 1)) - 1), "{file} step {n}");
            assert_eq!(rays.shadow, new_rays * ns, "{file} step {n}");
            let paper = (new_rays - hl) as f64 / (new_rays * (1 + ns)) as f64;
            assert!((r.overhead_relative() - paper).abs() < 1e-12, "{file} step {n}");
        }
    }
}

#[test]
fn a_session_without_steps_starts_empty() {
    let s = scene("spd/tetra.nff.gz");
    let aggregate = Aggregate::build(&s);
    let mut session = Session::new(Tracer::new(&s, &aggregate, TraceOptions::default()), 8, 8);
    let r = session.step(&ParamChange::default());
    assert_eq!((r.points_traced, r.params.depth), (64, 5));
}

#[test]
fn under_a_tight_reuse_budget_the_same_rays_are_kept_on_any_thread_count() {
    // Which chunks fit depends on the vectors' capacities: they must not depend on
    // which thread refilled which vector.
    let s = scene("spd/balls.nff.gz");
    let budgets = [24, 48, 96, 160, 256];
    let pixel = budgets.map(|k| format!("depth=1 reuse={k}KiB; depth=3; depth=5"));
    let cells = budgets.map(|k| format!("cell=8 min-cell=1 tolerance=0 depth=2 reuse={k}KiB; depth=4"));
    for steps in pixel.iter().chain(&cells) {
        let runs: Vec<Vec<(RayCounts, u64)>> = [1, 2, 3]
            .iter()
            .map(|&threads| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                pool.install(|| run(&s, (256, 192), steps).1.iter().map(|r| (r.rays, r.reuse_held)).collect())
            })
            .collect();
        assert!(runs.iter().all(|r| *r == runs[0]), "{steps}: {runs:?}");
    }
}
