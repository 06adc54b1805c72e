//! The session behind `render --steps` and a farm's task with `--steps`: one loop
//! of steps, checkpoints and the reference, whose images and rows go to a
//! [`Sink`], one per kind of output.
use super::table::StepTable;
use crate::args::{EyeRaysArg, ReferenceArg, RenderArgs};
use crate::checkpoints::{Checkpoints, Resume, Row};
use crate::load::{Loaded, session_memory};
use crate::report::seconds;
use crescendo_accel::Aggregate;
use crescendo_film::{Encoding, Image, OutputFormat, Window, write_atomically, write_image};
use crescendo_session::{
    Checkpoint, CheckpointError, Flow, ParamChange, ParamsInForce, Progress, Session, SessionMemory, SessionStats,
    StepReport, scene_fingerprint,
};
use crescendo_tracer::{SampleGrid, TraceOptions, Tracer, render_window};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Where a session's images and rows go.
pub trait Sink {
    /// Called once the session's memory is known to fit, before any work.
    fn start(&mut self) -> Result<(), String> {
        Ok(())
    }

    /// The work after each step: its images, its table row and its stats row.
    fn step(&mut self, step: Step) -> Result<(), String>;

    /// Before a checkpoint: the rows it keeps are filled in as far as they can be.
    fn sync(&mut self, _rows: &mut [Row]) -> Result<(), String> {
        Ok(())
    }

    /// After the last step: the render's result.
    fn finish(&mut self, end: Summary) -> Result<(), String>;

    /// The checkpoints' end, once the result is written.
    fn close(&mut self, checkpoints: Checkpoints, session: &mut Session, rows: &[Row]) -> Result<(), String>;
}

/// A step just done, for [`Sink::step`].
pub struct Step<'s, 't> {
    pub session: &'s mut Session<'t>,
    pub report: &'s StepReport,
    /// The reference's 8-bit bytes, with `--reference full`.
    pub reference: Option<&'s [u8]>,
    pub table: &'s StepTable,
    pub rows: &'s mut Vec<Row>,
    /// Steps in the whole sequence.
    pub steps: usize,
}

/// The session at its end, for [`Sink::finish`].
pub struct Summary<'s, 't> {
    pub session: &'s mut Session<'t>,
    pub loaded: &'s Loaded,
    pub rows: &'s mut Vec<Row>,
    /// Steps in the whole sequence.
    pub steps: usize,
    pub window: Window,
    pub build: Duration,
}

impl Summary<'_, '_> {
    /// The session's `stats.json`.
    pub fn stats(&self) -> SessionStats {
        SessionStats {
            scene: self.loaded.name.clone(),
            width: self.window.size.0,
            height: self.window.size.1,
            parse_ms: self.loaded.parse_time.as_secs_f64() * 1e3,
            build_ms: self.build.as_secs_f64() * 1e3,
            steps: self.rows.iter().map(Row::stats).collect(),
        }
    }
}

/// Writes `value` as pretty JSON to `path`, atomically.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<(), String> {
    let text = serde_json::to_string_pretty(value).expect("json");
    write_atomically(path, |tmp| std::fs::write(tmp, &text))
        .map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

/// The end of a render's checkpoints as its flags ask: the last one kept with
/// `--keep-checkpoint`; otherwise removed, since the images are the result and a
/// checkpoint of the render would only make `--resume` write them again.
pub fn close_as_asked(
    args: &RenderArgs,
    checkpoints: Checkpoints,
    session: &mut Session,
    rows: &[Row],
) -> Result<(), String> {
    if args.keep_checkpoint {
        checkpoints.save_last(session, rows)
    } else {
        checkpoints.remove();
        Ok(())
    }
}

/// Where a `--reference full` image comes from.
pub enum Reference {
    /// Rendered each run, kept in memory only.
    Rendered,
    /// Rendered once and written to this file, which a resumed run reads again.
    Kept(PathBuf),
}

/// A session's work, fixed before it runs.
pub struct Run<'a> {
    pub args: &'a RenderArgs,
    pub loaded: &'a Loaded,
    pub encoding: Encoding,
    pub window: Window,
    pub changes: Vec<ParamChange>,
    pub resumed: Option<Checkpoint<Resume>>,
    /// Where the session checkpoints to, if anywhere.
    pub checkpoint: Option<PathBuf>,
    pub reference: Reference,
}

