//! What each fuzz target does with its input, shared by the targets
//! (`fuzz_targets/*.rs`) and by the test that replays the corpus and every crash
//! found (`crates/cli/tests/fuzz_corpus.rs`). Each reads its input as a user's
//! file or message would be read; an error is the right answer, a panic is a bug.
#![allow(dead_code)] // each target and the replay test use only part of it

use std::path::Path;

/// What a target does with one input.
pub type Target = fn(&[u8]);

/// The targets, by name: the folder of each one's corpus.
pub const TARGETS: [(&str, Target); 7] = [
    ("nff", nff),
    ("native", native),
    ("obj", obj),
    ("steps", steps),
    ("checkpoint", checkpoint),
    ("viewer", viewer),
    ("plan", plan),
];

fn text(data: &[u8]) -> Option<&str> {
    std::str::from_utf8(data).ok()
}

pub fn nff(data: &[u8]) {
    if let Some(t) = text(data) {
        let _ = crescendo_scene::nff::parse(t, Path::new("fuzz.nff"));
    }
}

/// A native scene; its meshes and includes resolve against a folder that does
/// not exist, so only the text itself is read.
pub fn native(data: &[u8]) {
    if let Some(t) = text(data) {
        let _ = crescendo_scene::native::parse(t, Path::new("/nonexistent/fuzz.toml"));
    }
}

pub fn obj(data: &[u8]) {
    if let Some(t) = text(data) {
        let options = crescendo_scene::obj::MeshOptions { materials: false, ..Default::default() };
        let _ = crescendo_scene::obj::parse(t, Path::new("fuzz.obj"), &options);
    }
}

pub fn steps(data: &[u8]) {
    if let Some(t) = text(data) {
        let _ = crescendo_session::parse_steps(t);
    }
}

/// A checkpoint: the input as a whole file, and the input as the payload its
/// commit puts together, so that the decoder itself is reached past the hashes;
/// the same for a plain render's journal.
pub fn checkpoint(data: &[u8]) {
    let _ = crescendo_session::Checkpoint::<CheckpointCaller>::decode(data);
    let _ = crescendo_session::Checkpoint::<CheckpointCaller>::decode_payload(data);
    // A plain render's journal: the input whole, and as records behind a right header.
    use crescendo_session::journal;
    let _ = journal::decode(data);
    let header = journal::Header {
        version: crescendo_session::CHECKPOINT_VERSION.into(),
        scene: 0,
        args: vec!["crescendo".into()],
        dir: "/".into(),
        size: (2, 3),
    };
    let _ = journal::decode(&[journal::head(&header), data.to_vec()].concat());
}

/// The command line's part of a checkpoint, as `crescendo render` writes it
/// (`crates/cli/src/checkpoints.rs`: `Resume`, its rows `Row`s, a row's comparison
/// its RMSE, PSNR and FLIP).
pub type CheckpointCaller = (Vec<std::ffi::OsString>, std::path::PathBuf, Vec<CheckpointRow>, Option<u64>);

/// A finished step in a checkpoint: its report, image name, bytes per point,
/// comparison with the reference and write time.
pub type CheckpointRow = (crescendo_session::StepReport, String, usize, Option<(f64, f64, f64)>, Option<f64>);

/// A message from the viewer's page.
pub fn viewer(data: &[u8]) {
    if let Some(t) = text(data) {
        let _ = crescendo_viewer::parse_client(t);
    }
}

/// A farm's `plan.json`, and what a task and `merge` ask of one read: its
/// tasks' windows, its identity, where its scenes lie.
pub fn plan(data: &[u8]) {
    let Some(t) = text(data) else { return };
    let Ok(plan) = crescendo_farm::Plan::parse(t, Path::new("plan/plan.json")) else { return };
    let _ = plan.id();
    for index in 0..plan.tasks().min(64) {
        if let Some(task) = plan.task(index) {
            let _ = plan.scene_inside(task.frame);
            let _ = plan.scene_path(Path::new("plan"), task.frame);
        }
    }
}
