//! Pixels from cells: bilinear interpolation of a cell's corners, and below a pixel
//! the area-weighted average of the cells inside it (the paper's section 3).
//!
//! For each pixel, one of two rules:
//! - **point sample**, when no leaf smaller than a pixel lies in the pixel's square:
//!   the pixel is the bilinear interpolation, at its centre, of the four corners of the
//!   leaf containing the centre (leaves half-open, `[x, x + size)`). Pixel centres are
//!   lattice points (the half-pixel offset), so a centre on a leaf's top-left corner
//!   takes that corner's colour exactly: with every cell split to one pixel, pixel
//!   `(i, j)` *is* the point traced at its centre, and the image is bit for bit the
//!   conventional one-ray-per-pixel-centre render.
//! - **area average**, when a sub-pixel leaf lies in the pixel's square
//!   `[i, i + 1] x [j, j + 1]`: the mean of the piecewise-bilinear image over the
//!   square, taken quarter by quarter (each quarter of the square is a half-pixel
//!   cell of the lattice, or lies in a larger leaf). A leaf wholly inside
//!   contributes its area times the mean of its corners (the exact integral of a
//!   bilinear patch); a larger leaf holding a whole quarter contributes the quarter's
//!   area times its bilinear value at the quarter's centre (also exact). All cells at
//!   1/8 pixel make each pixel the mean of an 8 x 8 grid of cells, converging to a
//!   supersampled render.
//!
//! The lattice starts at the centre of pixel `(0, 0)`, so the outer half of the first
//! column and row of pixels (film `x < 0.5` or `y < 0.5`) has no cells; an
//! area-averaged pixel there is the mean over the part of its square that has cells.
//! The right and bottom edges are covered (root cells reach past them).
//!
//! A pass draws the blocks of [`BLOCK`] x [`BLOCK`] pixels asked for, in parallel by
//! rows of blocks: each block's pixels from the leaves that meet it, each pixel
//! from the leaf its centre lies in.
//! The edge-aware rule ([`Rule::Edges`], [`crate::edges`]) changes only the point
//! samples inside mixed leaves; area-averaged pixels keep the bilinear values.
use crate::bits::Bits;
use crate::edges::{Label, Labels, Near, edge_value, is_mixed, nearest_among, points_near};
use crate::interpolate::{Colors, bilinear};
use crate::lattice::{Cell, LATTICE_PER_PIXEL, Lattice};
use glam::Vec3;
use rayon::prelude::*;

const PIXEL: u32 = LATTICE_PER_PIXEL;
const HALF: u32 = PIXEL / 2;

/// How a leaf's pixels are drawn from its corners.
#[derive(Clone, Copy)]
pub enum Rule<'a> {
    /// The paper's: the bilinear interpolation of the four corners.
    Bilinear,
    /// Bilinear within each surface, the corners' and pixels' labels telling them
    /// apart ([`crate::edges`]).
    Edges(Labels<'a>),
}

/// The image of `lattice` given each point's colour, row-major, `width * height`
/// pixels, by the paper's bilinear rule.
pub fn reconstruct(lattice: &Lattice, colors: Colors) -> Vec<Vec3> {
    let mut out = vec![Vec3::ZERO; lattice.width() as usize * lattice.height() as usize];
    reconstruct_blocks(lattice, colors, Rule::Bilinear, None, Canvas::colors(&mut out));
    out
}

/// What [`reconstruct_blocks`] draws on: `per` values of `T` a pixel, row-major,
/// each row of a block's pixels written by `write` from their colours.
pub struct Canvas<'a, T> {
    /// The image: `per` values a pixel, `width * height` pixels, row-major.
    pub values: &'a mut [T],
    /// Values a pixel (1 for colours, 3 for 8-bit RGB).
    pub per: usize,
    /// Writes a run of pixels' colours (`n` of them) into their `n * per` values.
    pub write: &'a (dyn Fn(&[Vec3], &mut [T]) + Sync),
}

