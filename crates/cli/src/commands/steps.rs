//! `render --steps`: a progressive session, one image and one stats row a step
//! (and with `--points`, one image of the sample points); any render with
//! `--checkpoint` or `--resume`, which runs as a session to be saved; and a
//! farm's task (`--plan`), a session over its tile, its tile file after each step.
use super::render::{Times, finish};
use super::tile::TileJob;
use crate::args::{EyeRaysArg, ReferenceArg, RenderArgs};
use crate::checkpoints::{Checkpoints, Resume};
use crate::load::{Loaded, session_memory};
use crate::report::{progress_bar, seconds};
use crescendo_accel::Aggregate;
use crescendo_film::Window;
use crescendo_film::compare::{Comparison, compare_rgb8};
use crescendo_film::{
    BackgroundWriter, Encoding, Image, OutputFormat, Rgb8Image, Written, write_atomically, write_image,
};
use crescendo_session::{
    Checkpoint, CheckpointError, Flow, ParamsInForce, Progress, Session, SessionMemory, SessionStats, StepReport,
    StepStats, parse_steps, scene_fingerprint,
};
use crescendo_tev::DisplayServer;
use crescendo_tracer::{RayCounts, SampleGrid, TraceOptions, Tracer, render_window};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Where a session's images go: a `--steps` session's into `--out-dir`, a step
/// PNG each and `stats.json`; a plain render's (with `--checkpoint`) into `-o`;
/// a farm task's into its plan's folder, its tile after each step.
pub enum Output {
    Steps,
    Image(OutputFormat),
    Tile(Box<TileJob>),
}

