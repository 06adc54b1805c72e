//! A pixel's value from sample points, as both reconstructions share it: the
//! bilinear blend of a cell's corners, and a point's colour looked up by slot.
use crate::lattice::Slot;
use glam::Vec3;

/// The bilinear interpolation of a cell's corners (top-left, top-right, bottom-right,
/// bottom-left) at fractions `(fx, fy)` of its side. Exact at the corners.
#[inline]
pub fn bilinear(c: [Vec3; 4], fx: f32, fy: f32) -> Vec3 {
    if fx == 0.0 && fy == 0.0 {
        return c[0];
    }
    let top = c[0] * (1.0 - fx) + c[1] * fx;
    let bottom = c[3] * (1.0 - fx) + c[2] * fx;
    top * (1.0 - fy) + bottom * fy
}

/// What the points give a reconstruction: each used slot's colour.
pub type Colors<'a> = &'a (dyn Fn(Slot) -> Vec3 + Sync);
