//! `crescendo bench-rays`: the flags into [`crescendo_bench_rays::Options`], and the
//! report as text or JSON (the keys `bench/vs-embree.sh` reads).
use crate::args::BenchRaysArgs;
use crescendo_bench_rays::{Options, Report};
use glam::Vec3;

pub fn run(args: BenchRaysArgs) -> Result<(), String> {
    let options = Options {
        scene: args.scene.clone(),
        eye: args.eye,
        at: args.at,
        up: args.up,
        fov: args.fov,
        light: args.light,
        size: args.size,
        reps: args.reps,
        seed: args.seed,
    };
    let report = crescendo_bench_rays::run(&options)?;
    if args.json {
        println!("{}", json(&options, &report));
    } else {
        print_text(&options, &report);
    }
    match report.problems.is_empty() {
        true => Ok(()),
        false => Err(format!("check failed: {}", report.problems.join("; "))),
    }
}

fn json(o: &Options, r: &Report) -> serde_json::Value {
    let i = &r.info;
    let m = |name| round3(r.mode(name).median);
    serde_json::json!({
        "primary_1t": m("primary_1t"),
        "shadow_1t": m("shadow_1t"),
        "secondary_1t": m("secondary_1t"),
        "primary_nt": m("primary_nt"),
        "shadow_nt": m("shadow_nt"),
        "secondary_nt": m("secondary_nt"),
        "primary_packets_1t": m("primary_packets_1t"),
        "primary_packets_nt": m("primary_packets_nt"),
        "shadow_packets_1t": m("shadow_packets_1t"),
        "secondary_packets_1t": m("secondary_packets_1t"),
        "scene": o.scene.display().to_string(),
        "triangles": r.triangles,
        "primitives": i.triangles + i.spheres + i.cones,
        "skipped_faces": r.skipped_faces,
        "width": o.size.0,
        "height": o.size.1,
        "threads": r.threads,
        "reps": o.reps,
        "seed": o.seed,
        "eye": r.eye.to_array(),
        "at": r.at.to_array(),
        "up": r.up.to_array(),
        "fov": r.fov,
        "light": r.light.to_array(),
        "radius": r.radius,
        "build_ms": round3(r.build_ms),
        "rays": r.mode("primary_1t").rays,
        "secondary_rays": r.mode("secondary_1t").rays,
        "primary_hits": r.mode("primary_1t").hits,
        "secondary_hits": r.mode("secondary_1t").hits,
        "shadow_occluded": r.mode("shadow_1t").hits,
        "mismatch": r.mismatch,
        "check": if r.problems.is_empty() { "OK" } else { "FAILED" },
    })
}

fn print_text(o: &Options, r: &Report) {
    let show = |v: Vec3| format!("{},{},{}", v.x, v.y, v.z);
    let i = &r.info;
    println!("scene      {}", o.scene.display());
    match r.triangles {
        Some(t) => println!("mesh       {t} triangles, {} faces skipped, all two-sided", r.skipped_faces),
        None => println!(
            "contents   {} primitives (triangles {}, spheres {}, cones {}), all two-sided",
            i.triangles + i.spheres + i.cones,
            i.triangles,
            i.spheres,
            i.cones
        ),
    }
    let (lo, hi) = r.bounds;
    println!("bounds     lo {} hi {} centre {} radius {}", show(lo), show(hi), show((lo + hi) * 0.5), r.radius);
    let (width, height) = o.size;
    println!("camera     eye {} at {} up {} fov {} size {width}x{height}", show(r.eye), show(r.at), show(r.up), r.fov);
    println!("light      {}", show(r.light));
    println!("threads    {} (the _nt modes), reps {}, seed {}", r.threads, o.reps, o.seed);
    println!("build      {:.2} ms (median of {}), {} nodes", r.build_ms, o.reps, i.nodes);
    println!(
        "{:<20} {:>9} {:>10} {:>10} {:>7} {:>9} {:>9}",
        "mode", "Mrays/s", "rays", "hits", "threads", "min", "max"
    );
    for m in &r.modes {
        println!(
            "{:<20} {:>9.3} {:>10} {:>10} {:>7} {:>9.3} {:>9.3}",
            m.name, m.median, m.rays, m.hits, m.threads, m.min, m.max
        );
    }
    println!("(shadow hits are occluded rays; secondary and shadow rays: one per primary hit)");
    println!("check      {}", if r.problems.is_empty() { "OK" } else { "FAILED" });
}

fn round3(x: f64) -> f64 {
    (x * 1000.0).round() / 1000.0
}
