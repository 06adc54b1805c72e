//! `render --plan DIR --tile I`: one task of a farm's tile plan, its files in
//! the plan's folder: its rows rendered as a plain render renders them, or with
//! `--steps` a session of its own over its rectangle of the frame.
use super::session::{self, Reference, Run, Sink, Step, Summary, write_json};
use crate::args::{EncodingArg, RenderArgs};
use crate::checkpoints::{self, Checkpoints, Resume, Row};
use crate::load::load_scene_quoting;
use crescendo_farm::{Area, Plan, Task, TaskFiles, TileImage, read_tile, write_tile};
use crescendo_film::compare::compare_rgb8;
use crescendo_film::{Encoding, Image};
use crescendo_refine::CellSize;
use crescendo_session::{Checkpoint, ParamChange, ParamsInForce, Region, Session, parse_steps, scene_fingerprint};
use std::cell::Cell;
use std::ffi::OsString;
use std::path::{Path, PathBuf};

/// A task of a plan, and where its files go.
struct TileJob {
    dir: PathBuf,
    plan: Plan,
    id: String,
    task: Task,
    files: TaskFiles,
    command: String,
    /// The steps done when the tile file was last written by this run.
    written: Cell<usize>,
}

pub fn run(mut args: RenderArgs, resumed: Option<Checkpoint<Resume>>) -> Result<(), String> {
    let dir = args.plan.clone().expect("a tile render has a plan");
    let index = args.tile.expect("--plan requires --tile");
    let plan = Plan::read(&dir).map_err(|e| e.to_string())?;
    let task = plan
        .task(index)
        .ok_or_else(|| format!("--tile {index}: the plan in {} has tasks 0 to {}", dir.display(), plan.tasks() - 1))?;
    let frame = &plan.frames[task.frame];
    let mut quote = true;
    if args.scene.scene.is_none() {
        args.scene.scene = Some(plan.scene_path(&dir, task.frame));
        args.scene.two_sided = frame.two_sided;
        quote = plan.scene_inside(task.frame);
    }
    let loaded = load_scene_quoting(&args.scene, quote)?;
    if format!("{:016x}", scene_fingerprint(&loaded.scene)) != frame.fingerprint {
        return Err(format!(
            "{}: not the scene the plan in {} was made from (it changed since, or other flags read it): \
             make the plan again",
            loaded.name,
            dir.display()
        ));
    }
    let files = Plan::files(&dir, index);
    let id = plan.id();
    // The task's command line: this one, or with `--resume`, the one that began it.
    let (command_line, here): (Vec<OsString>, PathBuf) = match &resumed {
        Some(c) => (c.caller.args.iter().skip(1).cloned().collect(), c.caller.dir.clone()),
        None => (
            std::env::args_os().skip(1).collect(),
            std::env::current_dir().map_err(|e| format!("cannot tell the current directory: {e}"))?,
        ),
    };
    let command = command_fingerprint(&command_line, &here);
    if resumed.is_none()
        && let Ok(Some(tile)) = read_tile(&id, &task, &files.image)
        && tile.done()
        && tile.command == command
    {
        eprintln!("task {index}: done already, by the same command line -> {}", files.image.display());
        return Ok(());
    }
    if args.steps.is_none() {
        // A conventional tile: rendered as without a session, its rows journaled.
        let job = TileJob { dir, plan, id, task, files, command, written: Cell::new(0) };
        return conventional(&args, &loaded, job, &command_line, &here);
    }
    let Area::Window(window) = task.area else {
        return Err(format!(
            "--steps: task {index}'s tile is interleaved rows, and a session refines cells of a rectangle: \
             make the plan with --rects"
        ));
    };
    let resumed = match resumed {
        Some(r) => Some(r),
        None => taken_up(&files, &command_line, &here),
    };
    let encoding = EncodingArg::or_scene(args.encoding, plan.encoding);
    let (w, h) = window.size;
    // A wrong address is refused before any work, as in every render, though a
    // tile's steps go to its file and not to tev.
    let _display = match &args.display_server {
        Some(address) => Some(crate::load::display_server(address, &loaded.name, (w, h))?),
        None => None,
    };
    eprintln!("task {index} of {}: frame {}, tile {} ({window})", plan.tasks(), task.frame, task.tile);
    let job = TileJob { dir, plan, id, task, files, command, written: Cell::new(0) };
    let steps = args.steps.as_deref().expect("a session's tile has steps");
    let changes = parse_steps(steps).map_err(|e| format!("--steps: {e}"))?;
    job.check_steps(&changes)?;
    let run = Run {
        args: &args,
        loaded: &loaded,
        encoding,
        window,
        changes,
        resumed,
        checkpoint: Some(job.files.checkpoint.clone()),
        reference: Reference::Rendered,
    };
    session::run(run, &mut TileSink { job, encoding })
}

