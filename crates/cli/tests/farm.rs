//! The farm: a frame planned into tiles, each rendered by its own process,
//! merged back; byte-identical to the one-machine image where the method allows,
//! partial merges, requeued tasks, damaged tiles and stale plans.
mod common;

use common::{BIN, crescendo, spd, stderr};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

const SIZE: &str = "160x120";

fn ok(o: Output) -> Output {
    assert!(o.status.success(), "failed: {}", stderr(&o));
    o
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// A plan of interleaved rows, as tasks without `--steps` take.
fn plan(scenes: &[&str], dir: &Path, tiles: &str) {
    let mut args = vec!["plan"];
    args.extend(scenes);
    args.extend(["--tiles", tiles, "--size", SIZE, "--out-dir", p(dir)]);
    ok(crescendo(&args));
}

/// A plan of rectangles, as sessions' tasks need.
fn plan_rects(scenes: &[&str], dir: &Path, tiles: &str, align: &str) {
    let mut args = vec!["plan", "--rects"];
    args.extend(scenes);
    args.extend(["--tiles", tiles, "--size", SIZE, "--align", align, "--out-dir", p(dir)]);
    ok(crescendo(&args));
}

fn render_tile(dir: &Path, tile: usize, extra: &[&str]) -> Output {
    let t = tile.to_string();
    crescendo(&[&["render", "--plan", p(dir), "--tile", &t][..], extra].concat())
}

fn tasks(dir: &Path) -> usize {
    let plan: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("plan.json")).unwrap()).unwrap();
    plan["frames"].as_array().unwrap().len() * plan["tiles"].as_array().unwrap().len()
}

