//! The acceleration structure: every scene primitive, prepared for fast ray
//! intersection, under one 8-wide compressed BVH (obvhs's CWBVH).
//!
//! Polygons are triangulated when the aggregate is built, so the hot loop sees
//! only triangles, spheres and cones. One-sided primitives cull back-face hits
//! inside the intersection routines, for closest-hit and shadow queries alike.

mod aggregate;
mod frustum;
mod leaf_packets;
mod node_test;
mod polygon;
mod shapes;
mod traversal;

pub use aggregate::{Aggregate, AggregateInfo, Hit, SurfaceHit};
pub use frustum::{Candidate, CornerHit, Pyramid, PyramidContents};
pub use obvhs::ray::Ray;
pub use polygon::triangulate;
pub use shapes::Sidedness;
