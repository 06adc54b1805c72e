//! `render --checkpoint` and `--resume`: when a render saves its session, what
//! the command line keeps beside it, and taking a render up again.
use crate::args::{Cli, Command, RenderArgs};
use clap::Parser;
use crescendo_film::compare::Comparison;
use crescendo_film::{remove_stale_temporaries, write_atomically_for};
use crescendo_session::{Checkpoint, Flow, Session, StepReport, StepStats};
use serde::{Deserialize, Serialize};
use std::ffi::OsString;
use std::io::Seek;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The exit status of a render stopped by SIGINT or SIGTERM after its last checkpoint.
pub const INTERRUPTED: i32 = 130;

/// Catches Ctrl-C and SIGTERM: the first sets the flag returned (and says `saving`,
/// what the render does about it), the second exits at once.
pub fn catch_interrupts(saving: &'static str) -> Result<Arc<AtomicBool>, String> {
    let interrupted = Arc::new(AtomicBool::new(false));
    let flag = interrupted.clone();
    ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::SeqCst) {
            eprintln!("crescendo: interrupted again: stopping without a checkpoint");
            std::process::exit(INTERRUPTED);
        }
        eprintln!("crescendo: interrupted: {saving}");
    })
    .map_err(|e| format!("cannot catch Ctrl-C: {e}"))?;
    Ok(interrupted)
}

/// What the command line keeps in a checkpoint beside the session.
#[derive(Serialize, Deserialize)]
pub struct Resume {
    /// The render's command line, as given (program name first).
    pub args: Vec<OsString>,
    /// The directory it ran in: the relative paths among `args` are relative to it.
    pub dir: PathBuf,
    /// The steps finished.
    pub rows: Vec<Row>,
    /// The XXH3 of `--reference full`'s 8-bit image, written beside the steps as
    /// `reference.png`: a resumed render that finds that file unchanged reads it
    /// instead of rendering it again.
    pub reference: Option<u64>,
}

/// A finished step as the render keeps it, in memory and in its checkpoint: the
/// session's report and what the render added. Its `stats.json` record is made
/// from it when the file is written ([`Row::stats`]), so that the checkpoint holds
/// the report as the session made it (postcard cannot carry that record's
/// flattened and optional keys, and needs none of them).
#[derive(Clone, Serialize, Deserialize)]
pub struct Row {
    /// What the session said of the step.
    pub report: StepReport,
    /// The step image's file name.
    pub image: String,
    /// [`Session::bytes_per_point`] after the step.
    pub bytes_per_point: usize,
    /// Against the `--reference full` image, when there is one.
    pub quality: Option<Comparison>,
    /// The milliseconds its image took to write; `None` until it is written.
    pub write_ms: Option<f64>,
}

impl Row {
    /// The row of `report`, just made by `session`, whose image is `image`.
    pub fn new(report: &StepReport, image: String, session: &Session, quality: Option<Comparison>) -> Row {
        Row { report: report.clone(), image, bytes_per_point: session.bytes_per_point(), quality, write_ms: None }
    }

    /// Its record in `stats.json`.
    pub fn stats(&self) -> StepStats {
        let record = StepStats::new(&self.report, &self.image, self.bytes_per_point, self.quality);
        StepStats { write_ms: self.write_ms, ..record }
    }
}

/// How far a saved session got, as the checkpoint lines say it.
fn describe(session: &Session) -> String {
    let under_way = if session.in_step() { " and one under way" } else { "" };
    format!("{} steps done{under_way}, {} points", session.steps_done(), session.positions().len())
}

/// Writes the checkpoint file `path` (atomically) straight from the session's
/// arrays, with no copy of them in memory, for the render whose process is
/// `render` (its temporary file is that render's); returns its size in bytes.
fn write_file(render: u32, path: &Path, session: &mut Session, scene: u64, resume: &Resume) -> Result<u64, String> {
    let mut size = 0;
    write_atomically_for(render, path, |tmp| {
        let mut out = std::io::BufWriter::with_capacity(4 << 20, std::fs::File::create(tmp)?);
        session.write_checkpoint(scene, resume, &mut out)?;
        size = out.stream_position()?;
        out.into_inner().map_err(|e| e.into_error()).map(drop)
    })
    .map_err(|e| format!("{}: cannot write the checkpoint: {e} (the previous one, if any, is kept)", path.display()))?;
    Ok(size)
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
    let args = render_args(path, &checkpoint.caller.args, &checkpoint.caller.dir)?;
    Ok(Resumed { args, checkpoint })
}

/// The flags of the render whose checkpoint `path` recorded `command_line` run
/// in `dir`, its relative paths made relative to `dir`.
pub fn render_args(path: &Path, command_line: &[OsString], dir: &Path) -> Result<RenderArgs, String> {
    let cli = Cli::try_parse_from(command_line)
        .map_err(|e| format!("{}: its command line no longer parses: {e}", path.display()))?;
    let Command::Render(mut args) = cli.command else {
        return Err(format!("{}: not written by `crescendo render`", path.display()));
    };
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
    Ok(args)
}