impl<'a> Canvas<'a, Vec3> {
    /// The colours themselves.
    pub fn colors(values: &'a mut [Vec3]) -> Canvas<'a, Vec3> {
        Canvas { values, per: 1, write: &|row, out| out.copy_from_slice(row) }
    }
}

/// Pixels a side of the blocks [`reconstruct_blocks`] draws.
pub const BLOCK: u32 = 8;

/// Blocks across and down over a `width x height` image.
pub fn blocks(width: u32, height: u32) -> (u32, u32) {
    (width.div_ceil(BLOCK), height.div_ceil(BLOCK))
}

/// The pixels of the [`BLOCK`]-pixel blocks `dirty` marks (row-major; all of them
/// for `None`), by `rule`, onto `canvas` (`width * height` pixels, row-major); the
/// other pixels are left as they are. In parallel by rows of blocks; each pixel's
/// sums are added in one order whatever the thread count. Returns the blocks drawn
/// that have a pixel whose surface no corner of its leaf met: its value depends on
/// points up to [`crate::edges::SEARCH_RADIUS`] pixels away
/// ([`crate::edges::nearest_on_surface`]).
pub fn reconstruct_blocks<T: Send>(
    lattice: &Lattice,
    colors: Colors,
    rule: Rule,
    dirty: Option<&Bits>,
    canvas: Canvas<T>,
) -> Vec<u32> {
    let (w, h) = (lattice.width() as usize, lattice.height() as usize);
    let Canvas { values, per, write } = canvas;
    assert_eq!(values.len(), w * h * per, "the canvas is not width x height");
    let labels = match rule {
        Rule::Bilinear => None,
        Rule::Edges(labels) => {
            assert!(labels.pixels.is_empty() || labels.pixels.len() == w * h, "a label per pixel");
            Some(labels)
        }
    };
    if values.is_empty() {
        return Vec::new();
    }
    let (bx, _) = blocks(w as u32, h as u32);
    let draw = Draw { lattice, colors, labels, sub_pixel: lattice.fine().lattice() < PIXEL };
    let b = BLOCK as usize;
    let orphans: Vec<Vec<u32>> = values
        .par_chunks_mut(b * w * per)
        .enumerate()
        .map(|(by, band)| {
            let mut orphans = Vec::new();
            let mut block = [Vec3::ZERO; (BLOCK * BLOCK) as usize];
            for i in 0..bx as usize {
                let k = (by * bx as usize + i) as u32;
                if dirty.is_some_and(|d| !d.get(k as usize)) {
                    continue;
                }
                let (x0, x1, rows) = (i * b, ((i + 1) * b).min(w), band.len() / (w * per));
                let pixels = (x0 as u32, (by * b) as u32, x1 as u32, (by * b + rows) as u32);
                if draw.block(pixels, &mut block) {
                    orphans.push(k);
                }
                for r in 0..rows {
                    write(&block[r * b..r * b + x1 - x0], &mut band[(r * w + x0) * per..(r * w + x1) * per]);
                }
            }
            orphans
        })
        .collect();
    orphans.concat()
}

/// The points around a leaf on the surfaces its pixels met where none of its
/// corners did, gathered once a surface.
struct Nearby {
    pixels: (u32, u32, u32, u32),
    lists: Vec<(Label, Vec<Near>)>,
}

impl Nearby {
    fn points(&mut self, labels: &Labels, lattice: &Lattice, colors: Colors, at: Label) -> &[Near] {
        let k = match self.lists.iter().position(|(label, _)| *label == at) {
            Some(k) => k,
            None => {
                self.lists.push((at, points_near(labels, lattice, colors, self.pixels, at)));
                self.lists.len() - 1
            }
        };
        &self.lists[k].1
    }
}

/// What every tile's drawing shares.
struct Draw<'a> {
    lattice: &'a Lattice,
    colors: Colors<'a>,
    labels: Option<Labels<'a>>,
    /// Whether the lattice has cells below a pixel.
    sub_pixel: bool,
}

