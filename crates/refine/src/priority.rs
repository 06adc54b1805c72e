//! The automatic mode's priorities: the paper's future work, "let the system decide
//! which cells need division most", with depth growth competing in the same queue.
//!
//! Every action the session could take next — split one leaf cell, or shade one more
//! level of every tree — gets an [`Estimate`]: the image error it would remove, and
//! the rays it would cost. The queue takes the best ratio first. Both gains are in one
//! unit, so they can be compared: the L1 error, in displayed values (channels clamped
//! to `[0, 1]`), summed over the R, G, B channels of the pixels it covers.
//!
//! - **A split** ([`split_gain`]): a cell drawn from corners whose boundary colours
//!   spread by `s` ([`crate::ColorRange::spread`]) is off by up to `s` wherever its
//!   content is not the bilinear blend of its corners; an edge through the middle
//!   leaves half the cell that far off, so a split is credited with `s * area / 2`.
//!   A homogeneous cell that the inclusion test says may hide an object is credited as
//!   if its spread were at least [`HIDDEN_SPREAD`]: the object is unseen, so its
//!   contrast is unknown, and the assumed one keeps such cells behind clear edges but
//!   ahead of faint shading.
//! - **A level** ([`next_level`]): the rays the next level would trace are known
//!   before they are traced, with their weights (the products of the reflection and
//!   transmission coefficients down the tree): the level adds about their weight times
//!   what a ray finds, taken as the mean light the eye rays found (level 1, per
//!   pixel). Its cost is the last level's rays per point, times the ratio of the last
//!   two levels' rays when both are known (trees widen or narrow as they go), times
//!   the points now.
//!
//! A ratio of estimates is only a ranking: the queue stops at the budget, the time
//! limit, or when nothing is left to do, never because a priority is small.

/// The spread assumed for a cell that may hide an unseen object. Of 0.3, 0.1, 0.03
/// and 0.01, 0.03 and below did best on SPD gears and tree (whose non-convex
/// polygons and many small objects make most cells suspect) and no worse elsewhere.
pub const HIDDEN_SPREAD: f32 = 0.03;

/// What an action is expected to remove from the image's error, and what it costs.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Estimate {
    /// L1 error removed, in displayed channel values summed over pixels.
    pub gain: f64,
    /// Rays it would cast.
    pub rays: f64,
}

impl Estimate {
    /// Gain per ray; an action that costs nothing (it cannot) counts as costing one.
    pub fn priority(&self) -> f64 {
        self.gain / self.rays.max(1.0)
    }
}

/// The error a split of a cell of `area` pixels would remove, given its boundary's
/// `spread` and whether the inclusion test suspects a hidden object.
pub fn split_gain(spread: f32, area: f32, suspect_hidden: bool) -> f64 {
    let s = if suspect_hidden { spread.max(HIDDEN_SPREAD) } else { spread };
    0.5 * s as f64 * area as f64
}

/// The estimate for shading one more level at `points` sample points:
/// - `open_weight`: the weights of the rays that level would trace, summed over the
///   image's pixels (each pixel counting the weights its reconstruction takes from
///   the points);
/// - `radiance`: the light a ray is expected to find, as a sum of displayed channels;
/// - `rays_per_point`: what each level computed so far cost per point, level 1 first,
///   `None` for a level shaded together with others.
///
/// `None` when no tree goes on.
pub fn next_level(open_weight: f64, radiance: f64, rays_per_point: &[Option<f64>], points: usize) -> Option<Estimate> {
    if open_weight <= 0.0 {
        return None;
    }
    let per_point = match rays_per_point {
        [.., Some(before), Some(last)] if *before > 0.0 => last * (last / before).clamp(0.25, 2.0),
        [.., Some(last)] => *last,
        _ => 1.0,
    };
    Some(Estimate { gain: open_weight * radiance, rays: per_point * points as f64 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sharper_edge_or_a_larger_cell_gains_more() {
        assert!(split_gain(0.5, 16.0, false) > split_gain(0.1, 16.0, false));
        assert!(split_gain(0.1, 64.0, false) > split_gain(0.1, 16.0, false));
        assert_eq!(split_gain(0.0, 256.0, false), 0.0);
        // A flat cell that may hide an object is worth something; a contrasted one as much as its spread.
        assert_eq!(split_gain(0.0, 256.0, true), split_gain(HIDDEN_SPREAD, 256.0, false));
        assert_eq!(split_gain(0.4, 256.0, true), split_gain(0.4, 256.0, false));
    }

    #[test]
    fn the_next_level_gains_its_rays_weight_times_what_they_find() {
        let e = next_level(200.0, 0.5, &[Some(3.0), Some(1.5)], 10).unwrap();
        assert_eq!(e.gain, 100.0);
        // Rays: 1.5 per point, and they halved from level 1 to 2: 0.75 per point.
        assert_eq!(e.rays, 7.5);
        // With one level known, or the last shaded together with others.
        assert_eq!(next_level(200.0, 0.5, &[Some(3.0)], 10).unwrap().rays, 30.0);
        assert_eq!(next_level(200.0, 0.5, &[Some(3.0), None], 10).unwrap().rays, 10.0);
        // Growth is bounded: a tree at most doubles a level.
        assert_eq!(next_level(1.0, 1.0, &[Some(1.0), Some(8.0)], 1).unwrap().rays, 16.0);
    }

    #[test]
    fn nothing_to_gain_when_every_tree_has_ended() {
        assert_eq!(next_level(0.0, 1.0, &[Some(2.0)], 10), None);
    }

    #[test]
    fn priority_is_gain_per_ray() {
        assert_eq!(Estimate { gain: 10.0, rays: 4.0 }.priority(), 2.5);
        assert_eq!(Estimate { gain: 10.0, rays: 0.0 }.priority(), 10.0);
    }
}
