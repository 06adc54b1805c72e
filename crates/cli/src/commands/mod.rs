mod bench_rays;
mod checkpoint;
mod convert;
mod diff;
mod info;
mod merge;
mod plan;
mod render;
mod stats;
mod surfaces;
mod view;

use crate::args::Command;

pub fn run(command: Command) -> Result<(), String> {
    match command {
        Command::Render(a) => render::run(a),
        Command::Info(a) => info::run(a),
        Command::Stats(a) => stats::run(a),
        Command::BenchRays(a) => bench_rays::run(a),
        Command::Diff(a) => diff::run(a),
        Command::Checkpoint(a) => checkpoint::run(a),
        Command::Convert(a) => convert::run(a),
        Command::View(a) => view::run(a),
        Command::Plan(a) => plan::run(a),
        Command::Merge(a) => merge::run(a),
        Command::Surfaces(a) => surfaces::run(a),
    }
}
