//! `render --checkpoint` and `--resume`: when a render saves its session, what
//! the command line keeps beside it, and taking a render up again.
use crate::args::{Cli, Command, RenderArgs};
use clap::Parser;
use crescendo_film::{remove_stale_temporaries, write_atomically};
use crescendo_session::{Checkpoint, Flow, Session};
use serde::{Deserialize, Serialize};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The exit status of a render stopped by SIGINT or SIGTERM after its last checkpoint.
pub const INTERRUPTED: i32 = 130;

/// What the command line keeps in a checkpoint beside the session.
#[derive(Serialize, Deserialize)]
pub struct Resume {
    /// The render's command line, as given (program name first).
    pub args: Vec<OsString>,
    /// The directory it ran in: the relative paths among `args` are relative to it.
    pub dir: PathBuf,
    /// The `stats.json` rows of the steps finished, as JSON.
    pub rows: String,
    /// The XXH3 of `--reference full`'s 8-bit image, written beside the steps as
    /// `reference.png`: a resumed render that finds that file unchanged reads it
    /// instead of rendering it again.
    pub reference: Option<u64>,
}

/// A render taken up from a checkpoint: its flags, and the checkpoint.
pub struct Resumed {
    pub args: RenderArgs,
    pub checkpoint: Checkpoint<Resume>,
}

/// Reads a checkpoint and the flags of the render that wrote it, its relative
/// paths made relative to the directory it ran in.
pub fn read(path: &Path) -> Result<Resumed, String> {
    let checkpoint = open(path)?;
    let resume = &checkpoint.caller;
    let cli = Cli::try_parse_from(&resume.args)
        .map_err(|e| format!("{}: its command line no longer parses: {e}", path.display()))?;
    let Command::Render(mut args) = cli.command else {
        return Err(format!("{}: not written by `crescendo render`", path.display()));
    };
    let dir = &resume.dir;
    let anchor = |p: &mut PathBuf| {
        if p.is_relative() {
            *p = dir.join(&*p);
        }
    };
    if let Some(scene) = args.scene.scene.as_mut() {
        anchor(scene);
    }
    anchor(&mut args.output);
    anchor(&mut args.out_dir);
    if let Some(c) = args.checkpoint.as_mut() {
        anchor(c);
    }
    if let Some(p) = args.plan.as_mut() {
        anchor(p);
    }
    Ok(Resumed { args, checkpoint })
}

/// Reads and checks a checkpoint file.
pub fn open(path: &Path) -> Result<Checkpoint<Resume>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    Checkpoint::decode(&bytes).map_err(|e| format!("{}: {e}", path.display()))
}

/// When a render saves its session, and where.
pub struct Checkpoints {
    path: PathBuf,
    every: Duration,
    last: Instant,
    /// The session's scene, fingerprinted once.
    scene: u64,
    args: Vec<OsString>,
    dir: PathBuf,
    reference: Option<u64>,
    /// Set by SIGINT and SIGTERM.
    interrupted: Arc<AtomicBool>,
    /// The checkpoint being written.
    writing: Option<JoinHandle<Result<(), String>>>,
}

impl Checkpoints {
    /// Checkpoints to `path` every `every` seconds of a render started with
    /// `command_line` in `dir`; from now on SIGINT and SIGTERM stop the render at
    /// its next batch, after a last checkpoint (a second one ends it at once).
    pub fn start(
        path: PathBuf,
        every: f64,
        command_line: Vec<OsString>,
        dir: PathBuf,
        scene: u64,
    ) -> Result<Self, String> {
        let interrupted = Arc::new(AtomicBool::new(false));
        let flag = interrupted.clone();
        ctrlc::set_handler(move || {
            if flag.swap(true, Ordering::SeqCst) {
                eprintln!("crescendo: interrupted again: stopping without a checkpoint");
                std::process::exit(INTERRUPTED);
            }
            eprintln!("crescendo: interrupted: saving a checkpoint at the end of this batch");
        })
        .map_err(|e| format!("cannot catch Ctrl-C: {e}"))?;
        // A render killed while it wrote left its temporary file: it is not ours to keep.
        remove_stale_temporaries(&path);
        eprintln!("checkpoints: every {every}s, on Ctrl-C and at the end -> {}", path.display());
        Ok(Checkpoints {
            path,
            every: Duration::from_secs_f64(every),
            last: Instant::now(),
            scene,
            args: command_line,
            dir,
            reference: None,
            interrupted,
            writing: None,
        })
    }

    /// What a batch's callback says: stop for a checkpoint when one is due.
    /// Records the reference image's hash ([`Resume::reference`]) in the checkpoints from now on.
    pub fn keep_reference(&mut self, hash: u64) {
        self.reference = Some(hash);
    }

    pub fn flow(&self) -> Flow {
        match self.interrupted() || self.last.elapsed() >= self.every {
            true => Flow::Stop,
            false => Flow::Continue,
        }
    }

    pub fn interrupted(&self) -> bool {
        self.interrupted.load(Ordering::SeqCst)
    }

    /// Saves the session with the rows of the steps it finished. The state is
    /// encoded at once; the file is written, flushed and renamed into place on
    /// a thread of its own while the render goes on (atomically: the file is the
    /// previous checkpoint until the new one is whole on disk). A write that
    /// failed is the error of the next save, or of [`Checkpoints::finish`].
    pub fn save(&mut self, session: &mut Session, rows: &[serde_json::Value]) -> Result<(), String> {
        let start = Instant::now();
        let resume = Resume {
            args: self.args.clone(),
            dir: self.dir.clone(),
            rows: serde_json::to_string(rows).expect("json"),
            reference: self.reference,
        };
        let bytes = session.checkpoint(self.scene, &resume);
        let encoded = start.elapsed();
        self.wait()?;
        let path = self.path.clone();
        let what =
            format!("{} steps done{}", session.steps_done(), if session.in_step() { " and one under way" } else { "" });
        self.writing = Some(std::thread::spawn(move || {
            let write_start = Instant::now();
            write_atomically(&path, |tmp| std::fs::write(tmp, &bytes)).map_err(|e| {
                format!("{}: cannot write the checkpoint: {e} (the previous one, if any, is kept)", path.display())
            })?;
            eprintln!(
                "checkpoint: {what}, {:.1} MB, encoded in {:.0} ms, written in {:.0} ms -> {}",
                bytes.len() as f64 / 1e6,
                encoded.as_secs_f64() * 1e3,
                write_start.elapsed().as_secs_f64() * 1e3,
                path.display()
            );
            Ok(())
        }));
        self.last = Instant::now();
        Ok(())
    }

    /// Waits for the checkpoint being written, if any.
    fn wait(&mut self) -> Result<(), String> {
        match self.writing.take() {
            Some(thread) => thread.join().unwrap_or_else(|_| Err("the checkpoint writer failed".into())),
            None => Ok(()),
        }
    }

    /// Waits for the last checkpoint to be on disk.
    pub fn finish(mut self) -> Result<(), String> {
        self.wait()
    }

    /// After the checkpoint of an interrupted render: waits for it to be on
    /// disk, says how to go on, and exits.
    pub fn exit_interrupted(mut self) -> ! {
        if let Err(e) = self.wait() {
            eprintln!("crescendo: error: {e}");
            std::process::exit(1);
        }
        eprintln!("crescendo: interrupted; resume with: crescendo render --resume {}", self.path.display());
        std::process::exit(INTERRUPTED)
    }
}