impl Draw<'_> {
    fn corners(&self, cell: Cell) -> [Vec3; 4] {
        self.lattice.corners(cell).map(|s| (self.colors)(s))
    }

    /// The pixels `i0..i1` by `j0..j1` (one block) into `block`, [`BLOCK`] to a row:
    /// leaf by leaf, each tile's leaves that meet them. Whether a pixel took the
    /// nearest points on its surface.
    fn block(&self, (i0, j0, i1, j1): (u32, u32, u32, u32), block: &mut [Vec3]) -> bool {
        let mut orphans = false;
        let root = self.lattice.root().lattice();
        // Pixel centres on the lattice, half-open: `[x0, x1)`.
        let (x0, x1, y0, y1) = (i0 * PIXEL, (i1 - 1) * PIXEL + 1, j0 * PIXEL, (j1 - 1) * PIXEL + 1);
        let (tx, ty) = self.lattice.tiles();
        for tj in y0 / root..=((y1 - 1) / root).min(ty - 1) {
            for ti in x0 / root..=((x1 - 1) / root).min(tx - 1) {
                let mut stack = vec![self.lattice.tile_root(tj * tx + ti)];
                while let Some(cell) = stack.pop() {
                    let (x, y, size) = self.lattice.square(cell);
                    if x >= x1 || y >= y1 || x + size <= x0 || y + size <= y0 {
                        continue;
                    }
                    if cell.level < self.lattice.depth() && self.lattice.is_split(cell) {
                        stack.extend(cell.children());
                    } else {
                        orphans |= self.leaf(cell, (i0, j0, i1, j1), block);
                    }
                }
            }
        }
        orphans
    }

    /// The pixels of `clip` (a block, drawn into `block` from its top-left pixel,
    /// [`BLOCK`] to a row) whose centres lie in the half-open leaf; whether one took
    /// the nearest points on its surface.
    fn leaf(&self, leaf: Cell, clip: (u32, u32, u32, u32), block: &mut [Vec3]) -> bool {
        let w = self.lattice.width();
        let (x, y, size) = self.lattice.square(leaf);
        let (i0, j0) = (x.div_ceil(PIXEL).max(clip.0), y.div_ceil(PIXEL).max(clip.1));
        let (i1, j1) = ((x + size).div_ceil(PIXEL).min(clip.2), (y + size).div_ceil(PIXEL).min(clip.3));
        if i0 >= i1 || j0 >= j1 {
            return false;
        }
        // A pixel wide: its one pixel centre is the leaf's top-left corner.
        if size == PIXEL && !self.sub_pixel {
            block[((j0 - clip.1) * BLOCK + i0 - clip.0) as usize] = (self.colors)(self.lattice.corners(leaf)[0]);
            return false;
        }
        let mut orphans = false;
        // Per surface no corner met, the points on it around the leaf.
        let mut near = Nearby {
            pixels: (x.div_ceil(PIXEL), y.div_ceil(PIXEL), (x + size).div_ceil(PIXEL), (y + size).div_ceil(PIXEL)),
            lists: Vec::new(),
        };
        let c = self.corners(leaf);
        let mixed = self.labels.map(|l| self.lattice.corners(leaf).map(|s| (l.point)(s))).filter(|&l| is_mixed(l));
        let inv = 1.0 / size as f32;
        if mixed.is_none() && !self.sub_pixel {
            // Plain bilinear interpolation, row by row.
            for j in j0..j1 {
                let (cy, row) = (j * PIXEL, ((j - clip.1) * BLOCK) as usize);
                let fy = (cy - y) as f32 * inv;
                let (left, right) = (c[0] * (1.0 - fy) + c[3] * fy, c[1] * (1.0 - fy) + c[2] * fy);
                let cols = row + (i0 - clip.0) as usize..row + (i1 - clip.0) as usize;
                for (i, out) in (i0..i1).zip(&mut block[cols]) {
                    let fx = (i * PIXEL - x) as f32 * inv;
                    *out = if fx == 0.0 && fy == 0.0 { c[0] } else { left * (1.0 - fx) + right * fx };
                }
            }
            return orphans;
        }
        for j in j0..j1 {
            let (cy, row) = (j * PIXEL, ((j - clip.1) * BLOCK) as usize);
            let fy = (cy - y) as f32 * inv;
            // Near a leaf's edge a sub-pixel leaf may lie in the pixel's square.
            let y_inside = cy >= y + HALF && cy + HALF <= y + size;
            for i in i0..i1 {
                let cx = i * PIXEL;
                let inside = y_inside && cx >= x + HALF && cx + HALF <= x + size;
                if self.sub_pixel
                    && !inside
                    && let Some(v) = self.averaged(cx, cy)
                {
                    block[row + (i - clip.0) as usize] = v;
                    continue;
                }
                let fx = (cx - x) as f32 * inv;
                block[row + (i - clip.0) as usize] = match (mixed, self.labels) {
                    (Some(corners), Some(l)) => {
                        let at = l.pixel((j * w + i) as usize);
                        edge_value(c, corners, fx, fy, at, || {
                            orphans = true;
                            nearest_among(near.points(&l, self.lattice, self.colors, at), (i, j))
                        })
                    }
                    _ => bilinear(c, fx, fy),
                };
            }
        }
        orphans
    }

    /// The area average over the square of the pixel centred at lattice `(cx, cy)`,
    /// if a leaf smaller than a pixel lies in it.
    fn averaged(&self, cx: u32, cy: u32) -> Option<Vec3> {
        let quarters = [(0, 0), (1, 0), (0, 1), (1, 1)]
            .map(|(dx, dy)| Some(((cx + dx * HALF).checked_sub(HALF)?, (cy + dy * HALF).checked_sub(HALF)?)));
        let fine =
            quarters.iter().flatten().any(|&(x, y)| self.lattice.square(self.lattice.leaf_at_lattice(x, y)).2 < PIXEL);
        if !fine {
            return None;
        }
        let (mut sum, mut area) = (Vec3::ZERO, 0);
        for (x, y) in quarters.into_iter().flatten() {
            self.integrate(x, y, HALF, &mut sum, &mut area);
        }
        Some(sum / area as f32)
    }

    /// Adds the integral of the piecewise-bilinear image over the aligned square at
    /// lattice `(x, y)` of side `side`, and its area.
    fn integrate(&self, x: u32, y: u32, side: u32, sum: &mut Vec3, area: &mut u32) {
        let leaf = self.lattice.leaf_at_lattice(x, y);
        let (lx, ly, size) = self.lattice.square(leaf);
        if size >= side {
            let a = side * side;
            let c = self.corners(leaf);
            *sum += a as f32
                * match size == side {
                    true => (c[0] + c[1] + c[2] + c[3]) * 0.25,
                    false => {
                        let f = |lo: u32, at: u32| ((lo - at) as f32 + side as f32 * 0.5) / size as f32;
                        bilinear(c, f(x, lx), f(y, ly))
                    }
                };
            *area += a;
            return;
        }
        let h = side / 2;
        for (dx, dy) in [(0, 0), (h, 0), (0, h), (h, h)] {
            self.integrate(x + dx, y + dy, h, sum, area);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edges::{UNPROBED, nearest_on_surface};
    use crate::lattice::{CellSize, Slot};
    use crescendo_testkit::Rng;

    /// Splits random leaves no smaller than `min` (lattice units).
    fn random_lattice(w: u32, h: u32, root: &str, fine: &str, min: u32, splits: usize, seed: u64) -> Lattice {
        let mut l = Lattice::new(w, h, root.parse().unwrap(), fine.parse().unwrap()).unwrap();
        let mut rng = Rng::new(seed);
        for _ in 0..splits {
            let leaves: Vec<_> =
                l.leaves().into_iter().filter(|&c| c.level < l.depth() && l.size(c.level).lattice() > min).collect();
            if leaves.is_empty() {
                break;
            }
            l.split(leaves[rng.below(leaves.len())]);
        }
        l
    }

    /// The rules pixel by pixel, each looking at every leaf: the reference.
    fn brute_force(l: &Lattice, colors: Colors, labels: Option<Labels>) -> Vec<Vec3> {
        let (w, h) = (l.width(), l.height());
        let leaves: Vec<(u32, u32, u32, Cell)> = l
            .leaves()
            .into_iter()
            .map(|c| {
                let (x, y, s) = l.square(c);
                (x, y, s, c)
            })
            .collect();
        let corners = |c: Cell| l.corners(c).map(colors);
        let mut out = Vec::with_capacity(w as usize * h as usize);
        for j in 0..h {
            for i in 0..w {
                let (cx, cy) = (i * PIXEL, j * PIXEL);
                let (x0, x1, y0, y1) = (cx.saturating_sub(HALF), cx + HALF, cy.saturating_sub(HALF), cy + HALF);
                let inside = |&&(x, y, s, _): &&(u32, u32, u32, Cell)| x >= x0 && x + s <= x1 && y >= y0 && y + s <= y1;
                if !leaves.iter().filter(inside).any(|&(_, _, s, _)| s < PIXEL) {
                    let &(x, y, s, c) = leaves
                        .iter()
                        .find(|&&(x, y, s, _)| x <= cx && cx < x + s && y <= cy && cy < y + s)
                        .expect("every pixel centre is in a leaf");
                    let (fx, fy) = ((cx - x) as f32 / s as f32, (cy - y) as f32 / s as f32);
                    let k = labels.map(|lb| (l.corners(c).map(|p| (lb.point)(p)), lb.pixel((j * w + i) as usize)));
                    out.push(match k {
                        Some((k, at)) if is_mixed(k) => edge_value(corners(c), k, fx, fy, at, || {
                            nearest_on_surface(&labels.unwrap(), l, colors, (i, j), at)
                        }),
                        _ => bilinear(corners(c), fx, fy),
                    });
                    continue;
                }
                let (mut sum, mut area) = (Vec3::ZERO, 0.0);
                for &(x, y, s, c) in &leaves {
                    let (xa, xb) = (x0.max(x), x1.min(x + s));
                    let (ya, yb) = (y0.max(y), y1.min(y + s));
                    if xb <= xa || yb <= ya {
                        continue;
                    }
                    let a = ((xb - xa) * (yb - ya)) as f32;
                    let k = corners(c);
                    sum += a * match s < PIXEL {
                        true => (k[0] + k[1] + k[2] + k[3]) * 0.25,
                        false => {
                            let f = |lo: u32, hi: u32, at: u32| ((lo + hi) as f32 * 0.5 - at as f32) / s as f32;
                            bilinear(k, f(xa, xb, x), f(ya, yb, y))
                        }
                    };
                    area += a;
                }
                out.push(sum / area);
            }
        }
        out
    }

    #[test]
    fn tiles_in_parallel_give_the_rules_image_on_any_thread_count() {
        let mut rng = Rng::new(5);
        for (root, fine, min, seed) in
            [("1/2", "1/8", 1, 1), ("1", "1/4", 1, 2), ("2", "1", 16, 3), ("16", "1/2", 4, 4), ("4", "1/8", 8, 5)]
        {
            let l = random_lattice(45, 37, root, fine, min, 900, seed);
            let colors: Vec<Vec3> = (0..l.slot_count()).map(|_| rng.vec3(0.0, 1.0)).collect();
            // Three surfaces, and a few pixels not probed.
            let points: Vec<Label> = (0..l.slot_count()).map(|_| rng.below(3) as Label).collect();
            let pixels: Vec<Label> = (0..45 * 37).map(|_| [0, 1, 2, UNPROBED][rng.below(4)]).collect();
            let mut used = Bits::new(l.slot_count());
            l.mark_corners(&mut used);
            let color = |s: Slot| colors[s as usize];
            let point = |s: Slot| points[s as usize];
            let labels = Labels { point: &point, pixels: &pixels, used: &used };
            for rule in [Rule::Bilinear, Rule::Edges(labels)] {
                let edges = matches!(rule, Rule::Edges(_));
                let reference = brute_force(&l, &color, edges.then_some(labels));
                let on = |threads| {
                    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                    let mut out = vec![Vec3::ZERO; 45 * 37];
                    pool.install(|| reconstruct_blocks(&l, &color, rule, None, Canvas::colors(&mut out)));
                    out
                };
                let one = on(1);
                assert_eq!(one, on(3), "root {root}");
                for (p, (a, b)) in one.iter().zip(&reference).enumerate() {
                    assert!(
                        (*a - *b).abs().max_element() < 1e-5,
                        "root {root}, edges {edges}, pixel {p}: {a} against {b}"
                    );
                }
            }
        }
    }

    #[test]
    fn one_pixel_leaves_give_each_pixel_its_centres_colour() {
        let mut l = Lattice::new(20, 11, CellSize::pixels(4).unwrap(), CellSize::PIXEL).unwrap();
        while let Some(&c) = l.leaves().iter().find(|c| c.level < l.depth()) {
            l.split(c);
        }
        let color = |s: Slot| {
            let f = l.slot_film(s);
            Vec3::new(f.x, f.y, 1.0)
        };
        let out = reconstruct(&l, &color);
        for j in 0..11 {
            for i in 0..20 {
                assert_eq!(out[(j * 20 + i) as usize], Vec3::new(i as f32 + 0.5, j as f32 + 0.5, 1.0));
            }
        }
    }

    #[test]
    fn only_the_blocks_asked_for_are_drawn() {
        let l = random_lattice(40, 24, "8", "1", 8, 40, 9);
        let color = |s: Slot| Vec3::splat(l.slot_film(s).x);
        let mut all = vec![Vec3::ZERO; 40 * 24];
        reconstruct_blocks(&l, &color, Rule::Bilinear, None, Canvas::colors(&mut all));
        let (bx, by) = blocks(40, 24);
        let mut dirty = Bits::new((bx * by) as usize);
        dirty.set(7);
        let mut some = vec![Vec3::NEG_ONE; 40 * 24];
        reconstruct_blocks(&l, &color, Rule::Bilinear, Some(&dirty), Canvas::colors(&mut some));
        // Block 7 is the third block of the second row: pixels 16..24 across, 8..16 down.
        for (p, (a, b)) in some.iter().zip(&all).enumerate() {
            let (i, j) = (p % 40, p / 40);
            let mine = (16..24).contains(&i) && (8..16).contains(&j);
            assert_eq!(*a == *b, mine, "pixel {i}, {j}");
        }
    }
}
