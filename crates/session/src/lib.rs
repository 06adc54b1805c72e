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
//! corners of a quadtree of image cells, split where the image is not homogeneous or
//! may hide an object (the paper's width refinement, in `width.rs`), each pixel
//! reconstructed from its cell. The command line's `--steps` and the viewer drive the
//! same API.

mod auto;
mod control;
mod kept_rays;
mod params;
mod session;
mod stats;
mod store;
mod walk;
mod width;

pub use auto::{AutoReport, Stop};
pub use control::{Flow, PixelRect, Progress};
pub use crescendo_tracer::MAX_DEPTH;
pub use params::{
    DEFAULT_TOLERANCE, ParamChange, Params, ParamsInForce, Region, WidthParams, parse_bytes, parse_steps,
};
pub use session::{Session, SessionMemory, StepReport};
pub use stats::{SessionStats, StepMode, StepStats};