pub fn run(
    args: &RenderArgs,
    output: Output,
    loaded: &Loaded,
    encoding: Encoding,
    mut display: Option<DisplayServer>,
    resumed: Option<Checkpoint<Resume>>,
    window: Window,
) -> Result<(), String> {
    let total = Instant::now();
    let steps = match (&args.steps, &output) {
        (Some(steps), Output::Steps | Output::Tile(_)) => steps.clone(),
        _ => format!("depth={}", args.trace.depth),
    };
    let changes = parse_steps(&steps).map_err(|e| format!("--steps: {e}"))?;
    if let Output::Tile(job) = &output {
        job.check_steps(&changes)?;
    }
    let scene = &loaded.scene;
    let (width, height) = window.size;
    let limit = session_memory((width, height), &changes, args.image.max_memory)?;
    if let Output::Steps = output {
        std::fs::create_dir_all(&args.out_dir)
            .map_err(|e| format!("{}: cannot create: {e}", args.out_dir.display()))?;
    }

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
    // The command line and directory a checkpoint records: the first run's.
    let (mut session, mut rows, (command_line, run_dir, kept_reference_hash)) = match (resumed, memory) {
        (Some(checkpoint), _) => {
            let traced = checkpoint.points_traced();
            let file = match &output {
                Output::Tile(job) => job.files.checkpoint.display().to_string(),
                _ => args.checkpoint.as_ref().map_or("checkpoint".into(), |c| c.display().to_string()),
            };
            let (session, resume) = checkpoint.into_session(tracer, window).map_err(|e| match e {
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
    let checkpoint = match &output {
        Output::Tile(job) => Some(job.files.checkpoint.clone()),
        _ => args.checkpoint.clone(),
    };
    let mut checkpoints = match checkpoint {
        Some(path) => {
            Some(Checkpoints::start(path, args.checkpoint_every(), command_line, run_dir, scene_fingerprint(scene))?)
        }
        None => None,
    };

    // The reference as 8-bit bytes: what the quality columns compare.
    let reference = match (args.reference, &output) {
        (Some(ReferenceArg::Full), Output::Steps | Output::Tile(_)) => {
            let file = args.out_dir.join("reference.png");
            let kept = match (&output, kept_reference_hash) {
                (Output::Steps, Some(hash)) => kept_reference(&file, (width, height), hash),
                _ => None,
            };
            let bytes = match kept {
                Some(bytes) => {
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
                    if let Output::Steps = output {
                        write_png(&image, &file, encoding)?;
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
    let stepwise = !matches!(output, Output::Image(_));
    if stepwise {
        println!("{}", table.header());
    }
    let bar = progress_bar(if stepwise { 0 } else { height as u64 });
    // Each step's images are written while the next step traces.
    let mut writer = BackgroundWriter::new().map_err(|e| format!("cannot start the image writer: {e}"))?;
    let mut writes = Writes::default();
    let first = session.steps_done();
    let mut counts = RayCounts::default();
    let trace_start = Instant::now();
    for (k, change) in changes.iter().enumerate().skip(first) {
        // A step a checkpoint left under way goes on; the others begin.
        if !(k == first && session.in_step()) {
            session.begin(change);
        }
        let report = loop {
            let mut after_batch = |p: &Progress| {
                if !stepwise {
                    bar.set_position(p.changed.y1 as u64);
                }
                checkpoints.as_ref().map_or(Flow::Continue, Checkpoints::flow)
            };
            if let Some(report) = session.run(&mut after_batch) {
                break report;
            }
            // Stopped for a checkpoint: the steps it counts as done are on disk first.
            let written = writer.sync().map_err(|e| format!("{}: {e}", args.out_dir.display()))?;
            writes.record(written, &mut rows)?;
            let c = checkpoints.take().expect("only a checkpoint stops a step");
            if c.interrupted() {
                bar.finish_and_clear();
                c.exit_interrupted(&mut session, &rows);
            }
            checkpoints.insert(c).save(&mut session, &rows)?;
        };
        counts += report.rays;
        if report.memory_limited {
            let (most, from) = limit.as_ref().expect("only a limit stops refinement");
            eprintln!(
                "crescendo: warning: step {}: cells left unsplit at the session's memory limit ({most} bytes, from {from}): \
                 give a larger --max-memory or a coarser min-cell",
                report.index
            );
        }
        if !stepwise {
            continue;
        }
        if let Output::Tile(job) = &output {
            let image = session.image();
            let quality = reference.as_ref().map(|r| compare_rgb8(r, &image.to_rgb8(encoding), width, height));
            println!("{}", table.row(&report, quality));
            job.write(image, session.steps_done(), changes.len())?;
            let name = job.image_name();
            rows.push(StepStats::new(&report, &name, session.bytes_per_point(), quality));
            continue;
        }
        // The last step's image is most likely written by now: fill it again.
        writes.record(writer.done(), &mut rows)?;
        let mut rgb = writes.spare.pop().unwrap_or_default();
        session.rgb8_into(encoding, &mut rgb);
        // The float image only when something reads it.
        let image = (args.points || display.is_some()).then(|| session.image());
        if let (Some(tev), Some(image)) = (display.as_mut(), &image) {
            tev.show(image).map_err(|e| format!("--display-server: {e}"))?;
        }
        let quality = reference.as_ref().map(|r| compare_rgb8(r, &rgb.bytes, width, height));
        println!("{}", table.row(&report, quality));
        let name = format!("step-{:02}.png", report.index);
        rows.push(StepStats::new(&report, &name, session.bytes_per_point(), quality));
        if let Some(image) = image.filter(|_| args.points) {
            let points = session.points_image(&image);
            let rgb = Rgb8Image { width: points.width, height: points.height, bytes: points.to_rgb8(encoding) };
            writes.queue(&mut writer, rgb, args.out_dir.join(format!("step-{:02}-points.png", report.index)), None)?;
        }
        writes.queue(&mut writer, rgb, args.out_dir.join(&name), Some(rows.len() - 1))?;
    }
    let trace_time = trace_start.elapsed();
    bar.finish_and_clear();
    let written = writer.finish().map_err(|e| format!("{}: {e}", args.out_dir.display()))?;
    writes.record(written, &mut rows)?;
    match &output {
        Output::Steps | Output::Tile(_) => {
            if let Output::Tile(job) = &output
                && job.written() < changes.len()
            {
                // Every step was done before this run: its image again, from the checkpoint.
                job.write(session.image(), session.steps_done(), changes.len())?;
            }
            let stats = SessionStats {
                scene: loaded.name.clone(),
                width,
                height,
                parse_ms: loaded.parse_time.as_secs_f64() * 1e3,
                build_ms: build_time.as_secs_f64() * 1e3,
                steps: rows.clone(),
            };
            let (path, shown) = match &output {
                Output::Tile(job) => (job.files.stats.clone(), job.describe()),
                _ => (args.out_dir.join("stats.json"), args.out_dir.display().to_string()),
            };
            let text = serde_json::to_string_pretty(&stats).expect("json");
            write_atomically(&path, |tmp| std::fs::write(tmp, &text))
                .map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
            eprintln!("{}: {} steps -> {shown}", loaded.name, changes.len());
        }
        Output::Image(format) => {
            let times = Times { total, build: build_time, trace: trace_time };
            finish(args, loaded, &session.image(), *format, display.as_mut(), times, &counts)?;
        }
    }
    if let Some(c) = checkpoints {
        match &output {
            // The finished tile is the task's result: no last checkpoint, and the
            // earlier ones go (after any still being written).
            Output::Tile(job) => {
                c.finish()?;
                job.finished()?;
            }
            _ if args.keep_checkpoint => c.save_last(&mut session, &rows)?,
            // The images are the result; a checkpoint of the render would only
            // make `--resume` write them again.
            _ => c.remove(),
        }
    }
    Ok(())
}

fn write_png(image: &Image, path: &Path, encoding: Encoding) -> Result<(), String> {
    write_image(image, path, OutputFormat::Png(encoding)).map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

/// What went to the background writer: which stats row each write's time
/// belongs to, and the images it handed back, to be filled again.
#[derive(Default)]
struct Writes {
    /// Per queued write, oldest first: the row of a step's image, `None` for a points image.
    rows: VecDeque<Option<usize>>,
    spare: Vec<Rgb8Image>,
}

impl Writes {
    fn queue(
        &mut self,
        writer: &mut BackgroundWriter,
        image: Rgb8Image,
        path: PathBuf,
        row: Option<usize>,
    ) -> Result<(), String> {
        let shown = path.display().to_string();
        writer.write(image, path).map_err(|e| format!("{shown}: cannot write: {e}"))?;
        self.rows.push_back(row);
        Ok(())
    }

    /// Puts the time of each finished write in its row; the first failed write is the error.
    fn record(&mut self, written: Vec<Written>, rows: &mut [StepStats]) -> Result<(), String> {
        for w in written {
            let row = self.rows.pop_front().expect("the writer hands back only what was queued");
            let time = w.result.map_err(|e| format!("{}: cannot write: {e}", w.path.display()))?;
            if let Some(row) = row {
                rows[row].write_ms = Some(time.as_secs_f64() * 1e3);
            }
            self.spare.push(w.image);
        }
        Ok(())
    }
}

/// The table `render --steps` prints, a row a step: the header and the rows
/// take their widths from one list.
struct StepTable {
    params_width: usize,
    /// Whether the PSNR and FLIP columns are shown.
    quality: bool,
}

impl StepTable {
    /// Every column but `params` (the second), with its width; all right-aligned.
    const COLUMNS: [(&'static str, usize); 17] = [
        ("step", 4),
        ("ms", 9),
        ("eye", 9),
        ("reflected", 9),
        ("transmit", 9),
        ("shadow", 9),
        ("retraced", 9),
        ("overhead", 9),
        ("held", 9),
        ("points", 8),
        ("cells", 7),
        ("split", 7),
        ("incl", 6),
        ("sent", 6),
        ("stop", 6),
        ("psnr", 8),
        ("flip", 7),
    ];

    fn header(&self) -> String {
        self.line("params", Self::COLUMNS.map(|(name, _)| name.to_string()))
    }

    fn row(&self, r: &StepReport, quality: Option<Comparison>) -> String {
        let (psnr, flip) =
            quality.map_or((String::new(), String::new()), |c| (format!("{:.2}", c.psnr), format!("{:.4}", c.flip)));
        let cells = [
            r.index.to_string(),
            format!("{:.1}", r.elapsed.as_secs_f64() * 1e3),
            r.rays.eye.to_string(),
            r.rays.reflected.to_string(),
            r.rays.transmitted.to_string(),
            r.rays.shadow.to_string(),
            r.rays.retraced.to_string(),
            format!("{:.2}%", r.overhead_relative() * 100.0),
            r.reuse_held.to_string(),
            format!("{:.2}%", r.points_fraction * 100.0),
            r.cells.to_string(),
            r.cells_split.to_string(),
            r.inclusion_splits.to_string(),
            r.secondary_splits.to_string(),
            r.auto.map_or("-", |a| a.stopped.as_str()).to_string(),
            psnr,
            flip,
        ];
        self.line(&r.params_in_force().to_string(), cells)
    }

    fn line(&self, params: &str, cells: [String; 17]) -> String {
        let shown = if self.quality { cells.len() } else { cells.len() - 2 };
        let mut line = format!("{:>4} {:<w$}", cells[0], params, w = self.params_width);
        for (cell, (_, width)) in cells.iter().zip(Self::COLUMNS).take(shown).skip(1) {
            line += &format!(" {cell:>width$}");
        }
        line
    }
}

/// The reference image a render interrupted before wrote as `file`, if it is
/// still there, of the size, and the bytes whose XXH3 the checkpoint kept.
fn kept_reference(file: &Path, (width, height): (u32, u32), hash: u64) -> Option<Vec<u8>> {
    let image = image::open(file).ok()?.into_rgb8();
    let bytes = (image.dimensions() == (width, height)).then(|| image.into_raw())?;
    (xxhash_rust::xxh3::xxh3_64(&bytes) == hash).then_some(bytes)
}
