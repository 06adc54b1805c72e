//! What commands print: progress on stderr, timings and ray counts at the end;
//! and a render's end, its one image written and what it did printed.
use crate::args::RenderArgs;
use crate::load::Loaded;
use crescendo_film::{Image, OutputFormat, write_image};
use crescendo_tev::DisplayServer;
use crescendo_tracer::RayCounts;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// A bar over `len` rows, drawn only when stderr is a terminal.
pub fn progress_bar(len: u64) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::hidden());
    }
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{spinner} tracing [{bar:40}] {pos}/{len} rows, {elapsed} (eta {eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar
}

pub fn seconds(d: Duration) -> String {
    format!("{:.3}s", d.as_secs_f64())
}

pub fn print_counts(c: &RayCounts) {
    eprintln!(
        "rays: eye {} (hit {}), reflected {}, transmitted {}, shadow {}, retraced {}, total {}",
        c.eye,
        c.eye_hit,
        c.reflected,
        c.transmitted,
        c.shadow,
        c.retraced,
        c.total()
    );
}

/// How long a render's phases took, and when it began.
pub struct Times {
    pub total: Instant,
    pub build: Duration,
    pub trace: Duration,
}

/// Shows the finished image in tev if asked, writes it to `-o`, and prints what
/// the render did: the end of every render of one image, with or without a session.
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
