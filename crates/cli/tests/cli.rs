//! The binary as a user runs it: exit codes, messages, files left behind.
mod common;

use common::{crescendo, read_stats, spd, stderr};
use std::path::Path;
use std::process::Output;

/// `render SCENE --size SIZE --steps STEPS --out-dir OUT`, and `extra` flags.
fn render_steps(scene: &str, size: &str, steps: &str, out: &std::path::Path, extra: &[&str]) -> Output {
    let base = ["render", scene, "--size", size, "--steps", steps, "--out-dir", out.to_str().unwrap()];
    crescendo(&[&base[..], extra].concat())
}

#[test]
fn render_writes_png_and_reports_times_and_rays() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tetra.png");
    let o = crescendo(&["render", &spd("tetra"), "--size", "64x48", "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let img = image::open(&out).unwrap();
    assert_eq!((img.width(), img.height()), (64, 48));
    let err = stderr(&o);
    assert!(err.contains("time: parse") && err.contains("build") && err.contains("trace"), "{err}");
    assert!(err.contains("rays: eye 3072"), "{err}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no temporary files left");
}

#[test]
fn render_without_a_scene_uses_the_built_in_one_and_exr_works() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("showcase.exr");
    let o = crescendo(&["render", "--size", "40x30", "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(&bytes[..4], &[0x76, 0x2f, 0x31, 0x01], "OpenEXR magic number");
}

#[test]
fn bad_scene_fails_with_a_located_message_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("bad.nff");
    std::fs::write(&scene, "v\nfrom 0 0 5\nat 0 0 0\nup 0 1 0\nangle 45\nhither 1\nresolution 8 8\ns 0 0 0 nan\n")
        .unwrap();
    let out = dir.path().join("out.png");
    let o = crescendo(&["render", scene.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains(&format!("{}:8:", scene.display())) && err.contains("expected"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists());
}

#[test]
fn an_image_too_large_is_refused_before_any_work_saying_where_its_size_came_from() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("huge.nff");
    let nff = "v\nfrom 0 0 5\nat 0 0 0\nup 0 1 0\nangle 40\nhither 0.1\nresolution 200000 200000\nl 0 5 5\nf 1 0 0 1 0 0 0 1\ns 0 0 0 1\n";
    std::fs::write(&scene, nff).unwrap();
    let out = dir.path().join("out.png");
    let steps = dir.path().join("steps");
    for extra in [&[][..], &["--steps", "depth=1", "--out-dir", steps.to_str().unwrap()][..]] {
        let o = crescendo(&[&["render", scene.to_str().unwrap(), "-o", out.to_str().unwrap()][..], extra].concat());
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        let err = stderr(&o);
        assert!(err.contains("huge.nff's resolution: 200000x200000") && err.contains("--size"), "{err}");
    }
    let o = crescendo(&["render", &spd("tetra"), "--size", "20000x20000", "-o", out.to_str().unwrap()]);
    assert!(stderr(&o).contains("--size: 20000x20000 is 400000000 pixels"), "{}", stderr(&o));
    assert!(!out.exists());
    let o = crescendo(&["stats", scene.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
}

/// Every packet a fake tev receives: (type, payload length).
fn tev_listener() -> (String, std::thread::JoinHandle<Vec<(u8, usize)>>) {
    use std::io::Read;
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let address = listener.local_addr().unwrap().to_string();
    let reader = std::thread::spawn(move || {
        let mut bytes = Vec::new();
        listener.accept().unwrap().0.read_to_end(&mut bytes).unwrap();
        let mut packets = Vec::new();
        let mut at = 0;
        while at + 5 <= bytes.len() {
            let len = u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
            packets.push((bytes[at + 4], len - 5));
            at += len;
        }
        packets
    });
    (address, reader)
}

#[test]
fn display_server_sends_tev_the_image_when_done_and_after_every_step() {
    let dir = tempfile::tempdir().unwrap();
    let (address, tev) = tev_listener();
    let o = render_steps(&spd("tetra"), "24x16", "depth=1; depth=2", dir.path(), &["--display-server", &address]);
    assert!(o.status.success(), "{}", stderr(&o));
    let packets = tev.join().unwrap();
    // Created (type 4), then one whole image (type 6, its 24 x 16 x 3 floats last) a step.
    assert_eq!(packets.iter().map(|p| p.0).collect::<Vec<_>>(), vec![4, 6, 6]);
    assert!(packets[1..].iter().all(|p| p.1 > 24 * 16 * 3 * 4));
    let (address, tev) = tev_listener();
    let out = dir.path().join("plain.png");
    let o = crescendo(&[
        "render",
        &spd("tetra"),
        "--size",
        "24x16",
        "-o",
        out.to_str().unwrap(),
        "--display-server",
        &address,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(tev.join().unwrap().iter().map(|p| p.0).collect::<Vec<_>>(), vec![4, 6]);
    // Nobody listening: a clear error before any work.
    let o = crescendo(&["render", &spd("tetra"), "-o", out.to_str().unwrap(), "--display-server", "127.0.0.1:1"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--display-server 127.0.0.1:1: cannot connect"), "{}", stderr(&o));
}

#[test]
fn a_render_that_would_not_fit_in_max_memory_is_refused_saying_what_would() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("big.png");
    let steps = dir.path().join("steps");
    for extra in [&[][..], &["--steps", "depth=1; depth=3", "--out-dir", steps.to_str().unwrap()][..]] {
        let base =
            ["render", &spd("tetra"), "--size", "4096x2048", "--max-memory", "64MiB", "-o", out.to_str().unwrap()];
        let o = crescendo(&[&base[..], extra].concat());
        let err = stderr(&o);
        assert!(!o.status.success(), "{err}");
        assert!(
            err.contains("a 4096x2048 render needs about") && err.contains("64.0 MiB allowed (--max-memory)"),
            "{err}"
        );
        // The size it proposes fits: it renders.
        let fit = err.split(" would fit").next().unwrap().rsplit("; ").next().unwrap().to_string();
        let o = crescendo(
            &[
                &["render", &spd("tetra"), "--size", &fit, "--max-memory", "64MiB", "-o", out.to_str().unwrap()][..],
                extra,
            ]
            .concat(),
        );
        assert!(o.status.success(), "{fit}: {}", stderr(&o));
    }
}

#[test]
fn convert_writes_a_native_scene_that_renders_the_same_image() {
    let dir = tempfile::tempdir().unwrap();
    let toml = dir.path().join("balls.toml");
    let o = crescendo(&["convert", &spd("balls"), "-o", toml.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let render = |scene: &str, name: &str| {
        let out = dir.path().join(name);
        let o = crescendo(&["render", scene, "--size", "96x96", "-o", out.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read(out).unwrap()
    };
    assert!(render(&spd("balls"), "nff.png") == render(toml.to_str().unwrap(), "native.png"));
    // Triangles have no inline form: refused, saying so, and nothing written.
    let teapot = dir.path().join("teapot.toml");
    let o = crescendo(&["convert", &spd("teapot"), "-o", teapot.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("reads triangles from OBJ files only"), "{}", stderr(&o));
    assert!(!teapot.exists());
}

#[test]
fn missing_scene_and_unknown_output_format_are_clear_errors() {
    let o = crescendo(&["render", "/nonexistent/scene.nff", "-o", "/tmp/x.png"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("/nonexistent/scene.nff: cannot read"), "{}", stderr(&o));
    let o = crescendo(&["render", &spd("tetra"), "-o", "image.tiff"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("expected an output ending in .png or .exr"), "{}", stderr(&o));
    let o = crescendo(&["render", &spd("tetra"), "--size", "0x10"]);
    assert!(!o.status.success());
}

/// The library checks its options in its own words; the command line refuses
/// them first, naming the flag.
#[test]
fn bench_rays_refuses_no_repetitions_and_a_field_of_view_out_of_range_naming_the_flag() {
    for (flag, value) in [("--reps", "0"), ("--fov", "180"), ("--fov", "0")] {
        let o = crescendo(&["bench-rays", &spd("tetra"), "--size", "8x8", flag, value]);
        assert_eq!(o.status.code(), Some(2), "{flag} {value}: {}", stderr(&o));
        assert!(stderr(&o).contains(&format!("for '{flag} ")), "{flag} {value}: {}", stderr(&o));
    }
}

#[test]
fn info_describes_primitives_lights_camera_and_bvh() {
    let o = crescendo(&["info", &spd("rings")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("primitives  8401 (spheres 4200, cylinders 4200, cones 0, polygons 1"), "{out}");
    assert!(out.contains("lights      3"), "{out}");
    assert!(out.contains("camera      from"), "{out}");
    assert!(out.contains("bvh") && out.contains("nodes"), "{out}");
}

/// SPD's published counts (SPD-Readme.txt): eye hit, reflect, refract, shadow rays
/// for 513 x 513 corner eye rays at depth 5. The teapot is two-sided, as SPD asks.
const SPD_TABLE: [(&str, [u64; 4]); 7] = [
    ("balls", [263169, 175095, 0, 954368]),
    ("gears", [245086, 304643, 207564, 2246955]),
    ("mount", [173125, 354769, 354769, 412922]),
    ("rings", [263169, 315236, 0, 1085002]),
    ("teapot-s12", [161120, 225248, 0, 407656]),
    ("tetra", [49788, 0, 0, 46112]),
    ("tree", [169836, 0, 0, 1097419]),
];

#[test]
fn stats_are_within_ten_percent_of_spds_published_table() {
    for (name, expected) in SPD_TABLE {
        let path = spd(name);
        let mut args = vec!["stats", path.as_str(), "--json"];
        if name.starts_with("teapot") {
            args.push("--two-sided");
        }
        let o = crescendo(&args);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["eye"], 513 * 513, "{name}");
        let got = ["eye_hit", "reflect", "refract", "shadow"].map(|k| v[k].as_u64().unwrap());
        for (k, (g, e)) in got.iter().zip(expected).enumerate() {
            let close = if e == 0 { *g == 0 } else { (*g as f64 - e as f64).abs() <= 0.1 * e as f64 };
            assert!(close, "{name}: column {k}: {g} vs SPD's {e}");
        }
    }
}

#[test]
fn steps_write_one_image_a_step_and_stats_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let steps = "depth=1 reuse=0; depth=2; depth=4, reuse=1MiB; depth=5; depth=2";
    let o = render_steps(&spd("gears"), "40x32", steps, &out, &["--reference", "full"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert_eq!(table.lines().count(), 6, "a header and one row a step:\n{table}");
    let stats = read_stats(&out);
    assert_eq!((stats["width"].as_u64(), stats["height"].as_u64()), (Some(40), Some(32)));
    assert!(stats["scene"].as_str().unwrap().ends_with("gears.nff.gz"));
    let steps = stats["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 5);
    for (k, s) in steps.iter().enumerate() {
        assert_eq!(s["index"], k + 1);
        assert_eq!(s["image"], format!("step-{:02}.png", k + 1));
        assert!(out.join(s["image"].as_str().unwrap()).exists());
        for key in ["eye", "reflected", "transmitted", "shadow", "retraced"] {
            assert!(s["rays"][key].is_u64(), "step {k} rays.{key}");
        }
        for key in ["elapsed_ms", "write_ms", "points_fraction", "overhead_relative", "psnr", "flip"] {
            assert!(s[key].is_number() || s[key] == "inf", "step {k} {key}: {}", s[key]);
        }
        assert_eq!(s["points_traced"], 40 * 32);
    }
    assert_eq!(steps[0]["params"], serde_json::json!({"depth": 1, "reuse": 0}));
    assert_eq!(steps[2]["params"], serde_json::json!({"depth": 4, "reuse": 1 << 20}));
    assert!(steps[1]["rays"]["retraced"].as_u64().unwrap() > 0, "reuse=0 re-traces");
    assert_eq!(steps[3]["rays"]["retraced"], 0, "reuse resumes from kept rays");
    assert_eq!(steps[4]["rays"]["eye"], 0);
    // The reference is the conventional render at the last step's depth (2),
    // which the session reaches by lowering the depth from 5.
    let flip = |k: usize| steps[k]["flip"].as_f64().unwrap();
    assert!(flip(4) < 1e-3, "{}", flip(4));
    assert!(flip(0) > flip(4) && flip(3) > flip(4));
    assert!(out.join("reference.png").exists());
}

#[test]
fn the_last_step_writes_the_conventional_png_and_a_failed_write_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let (out, conventional) = (dir.path().join("run"), dir.path().join("c.png"));
    let steps = "depth=1; depth=2; depth=3; depth=4; depth=5";
    let render = ["render", &spd("gears"), "--size", "40x32"];
    let o = crescendo(&[&render[..], &["--steps", steps, "--out-dir", out.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let o = crescendo(&[&render[..], &["--depth", "5", "-o", conventional.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let pixels = |p: &Path| image::open(p).unwrap().to_rgb8().into_raw();
    assert_eq!(pixels(&out.join("step-05.png")), pixels(&conventional));

    // A folder where step 3's image goes: its rename fails, after the trace moved on.
    let out = dir.path().join("blocked");
    std::fs::create_dir_all(out.join("step-03.png/x")).unwrap();
    let o = crescendo(&[&render[..], &["--steps", steps, "--out-dir", out.to_str().unwrap()]].concat());
    assert!(!o.status.success());
    assert!(stderr(&o).contains("step-03.png: cannot write"), "{}", stderr(&o));
    assert!(!out.join("stats.json").exists());
    assert!(std::fs::read_dir(&out).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().ends_with(".tmp")));
}

#[test]
fn bad_steps_are_reported_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = crescendo(&["render", &spd("tetra"), "--steps", "depth=1; depth=x", "--out-dir", out.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--steps: step 2 (`depth=x`): depth: expected a number from 1 to"), "{}", stderr(&o));
    assert!(!out.exists());
}

#[test]
fn diff_reports_metrics_and_writes_the_scaled_difference() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, d) = (dir.path().join("a.png"), dir.path().join("b.png"), dir.path().join("d.png"));
    for (path, depth) in [(&a, "5"), (&b, "1")] {
        let o =
            crescendo(&["render", &spd("gears"), "--size", "32x32", "--depth", depth, "-o", path.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let o = crescendo(&["diff", a.to_str().unwrap(), b.to_str().unwrap(), "-o", d.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["rmse"].as_f64().unwrap() > 0.0 && v["flip"].as_f64().unwrap() > 0.0);
    assert!(v["psnr"].as_f64().unwrap() < 40.0);
    assert_eq!(image::open(&d).unwrap().width(), 32);
    let same = crescendo(&["diff", a.to_str().unwrap(), a.to_str().unwrap(), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&same.stdout).unwrap();
    assert_eq!((v["rmse"].as_f64(), v["psnr"].as_str()), (Some(0.0), Some("inf")));
    let o = crescendo(&["diff", a.to_str().unwrap(), "/nonexistent.png"]);
    assert!(!o.status.success() && stderr(&o).contains("/nonexistent.png: cannot read image"));
}

/// The paper's Table 2, measured on its 27-light scene: re-traced rays over the
/// other rays of each step. crescendo re-traces only ancestors of open branches.
#[test]
fn depth_refinement_overhead_on_the_27_light_scene_is_below_the_papers() {
    let dir = tempfile::tempdir().unwrap();
    let scene = crescendo_testkit::scene_path("paper-27-lights.toml");
    let steps = "depth=1 reuse=0; depth=2; depth=3; depth=4; depth=5";
    let o = render_steps(scene.to_str().unwrap(), "128x128", steps, dir.path(), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stats = read_stats(dir.path());
    let paper = [0.0, 0.062, 0.108, 0.151, 0.156];
    for (s, p) in stats["steps"].as_array().unwrap().iter().zip(paper) {
        let o = s["overhead_relative"].as_f64().unwrap();
        assert!(o <= p, "step {}: {o} > paper's {p}", s["index"]);
    }
}

#[test]
fn width_steps_write_points_images_and_cell_stats() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = render_steps(
        &spd("gears"),
        "64x48",
        "cell=16 tolerance=0.05; min-cell=1/2",
        &out,
        &["--points", "--reference", "full"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert_eq!(table.lines().count(), 3, "a header and one row a step:\n{table}");
    assert!(table.lines().next().unwrap().contains("cells"), "{table}");
    let stats = read_stats(&out);
    let steps = stats["steps"].as_array().unwrap();
    assert_eq!(
        steps[0]["params"],
        serde_json::json!({"depth": 5, "reuse": 256 << 20, "cell": 16.0, "min_cell": 1.0, "tolerance": 0.05,
                           "inclusion": "all", "reconstruct": "edges", "region": "all", "budget": null,
                           "time_ms": null})
    );
    assert_eq!(steps[1]["params"]["min_cell"], 0.5);
    for (k, s) in steps.iter().enumerate() {
        assert_eq!(s["mode"], "cell");
        for key in ["cells", "cells_split", "inclusion_splits", "points_traced"] {
            assert!(s[key].is_u64(), "step {k} {key}: {}", s[key]);
        }
        let points = image::open(out.join(format!("step-{:02}-points.png", k + 1))).unwrap().to_rgb8();
        assert_eq!(points.dimensions(), (64, 48));
        let white = points.pixels().filter(|p| p.0 == [255, 255, 255]).count();
        assert!(white > 0 && white < 64 * 48, "step {k}: {white} points drawn");
    }
    let fraction = |k: usize| steps[k]["points_fraction"].as_f64().unwrap();
    assert!(0.0 < fraction(0) && fraction(0) < fraction(1), "{} {}", fraction(0), fraction(1));
    assert!(steps[1]["cells"].as_u64() > steps[0]["cells"].as_u64());
    assert!(steps[1]["cells_split"].as_u64().unwrap() > 0);
    assert_eq!(
        steps[1]["rays"]["eye"],
        steps[1]["points_traced"].as_u64().unwrap() - steps[0]["points_traced"].as_u64().unwrap()
    );
    assert!(steps[0]["flip"].as_f64().unwrap() < 0.2, "{}", steps[0]["flip"]);
}

#[test]
fn auto_steps_say_what_they_did_in_the_stats() {
    let dir = tempfile::tempdir().unwrap();
    let o = render_steps(&spd("balls"), "96x96", "auto,budget=3k; auto,budget=none", dir.path(), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stats = read_stats(dir.path());
    let steps = stats["steps"].as_array().unwrap();
    assert_eq!(steps[0]["mode"], "auto");
    assert_eq!(steps[0]["params"]["budget"], 3000);
    assert_eq!(steps[0]["auto"]["stopped"], "budget");
    assert!(steps[0]["auto"]["levels_added"].as_u64().unwrap() >= 1);
    assert_eq!(steps[1]["params"]["budget"], serde_json::Value::Null);
    assert_eq!(steps[1]["auto"]["stopped"], "done");
    assert!(steps[1]["points_fraction"].as_f64() > steps[0]["points_fraction"].as_f64());
}

#[test]
fn pixel_mode_stats_say_so_and_write_points_images_too() {
    let dir = tempfile::tempdir().unwrap();
    let o = render_steps(&spd("tetra"), "16x8", "depth=1", dir.path(), &["--points"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stats = read_stats(dir.path());
    let s = &stats["steps"][0];
    assert_eq!(
        (s["mode"].as_str(), s["cells"].as_u64(), s["points_fraction"].as_f64()),
        (Some("pixel"), Some(0), Some(1.0))
    );
    let points = image::open(dir.path().join("step-01-points.png")).unwrap().to_rgb8();
    assert!(points.pixels().all(|p| p.0 == [255, 255, 255]), "every pixel is a point");
}

#[test]
fn bad_width_steps_are_reported_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    for (steps, message) in [
        ("cell=12", "--steps: step 1 (`cell=12`): cell: expected a power of two of pixels like 16, found `12`"),
        ("depth=2; min-cell=1/16", "step 2 (`min-cell=1/16`): min-cell: expected a power of two of pixels, or 1/2"),
        ("tolerance=-0.1", "tolerance: expected a number >= 0, found `-0.1`"),
        ("inclusion=maybe", "inclusion: expected all, eye or off, found `maybe`"),
        ("region=1,2,3", "region: expected all or x0,y0,x1,y1 in pixels"),
        ("region=10,20,5,30 depth=2", "found `10,20,5,30`"),
        (
            "cels=16",
            "found `cels` (or a width parameter: cell, min-cell, tolerance, inclusion, reconstruct, region, budget, time)",
        ),
        ("auto,budget=many", "budget: expected a number of rays like 200000 or 200k, or none, found `many`"),
    ] {
        let o = crescendo(&["render", &spd("tetra"), "--steps", steps, "--out-dir", out.to_str().unwrap()]);
        assert!(!o.status.success(), "{steps}");
        assert!(stderr(&o).contains(message), "{steps}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{steps}");
        assert!(!out.exists(), "{steps}");
    }
    let o = crescendo(&["render", &spd("tetra"), "--points", "-o", dir.path().join("x.png").to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--steps"), "{}", stderr(&o));
}

#[test]
fn surfaces_draws_each_surface_in_a_colour_of_its_own_and_the_background_black() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("surfaces.png");
    for scene in ["tetra", "balls"] {
        let o = crescendo(&["surfaces", &spd(scene), "--size", "64x48", "-o", out.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        let img = image::open(&out).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (64, 48));
        // The background is where the render's eye rays hit nothing.
        let render =
            crescendo(&["render", &spd(scene), "--size", "64x48", "-o", dir.path().join("r.png").to_str().unwrap()]);
        let err = stderr(&render);
        let hit: usize = err.split("(hit ").nth(1).and_then(|s| s.split(')').next()).unwrap().parse().unwrap();
        let black = img.pixels().filter(|p| p.0 == [0, 0, 0]).count();
        assert_eq!(black, 64 * 48 - hit, "{scene}");
        // As many colours as the surfaces it says it saw.
        let colours: std::collections::HashSet<[u8; 3]> = img.pixels().map(|p| p.0).collect();
        let said = format!(": 64x48, {} surfaces seen", colours.len());
        assert!(stderr(&o).contains(&said), "{scene}: {} / {said}", stderr(&o));
    }
    // Balls' spheres are surfaces of their own: many colours.
    let colours: std::collections::HashSet<[u8; 3]> =
        image::open(&out).unwrap().to_rgb8().pixels().map(|p| p.0).collect();
    assert!(colours.len() > 20, "{}", colours.len());
    let o = crescendo(&["surfaces", "no-such.nff", "-o", out.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("no-such.nff"), "{}", stderr(&o));
    // With --bounce, shadows and reflections part a surface's pixels further: the
    // same background, more colours, and each finer labelling parts the coarser
    // one's pixels (no colour of it on two of the coarser's).
    let labels = |flag: &str| {
        let path = dir.path().join(format!("{flag}.png"));
        let o = crescendo(&["surfaces", &spd("balls"), "--size", "64x48", flag, "-o", path.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        image::open(&path).unwrap().to_rgb8()
    };
    let parts = |fine: &image::RgbImage, coarse: &image::RgbImage| {
        let mut of = std::collections::HashMap::new();
        for (f, c) in fine.pixels().zip(coarse.pixels()) {
            assert_eq!(f.0 == [0, 0, 0], c.0 == [0, 0, 0]);
            assert_eq!(*of.entry(f.0).or_insert(c.0), c.0, "a finer label on two coarser ones");
        }
        of.len()
    };
    let eye = image::open(&out).unwrap().to_rgb8();
    let (all, shadows, mirrors) = (labels("--bounce"), labels("--bounce=shadows"), labels("--bounce=mirrors"));
    for part in [&shadows, &mirrors] {
        assert!(parts(part, &eye) > colours.len());
        parts(&all, part);
    }
    assert!(parts(&all, &eye) > parts(&shadows, &eye).max(parts(&mirrors, &eye)));
    let jpeg = dir.path().join("surfaces.jpg");
    let o = crescendo(&["surfaces", &spd("tetra"), "-o", jpeg.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("expected an output ending in .png"), "{}", stderr(&o));
    assert!(!jpeg.exists());
}
