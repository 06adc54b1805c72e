//! The progressive session: the state that grows towards the final image.
//!
//! A [`Session`] holds one sample point per pixel with the colour computed so far
//! and the shading-tree depth it has reached. Each step changes some
//! [`Params`] and brings the session to them, reusing everything already done:
//! deepening the tree adds levels without redoing the ones already shaded
//! (the paper's depth refinement), and lowering the depth is free.
//! The command line's `--steps` and the viewer drive the same API.

mod params;
mod pending;
mod session;

pub use params::{ParamChange, Params, parse_bytes, parse_steps};
pub use crescendo_tracer::MAX_DEPTH;
pub use session::{Session, StepReport};
