//! `crescendo render`: its flags decided once into a [`Job`], the job handed to
//! the output it makes: one image (`image`), a step folder (`step_folder`) or a
//! farm's tile (`tile`); the last two, and a resumed session's image, run
//! through one session loop (`session`).
mod image;
mod job;
mod session;
mod step_folder;
mod table;
mod tile;

use crate::args::{EncodingArg, RenderArgs};
use crate::load::{Loaded, check_memory, image_size, load_scene, memory_limit};
use crescendo_film::{Encoding, Window};
use crescendo_session::parse_steps;
use crescendo_tev::DisplayServer;
use job::{Job, with_encoding};
use session::{Reference, Run};

pub fn run(args: RenderArgs) -> Result<(), String> {
    match Job::decide(args)? {
        Job::Tile { args, resumed } => tile::run(args, resumed),
        Job::Image { args, format, journal } => {
            let (frame, display) = Frame::load(&args, true)?;
            let format = with_encoding(format, frame.encoding);
            image::conventional(&args, &frame.loaded, frame.size, format, display, journal)
        }
        Job::Steps { args, resumed } => {
            let (frame, display) = Frame::load(&args, false)?;
            let mut sink = step_folder::StepFolder::new(&args, frame.encoding, display)?;
            let steps = args.steps.as_deref().expect("a step folder's job has steps");
            let reference = Reference::Kept(args.out_dir.join("reference.png"));
            let run = frame.run(&args, steps, resumed, reference)?;
            session::run(run, &mut sink)
        }
    }
}

/// The whole frame a render of the scene makes, loaded, sized and checked.
struct Frame {
    loaded: Loaded,
    encoding: Encoding,
    size: (u32, u32),
}

impl Frame {
    /// Loads the scene and sizes its image; `conventional`: checks that a render
    /// without a session fits in memory (a session checks its own). With
    /// `--display-server`, tev connected too.
    fn load(args: &RenderArgs, conventional: bool) -> Result<(Frame, Option<DisplayServer>), String> {
        let loaded = load_scene(&args.scene)?;
        let encoding = EncodingArg::or_scene(args.encoding, loaded.scene.encoding);
        let (width, height) = image_size(args.image.size, &loaded)?;
        if conventional {
            // The float image, and its 8-bit or half-float copy as it is written;
            // journaled, its rows apart before they make the image.
            let journaled = args.checkpoint.is_some() as u64;
            let need = |w: u32, h: u32| w as u64 * h as u64 * ((12 + 6) * (1 + args.corners as u64) + 12 * journaled);
            check_memory((width, height), memory_limit(args.image.max_memory), need)?;
        }
        // Connected before any work, so that a wrong address costs nothing.
        let display = match &args.display_server {
            Some(address) => Some(crate::load::display_server(address, &loaded.name, (width, height))?),
            None => None,
        };
        Ok((Frame { loaded, encoding, size: (width, height) }, display))
    }

    /// The session over the whole frame that `steps` make.
    fn run<'a>(
        &'a self,
        args: &'a RenderArgs,
        steps: &str,
        resumed: Option<crescendo_session::Checkpoint<crate::checkpoints::Resume>>,
        reference: Reference,
    ) -> Result<Run<'a>, String> {
        let changes = parse_steps(steps).map_err(|e| format!("--steps: {e}"))?;
        Ok(Run {
            args,
            loaded: &self.loaded,
            encoding: self.encoding,
            window: Window::whole(self.size.0, self.size.1),
            changes,
            resumed,
            checkpoint: args.checkpoint.clone(),
            reference,
        })
    }
}
