//! Edge-aware reconstruction (`reconstruct=edges`): what the corners know of the
//! surfaces they hit, used to draw the edge between them where it is.
//!
//! Bilinear interpolation blends a cell's four corners everywhere inside it, so a
//! silhouette through a cell becomes a ramp from one surface's colour to the other's,
//! as wide as the cell. But each corner also knows *which* surface its eye ray met
//! (its [`Label`]). Where the corners disagree, the cell is *mixed*: an edge runs
//! through it. For each pixel centre inside a mixed leaf the session finds which
//! surface that pixel's eye ray meets, by *probes* (the eye ray's first hit through
//! the BVH, no shading, no shadow or secondary ray, made once per pixel and kept)
//! gathered along the edges, the pixels between taken from probes around them that
//! agree ([`label_leaf`]). The pixel is then the bilinear blend of only the corners
//! on the same surface, their weights renormalised ([`edge_value`]). The edge lands
//! on the pixel it passes through, and no surface's colour leaks across it.
//!
//! A pixel whose surface no corner met (an object thinner than the cell) takes the
//! nearest sample points on that surface ([`nearest_on_surface`]). Where that cannot
//! work the rule falls back to the bilinear blend of all four corners: no such point
//! within [`SEARCH_RADIUS`] pixels, or a pixel not yet probed.
//!
//! Surfaces are what shades continuously ([`crescendo_accel::surfaces`]): a sphere, a
//! cone, or the faces of one material joined by shared vertices, so the corners on
//! the many faces of one mesh still blend.
//!
//! The rule changes only pixels strictly inside mixed leaves, never a leaf's
//! top-left corner (a sample point): with every cell split to one pixel, the image
//! is still the conventional render, bit for bit.
use crate::bits::Bits;
use crate::homogeneity::ColorRange;
use crate::interpolate::{Colors, bilinear};
use crate::lattice::{Lattice, Slot};
use crescendo_accel::{Aggregate, Ray};
use glam::Vec3;

/// Which surface an eye ray met, as the reconstruction tells them apart:
/// [`BACKGROUND`], [`UNPROBED`], or a surface ([`label`]).
pub type Label = u32;

/// The eye ray met nothing.
pub const BACKGROUND: Label = 0;

/// Not known (a point whose eye hit is unknown, a pixel not probed): the rule does
/// not use it.
pub const UNPROBED: Label = u32::MAX;

/// The label of surface `surface` ([`crescendo_accel::surfaces`]).
pub fn label(surface: u32) -> Label {
    surface.saturating_add(1).min(UNPROBED - 1)
}

/// What the edge-aware rule reads: the label of each sample point (by slot), which
/// slots hold points, and a label per pixel (row-major, `width * height`, or empty
/// before any probe; [`UNPROBED`] where no probe was made).
#[derive(Clone, Copy)]
pub struct Labels<'a> {
    /// The label of the point in a slot (read only for slots that hold one).
    pub point: &'a (dyn Fn(Slot) -> Label + Sync),
    /// Which slots hold points, by slot.
    pub used: &'a Bits,
    /// Each pixel's label, row-major; empty before any probe.
    pub pixels: &'a [Label],
}

/// The scene's surfaces as the rule tells them apart.
#[derive(Clone, Copy)]
pub struct Surfaces<'a> {
    /// The scene's BVH: which object a primitive belongs to, and the probes' hits.
    pub aggregate: &'a Aggregate,
    /// Per scene object, its surface ([`crescendo_accel::surfaces`]).
    pub of_object: &'a [u32],
}

impl Surfaces<'_> {
    /// The label of the surface primitive `prim` belongs to.
    pub fn of_prim(&self, prim: u32) -> Label {
        label(self.of_object[self.aggregate.object_of(prim) as usize])
    }

    /// The label of the surface `ray` meets first: a probe, no shading, no other ray.
    pub fn of_ray(&self, ray: &Ray) -> Label {
        self.aggregate.intersect(ray).map_or(BACKGROUND, |hit| self.of_prim(hit.prim))
    }
}

/// How far, in pixels, [`nearest_on_surface`] looks.
pub const SEARCH_RADIUS: u32 = 8;

