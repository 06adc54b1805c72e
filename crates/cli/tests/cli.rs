//! The binary as a user runs it: exit codes, messages, files left behind.
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn crescendo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_crescendo")).args(args).output().expect("binary runs")
}

fn spd(name: &str) -> String {
    repo().join("scenes/spd").join(format!("{name}.nff.gz")).display().to_string()
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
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
    std::fs::write(&scene, "v\nfrom 0 0 5\nat 0 0 0\nup 0 1 0\nangle 45\nhither 1\nresolution 8 8\ns 0 0 0 nan\n").unwrap();
    let out = dir.path().join("out.png");
    let o = crescendo(&["render", scene.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains(&format!("{}:8:", scene.display())) && err.contains("expected"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists());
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
/// for 513 x 513 corner eye rays at depth 5.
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
        let o = crescendo(&["stats", &spd(name), "--json"]);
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
