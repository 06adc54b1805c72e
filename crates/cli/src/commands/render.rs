use super::steps::Output;
use crate::args::{EncodingArg, ExrArg, RenderArgs};
use crate::checkpoints::{self, Resume, Resumed};
use crate::journal;
use crate::load::{Loaded, check_memory, image_size, load_scene, memory_limit};
use crate::report::{print_counts, progress_bar, seconds};
use crescendo_accel::Aggregate;
use crescendo_film::Window;
use crescendo_film::{Encoding, ExrPrecision, Image, OutputFormat, write_image};
use crescendo_session::Checkpoint;
use crescendo_tev::DisplayServer;
use crescendo_tracer::{RayCounts, SampleGrid, Tracer, render};
use std::time::{Duration, Instant};

pub fn run(args: RenderArgs) -> Result<(), String> {
    let Some(path) = &args.resume else {
        return run_render(args, None, None);
    };
    let (first, checkpoint, journal) = if journal::is_journal(path) {
        let journal = journal::open(path)?;
        let first = checkpoints::render_args(path, &journal.header.args, &journal.header.dir)?;
        (first, None, Some(journal))
    } else {
        let Resumed { args: first, checkpoint } = checkpoints::read(path)?;
        (first, Some(checkpoint), None)
    };
    // The first run's thread count, unless one is given anew.
    if let (None, Some(n)) = (args.image.threads, first.image.threads)
        && let Err(e) = rayon::ThreadPoolBuilder::new().num_threads(n).build_global()
    {
        return Err(format!("cannot start {n} threads: {e}"));
    }
    run_render(first, checkpoint, journal)
}

