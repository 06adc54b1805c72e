//! Nothing lost: renders with `--checkpoint`, stopped by SIGKILL, SIGINT or a
//! full disk, and taken up again with `--resume`, end with the bytes of a render
//! never stopped; every checkpoint left behind is whole.
mod common;

use common::{BIN, crescendo, read_stats, spd, stderr};
use crescendo_testkit::Rng;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn spawn(args: &[&str]) -> Child {
    Command::new(BIN).args(args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().expect("binary runs")
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A session long enough to be stopped in every kind of step: depth, cells, `auto`.
const STEPS: &str =
    "depth=1; depth=3; cell=8 tolerance=0.1 depth=2; auto,budget=60k tolerance=0.02; min-cell=1/2 depth=4";
const SIZE: &str = "200x150";

fn session_args<'a>(out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    [&["render", "--size", SIZE, "--steps", STEPS, "--out-dir", path(out)][..], extra].concat()
}

/// Runs the session of `scene` into `whole` in `dir`, never stopped: what a run
/// stopped and resumed into `parts` must equal. Returns both folders.
fn run_whole_session(dir: &Path, scene: &str) -> (PathBuf, PathBuf) {
    let (whole, parts) = (dir.join("whole"), dir.join("parts"));
    let o = crescendo(&[&session_args(&whole, &[])[..], &[scene]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    (whole, parts)
}

/// What two runs of the same session must share: every step's image bytes and,
/// in `stats.json`, every number but the times.
fn assert_same_session(a: &Path, b: &Path) {
    for k in 1..=5 {
        let name = format!("step-{k:02}.png");
        let (x, y) = (std::fs::read(a.join(&name)).unwrap(), std::fs::read(b.join(&name)).unwrap());
        assert!(x == y, "{name} differs");
    }
    let rows = |dir: &Path| -> Vec<Value> {
        let mut rows = read_stats(dir)["steps"].as_array().unwrap().clone();
        for r in &mut rows {
            let r = r.as_object_mut().unwrap();
            r.remove("elapsed_ms");
            r.remove("write_ms");
        }
        rows
    };
    assert_eq!(rows(a), rows(b));
}

/// `crescendo checkpoint FILE` reads it whole.
fn assert_readable(checkpoint: &Path) {
    let o = crescendo(&["checkpoint", path(checkpoint)]);
    assert!(o.status.success(), "checkpoint unreadable: {}", stderr(&o));
}

fn modified(file: &Path) -> Option<std::time::SystemTime> {
    std::fs::metadata(file).and_then(|m| m.modified()).ok()
}

/// Waits until `file` is written anew (or the render ends: then `false`).
fn wait_for_new(file: &Path, child: &mut Child) -> bool {
    let (before, start) = (modified(file), Instant::now());
    while modified(file) == before {
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "no new checkpoint after a minute");
        std::thread::sleep(Duration::from_millis(2));
    }
    true
}

/// Starts a render and waits until it says it is taking checkpoints (it then
/// catches SIGINT and SIGTERM); the rest of its stderr comes from the receiver.
fn spawn_checkpointing(args: &[&str]) -> (Child, std::sync::mpsc::Receiver<String>) {
    use std::io::BufRead;
    let mut child = spawn(args);
    let lines = std::io::BufReader::new(child.stderr.take().unwrap()).lines();
    let (send, receive) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in lines.map_while(Result::ok) {
            let _ = send.send(line);
        }
    });
    loop {
        match receive.recv_timeout(Duration::from_secs(60)) {
            Ok(line) if line.starts_with("checkpoints: every") => return (child, receive),
            Ok(_) => {}
            Err(_) => {
                let _ = child.kill();
                let _ = child.wait();
                panic!("the render never said it takes checkpoints");
            }
        }
    }
}

