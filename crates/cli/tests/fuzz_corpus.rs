//! Every input the fuzz targets were seeded with, and every crash they found
//! (`fuzz/corpus/TARGET`, `fuzz/artifacts/TARGET`), through the same harness:
//! none may panic. Runs without cargo-fuzz; the fuzzing itself is `fuzz/README.md`.
#[path = "../../../fuzz/harness.rs"]
mod harness;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

#[test]
fn no_seed_and_no_crash_ever_found_panics() {
    let fuzz = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz");
    let mut replayed = 0;
    for (target, run) in harness::TARGETS {
        let mut seeds = 0;
        for folder in ["corpus", "artifacts"] {
            let Ok(entries) = std::fs::read_dir(fuzz.join(folder).join(target)) else { continue };
            for entry in entries {
                let path = entry.unwrap().path();
                let data = std::fs::read(&path).unwrap();
                if catch_unwind(AssertUnwindSafe(|| run(&data))).is_err() {
                    panic!("{target}: {} panics", path.display());
                }
                // The checkpoint seeds are real checkpoints: the harness reaches the session's decoder.
                if (target, folder) == ("checkpoint", "corpus") {
                    let ok = match data.starts_with(crescendo_session::journal::MAGIC) {
                        true => crescendo_session::journal::decode(&data).map(drop),
                        false => crescendo_session::Checkpoint::<harness::CheckpointCaller>::decode(&data)
                            .map(drop)
                            .map_err(|e| e.to_string()),
                    };
                    assert!(ok.is_ok(), "{}: {:?}; run fuzz/seed.sh", path.display(), ok.err());
                }
                seeds += (folder == "corpus") as usize;
                replayed += 1;
            }
        }
        assert!(seeds > 0, "{target} has no seed corpus: run fuzz/seed.sh");
    }
    assert!(replayed > 40, "only {replayed} inputs");
}