impl Labels<'_> {
    /// The label of pixel `p` (row-major).
    pub fn pixel(&self, p: usize) -> Label {
        self.pixels.get(p).copied().unwrap_or(UNPROBED)
    }
}

/// Whether the corners met different surfaces (all known): an edge runs through.
pub fn is_mixed(labels: [Label; 4]) -> bool {
    !labels.contains(&UNPROBED) && labels.iter().any(|&l| l != labels[0])
}

/// The widest block, in pixels, of a mixed leaf whose pixels [`label_leaf`] takes
/// from its four corners when they agree, unprobed. Wider blocks are cut again
/// whatever their corners say, so that anything at least this wide inside a mixed
/// leaf meets a probe.
pub const INFER_AT_MOST: u32 = 4;

/// A pixel's label as [`label_leaf`] found it: by a probe, or taken from the
/// corners of a block around it that agree.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Found {
    /// The pixel, `(x, y)` in the image (not in the leaf).
    pub pixel: (u32, u32),
    /// The surface it shows.
    pub label: Label,
    /// Whether a probe found it; `false` when it was taken from the corners of the
    /// block around it.
    pub probed: bool,
}

/// Labels the pixels of a mixed leaf, probing far fewer than all of them: the
/// pixel `(i0, j0)` at its top-left corner, `size` pixels a side (a power of
/// two), its corners' labels `corners` (top-left, top-right, bottom-right,
/// bottom-left, as [`Lattice::corners`]), in an image of `width x height` pixels.
///
/// The leaf is cut in four, the new corners of the quarters probed, and so on:
/// a block is done when it is 2 pixels wide (its other three pixels probed), or
/// at most [`INFER_AT_MOST`] wide with four corners on one surface (its pixels
/// take that label, unprobed). So probes gather along the edges, a few per
/// pixel of edge, instead of filling the leaf. `known` gives the label a probe
/// already found for a pixel of the image; `probe` makes one (at any position,
/// past the image's edges too, where a block's corner may lie). Appends to `out`
/// what it found for the pixels of the image, each once, in a fixed order;
/// returns the probes made.
pub fn label_leaf(
    (i0, j0): (u32, u32),
    size: u32,
    (width, height): (u32, u32),
    corners: [Label; 4],
    known: impl Fn(u32, u32) -> Option<Label>,
    probe: impl FnMut(u32, u32) -> Label,
    out: &mut Vec<Found>,
) -> u64 {
    debug_assert!(size.is_power_of_two());
    let side = size as usize + 1;
    let mut leaf = Leaf {
        origin: (i0, j0),
        image: (width, height),
        side,
        lattice: vec![UNPROBED; side * side],
        probes: 0,
        known,
        probe,
    };
    for (k, (x, y)) in [(0, 0), (size, 0), (size, size), (0, size)].into_iter().enumerate() {
        leaf.lattice[y as usize * side + x as usize] = corners[k];
    }
    // Blocks to do, the next one last: cut blocks push their quarters in reverse
    // so that they are done top-left first, as a recursion would.
    let mut blocks = vec![(0, 0, size)];
    while let Some((x, y, b)) = blocks.pop() {
        if b == 1 || !leaf.inside(x, y) {
            continue;
        }
        let c = [leaf.get(x, y, out), leaf.get(x + b, y, out), leaf.get(x + b, y + b, out), leaf.get(x, y + b, out)];
        if b <= INFER_AT_MOST && c.iter().all(|&l| l == c[0]) {
            for v in y..y + b {
                for u in x..x + b {
                    leaf.infer(u, v, c[0], out);
                }
            }
        } else if b == 2 {
            for (u, v) in [(x + 1, y), (x, y + 1), (x + 1, y + 1)] {
                leaf.get(u, v, out);
            }
        } else {
            let h = b / 2;
            blocks.extend([(x + h, y + h, h), (x, y + h, h), (x + h, y, h), (x, y, h)]);
        }
    }
    leaf.probes
}

/// [`label_leaf`]'s working state: the labels of the leaf's pixel lattice (its
/// far edges included) found so far, in leaf coordinates.
struct Leaf<K, P> {
    origin: (u32, u32),
    image: (u32, u32),
    side: usize,
    lattice: Vec<Label>,
    probes: u64,
    known: K,
    probe: P,
}

