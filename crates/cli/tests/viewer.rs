//! `crescendo view` in a real browser: `tests/browser/viewer.mjs` drives Debian's
//! chromium, headless, through Playwright (`playwright-core` from npm). It needs
//! `node`, `/usr/bin/chromium` (or `CHROMIUM`) and `npm ci` run in
//! `tests/browser`; `.ci/run` sees to all three. Without them it is skipped.
mod common;

use common::{has_parts, on_path};
use std::path::Path;
use std::process::Command;

#[test]
fn the_viewer_refines_steers_and_refuses_strangers_in_a_headless_browser() {
    browser_test("the_viewer_refines_steers_and_refuses_strangers_in_a_headless_browser", "viewer.mjs", "viewer");
}

#[test]
fn the_viewer_shows_a_farms_frame_growing_as_its_tiles_land() {
    browser_test("the_viewer_shows_a_farms_frame_growing_as_its_tiles_land", "farm.mjs", "farm");
}

/// Runs `tests/browser/SCRIPT` with the binary and an output folder of its own.
fn browser_test(test: &str, script: &str, out: &str) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser");
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    let mut missing = Vec::new();
    if !Path::new(&chromium).exists() {
        missing.push(chromium.clone());
    }
    if !on_path("node") {
        missing.push("node".into());
    }
    if !dir.join("node_modules/playwright-core").exists() {
        missing.push(format!("{}/node_modules/playwright-core", dir.display()));
    }
    let install = format!("apt-get install chromium nodejs npm && (cd {} && npm ci)", dir.display());
    if !has_parts(test, &missing, &install) {
        return;
    }
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join(out);
    let status = Command::new("node")
        .arg(script)
        .arg(env!("CARGO_BIN_EXE_crescendo"))
        .arg(&out)
        .current_dir(&dir)
        .env("CHROMIUM", &chromium)
        .status()
        .expect("node runs");
    assert!(
        status.success(),
        "the browser test failed (its checks are printed above); screenshot in {}",
        out.display()
    );
}