/// The plan's rectangles, `[x, y, width, height]` each.
fn tiles(dir: &Path) -> Vec<[u32; 4]> {
    let plan: serde_json::Value = serde_json::from_slice(&read(&dir.join("plan.json"))).unwrap();
    let n = |v: &serde_json::Value| v.as_u64().unwrap() as u32;
    let tiles = plan["tiles"].as_array().unwrap().iter().map(|t| &t["rect"]);
    tiles.map(|t| [n(&t["origin"][0]), n(&t["origin"][1]), n(&t["size"][0]), n(&t["size"][1])]).collect()
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn a_conventional_frame_merged_from_tiles_is_the_one_machine_image() {
    let dir = tempfile::tempdir().unwrap();
    let farm = dir.path().join("plan");
    plan(&[&spd("balls")], &farm, "5");
    assert_eq!(tasks(&farm), 5);
    for i in 0..5 {
        ok(render_tile(&farm, i, &["--threads", "2"]));
    }
    for (out, extra) in [("merged.png", &[][..]), ("merged.exr", &["--exr", "float"][..])] {
        let merged = dir.path().join(out);
        let o = ok(crescendo(&[&["merge", p(&farm), "-o", p(&merged)][..], extra].concat()));
        assert!(stderr(&o).contains("5 of 5 tiles done"), "{}", stderr(&o));
        let one = dir.path().join(format!("one-{out}"));
        ok(crescendo(&[&["render", &spd("balls"), "--size", SIZE, "-o", p(&one)][..], extra].concat()));
        assert!(read(&merged) == read(&one), "{out}: the merged frame differs from the one-machine render");
    }
}

#[test]
fn sessions_at_full_settings_merge_into_the_conventional_image() {
    let dir = tempfile::tempdir().unwrap();
    let farm = dir.path().join("plan");
    plan_rects(&[&spd("rings")], &farm, "3", "32");
    let steps = "cell=32 depth=2; auto,budget=20k; min-cell=1 tolerance=0 depth=5";
    for i in 0..3 {
        let o = ok(render_tile(&farm, i, &["--steps", steps]));
        assert!(String::from_utf8_lossy(&o.stdout).lines().count() >= 4, "a table row a step");
    }
    let merged = dir.path().join("merged.png");
    ok(crescendo(&["merge", p(&farm), "-o", p(&merged)]));
    let one = dir.path().join("one.png");
    ok(crescendo(&["render", &spd("rings"), "--size", SIZE, "-o", p(&one)]));
    assert!(read(&merged) == read(&one));
    // Each task wrote its session's stats beside its tile.
    let stats: serde_json::Value = serde_json::from_slice(&read(&farm.join("tiles/0002.json"))).unwrap();
    assert_eq!(stats["steps"].as_array().unwrap().len(), 3);
}

#[test]
fn a_partial_merge_shows_the_tiles_that_landed_and_a_checkerboard_for_the_others() {
    let dir = tempfile::tempdir().unwrap();
    let farm = dir.path().join("plan");
    plan_rects(&[&spd("balls")], &farm, "4", "16");
    ok(render_tile(&farm, 0, &[]));
    ok(render_tile(&farm, 1, &["--steps", "depth=1; depth=3"]));
    // Cells larger than the plan's alignment would not line up across tiles.
    let o = render_tile(&farm, 2, &["--steps", "cell=32 depth=2"]);
    assert!(stderr(&o).contains("--align 32"), "{}", stderr(&o));
    let merged = dir.path().join("partial.png");
    let o = ok(crescendo(&["merge", p(&farm), "-o", p(&merged)]));
    assert!(stderr(&o).contains("2 of 4 tiles done, 0 refining, 2 missing"), "{}", stderr(&o));
    let image = image::open(&merged).unwrap().to_rgb8();
    // A missing tile shows the checkerboard: two greys only.
    let [x0, y0, w, h] = tiles(&farm)[3];
    let mut greys = std::collections::BTreeSet::new();
    for y in y0..y0 + h {
        for x in x0..x0 + w {
            let [r, g, b] = image.get_pixel(x, y).0;
            assert!(r == g && g == b);
            greys.insert(r);
        }
    }
    assert_eq!(greys.len(), 2, "{greys:?}");
}

#[test]
fn interleaved_rows_land_in_their_rows_and_a_missing_tiles_rows_show_the_checkerboard() {
    let dir = tempfile::tempdir().unwrap();
    let farm = dir.path().join("plan");
    plan(&[&spd("balls")], &farm, "3");
    ok(render_tile(&farm, 0, &[]));
    ok(render_tile(&farm, 2, &[]));
    let merged = dir.path().join("partial.png");
    let o = ok(crescendo(&["merge", p(&farm), "-o", p(&merged)]));
    assert!(stderr(&o).contains("2 of 3 tiles done, 0 refining, 1 missing"), "{}", stderr(&o));
    let one = dir.path().join("one.png");
    ok(crescendo(&["render", &spd("balls"), "--size", SIZE, "-o", p(&one)]));
    let (image, one) = (image::open(&merged).unwrap().to_rgb8(), image::open(&one).unwrap().to_rgb8());
    let mut greys = std::collections::BTreeSet::new();
    for (x, y, px) in image.enumerate_pixels() {
        if y % 3 == 1 {
            let [r, g, b] = px.0;
            assert!(r == g && g == b);
            greys.insert(r);
        } else {
            assert_eq!(px, one.get_pixel(x, y), "({x}, {y})");
        }
    }
    assert_eq!(greys.len(), 2, "{greys:?}");
}

#[test]
fn a_task_run_again_resumes_and_one_killed_midway_ends_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let farm = dir.path().join("plan");
    plan_rects(&[&spd("balls")], &farm, "2", "16");
    let steps = "depth=1; depth=3; cell=8 tolerance=0.05 depth=5; min-cell=1/4 tolerance=0";
    let extra = ["--steps", steps, "--checkpoint-every", "0.02"];
    ok(render_tile(&farm, 0, &extra));
    let first = read(&farm.join("tiles/0000.exr"));
    // Run twice, as a requeued task is: it finds its tile finished, and only its tile is left.
    let o = ok(render_tile(&farm, 0, &extra));
    assert!(stderr(&o).contains("task 0: done already"), "{}", stderr(&o));
    assert!(read(&farm.join("tiles/0000.exr")) == first);
    assert!(!farm.join("tiles/0000.ckpt").exists(), "a finished task keeps no checkpoint");
    // Killed midway and run again: the same tile as a run never stopped.
    let t = "1".to_string();
    let args = [&["render", "--plan", p(&farm), "--tile", &t][..], &extra].concat();
    let checkpoint = farm.join("tiles/0001.ckpt");
    let midway = kill_after_a_checkpoint(&args, &checkpoint);
    let o = ok(render_tile(&farm, 1, &extra));
    assert_eq!(stderr(&o).contains("resuming"), midway, "{}", stderr(&o));
    let resumed = read(&farm.join("tiles/0001.exr"));
    std::fs::remove_file(farm.join("tiles/0001.exr")).unwrap();
    ok(render_tile(&farm, 1, &extra));
    assert!(read(&farm.join("tiles/0001.exr")) == resumed, "the resumed tile differs from one never stopped");
    // Taken up with --resume, the task counts as run by its own command line.
    std::fs::remove_file(farm.join("tiles/0001.exr")).unwrap();
    if kill_after_a_checkpoint(&args, &checkpoint) {
        ok(crescendo(&["render", "--resume", p(&checkpoint)]));
        let o = ok(render_tile(&farm, 1, &extra));
        assert!(stderr(&o).contains("task 1: done already"), "{}", stderr(&o));
        assert!(read(&farm.join("tiles/0001.exr")) == resumed);
    }
    // Another command line does not take up the checkpoint a run of this one left.
    std::fs::remove_file(farm.join("tiles/0001.exr")).unwrap();
    if kill_after_a_checkpoint(&args, &checkpoint) {
        let o = ok(render_tile(&farm, 1, &["--steps", "depth=2"]));
        assert!(stderr(&o).contains("left by another command line"), "{}", stderr(&o));
    }
}

