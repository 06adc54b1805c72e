//! What splitting a render into steps costs the session itself: sequences of
//! steps run again and again in one process, so that parsing, the BVH build,
//! PNG encoding, file writing and the process's own start and exit are left out
//! (`bench/depth-refinement.sh`, part `time`, measures the whole process).
//!
//! ```text
//! cargo run --release -p crescendo-session --example step_cost -- SCENE [ROUNDS [STEPS...]]
//! ```
//!
//! Each run makes a new session and brings it through one `STEPS` string
//! (default: `depth=5`, `depth=1; depth=5` and the five steps one by one),
//! taking each step's 8-bit image in the scene's encoding, as `render --steps`
//! does. A round runs every string once, in an order that reverses every round
//! (default 15 rounds); `THREADS` threads (default 2), at `SIZE` (`WxH`, default
//! the scene's). It prints the least,
//! lower-quartile and median times, and each least time over the first string's.
mod common;

use crescendo_accel::Aggregate;
use crescendo_film::Rgb8Image;
use crescendo_session::{Session, parse_steps};
use crescendo_tracer::{TraceOptions, Tracer};
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

const DEFAULT_STEPS: [&str; 3] = ["depth=5", "depth=1; depth=5", "depth=1; depth=2; depth=3; depth=4; depth=5"];

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("step_cost: {message}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(path) = args.first() else {
        return Err("usage: step_cost SCENE [ROUNDS [STEPS...]]".into());
    };
    let rounds = args.get(1).map_or(Ok(15), |r| count("ROUNDS", r))?;
    let sequences: Vec<String> =
        if args.len() > 2 { args[2..].to_vec() } else { DEFAULT_STEPS.iter().map(|s| s.to_string()).collect() };
    let changes =
        sequences.iter().map(|s| parse_steps(s).map_err(|e| format!("{s:?}: {e}"))).collect::<Result<Vec<_>, _>>()?;
    let threads = std::env::var("THREADS").map_or(Ok(2), |t| count("THREADS", &t))?;
    rayon::ThreadPoolBuilder::new().num_threads(threads).build_global().map_err(|e| e.to_string())?;
    let scene = crescendo_scene::load(Path::new(path)).map_err(|e| e.to_string())?;
    let aggregate = Aggregate::build(&scene);
    let (width, height) = common::image_size((scene.camera.width, scene.camera.height))?;

    let mut times = vec![Vec::with_capacity(rounds); sequences.len()];
    let mut rgb = Rgb8Image::default();
    for round in 0..rounds {
        for k in 0..sequences.len() {
            let k = if round % 2 == 0 { k } else { sequences.len() - 1 - k };
            let start = Instant::now();
            let mut session = Session::new(Tracer::new(&scene, &aggregate, TraceOptions::default()), width, height);
            session.plan(&changes[k]);
            for change in &changes[k] {
                session.step(change);
                session.rgb8_into(scene.encoding, &mut rgb);
            }
            times[k].push(start.elapsed().as_secs_f64() * 1e3);
        }
    }
    for t in &mut times {
        t.sort_by(f64::total_cmp);
    }
    println!("{path}: {rounds} rounds, {threads} threads, milliseconds");
    let first_least = times[0][0];
    for (steps, t) in sequences.iter().zip(&times) {
        println!(
            "{steps:<50} least {:8.2}  quartile {:8.2}  median {:8.2}  least / first {:.3}",
            t[0],
            t[t.len() / 4],
            t[t.len() / 2],
            t[0] / first_least
        );
    }
    Ok(())
}

/// A positive whole number given as `name`.
fn count(name: &str, text: &str) -> Result<usize, String> {
    text.parse().ok().filter(|&n| n > 0).ok_or(format!("{name}: expected a count above 0, found {text:?}"))
}
