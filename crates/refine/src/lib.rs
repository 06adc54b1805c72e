//! Width refinement, the paper's section 3: the image as square *cells* whose corners
//! are traced, each pixel interpolated from the corners of its cell, and cells split
//! where the image needs more points. This crate holds the building blocks; the
//! session decides which cells to split and traces the points.
//!
//! # Lattice positions
//!
//! Sample points live on a lattice of 1/8 pixel ([`LATTICE_PER_PIXEL`]), at integer
//! positions *offset by half a pixel*: position `(x, y)` is film position
//! `(x / 8 + 0.5, y / 8 + 0.5)`, so position `(8i, 8j)` is the centre of pixel `(i, j)`.
//! The offset is what makes `min-cell=1, tolerance=0` *equal* the conventional
//! render: once every cell is one pixel, the corners are exactly the pixel centres
//! (the same `f32` film positions, hence the same eye rays) and pixel `(i, j)` is the
//! colour of the point at its centre, not a blend of four. (Without the offset the
//! corners of one-pixel cells would be pixel *corners*, and each pixel the average of
//! four samples: a slightly blurred image, never the conventional one.) Below a pixel,
//! cells of 1/2, 1/4 and 1/8 pixel tile each pixel's square exactly, since pixel
//! edges fall on the lattice at `8i +- 4`.
//!
//! # The cells: [`Lattice`]
//!
//! Root cells of side `cell=S` (a [`CellSize`], a power of two of lattice units), the
//! *tiles*, cover the image from the centre of pixel `(0, 0)`, `ceil(W / S) x ceil(H /
//! S)` of them, reaching past the right and bottom edges (corners outside the image
//! are ordinary film positions). A cell of level `L` is `(L, i, j)`, of side `S /
//! 2^L`; it is implicit: [`Lattice::split`] sets one byte, and its corners, children
//! and the leaf at a position are index arithmetic. Sample points live in *slots*, a
//! dense grid at the spacing of the finest cell: a caller keeps its per-point data
//! in plain vectors indexed by slot, and a split's new points are the slots of
//! [`Lattice::split_sites`] that held none. Cells and slots are numbered tile by
//! tile, so that passes over tiles work on disjoint ranges, in parallel.
//!
//! The homogeneity test needs *every* known point on a cell's boundary, including
//! those finer neighbours made along shared edges: [`Lattice::boundary`] lists the
//! slots of its edges, and the caller keeps those that hold points.
//!
//! # The tests
//!
//! - [`homogeneity`]: per channel `((max - min) / (max + min))^2`, summed, against the
//!   tolerance; homogeneous iff strictly below it, so tolerance 0 splits everything.
//! - [`inclusion`]: for a homogeneous cell, the accel crate's pyramid query
//!   ([`crescendo_accel::Aggregate::query_pyramid`]) lists the primitives that may lie
//!   in the eye-and-cell pyramid; [`inclusion_test`] splits the cell unless there are
//!   none, or one convex object covers the cell (all four corner rays hit it,
//!   figure 1.d) and the rest lie behind it.
//! - [`secondary`]: for a cell one object covers, whether anything may lie in the
//!   rays its surface sends on (shadow rays to each light, reflected rays), which the
//!   paper's test cannot see: [`secondary_test`].
//!
//! # Priorities: [`priority`]
//!
//! For the automatic mode, the estimated error a split or one more shading level
//! would remove, and its cost in rays, in units that let the two compete.
//!
//! # Reconstruction: [`reconstruct()`]
//!
//! A pixel is point-sampled, the bilinear interpolation at its centre of the leaf
//! containing it, unless a sub-pixel leaf lies in its square: then it is the
//! area-weighted mean of the piecewise-bilinear image over the square (each sub-pixel
//! cell counting the mean of its corners). See [`reconstruct`](mod@reconstruct) for the
//! details and the one border case. The edge-aware rule ([`edges`]) draws the edge
//! between two surfaces where the pixels' own eye hits place it.
#![warn(missing_docs)]

pub mod bits;
pub mod edges;
pub mod homogeneity;
pub mod inclusion;
pub mod interpolate;
pub mod lattice;
pub mod priority;
pub mod reconstruct;
pub mod secondary;

pub use bits::Bits;
pub use crescendo_accel::CornerHit;
pub use edges::{Label, Labels};
pub use homogeneity::{ColorRange, inhomogeneity, is_homogeneous, within_tolerance};
pub use inclusion::{Inclusion, covering_object, inclusion_test};
pub use interpolate::{Colors, bilinear};
pub use lattice::{Cell, CellId, CellSize, LATTICE_PER_PIXEL, Lattice, LatticeError, Slot};
pub use priority::{Estimate, next_level, split_gain};
pub use reconstruct::{Rule, reconstruct, reconstruct_blocks};
pub use secondary::{Held, Lighting, Obstacles, Reach, Sends, secondary_test};