impl<K: Fn(u32, u32) -> Option<Label>, P: FnMut(u32, u32) -> Label> Leaf<K, P> {
    fn inside(&self, x: u32, y: u32) -> bool {
        self.origin.0 + x < self.image.0 && self.origin.1 + y < self.image.1
    }

    /// The label at `(x, y)`: found already, known from an earlier probe, or probed now.
    fn get(&mut self, x: u32, y: u32, out: &mut Vec<Found>) -> Label {
        let at = y as usize * self.side + x as usize;
        if self.lattice[at] == UNPROBED {
            let (i, j) = (self.origin.0 + x, self.origin.1 + y);
            let inside = self.inside(x, y);
            self.lattice[at] = match inside.then(|| (self.known)(i, j)).flatten() {
                Some(l) => l,
                None => {
                    self.probes += 1;
                    let label = (self.probe)(i, j);
                    if inside {
                        out.push(Found { pixel: (i, j), label, probed: true });
                    }
                    label
                }
            };
        }
        self.lattice[at]
    }

    /// Gives `(x, y)` the label of the block around it, unless it has one.
    fn infer(&mut self, x: u32, y: u32, label: Label, out: &mut Vec<Found>) {
        let at = y as usize * self.side + x as usize;
        let (i, j) = (self.origin.0 + x, self.origin.1 + y);
        if self.inside(x, y) && self.lattice[at] == UNPROBED && (self.known)(i, j).is_none() {
            self.lattice[at] = label;
            out.push(Found { pixel: (i, j), label, probed: false });
        }
    }
}

/// A mixed cell's value at fractions `(fx, fy)` of its side, for a pixel whose eye
/// ray met surface `at`: the bilinear blend of the corners with that label, their
/// weights renormalised. If their weights are all zero (the pixel lies on the
/// cell's far edge from them), their mean; if no corner has the label, `elsewhere`
/// (the sample points around on the same surface, [`nearest_on_surface`]), or when
/// there are none, or the label is [`UNPROBED`], the bilinear blend of all four.
/// At the top-left corner itself (`fx = fy = 0`), the cell's sample point there,
/// whatever label its pixel was given (one taken from a block around it, when the
/// pixel lay inside a larger leaf).
pub fn edge_value(
    c: [Vec3; 4],
    labels: [Label; 4],
    fx: f32,
    fy: f32,
    at: Label,
    elsewhere: impl FnOnce() -> Option<Vec3>,
) -> Vec3 {
    if at == UNPROBED || (fx == 0.0 && fy == 0.0) {
        return bilinear(c, fx, fy);
    }
    let weights = [(1.0 - fx) * (1.0 - fy), fx * (1.0 - fy), fx * fy, (1.0 - fx) * fy];
    let (mut sum, mut total, mut mean, mut n) = (Vec3::ZERO, 0.0, Vec3::ZERO, 0);
    for k in 0..4 {
        if labels[k] == at {
            sum += c[k] * weights[k];
            total += weights[k];
            mean += c[k];
            n += 1;
        }
    }
    match (total > 0.0, n) {
        (true, _) => sum / total,
        (false, 0) => elsewhere().unwrap_or_else(|| bilinear(c, fx, fy)),
        (false, n) => mean / n as f32,
    }
}

/// For pixel `(i, j)`, whose eye ray met surface `at` where no corner of its cell
/// did (an object thinner than the cell): the mean colour of the sample points on
/// that surface nearest to it, on the first square ring around it (1 to
/// [`SEARCH_RADIUS`] pixels out) that has any, each weighted by the inverse of its
/// squared distance. `None` when none lies that near.
pub fn nearest_on_surface(
    labels: &Labels,
    lattice: &Lattice,
    colors: Colors,
    (i, j): (u32, u32),
    at: Label,
) -> Option<Vec3> {
    let (width, height) = (lattice.width() as i64, lattice.height() as i64);
    let (i, j) = (i as i64, j as i64);
    for d in 1..=SEARCH_RADIUS as i64 {
        let (mut sum, mut total) = (Vec3::ZERO, 0.0);
        let mut look = |x: i64, y: i64| {
            if x < 0 || y < 0 || x >= width || y >= height {
                return;
            }
            let Some(s) = lattice.pixel_slot(x as u32, y as u32) else { return };
            if labels.used.get(s as usize) && (labels.point)(s) == at {
                let w = 1.0 / ((x - i).pow(2) + (y - j).pow(2)) as f32;
                sum += colors(s) * w;
                total += w;
            }
        };
        for k in -d..=d {
            look(i + k, j - d);
            look(i + k, j + d);
        }
        for k in -d + 1..d {
            look(i - d, j + k);
            look(i + d, j + k);
        }
        if total > 0.0 {
            return Some(sum / total);
        }
    }
    None
}