/// Reads and checks a checkpoint file. The header is read first, and then no
/// more than the state it promises (and a byte, to tell whether more follows):
/// an endless file (`/dev/zero`) or one with bytes appended is refused without
/// reading it all, and so is a header promising more than the machine could
/// hold.
pub fn open(path: &Path) -> Result<Checkpoint<Resume>, String> {
    use std::io::Read;
    let named = |e: String| format!("{}: {e}", path.display());
    let file = std::fs::File::open(path).map_err(|e| named(format!("cannot read: {e}")))?;
    let mut bytes = Vec::new();
    let header = crescendo_session::CHECKPOINT_HEADER as u64;
    let read = |bytes: &mut Vec<u8>, n: u64| (&file).take(n).read_to_end(bytes);
    read(&mut bytes, header).map_err(|e| named(format!("cannot read: {e}")))?;
    let length = crescendo_session::promised_length(&bytes).map_err(|e| named(e.to_string()))?;
    if let Some((most, from)) = crate::load::memory_limit(None).filter(|(most, _)| length > *most) {
        return Err(named(format!(
            "its header promises {length} bytes of state, more than the {most} bytes crescendo may take ({from}): \
             not a checkpoint this machine wrote"
        )));
    }
    if let Ok(meta) = file.metadata()
        && meta.is_file()
        && meta.len() != header + length
    {
        use crescendo_session::CheckpointError::{Trailing, Truncated};
        let found = meta.len() - header;
        let e = match found < length {
            true => Truncated { expected: length, found },
            false => Trailing { expected: length, extra: found - length },
        };
        return Err(named(e.to_string()));
    }
    read(&mut bytes, length + 1).map_err(|e| named(format!("cannot read: {e}")))?;
    Checkpoint::decode(&bytes).map_err(|e| named(e.to_string()))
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
    /// Waits for the checkpoint being written.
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
        let interrupted = catch_interrupts("saving a checkpoint at the end of this batch")?;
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

    /// Saves the session with the rows of the steps it finished, without
    /// stopping the render to write it: a snapshot of the process writes the
    /// file ([`crate::snapshot`]), flushes it and renames it into place
    /// (atomically: the file is the previous checkpoint until the new one is
    /// whole on disk), while the render goes on. A write that failed is the
    /// error of the next save, or of [`Checkpoints::finish`].
    pub fn save(&mut self, session: &mut Session, rows: &[Row]) -> Result<(), String> {
        self.wait()?;
        let start = Instant::now();
        let resume = self.resume(rows);
        let what = describe(session);
        let (path, scene, render) = (&self.path, self.scene, std::process::id());
        let snapshot = crate::snapshot::spawn(|| {
            let size = write_file(render, path, session, scene, &resume)?;
            Ok(format!("{:.1} MB", size as f64 / 1e6))
        })?;
        let stalled = start.elapsed();
        let path = self.path.clone();
        self.writing = Some(std::thread::spawn(move || {
            let size = snapshot.wait()?;
            eprintln!(
                "checkpoint: {what}, {size}, the render stopped {:.0} ms, written in {:.0} ms -> {}",
                stalled.as_secs_f64() * 1e3,
                start.elapsed().as_secs_f64() * 1e3,
                path.display()
            );
            Ok(())
        }));
        self.last = Instant::now();
        Ok(())
    }

    /// Saves the session a last time, when the render is done, and waits for the
    /// file to be on disk.
    pub fn save_last(mut self, session: &mut Session, rows: &[Row]) -> Result<(), String> {
        self.wait()?;
        let start = Instant::now();
        let resume = self.resume(rows);
        let size = write_file(std::process::id(), &self.path, session, self.scene, &resume)?;
        eprintln!(
            "checkpoint: {}, {:.1} MB, written in {:.0} ms -> {}",
            describe(session),
            size as f64 / 1e6,
            start.elapsed().as_secs_f64() * 1e3,
            self.path.display()
        );
        Ok(())
    }

    /// What the command line keeps beside the session, with `rows`.
    fn resume(&self, rows: &[Row]) -> Resume {
        Resume { args: self.args.clone(), dir: self.dir.clone(), rows: rows.to_vec(), reference: self.reference }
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

    /// A completed render's end: waits for a periodic checkpoint still being
    /// written, then removes the file. The images are on disk by now, so a
    /// failed write or removal is only a warning.
    pub fn remove(mut self) {
        if let Err(e) = self.wait() {
            eprintln!("crescendo: warning: {e}; the render is complete");
        }
        match std::fs::remove_file(&self.path) {
            Ok(()) => eprintln!("checkpoint: render complete, removed {}", self.path.display()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => eprintln!("crescendo: warning: {}: cannot remove: {e}", self.path.display()),
        }
    }

    /// An interrupted render's last checkpoint: saves the session, waits for it
    /// to be on disk, says how to go on, and exits.
    pub fn exit_interrupted(self, session: &mut Session, rows: &[Row]) -> ! {
        let path = self.path.clone();
        if let Err(e) = self.save_last(session, rows) {
            eprintln!("crescendo: error: {e}");
            std::process::exit(1);
        }
        eprintln!("crescendo: interrupted; resume with: crescendo render --resume {}", path.display());
        std::process::exit(INTERRUPTED)
    }
}
