//! The homogeneity test (the paper's section 3.1): is a cell's boundary of one colour?
//!
//! Per channel, over all known points on the cell's boundary, `((max - min) /
//! (max + min))^2`: the squared contrast of the channel, 0 for a flat channel and 1
//! when its darkest point is black. The three channels are summed, so the measure lies
//! in `[0, 3]`, and compared with the user's tolerance. Contrast rather than a plain
//! difference makes the test relative, as the eye is: a step of 0.05 matters in a dark
//! region and hardly at all in a bright one.
use glam::Vec3;

/// The per-channel range of a set of colours, built one colour at a time so a caller
/// can feed it straight from its point store.
///
/// Channels below zero are taken as zero (colours are non-negative; this keeps the
/// denominator from vanishing or changing sign), and NaN channels are ignored.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ColorRange {
    min: Vec3,
    max: Vec3,
}

impl Default for ColorRange {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl ColorRange {
    /// The range of no colours: its [`ColorRange::measure`] is 0, and the first
    /// [`ColorRange::add`] makes it that colour's.
    pub const EMPTY: ColorRange = ColorRange { min: Vec3::INFINITY, max: Vec3::ZERO };

    /// Widens the range to hold `c` (negative channels as 0, NaN ones skipped).
    #[inline]
    pub fn add(&mut self, c: Vec3) {
        for k in 0..3 {
            let v = c[k];
            if !v.is_nan() {
                let v = v.max(0.0);
                self.min[k] = self.min[k].min(v);
                self.max[k] = self.max[k].max(v);
            }
        }
    }

    /// The paper's measure: `sum over R, G, B of ((max - min) / (max + min))^2`, a
    /// channel whose max and min are both 0 (0/0) counting 0. 0 for no colours.
    #[inline]
    pub fn measure(&self) -> f32 {
        let mut sum = 0.0;
        for k in 0..3 {
            let (lo, hi) = (self.min[k], self.max[k]);
            if hi > lo {
                let r = (hi - lo) / (hi + lo);
                sum += r * r;
            }
        }
        sum
    }

    /// The range with `darker` taken off its minimum (down to zero) and `brighter`
    /// added to its maximum: what it could become if something changed a colour
    /// on it by at most that much.
    pub fn widened(&self, darker: Vec3, brighter: Vec3) -> ColorRange {
        if self.min.x > self.max.x {
            return *self;
        }
        ColorRange { min: (self.min - darker).max(Vec3::ZERO), max: self.max + brighter }
    }

    /// The sum over R, G, B of `max - min` with both clamped to `[0, 1]`, the range
    /// an image shows: how far apart the colours look, in absolute terms (the
    /// automatic mode's estimate of a cell's error, [`crate::priority`]). 0 for no colours.
    #[inline]
    pub fn spread(&self) -> f32 {
        let mut sum = 0.0;
        for k in 0..3 {
            if self.max[k] >= self.min[k] {
                sum += self.max[k].min(1.0) - self.min[k].min(1.0);
            }
        }
        sum
    }
}

/// The measure of a set of colours (see [`ColorRange::measure`]).
pub fn inhomogeneity(colors: impl IntoIterator<Item = Vec3>) -> f32 {
    let mut range = ColorRange::EMPTY;
    for c in colors {
        range.add(c);
    }
    range.measure()
}

/// The decision: homogeneous iff `measure < tolerance`, strictly.
///
/// So tolerance 0 never finds a cell homogeneous and divides everything down to the
/// smallest cell allowed (the issue's `tolerance=0`), even a cell of one flat colour;
/// any positive tolerance accepts identical colours (measure 0); a tolerance above 3
/// accepts every cell.
#[inline]
pub fn within_tolerance(measure: f32, tolerance: f32) -> bool {
    measure < tolerance
}

/// Whether a set of colours is homogeneous at `tolerance` (see [`within_tolerance`]).
pub fn is_homogeneous(colors: impl IntoIterator<Item = Vec3>, tolerance: f32) -> bool {
    within_tolerance(inhomogeneity(colors), tolerance)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measure_is_the_summed_squared_contrast() {
        let m = inhomogeneity([Vec3::new(0.2, 0.5, 1.0), Vec3::new(0.6, 0.5, 0.0), Vec3::new(0.4, 0.5, 0.5)]);
        // R: (0.6-0.2)/(0.8) = 0.5; G flat; B: min 0 gives 1.
        assert!((m - (0.25 + 0.0 + 1.0)).abs() < 1e-6, "{m}");
        assert_eq!(inhomogeneity([Vec3::ZERO, Vec3::ZERO]), 0.0, "0/0 counts 0");
        assert_eq!(inhomogeneity([]), 0.0);
        assert_eq!(inhomogeneity([Vec3::ZERO, Vec3::ONE]), 3.0, "the largest possible");
        // Relative: the same step matters more in the dark.
        let dark = inhomogeneity([Vec3::splat(0.05), Vec3::splat(0.10)]);
        let bright = inhomogeneity([Vec3::splat(0.90), Vec3::splat(0.95)]);
        assert!(dark > 50.0 * bright);
    }

    #[test]
    fn negative_and_nan_channels_do_not_break_it() {
        assert_eq!(inhomogeneity([Vec3::new(-1.0, 0.0, 0.0), Vec3::ZERO]), 0.0);
        assert_eq!(inhomogeneity([Vec3::new(f32::NAN, 0.5, 0.5), Vec3::splat(0.5)]), 0.0);
    }

    #[test]
    fn tolerance_zero_splits_everything_and_positive_accepts_flat() {
        let flat = [Vec3::splat(0.3); 4];
        assert!(!is_homogeneous(flat, 0.0), "tolerance 0 divides even flat cells");
        assert!(is_homogeneous(flat, 1e-6));
        let edge = [Vec3::splat(0.3), Vec3::splat(0.3), Vec3::splat(0.6), Vec3::splat(0.6)];
        let m = inhomogeneity(edge);
        assert!(!is_homogeneous(edge, m), "strictly below the tolerance");
        assert!(is_homogeneous(edge, m * 1.01));
        assert!(is_homogeneous([Vec3::ZERO, Vec3::ONE], 3.01));
    }
}
