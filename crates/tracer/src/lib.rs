//! The Whitted tracer: camera rays, the shading tree, and a count of every ray.
//!
//! A sample's *shading tree* is its eye ray and all the reflected and
//! transmitted rays it spawns; level 1 is the eye ray's hit. [`Tracer`] walks
//! the trees of a run of samples level by level, each level's rays traced
//! together, and counts each ray by [`RayKind`]. [`render()`] traces a whole
//! image in parallel, a row a run, identically for any thread count.
#![warn(missing_docs)]

mod camera;
mod counts;
mod levels;
mod render;
mod shade;
mod shadow_cache;
mod tracer;

pub use camera::CameraRays;
pub use counts::{RayCounts, RayKind};
pub use levels::{Eye, EyeHit, LevelWalk, MAX_DEPTH, PendingRay, SampleWalk, TRACKED_LEVELS};
pub use render::{SampleGrid, render, render_window, trace_grid};
pub use shade::{Bounce, Meets};
pub use shadow_cache::ShadowCache;
pub use tracer::{TraceOptions, Tracer};