/// A sample point near a pixel: its pixel and its colour.
pub type Near = (i64, i64, Vec3);

/// The sample points on surface `at` near the pixels `i0..i1` by `j0..j1` (a
/// leaf's): every one that [`nearest_on_surface`] could find for one of them, with
/// its pixel and colour, for [`nearest_among`].
pub fn points_near(
    labels: &Labels,
    lattice: &Lattice,
    colors: Colors,
    (i0, j0, i1, j1): (u32, u32, u32, u32),
    at: Label,
) -> Vec<Near> {
    let r = SEARCH_RADIUS;
    let (x0, x1) = (i0.saturating_sub(r), (i1 + r).min(lattice.width()));
    let (y0, y1) = (j0.saturating_sub(r), (j1 + r).min(lattice.height()));
    let mut out = Vec::new();
    let f = lattice.fine().lattice();
    if f != crate::LATTICE_PER_PIXEL {
        for y in y0..y1 {
            for x in x0..x1 {
                if let Some(s) = lattice.pixel_slot(x, y)
                    && labels.used.get(s as usize)
                    && (labels.point)(s) == at
                {
                    out.push((x as i64, y as i64, colors(s)));
                }
            }
        }
        return out;
    }
    // A slot a pixel, a tile's row of them contiguous: only the used ones are read.
    let side = lattice.side(0);
    for y in y0..y1 {
        let mut x = x0;
        while x < x1 {
            let end = ((x / side + 1) * side).min(x1);
            let first = lattice.slot(x, y) as usize;
            for s in labels.used.ones_in(first..first + (end - x) as usize) {
                if (labels.point)(s as Slot) == at {
                    out.push(((x as usize + s - first) as i64, y as i64, colors(s as Slot)));
                }
            }
            x = end;
        }
    }
    out
}

/// [`nearest_on_surface`] for pixel `(i, j)`, from the points [`points_near`] found
/// around it: the same value, without looking at every pixel around it again.
pub fn nearest_among(points: &[Near], (i, j): (u32, u32)) -> Option<Vec3> {
    let (i, j) = (i as i64, j as i64);
    let ring = |&(x, y, _): &Near| (x - i).abs().max((y - j).abs());
    let d = points.iter().map(ring).filter(|&d| d >= 1).min().filter(|&d| d <= SEARCH_RADIUS as i64)?;
    let (mut sum, mut total) = (Vec3::ZERO, 0.0);
    // In the order the ring search meets them: its sums are added in that order.
    let mut on_ring: Vec<&Near> = points.iter().filter(|p| ring(p) == d).collect();
    on_ring.sort_by_key(|&&(x, y, _)| ring_order(x - i, y - j, d));
    for &&(x, y, c) in &on_ring {
        let w = 1.0 / ((x - i).pow(2) + (y - j).pow(2)) as f32;
        sum += c * w;
        total += w;
    }
    Some(sum / total)
}

/// Where [`nearest_on_surface`] looks at offset `(dx, dy)` on ring `d`: the top
/// and bottom rows from the left, in pairs, then the sides from the top, in pairs.
fn ring_order(dx: i64, dy: i64, d: i64) -> (u8, i64, u8) {
    match (dy == -d, dy == d) {
        (true, _) => (0, dx, 0),
        (_, true) => (0, dx, 1),
        _ => (1, dy, (dx == d) as u8),
    }
}