#[test]
fn killed_at_random_moments_and_resumed_it_ends_as_if_never_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let scene = spd("gears");
    let (whole, parts) = run_whole_session(dir.path(), &scene);

    let checkpoint = dir.path().join("gears.ckpt");
    let every = ["--checkpoint", path(&checkpoint), "--checkpoint-every", "0.02"];
    let first = [&session_args(&parts, &every)[..], &[scene.as_str()]].concat();
    let resume = ["render", "--resume", path(&checkpoint)];
    let mut rng = Rng::new(5);
    let mut kills = 0;
    let mut child = spawn(&first);
    let mut completed = false;
    // Each run is killed some time after it wrote a checkpoint of its own, so
    // that every run gets further than the one before.
    while kills < 4 && wait_for_new(&checkpoint, &mut child) {
        std::thread::sleep(Duration::from_millis(rng.below(40) as u64));
        child.kill().unwrap(); // SIGKILL
        if child.wait().unwrap().success() {
            // It completed first (and removed its checkpoint).
            completed = true;
            break;
        }
        kills += 1;
        assert_readable(&checkpoint);
        child = spawn(&resume);
    }
    if !completed {
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
    assert!(kills >= 3, "killed only {kills} times: the session ran too fast to test");
    assert_same_session(&whole, &parts);
    // The completed render removed its checkpoint, and what a killed write left beside it.
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(!checkpoint.exists(), "{left:?}");
    assert!(left.iter().all(|n| !n.to_string_lossy().ends_with(".tmp")), "{left:?}");
}

#[test]
fn a_kept_checkpoint_is_the_whole_session_and_resumed_writes_the_outputs_again() {
    let dir = tempfile::tempdir().unwrap();
    let scene = spd("gears");
    let (whole, parts) = run_whole_session(dir.path(), &scene);
    let checkpoint = dir.path().join("gears.ckpt");
    let keep = ["--checkpoint", path(&checkpoint), "--checkpoint-every", "0.02", "--keep-checkpoint"];
    let resume = ["render", "--resume", path(&checkpoint)];
    // Killed once part-way, then resumed to the end: the last checkpoint stays.
    let mut child = spawn(&[&session_args(&parts, &keep)[..], &[scene.as_str()]].concat());
    assert!(wait_for_new(&checkpoint, &mut child), "no checkpoint before the end");
    child.kill().unwrap();
    child.wait().unwrap();
    let o = crescendo(&resume);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_session(&whole, &parts);
    let said = String::from_utf8_lossy(&crescendo(&["checkpoint", path(&checkpoint)]).stdout).into_owned();
    assert!(said.lines().any(|l| l == "steps done: 5"), "{said}");
    // Resuming a finished session writes its outputs again, tracing nothing.
    std::fs::remove_file(parts.join("stats.json")).unwrap();
    let o = crescendo(&resume);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_session(&whole, &parts);
    assert_readable(&checkpoint);
}

