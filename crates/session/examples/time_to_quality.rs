//! How soon `auto` shows an image of a given quality, against the conventional
//! render of the same scene in the same process: the paper's promise, measured.
//!
//! ```text
//! cargo run --release -p crescendo-session --example time_to_quality -- SCENE [REPS]
//! ```
//!
//! The conventional render (`depth=5` in pixel mode, its 8-bit image taken) runs
//! `REPS` times (default 3); its median is the yardstick. Then one session runs
//! `auto` steps whose budgets grow `GROWTH` percent a step (default 15) from `FIRST`
//! rays (default 10000), taking each step's 8-bit image as a viewer or
//! `render --steps` would; the clock stops while each image is compared with the
//! conventional one (mean FLIP). Prints, in milliseconds of session time: the
//! conventional render, when mean FLIP first reached `TARGET` (default 0.05) and
//! the points traced then, and the end of `auto` (nothing left to refine). `SIZE`
//! (`WxH`, default the scene's) and `THREADS` (default 2) as in `step_cost`.
//!
//! `REFERENCE` replaces the yardstick's step (default `depth=5`) and `AUTO` the
//! parameters of the `auto` steps (default `auto`): for anti-aliasing,
//! `REFERENCE="cell=16 min-cell=1/4 tolerance=0" AUTO="auto min-cell=1/4" TARGET=0.01`.
mod common;

use crescendo_accel::Aggregate;
use crescendo_film::Rgb8Image;
use crescendo_film::compare::compare_rgb8;
use crescendo_session::{Session, Stop, parse_steps};
use crescendo_tracer::{TraceOptions, Tracer};
use std::path::Path;
use std::process::ExitCode;
use std::time::{Duration, Instant};

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("time_to_quality: {message}");
            ExitCode::FAILURE
        }
    }
}

fn env<T: std::str::FromStr>(name: &str, default: T) -> Result<T, String> {
    match std::env::var(name) {
        Ok(v) => v.parse().map_err(|_| format!("{name}: cannot read {v:?}")),
        Err(_) => Ok(default),
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(path) = args.first() else { return Err("usage: time_to_quality SCENE [REPS]".into()) };
    let reps: usize = args.get(1).map_or(Ok(3), |r| r.parse().map_err(|_| format!("REPS: {r:?}")))?;
    let (threads, first, growth, target): (usize, u64, u64, f64) =
        (env("THREADS", 2)?, env("FIRST", 10_000)?, env("GROWTH", 15)?, env("TARGET", 0.05)?);
    rayon::ThreadPoolBuilder::new().num_threads(threads).build_global().map_err(|e| e.to_string())?;
    let scene = crescendo_scene::load(Path::new(path)).map_err(|e| e.to_string())?;
    let aggregate = Aggregate::build(&scene);
    let (width, height) = common::image_size((scene.camera.width, scene.camera.height))?;
    let tracer = || Tracer::new(&scene, &aggregate, TraceOptions::default());
    let reference_step = env("REFERENCE", "depth=5".to_string())?;
    let auto = env("AUTO", "auto".to_string())?;
    let yardstick = &parse_steps(&reference_step).map_err(|e| format!("REFERENCE: {e}"))?[0];
    parse_steps(&auto).map_err(|e| format!("AUTO: {e}"))?;

    let mut reference = Rgb8Image::default();
    let mut times = Vec::new();
    for _ in 0..reps.max(1) {
        let start = Instant::now();
        let mut session = Session::new(tracer(), width, height);
        session.plan(std::slice::from_ref(yardstick));
        session.step(yardstick);
        session.rgb8_into(scene.encoding, &mut reference);
        times.push(start.elapsed());
    }
    times.sort();
    let conventional = times[times.len() / 2];

    let mut session = Session::new(tracer(), width, height);
    let mut image = Rgb8Image::default();
    let (mut elapsed, mut budget, mut spent) = (Duration::ZERO, first, 0u64);
    let mut reached: Option<(Duration, f64, f64)> = None;
    loop {
        let step = &parse_steps(&format!("{auto},budget={budget}")).expect("a step")[0];
        let start = Instant::now();
        let report = session.step(step);
        session.rgb8_into(scene.encoding, &mut image);
        elapsed += start.elapsed();
        spent += report.rays.total();
        if reached.is_none() {
            let flip = compare_rgb8(&reference.bytes, &image.bytes, width, height).flip;
            if flip <= target {
                reached = Some((elapsed, report.points_fraction, flip));
            }
        }
        if report.auto.map(|a| a.stopped) == Some(Stop::Done) {
            break;
        }
        budget = (spent + first) * growth / 100;
    }
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    println!("{path}: {width}x{height}, {threads} threads, milliseconds of session time");
    let yardstick_name = if reference_step == "depth=5" { "conventional" } else { &reference_step };
    println!("{yardstick_name:12} {:9.1}", ms(conventional));
    match reached {
        Some((t, points, flip)) => println!(
            "flip<={target} {:9.1}  ratio {:.3}  points {:.2}%  flip {flip:.4}",
            ms(t),
            ms(t) / ms(conventional),
            100.0 * points
        ),
        None => println!("flip<={target} not reached"),
    }
    println!("auto-end     {:9.1}  ratio {:.3}", ms(elapsed), ms(elapsed) / ms(conventional));
    Ok(())
}
