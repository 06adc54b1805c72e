//! `crescendo`: the command line. It parses flags and calls the library crates;
//! no rendering logic lives here.

mod args;
mod checkpoints;
mod commands;
mod journal;
mod load;
mod report;
mod snapshot;

use std::process::ExitCode;

fn main() -> ExitCode {
    // Like other Unix filters, end quietly when the reader of our output goes away
    // (`crescendo stats … | head`) instead of failing to print.
    #[cfg(unix)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = args::Cli::parse_checked();
    if let Some(n) = cli.threads()
        && let Err(e) = rayon::ThreadPoolBuilder::new().num_threads(n).build_global()
    {
        eprintln!("crescendo: error: cannot start {n} threads: {e}");
        return ExitCode::FAILURE;
    }
    match commands::run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("crescendo: error: {message}");
            ExitCode::FAILURE
        }
    }
}
