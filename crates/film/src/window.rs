//! Which pixels of a frame an image holds.
use serde::{Deserialize, Serialize};
use std::fmt;

/// Which part of the camera's frame an image shows: all of it, or a tile, whose
/// pixels get exactly the rays the whole frame's pixels get (so tiles rendered
/// apart put together the whole frame's image, bit for bit).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Window {
    /// The whole frame's size, which sets the field of view's scale.
    pub frame: (u32, u32),
    /// The image's top-left pixel in the frame.
    pub origin: (u32, u32),
    /// The image's size.
    pub size: (u32, u32),
}

impl Window {
    /// The whole `width x height` frame.
    pub const fn whole(width: u32, height: u32) -> Window {
        Window { frame: (width, height), origin: (0, 0), size: (width, height) }
    }

    /// The `size` tile at `origin` of a `frame`, if it lies inside it and is not empty.
    pub fn tile(frame: (u32, u32), origin: (u32, u32), size: (u32, u32)) -> Option<Window> {
        let fits = |o: u32, s: u32, f: u32| s > 0 && o.checked_add(s).is_some_and(|end| end <= f);
        (fits(origin.0, size.0, frame.0) && fits(origin.1, size.1, frame.1)).then_some(Window { frame, origin, size })
    }

    /// Whether the window is the whole frame.
    pub fn is_whole(&self) -> bool {
        self.origin == (0, 0) && self.size == self.frame
    }
}

impl fmt::Display for Window {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{}x{}", self.size.0, self.size.1)?;
        if !self.is_whole() {
            let (x, y) = self.origin;
            write!(f, " at ({x}, {y}) of {}x{}", self.frame.0, self.frame.1)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_lie_inside_their_frame() {
        assert!(Window::tile((64, 64), (32, 0), (32, 64)).is_some());
        assert!(Window::tile((64, 64), (33, 0), (32, 64)).is_none());
        assert!(Window::tile((64, 64), (0, 0), (0, 64)).is_none());
        assert!(Window::tile((64, 64), (u32::MAX, 0), (2, 64)).is_none());
        assert_eq!(Window::whole(8, 4).to_string(), "8x4");
        assert_eq!(Window::tile((64, 64), (32, 16), (32, 8)).unwrap().to_string(), "32x8 at (32, 16) of 64x64");
    }
}
