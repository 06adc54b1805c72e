//! What commands print: progress on stderr, timings and ray counts at the end.
use crescendo_tracer::RayCounts;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::time::Duration;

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
