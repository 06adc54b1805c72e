//! `crescendo view` in a real browser: `tests/browser/viewer.mjs` drives Debian's
//! chromium, headless, through Playwright (`playwright-core` from npm). It needs
//! `node`, `npm` and `/usr/bin/chromium` (or `CHROMIUM`); `.ci/run` installs them.
use std::path::Path;
use std::process::Command;

#[test]
fn the_viewer_refines_steers_and_refuses_strangers_in_a_headless_browser() {
    browser_test("viewer.mjs", "viewer");
}

#[test]
fn the_viewer_shows_a_farms_frame_growing_as_its_tiles_land() {
    browser_test("farm.mjs", "farm");
}

/// Runs `tests/browser/SCRIPT` with the binary and an output folder of its own.
fn browser_test(script: &str, out: &str) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser");
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    assert!(
        Path::new(&chromium).exists(),
        "{chromium}: no chromium; install Debian's (apt-get install chromium) or set CHROMIUM"
    );
    if !dir.join("node_modules/playwright-core").exists() {
        let npm = Command::new("npm").args(["ci", "--no-audit", "--no-fund"]).current_dir(&dir).status();
        assert!(
            npm.is_ok_and(|s| s.success()),
            "npm ci in {} failed: the test needs node and npm (apt-get install nodejs npm)",
            dir.display()
        );
    }
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join(out);
    let status = Command::new("node")
        .arg(script)
        .arg(env!("CARGO_BIN_EXE_crescendo"))
        .arg(&out)
        .current_dir(&dir)
        .env("CHROMIUM", &chromium)
        .status()
        .expect("node runs (apt-get install nodejs)");
    assert!(
        status.success(),
        "the browser test failed (its checks are printed above); screenshot in {}",
        out.display()
    );
}
