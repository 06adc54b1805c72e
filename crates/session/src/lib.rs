//! The progressive session: the state that grows towards the final image.
//!
//! A [`Session`] holds sample points with the colour computed so far and the
//! shading-tree depth they have reached. Each step changes some parameters
//! ([`ParamChange`]) and brings the session to them, reusing everything already
//! done: deepening the tree adds levels without redoing the ones already shaded
//! (the paper's depth refinement), and lowering the depth is free.
//!
//! In *pixel mode* (the start) there is one point per pixel centre. The first step
//! that names a width parameter ([`WidthParams`]: `cell`, `min-cell`, `tolerance`,
//! `inclusion`, `region`) puts the session in *cell mode* for good: the points are the
//! corners of image cells on a lattice, split where the image is not homogeneous or
//! may hide an object (the paper's width refinement, in `cells/`), each pixel
//! reconstructed from its cell. The command line's `--steps` and the viewer drive the
//! same API.
//!
//! A step runs at once ([`Session::step`]) or incrementally, which is what an
//! interactive caller wants: [`Session::begin`] sets the parameters (a lower depth
//! shows at once), [`Session::run`] works in bounded batches and after each hands a
//! [`Progress`] (the pixels that changed, the rays so far) to a callback that says
//! whether to go on ([`Flow`]). A step stopped between batches leaves the session
//! consistent; the next `run` continues it, and a new `begin` starts from what it did.
//!
//! ```no_run
//! # fn frame(session: &mut crescendo_session::Session, deadline: std::time::Instant) {
//! use crescendo_session::{Flow, PixelRect, parse_steps};
//! session.begin(&parse_steps("depth=3").unwrap()[0]);
//! let mut changed = PixelRect::EMPTY;
//! let finished = session.run(&mut |p| {
//!     changed = changed.union(p.changed);
//!     if std::time::Instant::now() < deadline { Flow::Continue } else { Flow::Stop }
//! });
//! // Show `changed` of session.image(); call run again next frame unless `finished`.
//! # }
//! ```
//!
//! Modules, in data-flow order: `params` (what a step asks), `store` (the points and
//! what each keeps), `kept_rays` (the rays kept for the next level), `walk` (shading
//! levels of the store in batches), `session` (the API, pixel and cell mode, depth),
//! `cells` (cell mode: the paper's width refinement, and `auto`'s refinement by
//! priority), `control` (what an incremental caller sees), `stats` (`stats.json`),
//! `checkpoint` (the session saved whole).
#![warn(missing_docs)]

mod cells;
mod checkpoint;
mod control;
pub mod journal;
mod kept_rays;
mod params;
mod session;
mod stats;
mod store;
mod walk;

pub use cells::{AutoReport, RefinementCounts, Stop};
pub use checkpoint::{
    Checkpoint, CheckpointError, Committed, FORMAT as CHECKPOINT_FORMAT, JournalFile, VERSION as CHECKPOINT_VERSION,
    scene_fingerprint,
};
pub use control::{Flow, PixelRect, Progress};
pub use crescendo_tracer::MAX_DEPTH;
pub use params::{
    DEFAULT_TOLERANCE, DepthParams, InclusionTest, Limit, ParamChange, ParamError, ParamsInForce, Reconstruction,
    Region, SizeError, StepsError, WidthParams, check_for_image, parse_bytes, parse_steps,
};
pub use session::{Session, SessionMemory};
pub use stats::{SessionStats, StepMode, StepReport, StepStats};