/// A session's tile: the tile file after each step, and its `stats.json`.
struct TileSink {
    job: TileJob,
    encoding: Encoding,
}

impl Sink for TileSink {
    fn step(&mut self, step: Step) -> Result<(), String> {
        let Step { session, report, reference, table, rows, steps } = step;
        let image = session.image();
        let quality = reference.map(|r| compare_rgb8(r, &image.to_rgb8(self.encoding), image.width, image.height));
        println!("{}", table.row(report, quality));
        self.job.write(image, session.steps_done(), steps)?;
        rows.push(Row::new(report, self.job.image_name(), session, quality));
        Ok(())
    }

    fn finish(&mut self, end: Summary) -> Result<(), String> {
        if self.job.written() < end.steps {
            // Every step was done before this run: its image again, from the checkpoint.
            self.job.write(end.session.image(), end.session.steps_done(), end.steps)?;
        }
        write_json(&self.job.files.stats, &end.stats())?;
        eprintln!("{}: {} steps -> {}", end.loaded.name, end.steps, self.job.describe());
        Ok(())
    }

    /// The finished tile is the task's result: no last checkpoint, and the
    /// earlier ones go (after any still being written).
    fn close(&mut self, checkpoints: Checkpoints, _: &mut Session, _: &[Row]) -> Result<(), String> {
        checkpoints.finish()?;
        self.job.finished()
    }
}

/// A task without `--steps`: the tile rendered as a plain render renders (a
/// session to be saved whole ran 1.25-1.5x that), its finished rows journaled
/// to the task's checkpoint file, which a run of the same command line resumes.
fn conventional(
    args: &RenderArgs,
    loaded: &crate::load::Loaded,
    job: TileJob,
    command_line: &[OsString],
    here: &Path,
) -> Result<(), String> {
    let area = job.task.area;
    let path = job.files.checkpoint.clone();
    let scene = scene_fingerprint(&loaded.scene);
    let journal = match crate::journal::is_journal(&path).then(|| crate::journal::open(&path)) {
        Some(Ok(j)) if j.header.args.get(1..) == Some(command_line) && j.header.dir == here => {
            eprintln!("resuming: {} of {} rows done", j.rows_done(), area.size().1);
            Some(j)
        }
        Some(Ok(_)) | None if path.exists() => {
            eprintln!("crescendo: warning: {}: left by another command line; the task starts anew", path.display());
            None
        }
        Some(Err(e)) => {
            eprintln!("crescendo: warning: {e}; the task starts anew");
            None
        }
        _ => None,
    };
    let header = crate::journal::Header {
        version: crescendo_session::CHECKPOINT_VERSION.into(),
        scene,
        args: std::iter::once(OsString::from("crescendo")).chain(command_line.iter().cloned()).collect(),
        dir: here.to_path_buf(),
        size: area.size(),
    };
    if journal.as_ref().is_some_and(|j| j.header.scene != scene || j.header.size != area.size()) {
        return Err(format!("{}: made from another scene than {}, or another tile", path.display(), loaded.name));
    }
    eprintln!(
        "task {} of {}: frame {}, tile {} ({})",
        job.task.index,
        job.plan.tasks(),
        job.task.frame,
        job.task.tile,
        area
    );
    let build_start = std::time::Instant::now();
    let aggregate = crescendo_accel::Aggregate::build(&loaded.scene);
    let build_time = build_start.elapsed();
    let tracer = crescendo_tracer::Tracer::new(&loaded.scene, &aggregate, args.trace.options());
    let (image, counts) = crate::journal::render(crate::journal::Plain {
        path: path.clone(),
        every: std::time::Duration::from_secs_f64(args.checkpoint_every()),
        keep: false,
        header,
        resumed: journal,
        tracer: &tracer,
        area,
        progress: &|_| {},
    })?;
    job.write(image, 1, 1)?;
    let stats = crescendo_session::SessionStats {
        scene: loaded.name.clone(),
        width: area.size().0,
        height: area.size().1,
        parse_ms: loaded.parse_time.as_secs_f64() * 1e3,
        build_ms: build_time.as_secs_f64() * 1e3,
        steps: Vec::new(),
    };
    let mut stats = serde_json::to_value(&stats).expect("json");
    // One step, the conventional render, with what `view --farm` and `merge` read of a step.
    stats["steps"] = serde_json::json!([{
        "index": 1,
        "image": job.image_name(),
        "params": format!("depth={}", args.trace.depth),
        "rays": counts,
    }]);
    write_json(&job.files.stats, &stats)?;
    crate::report::print_counts(&counts);
    eprintln!("{}: 1 steps -> {}", loaded.name, job.describe());
    job.finished()
}