fn run_render(
    args: RenderArgs,
    resumed: Option<Checkpoint<Resume>>,
    journal: Option<journal::Journal>,
) -> Result<(), String> {
    if args.checkpoint_every.is_some() && args.checkpoint.is_none() && args.plan.is_none() {
        return Err("--checkpoint-every needs --checkpoint FILE (or --plan)".into());
    }
    if args.plan.is_some() {
        return super::tile::run(args, resumed);
    }
    let total = Instant::now();
    let precision = match args.exr {
        ExrArg::Half => ExrPrecision::Half,
        ExrArg::Float => ExrPrecision::Float,
    };
    // Checked before any work, so a typo costs nothing.
    let format = OutputFormat::from_path(&args.output, Encoding::Linear, precision)
        .ok_or_else(|| format!("{}: expected an output ending in .png or .exr", args.output.display()))?;

    let loaded = load_scene(&args.scene)?;
    let scene = &loaded.scene;
    let encoding = EncodingArg::or_scene(args.encoding, scene.encoding);
    let format = match format {
        OutputFormat::Png(_) => OutputFormat::Png(encoding),
        exr => exr,
    };
    let (width, height) = image_size(args.image.size, &loaded)?;
    if args.steps.is_none() && resumed.is_none() {
        // The float image, and its 8-bit or half-float copy as it is written;
        // journaled, its rows apart before they make the image.
        let journaled = args.checkpoint.is_some() as u64;
        let need = |w: u32, h: u32| w as u64 * h as u64 * ((12 + 6) * (1 + args.corners as u64) + 12 * journaled);
        check_memory((width, height), memory_limit(args.image.max_memory), need)?;
    }
    // Connected before any work, so that a wrong address costs nothing.
    let mut display = match &args.display_server {
        Some(address) => Some(crate::load::display_server(address, &loaded.name, (width, height))?),
        None => None,
    };
    let window = Window::whole(width, height);
    if args.steps.is_some() {
        return super::steps::run(&args, Output::Steps, &loaded, encoding, display, resumed, window);
    }
    if resumed.is_some() {
        // A plain render's checkpoint of an earlier crescendo, a session's.
        return super::steps::run(&args, Output::Image(format), &loaded, encoding, display, resumed, window);
    }
    let fingerprint = crescendo_session::scene_fingerprint(scene);
    let journaled = match (&args.checkpoint, journal) {
        (Some(path), journal) => {
            if let Some(j) = &journal {
                if j.header.scene != fingerprint {
                    let name = &loaded.name;
                    return Err(format!(
                        "{}: made from another scene than {name}, or it changed since",
                        path.display()
                    ));
                }
                if j.header.size != (width, height) {
                    let ((w, h), path) = (j.header.size, path.display());
                    return Err(format!("{path}: made at {w}x{h}, not {width}x{height}"));
                }
                eprintln!("resuming: {} of {height} rows done", j.rows_done());
            }
            let header = match &journal {
                Some(j) => j.header.clone(),
                None => journal::Header {
                    version: crescendo_session::CHECKPOINT_VERSION.into(),
                    scene: fingerprint,
                    args: std::env::args_os().collect(),
                    dir: std::env::current_dir().map_err(|e| format!("cannot tell the current directory: {e}"))?,
                    size: (width, height),
                },
            };
            Some((path.clone(), header, journal))
        }
        (None, _) => None,
    };
    let (journaled, resumed_rows) = match journaled {
        Some((path, header, rows)) => (Some((path, header)), rows),
        None => (None, None),
    };

    let build_start = Instant::now();
    let aggregate = Aggregate::build(scene);
    let build_time = build_start.elapsed();

    let options = args.trace.options();
    let tracer = Tracer::new(scene, &aggregate, options);
    let grid = if args.corners { SampleGrid::PixelCorners } else { SampleGrid::PixelCentres };
    let bar = progress_bar(height as u64 + u64::from(args.corners));
    let trace_start = Instant::now();
    let (image, counts) = match &journaled {
        Some((path, header)) => journal::render(journal::Plain {
            path: path.clone(),
            every: Duration::from_secs_f64(args.checkpoint_every()),
            keep: args.keep_checkpoint,
            header: header.clone(),
            resumed: resumed_rows,
            tracer: &tracer,
            window,
            progress: &|n| bar.inc(n),
        })?,
        None => render(&tracer, width, height, grid, &|n| bar.inc(n)),
    };
    let trace_time = trace_start.elapsed();
    bar.finish_and_clear();

    let times = Times { total, build: build_time, trace: trace_time };
    finish(&args, &loaded, &image, format, display.as_mut(), times, &counts)?;
    if let Some((path, ..)) = &journaled {
        journal::finish(path, args.keep_checkpoint);
    }
    Ok(())
}

/// How long a render's phases took, and when it began.
pub struct Times {
    pub total: Instant,
    pub build: Duration,
    pub trace: Duration,
}

/// Shows the finished image in tev if asked, writes it to `-o`, and prints what
/// the render did: the end of every render, with or without a session.
pub fn finish(
    args: &RenderArgs,
    loaded: &Loaded,
    image: &Image,
    format: OutputFormat,
    display: Option<&mut DisplayServer>,
    times: Times,
    counts: &RayCounts,
) -> Result<(), String> {
    if let Some(tev) = display {
        tev.show(image).map_err(|e| format!("--display-server: {e}"))?;
    }
    let write_start = Instant::now();
    write_image(image, &args.output, format).map_err(|e| format!("{}: cannot write: {e}", args.output.display()))?;
    let write_time = write_start.elapsed();
    eprintln!(
        "{}: {}x{}, depth {}, {} threads -> {}",
        loaded.name,
        image.width,
        image.height,
        args.trace.depth,
        rayon::current_num_threads(),
        args.output.display()
    );
    eprintln!(
        "time: parse {}, build {}, trace {}, write {}, total {}",
        seconds(loaded.parse_time),
        seconds(times.build),
        seconds(times.trace),
        seconds(write_time),
        seconds(times.total.elapsed())
    );
    print_counts(counts);
    Ok(())
}