/// Runs the binary and kills it (SIGKILL) once it has saved a checkpoint;
/// whether it had one by then, and had not finished (a finished task removes its own).
fn kill_after_a_checkpoint(args: &[&str], checkpoint: &Path) -> bool {
    let mut child = Command::new(BIN).args(args).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    while !checkpoint.exists() && child.try_wait().unwrap().is_none() {
        std::thread::sleep(Duration::from_millis(1));
    }
    let _ = child.kill();
    child.wait().unwrap();
    checkpoint.exists()
}

#[test]
fn damaged_tiles_stale_plans_and_changed_scenes_are_refused_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let farm = dir.path().join("plan");
    let scene = dir.path().join("balls.nff");
    std::fs::write(&scene, flate(&spd("balls"))).unwrap();
    plan(&[p(&scene)], &farm, "2");
    ok(render_tile(&farm, 0, &[]));
    ok(render_tile(&farm, 1, &[]));
    // A byte flipped in the middle of a tile.
    let tile = farm.join("tiles/0001.exr");
    let mut bytes = read(&tile);
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x5a;
    std::fs::write(&tile, &bytes).unwrap();
    let o = crescendo(&["merge", p(&farm), "-o", p(&dir.path().join("m.png"))]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("0001.exr") && stderr(&o).contains("render task 1 again"), "{}", stderr(&o));
    assert!(!dir.path().join("m.png").exists(), "nothing written from a damaged tile");
    // No such task.
    let o = render_tile(&farm, 2, &[]);
    assert!(stderr(&o).contains("--tile 2: the plan in") && stderr(&o).contains("tasks 0 to 1"), "{}", stderr(&o));
    // A session cannot take interleaved rows.
    let o = render_tile(&farm, 0, &["--steps", "depth=2"]);
    assert!(!o.status.success() && stderr(&o).contains("make the plan with --rects"), "{}", stderr(&o));
    // A plan made again with other tiles: the old tiles are another plan's.
    plan(&[p(&scene)], &farm, "3");
    let o = crescendo(&["merge", p(&farm), "-o", p(&dir.path().join("m.png"))]);
    assert!(stderr(&o).contains("not this plan"), "{}", stderr(&o));
    // The scene edited since the plan.
    let text = std::fs::read_to_string(&scene).unwrap() + "\nl 10 10 10\n";
    std::fs::write(&scene, text).unwrap();
    let o = render_tile(&farm, 0, &[]);
    assert!(!o.status.success() && stderr(&o).contains("make the plan again"), "{}", stderr(&o));
}

