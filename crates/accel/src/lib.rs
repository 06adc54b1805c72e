//! The acceleration structure: every scene primitive, prepared for fast ray
//! intersection, under one 8-wide BVH (obvhs builds it as a CWBVH; `nodes` holds
//! its child boxes in `f32`).
//!
//! Polygons are triangulated when the aggregate is built, so the hot loop sees
//! only triangles, spheres and cones. One-sided primitives cull back-face hits
//! inside the intersection routines, for closest-hit and shadow queries alike.
#![warn(missing_docs)]

mod aggregate;
mod candidates;
mod leaf;
mod leaf_packets;
mod nodes;
mod packet;
mod ploc;
mod polygon;
mod pyramid;
mod shapes;
mod surfaces;
mod traversal;

pub use aggregate::{Aggregate, AggregateInfo, Hit, SurfaceHit, SurfaceShape};
pub use candidates::{Candidate, CornerHit, PyramidContents};
pub use obvhs::ray::Ray;
pub use polygon::triangulate;
pub use pyramid::Pyramid;
pub use shapes::Sidedness;
pub use surfaces::surfaces;
