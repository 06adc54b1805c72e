//! `render --steps`: a progressive session, one image and one stats row a step
//! (and with `--points`, one image of the sample points).
use crate::args::{ReferenceArg, RenderArgs};
use crate::load::Loaded;
use crate::report::seconds;
use crescendo_accel::Aggregate;
use crescendo_film::compare::{Comparison, compare};
use crescendo_film::{Encoding, Image, OutputFormat, write_atomically, write_image};
use crescendo_session::{ParamsInForce, Session, StepReport, parse_steps};
use crescendo_tracer::{SampleGrid, TraceOptions, Tracer, render};
use serde_json::{Value, json};
use std::time::Instant;

pub fn run(args: &RenderArgs, steps: &str, loaded: &Loaded, encoding: Encoding) -> Result<(), String> {
    let changes = parse_steps(steps).map_err(|e| format!("--steps: {e}"))?;
    let scene = &loaded.scene;
    let (width, height) = args.size.unwrap_or((scene.camera.width, scene.camera.height));
    std::fs::create_dir_all(&args.out_dir).map_err(|e| format!("{}: cannot create: {e}", args.out_dir.display()))?;

    let build_start = Instant::now();
    let aggregate = Aggregate::build(scene);
    let build_time = build_start.elapsed();
    let options = args.trace.options();
    let mut session = Session::new(Tracer::new(scene, &aggregate, options), width, height);
    session.plan(&changes);

    let reference = match args.reference {
        Some(ReferenceArg::Full) => {
            let mut final_params = session.params().clone();
            changes.iter().for_each(|c| final_params.apply(c));
            let opts = TraceOptions { max_depth: final_params.depth, ..options };
            let tracer = Tracer::new(scene, &aggregate, opts);
            let start = Instant::now();
            let (image, _) = render(&tracer, width, height, SampleGrid::PixelCentres, &|_| {});
            eprintln!("reference: conventional render at depth {} in {}", final_params.depth, seconds(start.elapsed()));
            write_png(&image, &args.out_dir.join("reference.png"), encoding)?;
            Some(image)
        }
        None => None,
    };

    // The parameters of every step are known before it runs: size the column once.
    let labels: Vec<String> = ParamsInForce::sequence(&changes).iter().map(ToString::to_string).collect();
    let params_width = labels.iter().map(String::len).max().unwrap_or(0).max(22);
    println!(
        "{:>4} {:<params_width$} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8} {:>7} {:>7} {:>6}{}",
        "step",
        "params",
        "ms",
        "eye",
        "reflected",
        "transmit",
        "shadow",
        "retraced",
        "overhead",
        "held",
        "points",
        "cells",
        "split",
        "incl",
        if reference.is_some() { format!(" {:>8} {:>7}", "psnr", "flip") } else { String::new() }
    );
    let mut rows = Vec::new();
    for change in &changes {
        let report = session.step(change);
        let image = session.image();
        let name = format!("step-{:02}.png", report.index);
        let write_start = Instant::now();
        write_png(&image, &args.out_dir.join(&name), encoding)?;
        let write_time = write_start.elapsed();
        if args.points {
            let points = format!("step-{:02}-points.png", report.index);
            write_png(&session.points_image(&image), &args.out_dir.join(points), encoding)?;
        }
        let quality = reference.as_ref().map(|r| compare(r, &image, encoding));
        print_row(&report, params_width, quality);
        rows.push(step_json(&report, &name, write_time.as_secs_f64() * 1e3, session.bytes_per_point(), quality));
    }
    let stats = json!({
        "scene": loaded.name,
        "width": width,
        "height": height,
        "parse_ms": loaded.parse_time.as_secs_f64() * 1e3,
        "build_ms": build_time.as_secs_f64() * 1e3,
        "steps": rows,
    });
    let path = args.out_dir.join("stats.json");
    let text = serde_json::to_string_pretty(&stats).expect("json");
    write_atomically(&path, |tmp| std::fs::write(tmp, &text))
        .map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
    eprintln!("{}: {} steps -> {}", loaded.name, changes.len(), args.out_dir.display());
    Ok(())
}

fn write_png(image: &Image, path: &std::path::Path, encoding: Encoding) -> Result<(), String> {
    write_image(image, path, OutputFormat::Png(encoding)).map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

fn print_row(r: &StepReport, params_width: usize, quality: Option<Comparison>) {
    let params = r.params_in_force().to_string();
    let q = quality.map(|c| format!(" {:>8.2} {:>7.4}", c.psnr, c.flip)).unwrap_or_default();
    println!(
        "{:>4} {:<params_width$} {:>9.1} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8.2}% {:>9} {:>7.2}% {:>7} {:>7} {:>6}{q}",
        r.index,
        params,
        r.elapsed.as_secs_f64() * 1e3,
        r.rays.eye,
        r.rays.reflected,
        r.rays.transmitted,
        r.rays.shadow,
        r.rays.retraced,
        r.overhead_relative() * 100.0,
        r.reuse_held,
        r.points_fraction * 100.0,
        r.cells,
        r.cells_split,
        r.inclusion_splits,
    );
}

fn step_json(r: &StepReport, image: &str, write_ms: f64, bytes_per_point: usize, q: Option<Comparison>) -> Value {
    let mut v = json!({
        "index": r.index,
        "params": r.params_in_force(),
        "mode": if r.width.is_some() { "cell" } else { "pixel" },
        "elapsed_ms": r.elapsed.as_secs_f64() * 1e3,
        "write_ms": write_ms,
        "points_traced": r.points_traced,
        "points_fraction": r.points_fraction,
        "rays": {
            "eye": r.rays.eye,
            "eye_hit": r.rays.eye_hit,
            "reflected": r.rays.reflected,
            "transmitted": r.rays.transmitted,
            "shadow": r.rays.shadow,
            "retraced": r.rays.retraced,
        },
        "overhead_relative": r.overhead_relative(),
        "finished_skipped": r.finished_skipped,
        "cells": r.cells,
        "cells_split": r.cells_split,
        "inclusion_splits": r.inclusion_splits,
        "inclusion_tests": r.inclusion_tests,
        "inclusion_rays": r.inclusion_rays,
        "reuse_held_bytes": r.reuse_held,
        "session_bytes_per_point": bytes_per_point,
        "image": image,
    });
    if let Some(c) = q {
        v["psnr"] = if c.psnr.is_finite() { json!(c.psnr) } else { json!("inf") };
        v["flip"] = json!(c.flip);
        v["rmse"] = json!(c.rmse);
    }
    v
}