/// The task's own checkpoint, when a run of the same command line left one: a
/// requeued task goes on where it stopped. One of another command line, or one
/// that does not read, is not resumed (and is replaced by this run's).
fn taken_up(files: &TaskFiles, command_line: &[OsString], here: &Path) -> Option<Checkpoint<Resume>> {
    if !files.checkpoint.exists() {
        return None;
    }
    match checkpoints::open(&files.checkpoint) {
        Ok(c) if c.caller.args.get(1..) == Some(command_line) && c.caller.dir == here => Some(c),
        Ok(_) => {
            eprintln!(
                "crescendo: warning: {}: left by another command line; the task starts anew",
                files.checkpoint.display()
            );
            None
        }
        Err(e) => {
            eprintln!("crescendo: warning: {e}; the task starts anew");
            None
        }
    }
}

/// What tells two runs of a task apart: their command line (less the program's
/// name, which differs between a node's path and another's) and directory.
fn command_fingerprint(command_line: &[OsString], dir: &Path) -> String {
    let mut bytes = Vec::new();
    for arg in command_line {
        bytes.extend_from_slice(arg.as_encoded_bytes());
        bytes.push(0);
    }
    bytes.extend_from_slice(dir.as_os_str().as_encoded_bytes());
    format!("{:016x}", xxhash_rust::xxh3::xxh3_64(&bytes))
}

impl TileJob {
    /// Steps whose root cells would not line up with the whole frame's are refused,
    /// and so are regions (a task's coordinates are its tile's, not the frame's).
    fn check_steps(&self, changes: &[ParamChange]) -> Result<(), String> {
        let align = CellSize::pixels(self.plan.align).expect("a plan's align is a power of two");
        for (k, p) in ParamsInForce::sequence(changes).iter().enumerate() {
            let Some(width) = &p.width else { continue };
            if width.cell > align {
                return Err(format!(
                    "--steps: step {}: cells of {} pixels do not line up across tiles aligned to {} pixels: \
                     make the plan with --align {} or more",
                    k + 1,
                    width.cell,
                    self.plan.align,
                    width.cell
                ));
            }
            if width.region != Region::All {
                return Err(format!("--steps: step {}: a region cannot be given to a farm's tile", k + 1));
            }
        }
        Ok(())
    }

    /// Writes the tile after `steps_done` of `steps` steps.
    fn write(&self, image: Image, steps_done: usize, steps: usize) -> Result<(), String> {
        let tile = TileImage { image, steps_done, steps, command: self.command.clone() };
        write_tile(&self.id, &self.task, &tile, &self.files.image)
            .map_err(|e| format!("{}: cannot write: {e}", self.files.image.display()))?;
        self.written.set(steps_done);
        Ok(())
    }

    /// The steps done when this run last wrote the tile (0: not yet).
    fn written(&self) -> usize {
        self.written.get()
    }

    /// The tile file's name in the plan's folder, as `stats.json` names it.
    fn image_name(&self) -> String {
        self.files.image.strip_prefix(&self.dir).unwrap_or(&self.files.image).display().to_string()
    }

    /// Once the tile has landed finished: its checkpoint is not needed any more
    /// (a run again finds the tile done), and is the largest of a task's files.
    fn finished(&self) -> Result<(), String> {
        match std::fs::remove_file(&self.files.checkpoint) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                Err(format!("{}: cannot remove: {e}", self.files.checkpoint.display()))
            }
            _ => Ok(()),
        }
    }

    fn describe(&self) -> String {
        format!("{} (task {})", self.files.image.display(), self.task.index)
    }
}
