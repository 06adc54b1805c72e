//! `render --checkpoint` and `--resume`: when a render saves its session, what
//! the command line keeps beside it, and taking a render up again.
use crate::args::{Cli, Command, RenderArgs};
use clap::Parser;
use crescendo_film::compare::Comparison;
use crescendo_film::direct::DirectFile;
use crescendo_film::{remove_stale_temporaries, write_atomically_for};
use crescendo_session::{Checkpoint, CheckpointError, Committed, Flow, Session, StepReport, StepStats};
use serde::{Deserialize, Serialize};
use std::ffi::OsString;
use std::io::ErrorKind;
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

/// Writes a checkpoint of the session to `path` straight from its arrays, with
/// no copy of them in memory: appended to the journal there after `last` (what
/// changed since), or, the first time and once the journal holds more than
/// twice the state, as a new journal written whole and renamed over it
/// (atomically), for the render whose process is `render` (its temporary file
/// is that render's).
fn write_file(
    render: u32,
    path: &Path,
    session: &mut Session,
    scene: u64,
    resume: &Resume,
    last: Option<&Committed>,
) -> Result<Committed, String> {
    let failed = |e: std::io::Error| {
        format!("{}: cannot write the checkpoint: {e} (the previous one, if any, is kept)", path.display())
    };
    let write = |session: &mut Session, direct: bool| {
        let open = |path: &Path, fresh| match direct {
            true => DirectFile::open(path, fresh),
            false => DirectFile::cached(path, fresh),
        };
        if let Some(last) = last.filter(|c| !c.outgrown()) {
            let appended =
                open(path, false).and_then(|mut file| session.append_checkpoint(scene, resume, &mut file, Some(last)));
            match appended {
                // Not the file the last checkpoint went to (moved, or replaced): written whole.
                Err(e) if matches!(e.kind(), ErrorKind::NotFound | ErrorKind::InvalidData) => {}
                appended => return appended,
            }
        }
        let mut committed = None;
        write_atomically_for(render, path, |tmp| {
            committed = Some(session.append_checkpoint(scene, resume, &mut open(tmp, true)?, None)?);
            Ok(())
        })?;
        Ok(committed.expect("written"))
    };
    // A file system that takes the direct flag but not its writes (some
    // network ones) gets them through the cache.
    let written = match write(session, true) {
        Err(e) if e.kind() == ErrorKind::InvalidInput => write(session, false),
        written => written,
    };
    written.map_err(failed)
}

/// What a checkpoint line says of a write: the state's size, and what was written.
fn written(c: &Committed) -> String {
    let mb = |n: u64| n as f64 / 1e6;
    match c.written == c.end {
        true => format!("{:.1} MB, written whole", mb(c.payload)),
        false => format!("{:.1} MB, {:.1} MB of it changed and appended", mb(c.payload), mb(c.written)),
    }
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

/// Reads and checks a checkpoint file: the last checkpoint in it that reads
/// back whole. A state longer than the machine could hold is refused before it
/// is read, and so is a file that is not one (`/dev/zero` at its first bytes).
/// What was passed over to reach it (a write cut short, a damaged later
/// checkpoint) is said.
pub fn open(path: &Path) -> Result<Checkpoint<Resume>, String> {
    let named = |e: String| format!("{}: {e}", path.display());
    let mut file = std::fs::File::open(path).map_err(|e| named(format!("cannot read: {e}")))?;
    let limit = crate::load::memory_limit(None);
    let checkpoint =
        Checkpoint::read(&mut file, limit.as_ref().map(|(most, _)| *most)).map_err(|e| match (e, &limit) {
            (e @ CheckpointError::TooLarge { .. }, Some((_, from))) => {
                named(format!("{e} ({from}): not a checkpoint this machine wrote"))
            }
            (e, _) => named(e.to_string()),
        })?;
    match checkpoint.passed_over() {
        (0, _) => {}
        (dropped, 0) => eprintln!(
            "checkpoint: {}: the last {dropped} bytes are not a whole checkpoint (a write cut short): \
             taking up the one before them",
            path.display()
        ),
        (dropped, damaged) => eprintln!(
            "crescendo: warning: {}: {damaged} later checkpoints in it are damaged ({dropped} bytes): \
             taking up the one before them",
            path.display()
        ),
    }
    Ok(checkpoint)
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
    writing: Option<JoinHandle<Result<Committed, String>>>,
    /// The last checkpoint written, which the next is appended after.
    committed: Option<Committed>,
}

impl Checkpoints {
    /// Checkpoints to `path` every `every` seconds of a render started with
    /// `command_line` in `dir`, after `resumed` when the file holds the
    /// checkpoint the render was taken up from; from now on SIGINT and SIGTERM
    /// stop the render at its next batch, after a last checkpoint (a second one
    /// ends it at once).
    pub fn start(
        path: PathBuf,
        every: f64,
        command_line: Vec<OsString>,
        dir: PathBuf,
        scene: u64,
        resumed: Option<Committed>,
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
            committed: resumed,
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
    /// stopping the render to write it: a snapshot of the process appends what
    /// changed to the file ([`crate::snapshot`], [`write_file`]) and flushes it
    /// (the file's last whole checkpoint is the previous one until the new one is
    /// on disk), while the render goes on. A write that failed is the error of
    /// the next save, or of [`Checkpoints::finish`].
    pub fn save(&mut self, session: &mut Session, rows: &[Row]) -> Result<(), String> {
        self.wait()?;
        let start = Instant::now();
        let resume = self.resume(rows);
        let what = describe(session);
        let (path, scene, render, last) = (&self.path, self.scene, std::process::id(), self.committed.as_ref());
        let snapshot = crate::snapshot::spawn(|| {
            let committed = write_file(render, path, session, scene, &resume, last)?;
            Ok(postcard::to_allocvec(&committed).expect("encodes"))
        })?;
        let stalled = start.elapsed();
        let path = self.path.clone();
        self.writing = Some(std::thread::spawn(move || {
            let (said, cpu) = snapshot.wait();
            let committed: Committed = postcard::from_bytes(&said?)
                .map_err(|_| "the checkpoint writer said nothing of its write".to_string())?;
            let cpu = cpu.map_or(String::new(), |t| format!(" ({:.0} ms of processor time)", t.as_secs_f64() * 1e3));
            eprintln!(
                "checkpoint: {what}, {}, the render stopped {:.0} ms, written in {:.0} ms{cpu} -> {}",
                written(&committed),
                stalled.as_secs_f64() * 1e3,
                start.elapsed().as_secs_f64() * 1e3,
                path.display()
            );
            Ok(committed)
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
        let committed =
            write_file(std::process::id(), &self.path, session, self.scene, &resume, self.committed.as_ref())?;
        eprintln!(
            "checkpoint: {}, {}, written in {:.0} ms -> {}",
            describe(session),
            written(&committed),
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
        if let Some(thread) = self.writing.take() {
            let committed = thread.join().unwrap_or_else(|_| Err("the checkpoint writer failed".into()))?;
            self.committed = Some(committed);
        }
        Ok(())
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