/// Runs the session of `run`, its output into `sink`.
pub fn run(run: Run, sink: &mut dyn Sink) -> Result<(), String> {
    let Run { args, loaded, encoding, window, changes, resumed, checkpoint, reference } = run;
    let scene = &loaded.scene;
    let (width, height) = window.size;
    let limit = session_memory((width, height), &changes, args.image.max_memory)?;
    sink.start()?;

    // The session's memory is faulted in on the other threads while the BVH is
    // built (unless it comes from a checkpoint).
    let fresh = resumed.is_none();
    let ((aggregate, build_time), memory) = rayon::join(
        || {
            let build_start = Instant::now();
            (Aggregate::build(scene), build_start.elapsed())
        },
        || fresh.then(|| SessionMemory::window(window)),
    );
    let options = args.trace.options();
    let tracer = Tracer::new(scene, &aggregate, options);
    // Where the checkpoint taken up lies in its file: the next is appended after it.
    let committed = resumed.as_ref().map(|c| c.committed().clone());
    // The command line and directory a checkpoint records: the first run's.
    let (mut session, mut rows, (command_line, run_dir, kept_reference_hash)) = match (resumed, memory) {
        (Some(resumed), _) => {
            let traced = resumed.points_traced();
            let file = checkpoint.as_ref().map_or("checkpoint".into(), |c| c.display().to_string());
            let (session, resume) = resumed.into_session(tracer, window).map_err(|e| match e {
                CheckpointError::Scene => {
                    format!("{file}: made from another scene than {}, or it changed since", loaded.name)
                }
                e => format!("{file}: {e}"),
            })?;
            eprintln!(
                "resuming: {} of {} steps done{}, {traced} points traced",
                session.steps_done(),
                changes.len(),
                if session.in_step() { " and one under way" } else { "" },
            );
            (session, resume.rows, (resume.args, resume.dir, resume.reference))
        }
        (None, memory) => {
            let mut session = Session::with_memory(tracer, memory.expect("made for a fresh session"));
            session.set_candidate_eye_rays(args.eye_rays == EyeRaysArg::Candidates);
            session.plan(&changes);
            let dir = std::env::current_dir().map_err(|e| format!("cannot tell the current directory: {e}"))?;
            (session, Vec::new(), (std::env::args_os().collect(), dir, None))
        }
    };
    session.set_memory_limit(limit.as_ref().map(|(most, _)| *most));
    let mut checkpoints = match checkpoint {
        Some(path) => {
            let scene = scene_fingerprint(scene);
            Some(Checkpoints::start(path, args.checkpoint_every(), command_line, run_dir, scene, committed)?)
        }
        None => None,
    };

    // The reference as 8-bit bytes: what the quality columns compare.
    let reference = match (args.reference, &reference) {
        (Some(ReferenceArg::Full), Reference::Rendered | Reference::Kept(_)) => {
            let file = match &reference {
                Reference::Kept(file) => Some(file.as_path()),
                _ => None,
            };
            let kept = match (file, kept_reference_hash) {
                (Some(file), Some(hash)) => kept_reference(file, (width, height), hash),
                _ => None,
            };
            let bytes = match kept {
                Some(bytes) => {
                    let file = file.expect("kept only in a file");
                    eprintln!("reference: {}, kept from before the interruption", file.display());
                    bytes
                }
                None => {
                    let mut final_params = session.params().clone();
                    changes.iter().for_each(|c| final_params.apply(c));
                    let opts = TraceOptions { max_depth: final_params.depth, ..options };
                    let tracer = Tracer::new(scene, &aggregate, opts);
                    let start = Instant::now();
                    let (image, _) = render_window(&tracer, &window, SampleGrid::PixelCentres, &|_| {});
                    let depth = final_params.depth;
                    eprintln!("reference: conventional render at depth {depth} in {}", seconds(start.elapsed()));
                    if let Some(file) = file {
                        write_png(&image, file, encoding)?;
                    }
                    image.to_rgb8(encoding)
                }
            };
            if let Some(c) = checkpoints.as_mut() {
                c.keep_reference(xxhash_rust::xxh3::xxh3_64(&bytes));
            }
            Some(bytes)
        }
        _ => None,
    };
    // The parameters of every step are known before it runs: size the column once.
    let labels: Vec<String> = ParamsInForce::sequence(&changes).iter().map(ToString::to_string).collect();
    let table = StepTable {
        params_width: labels.iter().map(String::len).max().unwrap_or(0).max(22),
        quality: reference.is_some(),
    };
    println!("{}", table.header());
    let first = session.steps_done();
    for (k, change) in changes.iter().enumerate().skip(first) {
        // A step a checkpoint left under way goes on; the others begin.
        if !(k == first && session.in_step()) {
            session.begin(change);
        }
        let report = loop {
            let mut after_batch = |_: &Progress| checkpoints.as_ref().map_or(Flow::Continue, Checkpoints::flow);
            if let Some(report) = session.run(&mut after_batch) {
                break report;
            }
            // Stopped for a checkpoint: the steps it counts as done are on disk first.
            sink.sync(&mut rows)?;
            let c = checkpoints.take().expect("only a checkpoint stops a step");
            if c.interrupted() {
                c.exit_interrupted(&mut session, &rows);
            }
            checkpoints.insert(c).save(&mut session, &rows)?;
        };
        if report.memory_limited {
            let (most, from) = limit.as_ref().expect("only a limit stops refinement");
            eprintln!(
                "crescendo: warning: step {}: cells left unsplit at the session's memory limit ({most} bytes, from {from}): \
                 give a larger --max-memory or a coarser min-cell",
                report.index
            );
        }
        sink.step(Step {
            session: &mut session,
            report: &report,
            reference: reference.as_deref(),
            table: &table,
            rows: &mut rows,
            steps: changes.len(),
        })?;
    }
    let steps = changes.len();
    sink.finish(Summary { session: &mut session, loaded, rows: &mut rows, steps, window, build: build_time })?;
    match checkpoints {
        Some(c) => sink.close(c, &mut session, &rows),
        None => Ok(()),
    }
}

fn write_png(image: &Image, path: &Path, encoding: Encoding) -> Result<(), String> {
    write_image(image, path, OutputFormat::Png(encoding)).map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

/// The reference image a render interrupted before wrote as `file`, if it is
/// still there, of the size, and the bytes whose XXH3 the checkpoint kept.
fn kept_reference(file: &Path, (width, height): (u32, u32), hash: u64) -> Option<Vec<u8>> {
    let image = image::open(file).ok()?.into_rgb8();
    let bytes = (image.dimensions() == (width, height)).then(|| image.into_raw())?;
    (xxhash_rust::xxh3::xxh3_64(&bytes) == hash).then_some(bytes)
}
