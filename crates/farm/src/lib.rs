//! crescendo on a render farm, with files as the interface and the farm's own
//! scheduler (Slurm, Kubernetes) doing the scheduling.
//!
//! [`Plan`] cuts a frame, or each frame of an animation, into tiles: interleaved
//! whole rows, tile `k` of `n` every `n`-th row from row `k` ([`interleave`]),
//! which cost alike whatever the estimate says; or, for tasks that run
//! sessions, rectangles of whole `align`-pixel blocks ([`balance`]), as even in
//! cost as a cheap coarse trace's rays ([`CostMap::measure`]) can tell. Each
//! task, one frame's tile, renders its [`Area`], whose pixels get exactly the
//! whole frame's rays (a session over a rectangle's
//! [`Window`](crescendo_film::Window)), and leaves a [tile file](write_tile)
//! after every step.
//! [`merge`] puts together whatever tiles exist: a frame grows on the farm as a
//! session's image does on one machine.
#![warn(missing_docs)]

mod cost;
mod error;
mod merge;
mod plan;
mod tile;
mod tiling;

pub use cost::CostMap;
pub use error::{FarmError, PlanProblem, TileProblem};
pub use merge::{Merged, TileState, merge};
pub use plan::{Area, Frame, PLAN_FILE, Plan, Task, TaskFiles, relative_to};
pub use tile::{TileImage, read_tile, write_tile};
pub use tiling::{Tile, TilingError, balance, interleave};