#[test]
fn ctrl_c_saves_a_checkpoint_and_the_resumed_render_is_the_uninterrupted_one() {
    let dir = tempfile::tempdir().unwrap();
    let scene = spd("rings");
    let base = ["render", scene.as_str(), "--size", "640x480", "--exr", "float"];
    let (plain, resumed) = render_uninterrupted(dir.path(), &base);

    let checkpoint = dir.path().join("rings.ckpt");
    // Only the interruption writes a checkpoint before the end.
    let args = [&base[..], &["-o", path(&resumed), "--checkpoint", path(&checkpoint), "--checkpoint-every", "600"]];
    let (mut child, rest) = spawn_checkpointing(&args.concat());
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let status = child.wait().unwrap();
    let err: String = rest.iter().collect::<Vec<_>>().join("\n");
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(err.contains("resume with: crescendo render --resume"), "{err}");
    assert!(!resumed.exists(), "an interrupted render writes no image");
    let o = crescendo(&["checkpoint", path(&checkpoint)]);
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("a plain render's journal") && said.contains("image: 640x480, rows done: "), "{said}");

    let o = crescendo(&["render", "--resume", path(&checkpoint), "--threads", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_bytes(&plain, &resumed);
}

#[test]
fn ctrl_c_while_a_snapshot_writes_is_one_interruption_and_the_resumed_session_is_the_uninterrupted_one() {
    use std::os::unix::process::CommandExt;
    let dir = tempfile::tempdir().unwrap();
    let scene = spd("gears");
    let (whole, parts) = run_whole_session(dir.path(), &scene);
    let checkpoint = dir.path().join("gears.ckpt");
    let every = ["--checkpoint", path(&checkpoint), "--checkpoint-every", "0.01"];
    let args = [&session_args(&parts, &every)[..], &[scene.as_str()]].concat();
    // In a process group of its own, as a terminal's foreground job is: Ctrl-C
    // reaches the render and its snapshot's writer alike.
    let mut child =
        Command::new(BIN).args(&args).stdout(Stdio::null()).stderr(Stdio::piped()).process_group(0).spawn().unwrap();
    let pid = child.id();
    // A writer at work: a child of the render's that has not exited.
    let writing = || {
        let children = std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children")).unwrap_or_default();
        children.split_whitespace().any(|c| {
            let stat = std::fs::read_to_string(format!("/proc/{c}/stat")).unwrap_or_default();
            stat.rsplit_once(") ").is_some_and(|(_, rest)| !rest.starts_with('Z'))
        })
    };
    let start = Instant::now();
    while !writing() {
        assert!(start.elapsed() < Duration::from_secs(60), "no checkpoint writer seen in a minute");
        assert!(child.try_wait().unwrap().is_none(), "the session ended before a checkpoint writer was seen");
        std::thread::sleep(Duration::from_micros(100));
    }
    unsafe { libc::kill(-(pid as i32), libc::SIGINT) };
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("resume with: crescendo render --resume") && !err.contains("interrupted again"), "{err}");
    let o = crescendo(&["render", "--resume", path(&checkpoint)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_session(&whole, &parts);
}

/// Renders `base`, a plain render's flags, to `plain.exr` in `dir`: the image a
/// render stopped and resumed must equal. Returns its path, and the path for the
/// other (`resumed.exr`).
fn render_uninterrupted(dir: &Path, base: &[&str]) -> (PathBuf, PathBuf) {
    let (plain, resumed) = (dir.join("plain.exr"), dir.join("resumed.exr"));
    let o = crescendo(&[base, &["-o", path(&plain)]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    (plain, resumed)
}

fn assert_same_bytes(a: &Path, b: &Path) {
    assert!(std::fs::read(a).unwrap() == std::fs::read(b).unwrap(), "{} and {} differ", a.display(), b.display());
}

#[test]
fn a_plain_render_with_checkpoints_writes_the_bytes_of_one_without() {
    let dir = tempfile::tempdir().unwrap();
    let scene = spd("teapot");
    let (a, b, c) = (dir.path().join("a.png"), dir.path().join("b.png"), dir.path().join("teapot.ckpt"));
    let base = ["render", scene.as_str(), "--size", "96x72", "--depth", "3"];
    let o = crescendo(&[&base[..], &["-o", path(&a)]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let o = crescendo(&[&base[..], &["-o", path(&b), "--checkpoint", path(&c), "--checkpoint-every", "0.01"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_bytes(&a, &b);
    // Same rays; the checkpoints went with the render's end.
    let rays = |o: &Output| stderr(o).lines().find(|l| l.starts_with("rays:")).unwrap().to_string();
    assert_eq!(rays(&crescendo(&[&base[..], &["-o", path(&a)]].concat())), rays(&o));
    let names: Vec<PathBuf> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(names.len(), 2, "no checkpoint nor temporary files left: {names:?}");
    // Kept, it is the whole render's.
    let kept = ["-o", path(&b), "--checkpoint", path(&c), "--keep-checkpoint"];
    let o = crescendo(&[&base[..], &kept[..]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    assert_readable(&c);
    let said = String::from_utf8_lossy(&crescendo(&["checkpoint", path(&c)]).stdout).into_owned();
    assert!(said.contains("rows done: 72 of 72"), "{said}");
}

#[test]
fn a_plain_render_killed_at_random_moments_and_resumed_writes_the_uninterrupted_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let scene = spd("rings");
    let base = ["render", scene.as_str(), "--size", "480x360", "--exr", "float"];
    let (plain, resumed) = render_uninterrupted(dir.path(), &base);
    let checkpoint = dir.path().join("rings.ckpt");
    let every = ["-o", path(&resumed), "--checkpoint", path(&checkpoint), "--checkpoint-every", "0.02"];
    let resume = ["render", "--resume", path(&checkpoint)];
    let mut rng = Rng::new(9);
    let (mut kills, mut completed) = (0, false);
    let mut child = spawn(&[&base[..], &every[..]].concat());
    while kills < 4 && wait_for_new(&checkpoint, &mut child) {
        std::thread::sleep(Duration::from_millis(rng.below(30) as u64));
        child.kill().unwrap();
        if child.wait().unwrap().success() {
            completed = true;
            break;
        }
        kills += 1;
        let said = String::from_utf8_lossy(&crescendo(&["checkpoint", path(&checkpoint)]).stdout).into_owned();
        assert!(said.contains("rows done: "), "{said}");
        child = spawn(&resume);
    }
    if !completed {
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
    assert!(kills >= 2, "killed only {kills} times: the render ran too fast to test");
    assert_same_bytes(&plain, &resumed);
    assert!(!checkpoint.exists(), "a completed render removes its journal");
}

#[test]
fn checkpoints_of_another_scene_or_damaged_are_refused_and_resume_takes_no_other_flags() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene.nff");
    let text = "v\nfrom 0 0 5\nat 0 0 0\nup 0 1 0\nangle 45\nhither 1\nresolution 32 24\nl 2 2 2\nf 1 0 0 1 0 0 1 1\ns 0 0 0 1\n";
    std::fs::write(&scene, text).unwrap();
    // A session's checkpoint: a plain render's is a journal (its tests are the kills above).
    let (out, checkpoint) = (dir.path().join("out"), dir.path().join("c.ckpt"));
    let kept = ["--out-dir", path(&out), "--checkpoint", path(&checkpoint), "--keep-checkpoint"];
    let o = crescendo(&[&["render", path(&scene), "--steps", "depth=2; depth=3"][..], &kept[..]].concat());
    assert!(o.status.success(), "{}", stderr(&o));

    let o = crescendo(&["render", "--resume", path(&checkpoint), "--depth", "2"]);
    assert!(!o.status.success() && stderr(&o).contains("cannot be used with"), "{}", stderr(&o));

    std::fs::write(&scene, text.replace("s 0 0 0 1", "s 0 0 0 1.5")).unwrap();
    let o = crescendo(&["render", "--resume", path(&checkpoint)]);
    assert!(!o.status.success() && stderr(&o).contains("made from another scene"), "{}", stderr(&o));

    let mut bytes = std::fs::read(&checkpoint).unwrap();
    let n = bytes.len();
    bytes[n / 2] ^= 0x10;
    std::fs::write(&checkpoint, &bytes).unwrap();
    let o = crescendo(&["render", "--resume", path(&checkpoint)]);
    assert!(!o.status.success() && stderr(&o).contains("corrupted"), "{}", stderr(&o));
    std::fs::write(&checkpoint, &bytes[..n / 3]).unwrap();
    let o = crescendo(&["checkpoint", path(&checkpoint)]);
    assert!(!o.status.success() && stderr(&o).contains("truncated"), "{}", stderr(&o));
    let o = crescendo(&["render", "--resume", path(&scene)]);
    assert!(!o.status.success() && stderr(&o).contains("not a crescendo checkpoint"), "{}", stderr(&o));
}

/// A tmpfs of `kib` KiB at `dir`, unmounted when dropped; `None` where this
/// process may not mount (not root): the test then says it did not run, and
/// under CI (which runs as root) that is a failure.
struct SmallDisk(PathBuf);

impl SmallDisk {
    fn mount(dir: &Path, kib: u64) -> Option<SmallDisk> {
        std::fs::create_dir_all(dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={kib}k"), "tmpfs", path(dir)])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            assert!(std::env::var_os("CI").is_none(), "CI runs as root and must be able to mount a tmpfs");
            eprintln!("not run: cannot mount a tmpfs here (not root)");
        }
        ok.then(|| SmallDisk(dir.to_path_buf()))
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_keeps_the_previous_checkpoint_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let Some(disk) = SmallDisk::mount(&dir.path().join("disk"), 64 << 10) else { return };
    let checkpoint = disk.0.join("c.ckpt");
    let out = dir.path().join("out");
    let scene = spd("balls");
    // Kept at the end: the last checkpoint is a write the render waits for.
    let keep = ["--checkpoint", path(&checkpoint), "--checkpoint-every", "600", "--keep-checkpoint"];
    let args = [&session_args(&out, &keep)[..], &[scene.as_str()]].concat();
    // Interrupted first: a checkpoint of the first step under way, which fits.
    let (mut child, rest) = spawn_checkpointing(&args);
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{}", rest.iter().collect::<Vec<_>>().join("\n"));
    let saved = std::fs::read(&checkpoint).unwrap();
    // Then the disk fills up, and the resumed render cannot write the next one.
    let free = fs_free(&disk.0);
    std::fs::write(disk.0.join("filler"), vec![0u8; (free - 4096) as usize]).unwrap();
    let o = crescendo(&["render", "--resume", path(&checkpoint)]);
    let err = stderr(&o);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("cannot write the checkpoint") && err.contains("No space left on device"), "{err}");
    assert!(err.contains("the previous one, if any, is kept"), "{err}");
    assert!(std::fs::read(&checkpoint).unwrap() == saved, "the previous checkpoint is intact");
    let left: Vec<_> = std::fs::read_dir(&disk.0).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left.len(), 2, "no temporary file left: {left:?}");
    // Room again: it goes on from the checkpoint kept.
    std::fs::remove_file(disk.0.join("filler")).unwrap();
    let o = crescendo(&["render", "--resume", path(&checkpoint)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let whole = dir.path().join("whole");
    let o = crescendo(&[&session_args(&whole, &[])[..], &[scene.as_str()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_session(&whole, &out);
}

/// Bytes free on the file system holding `dir`.
fn fs_free(dir: &Path) -> u64 {
    let c = std::ffi::CString::new(path(dir)).unwrap();
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    assert_eq!(unsafe { libc::statvfs(c.as_ptr(), &mut s) }, 0);
    s.f_bavail as u64 * s.f_frsize as u64
}

#[test]
fn a_resumed_render_takes_its_reference_image_up_again_unless_it_changed() {
    let dir = tempfile::tempdir().unwrap();
    let scene = spd("gears");
    let (whole, parts) = (dir.path().join("whole"), dir.path().join("parts"));
    let reference = ["--reference", "full"];
    let o = crescendo(&[&session_args(&whole, &reference)[..], &[scene.as_str()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let checkpoint = dir.path().join("gears.ckpt");
    let interrupted = || {
        let _ = std::fs::remove_dir_all(&parts);
        let every = [&reference[..], &["--checkpoint", path(&checkpoint), "--checkpoint-every", "600"]].concat();
        let (mut child, _) = spawn_checkpointing(&[&session_args(&parts, &every)[..], &[scene.as_str()]].concat());
        unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
        assert_eq!(child.wait().unwrap().code(), Some(130));
        assert!(parts.join("reference.png").exists(), "the reference is written before the first step");
    };
    let resume = ["render", "--resume", path(&checkpoint)];

    interrupted();
    let o = crescendo(&resume);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("kept from before the interruption"), "{}", stderr(&o));
    assert!(!stderr(&o).contains("conventional render"), "{}", stderr(&o));
    assert_same_session(&whole, &parts);

    // A reference.png changed since is not taken: the reference is rendered again.
    interrupted();
    std::fs::copy(whole.join("step-01.png"), parts.join("reference.png")).unwrap();
    let o = crescendo(&resume);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("reference: conventional render"), "{}", stderr(&o));
    assert_same_session(&whole, &parts);
    assert_eq!(
        std::fs::read(whole.join("reference.png")).unwrap(),
        std::fs::read(parts.join("reference.png")).unwrap()
    );
}
