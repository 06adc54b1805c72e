//! What a `render` does, decided once from its flags (and, with `--resume`, from
//! the flags of the render it takes up): the flags say how, the [`Job`] says what.
use crate::args::{ExrArg, RenderArgs};
use crate::checkpoints::{self, Resume, Resumed};
use crate::journal::{self, Journal};
use crescendo_film::{Encoding, ExrPrecision, OutputFormat};
use crescendo_session::Checkpoint;

/// One render's work, and the output it goes to.
pub enum Job {
    /// A conventional render into `-o`, its finished rows journaled to
    /// `--checkpoint` when one is given (and `journal` the rows an earlier run
    /// left, with `--resume`).
    Image { args: RenderArgs, format: OutputFormat, journal: Option<Journal> },
    /// `--steps`: a progressive session, its step images and `stats.json` in `--out-dir`.
    Steps { args: RenderArgs, resumed: Option<Checkpoint<Resume>> },
    /// `--plan DIR --tile I`: one task of a farm's plan, its tile in the plan's folder.
    Tile { args: RenderArgs, resumed: Option<Checkpoint<Resume>> },
}

impl Job {
    /// The job of `args`: with `--resume`, that of the render it takes up. Flags
    /// that cannot go together are refused here, before any work.
    pub fn decide(args: RenderArgs) -> Result<Job, String> {
        let (args, resumed, journal) = match &args.resume {
            None => (args, None, None),
            Some(path) => {
                let (first, resumed, journal) = if journal::is_journal(path) {
                    let journal = journal::open(path)?;
                    let first = checkpoints::render_args(path, &journal.header.args, &journal.header.dir)?;
                    (first, None, Some(journal))
                } else {
                    let Resumed { args: first, checkpoint } = checkpoints::read(path)?;
                    // Only a `--steps` session or a farm's task keeps a session's checkpoint.
                    if first.steps.is_none() && first.plan.is_none() {
                        return Err(format!("{}: a session's checkpoint of a render without --steps", path.display()));
                    }
                    (first, Some(checkpoint), None)
                };
                // The first run's thread count, unless one is given anew.
                if let (None, Some(n)) = (args.image.threads, first.image.threads)
                    && let Err(e) = rayon::ThreadPoolBuilder::new().num_threads(n).build_global()
                {
                    return Err(format!("cannot start {n} threads: {e}"));
                }
                (first, resumed, journal)
            }
        };
        if args.checkpoint_every.is_some() && args.checkpoint.is_none() && args.plan.is_none() {
            return Err("--checkpoint-every needs --checkpoint FILE (or --plan)".into());
        }
        if args.plan.is_some() {
            return Ok(Job::Tile { args, resumed });
        }
        // Checked before any work, so a typo costs nothing.
        let format = output_format(&args)?;
        Ok(match args.steps.is_some() {
            true => Job::Steps { args, resumed },
            // A journal is kept only where the render still checkpoints.
            false => {
                let journal = journal.filter(|_| args.checkpoint.is_some());
                Job::Image { args, format, journal }
            }
        })
    }
}

/// The format `-o` names, its PNG encoding linear until the scene's is known
/// ([`with_encoding`]).
fn output_format(args: &RenderArgs) -> Result<OutputFormat, String> {
    let precision = match args.exr {
        ExrArg::Half => ExrPrecision::Half,
        ExrArg::Float => ExrPrecision::Float,
    };
    OutputFormat::from_path(&args.output, Encoding::Linear, precision)
        .ok_or_else(|| format!("{}: expected an output ending in .png or .exr", args.output.display()))
}

/// `format` with the PNG encoding the render writes in.
pub fn with_encoding(format: OutputFormat, encoding: Encoding) -> OutputFormat {
    match format {
        OutputFormat::Png(_) => OutputFormat::Png(encoding),
        exr => exr,
    }
}
