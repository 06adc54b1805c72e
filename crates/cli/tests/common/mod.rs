//! What the binary's test files share: running it, naming the repository's SPD
//! scenes, reading what it wrote.
#![allow(dead_code)] // each test file uses its own part

use std::path::Path;
use std::process::{Command, Output};

/// The binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_crescendo");

/// Runs the binary to its end.
pub fn crescendo(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("binary runs")
}

/// The path of the repository's SPD scene `name` (`scenes/spd/NAME.nff.gz`).
pub fn spd(name: &str) -> String {
    crescendo_testkit::scene_path(&format!("spd/{name}.nff.gz")).display().to_string()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The `stats.json` a `render --steps` run wrote into `dir`.
pub fn read_stats(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("stats.json")).unwrap()).unwrap()
}

/// Whether a test's system parts are here (`missing` lists those that are not).
/// Without one the test is skipped: it says so, by name, with the line that
/// installs what is missing, and passes, so that `cargo test` passes on any
/// machine and says what it did not run. Under `CI=true` (`.ci/run` sets it) a
/// missing part fails the test instead: CI runs everything.
pub fn has_parts(test: &str, missing: &[String], install: &str) -> bool {
    if missing.is_empty() {
        return true;
    }
    let message = format!("skipped: {test} (install: {install}); missing {}", missing.join(", "));
    assert!(std::env::var("CI").as_deref() != Ok("true"), "CI=true, so nothing may be skipped: {message}");
    // Straight to stderr: the test harness shows a passing test's `eprintln!` to no one.
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "{message}");
    false
}

/// Whether `program` is on the PATH.
pub fn on_path(program: &str) -> bool {
    Command::new("sh").args(["-c", &format!("command -v {program}")]).output().is_ok_and(|o| o.status.success())
}