/// The largest spread ([`ColorRange::spread`]) among the boundary points of any one
/// surface met by two or more of them: what the rule leaves of a mixed cell's
/// contrast, since it blends no two surfaces. `None` when every surface was met by
/// one point only: then nothing is known of how any of them varies. `boundary`
/// holds the points' colours and labels.
pub fn spread_within_surfaces(boundary: impl IntoIterator<Item = (Vec3, Label)>) -> Option<f32> {
    // A cell's boundary meets few surfaces: a short list beats a map.
    let mut ranges: Vec<(Label, ColorRange, u32)> = Vec::with_capacity(4);
    for (color, l) in boundary {
        let k = match ranges.iter().position(|(k, _, _)| *k == l) {
            Some(k) => k,
            None => {
                ranges.push((l, ColorRange::EMPTY, 0));
                ranges.len() - 1
            }
        };
        ranges[k].1.add(color);
        ranges[k].2 += 1;
    }
    ranges.iter().filter(|(_, _, n)| *n > 1).map(|(_, r, _)| r.spread()).reduce(f32::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pixel_takes_only_the_corners_of_its_surface() {
        let c = [Vec3::ONE, Vec3::ONE, Vec3::ZERO, Vec3::splat(0.5)];
        let l = [3, 3, 7, 3];
        let none = || None;
        // Surface 7: only the bottom-right corner, whatever the weights.
        assert_eq!(edge_value(c, l, 0.25, 0.25, 7, none), Vec3::ZERO);
        // Surface 3: top-left and top-right weigh (1 - fy)(...), bottom-left fy (1 - fx).
        let v = edge_value(c, l, 0.5, 0.5, 3, none);
        assert!((v - Vec3::splat((0.25 + 0.25 + 0.125) / 0.75)).abs().max_element() < 1e-6, "{v}");
        // A surface no corner met: the points around on it, or bilinear; no probe: bilinear.
        assert_eq!(edge_value(c, l, 0.5, 0.5, 9, none), bilinear(c, 0.5, 0.5));
        assert_eq!(edge_value(c, l, 0.5, 0.5, 9, || Some(Vec3::Y)), Vec3::Y);
        assert_eq!(edge_value(c, l, 0.5, 0.5, UNPROBED, || Some(Vec3::Y)), bilinear(c, 0.5, 0.5));
        // On the left edge the right corners weigh nothing: their mean.
        assert_eq!(edge_value(c, l, 0.0, 0.5, 7, none), Vec3::ZERO);
        // At the top-left corner, its own sample, whatever the pixel's label.
        assert_eq!(edge_value(c, l, 0.0, 0.0, 7, none), c[0]);
    }

    #[test]
    fn a_thin_object_takes_the_nearest_points_on_it() {
        // 9 x 1 pixels; points at pixels 0, 4 (surface 5) and 8 (surface 6).
        let lattice = Lattice::new(9, 1, "4".parse().unwrap(), "1".parse().unwrap()).unwrap();
        let mut used = Bits::new(lattice.slot_count());
        let at = |i| lattice.pixel_slot(i, 0).unwrap();
        for i in [0, 4, 8] {
            used.set(at(i) as usize);
        }
        let point = |s: Slot| if s == at(8) { 6 } else { 5 };
        let color = |s: Slot| [Vec3::X, Vec3::Y, Vec3::Z][lattice.xy(s).0 as usize / 4];
        let labels = Labels { point: &point, used: &used, pixels: &[] };
        let near = |i, label| nearest_on_surface(&labels, &lattice, &color, (i, 0), label);
        // From pixel 2, both surface-5 points are 2 away: their mean.
        assert_eq!(near(2, 5), Some((Vec3::X + Vec3::Y) * 0.5));
        // From pixel 5, the nearest ring with surface 5 is 1 out.
        assert_eq!(near(5, 5), Some(Vec3::Y));
        assert_eq!(near(0, 6), Some(Vec3::Z));
        assert_eq!(near(0, 7), None);
        // From the points gathered around, the same values, bit for bit.
        for at in [5, 6, 7] {
            let around = points_near(&labels, &lattice, &color, (0, 0, 9, 1), at);
            for i in 0..9 {
                assert_eq!(nearest_among(&around, (i, 0)), near(i, at), "pixel {i}, surface {at}");
            }
        }
    }

    /// Runs [`label_leaf`] over a 32-pixel leaf at (8, 4) of a 40 x 30 image (so
    /// the leaf reaches past its bottom) against the labels `truth` gives; returns
    /// the labels found, by pixel, and the probes made.
    fn label_by(truth: impl Fn(u32, u32) -> Label, known: &[(u32, u32)]) -> (Vec<Found>, u64) {
        let (origin, size, image) = ((8, 4), 32, (40, 30));
        let corners = [(8, 4), (40, 4), (40, 36), (8, 36)].map(|(i, j)| truth(i, j));
        let known_label = |i, j| known.contains(&(i, j)).then(|| truth(i, j));
        let mut out = Vec::new();
        let probes = label_leaf(origin, size, image, corners, known_label, &truth, &mut out);
        (out, probes)
    }

    #[test]
    fn a_leaf_is_labelled_by_probes_along_its_edges() {
        // A straight edge: every pixel gets its true label, from far fewer probes.
        let line = |i: u32, j: u32| if 2 * i + j < 60 { 1 } else { 2 };
        let (found, probes) = label_by(line, &[]);
        let pixels: Vec<(u32, u32)> = found.iter().map(|f| f.pixel).collect();
        let inner = (8..40).flat_map(|i| (4..30).map(move |j| (i, j))).filter(|&p| p != (8, 4));
        let mut expected: Vec<(u32, u32)> = inner.collect();
        let mut sorted = pixels.clone();
        sorted.sort();
        expected.sort();
        assert_eq!(sorted, expected, "every pixel of the leaf in the image, once, but its corner");
        assert!(found.iter().all(|f| f.label == line(f.pixel.0, f.pixel.1)));
        // Blocks on the image's bottom edge probe their corners past it too.
        let past = probes as usize - found.iter().filter(|f| f.probed).count();
        assert!(past > 0 && past < 32, "{past}");
        assert!(probes * 3 < expected.len() as u64, "{probes} probes for {} pixels", expected.len());
        // An object at least INFER_AT_MOST wide inside the leaf meets a probe.
        let square = |i: u32, j: u32| if (20..24).contains(&i) && (13..17).contains(&j) { 7 } else { line(i, j) };
        let (found, _) = label_by(square, &[]);
        assert!(found.iter().all(|f| f.label == square(f.pixel.0, f.pixel.1)));
    }

    #[test]
    fn a_pixel_probed_before_is_not_probed_again() {
        let line = |i: u32, _: u32| if i < 21 { 1 } else { 2 };
        let (first, probes) = label_by(line, &[]);
        let probed: Vec<(u32, u32)> = first.iter().filter(|f| f.probed).map(|f| f.pixel).collect();
        let (again, past) = label_by(line, &probed);
        assert_eq!(past as usize, probes as usize - probed.len(), "only the corners past the image");
        assert!(again.iter().all(|f| !f.probed && !probed.contains(&f.pixel)));
        assert_eq!(first.len(), probed.len() + again.len());
        assert!(probes > 3);
    }

    #[test]
    fn mixed_needs_known_and_different_corners() {
        assert!(is_mixed([1, 1, 2, 1]));
        assert!(!is_mixed([4, 4, 4, 4]));
        assert!(!is_mixed([1, 2, UNPROBED, 1]));
        assert!(is_mixed([BACKGROUND, 5, 5, 5]));
    }

    #[test]
    fn the_spread_left_is_the_widest_surface_s() {
        let colors = [Vec3::ZERO, Vec3::ONE, Vec3::splat(0.2), Vec3::splat(0.9)];
        let points = [1, 2, 1, 2];
        let within = spread_within_surfaces(colors.into_iter().zip(points)).unwrap();
        let mut all = ColorRange::EMPTY;
        colors.iter().for_each(|&c| all.add(c));
        let range = |a: Vec3, b: Vec3| {
            let mut r = ColorRange::EMPTY;
            r.add(a);
            r.add(b);
            r.spread()
        };
        // Surface 1 spans 0 to 0.2, surface 2 0.9 to 1.
        assert_eq!(within, range(Vec3::ZERO, Vec3::splat(0.2)).max(range(Vec3::ONE, Vec3::splat(0.9))));
        assert!((within - 0.6).abs() < 1e-6);
        assert!(within < all.spread());
        // Each surface met once: nothing known.
        assert_eq!(spread_within_surfaces(colors.into_iter().zip(points).take(2)), None);
    }
}