#[test]
fn an_animation_is_a_task_a_frames_tile_and_merges_a_file_a_frame() {
    let dir = tempfile::tempdir().unwrap();
    let farm = dir.path().join("plan");
    plan(&[&spd("balls"), &spd("tetra")], &farm, "2");
    assert_eq!(tasks(&farm), 4);
    for i in 0..4 {
        ok(render_tile(&farm, i, &[]));
    }
    let o = crescendo(&["merge", p(&farm), "-o", p(&dir.path().join("f.png"))]);
    assert!(stderr(&o).contains("run of `#`"), "{}", stderr(&o));
    ok(crescendo(&["merge", p(&farm), "-o", p(&dir.path().join("f-##.png"))]));
    for (k, name) in ["balls", "tetra"].iter().enumerate() {
        let one = dir.path().join(format!("{name}.png"));
        ok(crescendo(&["render", &spd(name), "--size", SIZE, "-o", p(&one)]));
        assert!(read(&dir.path().join(format!("f-{k:02}.png"))) == read(&one), "frame {k}");
    }
}

/// A gzipped scene's text.
fn flate(path: &str) -> String {
    use std::io::Read;
    let mut text = String::new();
    flate2::read::GzDecoder::new(std::fs::File::open(path).unwrap()).read_to_string(&mut text).unwrap();
    text
}

#[test]
fn adaptive_sessions_merged_differ_only_in_cells_at_tile_borders() {
    let dir = tempfile::tempdir().unwrap();
    let farm = dir.path().join("plan");
    let size = "320x240";
    let args =
        ["plan", "--rects", &spd("balls"), "--tiles", "6", "--size", size, "--align", "16", "--out-dir", p(&farm)];
    ok(crescendo(&args));
    let steps = "cell=16 depth=5";
    for i in 0..6 {
        ok(render_tile(&farm, i, &["--steps", steps]));
    }
    let merged = dir.path().join("merged.png");
    ok(crescendo(&["merge", p(&farm), "-o", p(&merged)]));
    let one = dir.path().join("one");
    ok(crescendo(&["render", &spd("balls"), "--size", size, "--steps", steps, "--out-dir", p(&one)]));
    let (a, b) = (image::open(&merged).unwrap().to_rgb8(), image::open(one.join("step-01.png")).unwrap().to_rgb8());
    let tiles = tiles(&farm);
    // Within a root cell (16 pixels) of an edge its tile shares with another.
    let at_a_border = |x: u32, y: u32| {
        let [x0, y0, w, h] =
            *tiles.iter().find(|[x0, y0, w, h]| (*x0..x0 + w).contains(&x) && (*y0..y0 + h).contains(&y)).unwrap();
        (x0 > 0 && x < x0 + 16)
            || (y0 > 0 && y < y0 + 16)
            || (x0 + w < 320 && x + 16 >= x0 + w)
            || (y0 + h < 240 && y + 16 >= y0 + h)
    };
    let differing: Vec<(u32, u32)> =
        a.enumerate_pixels().filter(|(x, y, px)| b.get_pixel(*x, *y) != *px).map(|(x, y, _)| (x, y)).collect();
    let inside: Vec<_> = differing.iter().filter(|(x, y)| !at_a_border(*x, *y)).collect();
    assert!(
        inside.is_empty(),
        "{} of {} differing pixels lie away from tile borders: {inside:?}",
        inside.len(),
        differing.len()
    );
    assert!(differing.len() < 320 * 240 / 100, "{} pixels differ", differing.len());
}

