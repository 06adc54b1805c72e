//! A render whose output is one image in `-o`: a conventional render, its rows
//! journaled with `--checkpoint`.
use crate::args::RenderArgs;
use crate::journal::{self, Journal};
use crate::load::Loaded;
use crate::report::{Times, finish, progress_bar};
use crescendo_accel::Aggregate;
use crescendo_film::{OutputFormat, Window};
use crescendo_tev::DisplayServer;
use crescendo_tracer::{SampleGrid, Tracer, render};
use std::time::{Duration, Instant};

/// A conventional render of the whole frame, written to `-o` as `format`;
/// with `--checkpoint`, its rows journaled as they finish (`journal`: the rows
/// an earlier run left).
pub fn conventional(
    args: &RenderArgs,
    loaded: &Loaded,
    (width, height): (u32, u32),
    format: OutputFormat,
    mut display: Option<DisplayServer>,
    journal: Option<Journal>,
) -> Result<(), String> {
    let total = Instant::now();
    let scene = &loaded.scene;
    let window = Window::whole(width, height);
    let fingerprint = crescendo_session::scene_fingerprint(scene);
    let journaled = match &args.checkpoint {
        Some(path) => {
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
            Some((path.clone(), header))
        }
        None => None,
    };

    let build_start = Instant::now();
    let aggregate = Aggregate::build(scene);
    let build_time = build_start.elapsed();

    let tracer = Tracer::new(scene, &aggregate, args.trace.options());
    let grid = if args.corners { SampleGrid::PixelCorners } else { SampleGrid::PixelCentres };
    let bar = progress_bar(height as u64 + u64::from(args.corners));
    let trace_start = Instant::now();
    let (image, counts) = match &journaled {
        Some((path, header)) => journal::render(journal::Plain {
            path: path.clone(),
            every: Duration::from_secs_f64(args.checkpoint_every()),
            keep: args.keep_checkpoint,
            header: header.clone(),
            resumed: journal,
            tracer: &tracer,
            area: crescendo_farm::Area::Window(window),
            progress: &|n| bar.inc(n),
        })?,
        None => render(&tracer, width, height, grid, &|n| bar.inc(n)),
    };
    let trace_time = trace_start.elapsed();
    bar.finish_and_clear();

    let times = Times { total, build: build_time, trace: trace_time };
    finish(args, loaded, &image, format, display.as_mut(), times, &counts)?;
    if let Some((path, _)) = &journaled {
        journal::finish(path, args.keep_checkpoint);
    }
    Ok(())
}
