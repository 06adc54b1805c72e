//! How a caller runs a step incrementally: the session works in bounded batches and,
//! after each, reports what changed and asks whether to go on
//! ([`crate::Session::run`]).
use crescendo_tracer::RayCounts;
use serde::Serialize;

/// What the caller says after a batch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    /// Go on with the step.
    Continue,
    /// Stop here: the session stays consistent, its image shows everything done so
    /// far, and the next [`crate::Session::run`] continues from there.
    Stop,
}

/// A rectangle of pixels, `x0..x1` by `y0..y1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct PixelRect {
    /// The first column.
    pub x0: u32,
    /// The first row.
    pub y0: u32,
    /// The column past the last (`x0` or less: empty).
    pub x1: u32,
    /// The row past the last (`y0` or less: empty).
    pub y1: u32,
}

impl PixelRect {
    /// No pixel; the identity of [`PixelRect::union`].
    pub const EMPTY: PixelRect = PixelRect { x0: 0, y0: 0, x1: 0, y1: 0 };

    /// Every pixel of a `width` x `height` image.
    pub fn whole(width: u32, height: u32) -> PixelRect {
        PixelRect { x0: 0, y0: 0, x1: width, y1: height }
    }

    /// Whether it holds no pixel.
    pub fn is_empty(&self) -> bool {
        self.x0 >= self.x1 || self.y0 >= self.y1
    }

    /// The smallest rectangle holding both.
    pub fn union(self, other: PixelRect) -> PixelRect {
        match (self.is_empty(), other.is_empty()) {
            (true, _) => other,
            (_, true) => self,
            _ => PixelRect {
                x0: self.x0.min(other.x0),
                y0: self.y0.min(other.y0),
                x1: self.x1.max(other.x1),
                y1: self.y1.max(other.y1),
            },
        }
    }
}

/// What a batch did, as the step's callback sees it.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// The pixels of [`crate::Session::image`] the batch may have changed: every
    /// other pixel is as it was before the batch.
    pub changed: PixelRect,
    /// Rays the step has cast so far.
    pub rays: RayCounts,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_union_ignores_empty_rectangles() {
        let a = PixelRect { x0: 2, y0: 3, x1: 5, y1: 4 };
        let b = PixelRect { x0: 0, y0: 6, x1: 1, y1: 9 };
        assert_eq!(a.union(PixelRect::EMPTY), a);
        assert_eq!(PixelRect::EMPTY.union(b), b);
        assert_eq!(a.union(b), PixelRect { x0: 0, y0: 3, x1: 5, y1: 9 });
        assert!(PixelRect { x0: 4, y0: 0, x1: 4, y1: 9 }.is_empty());
    }
}
