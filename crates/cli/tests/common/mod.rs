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