#[test]
fn a_watching_merge_follows_the_tiles_as_they_land_and_ends_when_all_are_done() {
    let dir = tempfile::tempdir().unwrap();
    let farm = dir.path().join("plan");
    plan(&[&spd("balls")], &farm, "3");
    let merged = dir.path().join("merged.png");
    let watch = Command::new(BIN)
        .args(["merge", p(&farm), "-o", p(&merged), "--watch"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    for i in 0..3 {
        // Each landing seen before the next (the merge waits for writes to settle).
        std::thread::sleep(Duration::from_millis(400));
        ok(render_tile(&farm, i, &[]));
    }
    let o = watch.wait_with_output().unwrap();
    let log = stderr(&o);
    assert!(o.status.success(), "{log}");
    assert!(log.contains("0 of 3 tiles done") && log.contains("3 of 3 tiles done"), "{log}");
    let one = dir.path().join("one.png");
    ok(crescendo(&["render", &spd("balls"), "--size", SIZE, "-o", p(&one)]));
    assert!(read(&merged) == read(&one), "the last merge is the whole frame");
}

#[test]
fn without_tiles_a_plan_cuts_a_multiple_of_the_slots() {
    let dir = tempfile::tempdir().unwrap();
    let farm = dir.path().join("plan");
    for (slots, args) in [(2, &[][..]), (3, &["--slots", "3"][..])] {
        let o = crescendo(&[&["plan", &spd("balls"), "--size", "2048x2048", "--out-dir", p(&farm)][..], args].concat());
        assert!(o.status.success(), "{}", stderr(&o));
        let err = stderr(&o);
        let said: usize = err.split("tiles: ").nth(1).and_then(|t| t.split(',').next()).unwrap().parse().unwrap();
        assert_eq!(tasks(&farm), said);
        // Some seconds of work at 2048 x 2048: a tile or a few a slot.
        assert!(said.is_multiple_of(slots) && (slots..=16 * slots).contains(&said), "{err}");
    }
    // A small frame is not worth cutting.
    let small = dir.path().join("small");
    let o = crescendo(&["plan", &spd("balls"), "--size", "64x64", "--out-dir", p(&small)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(tasks(&small), 1);
}

#[test]
fn a_conventional_task_killed_midway_resumes_its_journal_and_merges_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let farm = dir.path().join("plan");
    let frame = "640x480";
    ok(crescendo(&["plan", &spd("rings"), "--tiles", "2", "--size", frame, "--out-dir", p(&farm)]));
    let extra = ["--checkpoint-every", "0.01", "--threads", "1"];
    let args = [&["render", "--plan", p(&farm), "--tile", "0"][..], &extra[..]].concat();
    let journal = farm.join("tiles/0000.ckpt");
    // Killed once it has journaled some rows (the header alone is some 200 bytes).
    let mut child = Command::new(BIN).args(&args).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let size = |f: &Path| std::fs::metadata(f).map_or(0, |m| m.len());
    while size(&journal) < 8192 && child.try_wait().unwrap().is_none() {
        std::thread::sleep(Duration::from_millis(1));
    }
    let _ = child.kill();
    assert!(!child.wait().unwrap().success(), "the tile rendered too fast to test");
    let said = String::from_utf8_lossy(&crescendo(&["checkpoint", p(&journal)]).stdout).into_owned();
    assert!(said.contains("a plain render's journal") && !said.contains("rows done: 0 "), "{said}");
    // Run again, it takes them up, and removes the journal once the tile is done.
    let o = ok(render_tile(&farm, 0, &extra));
    let err = stderr(&o);
    assert!(err.contains("resuming: ") && !err.contains("resuming: 0 "), "{err}");
    assert!(!journal.exists(), "a finished task removes its journal");
    ok(render_tile(&farm, 1, &extra));
    let merged = dir.path().join("merged.png");
    ok(crescendo(&["merge", p(&farm), "-o", p(&merged)]));
    let one = dir.path().join("one.png");
    ok(crescendo(&["render", &spd("rings"), "--size", frame, "-o", p(&one)]));
    assert!(read(&merged) == read(&one), "the merged frame differs from the one-machine render");
}
