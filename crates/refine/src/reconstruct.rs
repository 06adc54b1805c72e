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
//!   square. A leaf wholly inside contributes its area times the mean of its corners
//!   (the exact integral of a bilinear patch); a larger leaf overlapping part of the
//!   square contributes the overlap's area times its bilinear value at the overlap's
//!   centre (also exact: a bilinear function's mean over a rectangle is its value at
//!   the centre). All cells at 1/8 pixel make each pixel the mean of an 8 x 8 grid of
//!   cells, converging to a supersampled render.
//!
//! The lattice starts at the centre of pixel `(0, 0)`, so the outer half of the first
//! column and row of pixels (film `x < 0.5` or `y < 0.5`) has no cells; an
//! area-averaged pixel there is the mean over the part of its square that has cells.
//! The right and bottom edges are covered (root cells reach past them).
//!
//! The edge-aware rule ([`Rule::Edges`], [`crate::edges`]) changes only the point
//! samples inside mixed leaves; area-averaged pixels keep the bilinear values.
use crate::cells::{Cell, CellId, Cells, LATTICE_PER_PIXEL};
use crate::edges::{Labels, edge_value, is_mixed, nearest_on_surface};
use glam::Vec3;
use rayon::prelude::*;
use std::ops::Range;

const PIXEL: u32 = LATTICE_PER_PIXEL;
const HALF: u32 = PIXEL / 2;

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

/// How a leaf's pixels are drawn from its corners.
#[derive(Clone, Copy)]
pub enum Rule<'a> {
    /// The paper's: the bilinear interpolation of the four corners.
    Bilinear,
    /// Bilinear within each surface, the corners' and pixels' labels telling them
    /// apart ([`crate::edges`]).
    Edges(Labels<'a>),
}

/// The image of `cells` given each point's colour (`colors[point id]`), row-major,
/// `width * height` pixels, by the paper's bilinear rule.
pub fn reconstruct(cells: &Cells, colors: &[Vec3]) -> Vec<Vec3> {
    let mut out = vec![Vec3::ZERO; cells.width() as usize * cells.height() as usize];
    reconstruct_with(cells, colors, Rule::Bilinear, &mut out);
    out
}

/// [`reconstruct`] into a buffer of `width * height` pixels.
pub fn reconstruct_into(cells: &Cells, colors: &[Vec3], out: &mut [Vec3]) {
    reconstruct_with(cells, colors, Rule::Bilinear, out);
}

/// The image of `cells` by `rule`, into a buffer of `width * height` pixels.
///
/// In parallel, over bands of root-cell rows: a band's leaves write only the pixel
/// rows its cells reach (and the row below), so bands two apart never share a pixel,
/// and the even bands run together, then the odd ones. Each pass of the rules
/// (sub-pixel areas first, then the larger cells) takes a band's leaves in id order,
/// so every pixel's sums are added in one order whatever the thread count.
pub fn reconstruct_with(cells: &Cells, colors: &[Vec3], rule: Rule, out: &mut [Vec3]) {
    let (w, h) = (cells.width(), cells.height());
    let labels = match rule {
        Rule::Bilinear => None,
        Rule::Edges(labels) => {
            assert!(labels.pixels.is_empty() || labels.pixels.len() == out.len(), "a label per pixel");
            Some(labels)
        }
    };
    assert_eq!(out.len(), w as usize * h as usize, "output is not width x height");
    assert!(colors.len() >= cells.points_len(), "a colour per point");
    if out.is_empty() {
        return;
    }
    let bands = Bands::new(cells);
    let leaves: Vec<Vec<CellId>> = (0..bands.len()).into_par_iter().map(|b| bands.leaves(cells, b)).collect();
    let sub_pixel = leaves.par_iter().any(|band| band.iter().any(|&id| cells.cell(id).size < PIXEL));
    // Area-averaged pixels: the sum of area x value, and the area (lattice units^2)
    // with cells. Only allocated once a sub-pixel leaf exists.
    let (mut sum, mut area) = match sub_pixel {
        true => (vec![Vec3::ZERO; out.len()], vec![0u32; out.len()]),
        false => (Vec::new(), Vec::new()),
    };
    // Per parity, the pixels (as indices) each of its bands may write.
    let spans: [Vec<Range<usize>>; 2] = [0, 1].map(|parity| bands.spans(parity, w, h).collect());
    if sub_pixel {
        for (parity, spans) in spans.iter().enumerate() {
            let work: Vec<_> =
                averaged(&mut sum, &mut area, spans).into_iter().zip(spans).zip(bands.of_parity(parity)).collect();
            work.into_par_iter().for_each(|(((sum, area), span), b)| {
                Band { cells, colors, labels, first: span.start, out: &mut [], sum, area }.sub_pixel(&leaves[b]);
            });
        }
    }
    for (parity, spans) in spans.iter().enumerate() {
        let work: Vec<_> = split_disjoint(out, spans)
            .zip(averaged(&mut sum, &mut area, spans))
            .zip(spans)
            .zip(bands.of_parity(parity))
            .collect();
        work.into_par_iter().for_each(|(((out, (sum, area)), span), b)| {
            Band { cells, colors, labels, first: span.start, out, sum, area }.coarse(&leaves[b]);
        });
    }
    if sub_pixel {
        out.par_iter_mut().zip(&sum).zip(&area).for_each(|((o, s), &a)| {
            if a > 0 {
                *o = *s / a as f32;
            }
        });
    }
}

/// Root-cell rows grouped into bands at least two pixels high.
struct Bands {
    /// Root rows a band.
    per_band: u32,
    roots_y: u32,
    roots_x: u32,
    /// A band's height in lattice units.
    height: u32,
}

impl Bands {
    fn new(cells: &Cells) -> Bands {
        let root = cells.root_size().lattice();
        let per_band = (2 * PIXEL).div_ceil(root).max(1);
        let (roots_x, roots_y) = cells.roots();
        Bands { per_band, roots_y, roots_x, height: per_band * root }
    }

    fn len(&self) -> usize {
        self.roots_y.div_ceil(self.per_band) as usize
    }

    fn of_parity(&self, parity: usize) -> impl Iterator<Item = usize> + use<> {
        (parity..self.len()).step_by(2)
    }

    /// The pixel rows band `b`'s leaves may write: from the first whose centre or
    /// square its cells reach to the one its bottom edge lies in.
    fn pixel_rows(&self, b: usize, h: u32) -> Range<usize> {
        let y0 = b as u32 * self.height;
        let y1 = y0 + self.height;
        (y0 / PIXEL).min(h) as usize..(y1 / PIXEL + 1).min(h) as usize
    }

    /// The pixels (row-major indices) that the bands of `parity` may write.
    fn spans(&self, parity: usize, w: u32, h: u32) -> impl Iterator<Item = Range<usize>> + '_ {
        let w = w as usize;
        self.of_parity(parity).map(move |b| {
            let rows = self.pixel_rows(b, h);
            rows.start * w..rows.end * w
        })
    }

    /// Band `b`'s leaves, in id order.
    fn leaves(&self, cells: &Cells, b: usize) -> Vec<CellId> {
        let rows = b as u32 * self.per_band..((b as u32 + 1) * self.per_band).min(self.roots_y);
        let mut leaves = Vec::new();
        let mut stack: Vec<CellId> = rows.flat_map(|j| (0..self.roots_x).map(move |i| j * self.roots_x + i)).collect();
        while let Some(id) = stack.pop() {
            match cells.cell(id).children() {
                Some(children) => stack.extend(children),
                None => leaves.push(id),
            }
        }
        leaves.sort_unstable();
        leaves
    }
}

/// `buf` cut into the disjoint, increasing `ranges` (the rest dropped).
fn split_disjoint<'a, T>(
    mut buf: &'a mut [T],
    ranges: &[Range<usize>],
) -> impl Iterator<Item = &'a mut [T]> + use<'a, T> {
    let mut at = 0;
    let mut slices = Vec::with_capacity(ranges.len());
    for r in ranges {
        let (_, rest) = std::mem::take(&mut buf).split_at_mut(r.start - at);
        let (slice, rest) = rest.split_at_mut(r.len());
        slices.push(slice);
        buf = rest;
        at = r.end;
    }
    slices.into_iter()
}

/// Each band's share of the area-averaged sums and areas, empty slices when there
/// are none (no sub-pixel leaf).
fn averaged<'a>(
    sum: &'a mut [Vec3],
    area: &'a mut [u32],
    spans: &[Range<usize>],
) -> Vec<(&'a mut [Vec3], &'a mut [u32])> {
    match sum.is_empty() {
        true => spans.iter().map(|_| (&mut [][..], &mut [][..])).collect(),
        false => split_disjoint(sum, spans).zip(split_disjoint(area, spans)).collect(),
    }
}

/// One band's share of the image: pixel `p` is `out[p - first]` (and so for `sum`
/// and `area`, empty when no sub-pixel leaf exists).
struct Band<'a> {
    cells: &'a Cells,
    colors: &'a [Vec3],
    labels: Option<Labels<'a>>,
    first: usize,
    out: &'a mut [Vec3],
    sum: &'a mut [Vec3],
    area: &'a mut [u32],
}

impl Band<'_> {
    fn corners(&self, cell: &Cell) -> [Vec3; 4] {
        cell.corners.map(|p| self.colors[p as usize])
    }

    /// The sub-pixel leaves' areas and means, into their pixels.
    fn sub_pixel(&mut self, leaves: &[CellId]) {
        let (w, h) = (self.cells.width(), self.cells.height());
        for &id in leaves {
            let cell = self.cells.cell(id);
            if cell.size >= PIXEL {
                continue;
            }
            // A sub-pixel cell is aligned to its size, at most half a pixel, so it never
            // crosses a pixel square's edge (at lattice `8i +- 4`).
            let (i, j) = ((cell.x + HALF) / PIXEL, (cell.y + HALF) / PIXEL);
            if i < w && j < h {
                let p = (j * w + i) as usize - self.first;
                let c = self.corners(cell);
                let a = cell.size * cell.size;
                self.sum[p] += (c[0] + c[1] + c[2] + c[3]) * (0.25 * a as f32);
                self.area[p] += a;
            }
        }
    }

    /// The leaves of a pixel or more: point samples, and their share of the
    /// area-averaged pixels they overlap.
    fn coarse(&mut self, leaves: &[CellId]) {
        let (w, h) = (self.cells.width(), self.cells.height());
        let averaged = !self.area.is_empty();
        for &id in leaves {
            let cell = self.cells.cell(id);
            if cell.size < PIXEL {
                continue;
            }
            let c = self.corners(cell);
            let mixed = self.labels.map(|l| l.corners(cell)).filter(|&l| is_mixed(l));
            let inv = 1.0 / cell.size as f32;
            let (x1, y1) = (cell.x + cell.size, cell.y + cell.size);
            // Pixel centres in the half-open cell: point samples.
            let (i0, j0) = (cell.x / PIXEL, cell.y / PIXEL);
            let (i1, j1) = ((x1 / PIXEL).min(w), (y1 / PIXEL).min(h));
            for j in j0..j1 {
                let fy = (j * PIXEL - cell.y) as f32 * inv;
                let row = (j * w) as usize - self.first;
                for i in i0..i1 {
                    let p = row + i as usize;
                    if !averaged || self.area[p] == 0 {
                        let fx = (i * PIXEL - cell.x) as f32 * inv;
                        self.out[p] = match (mixed, self.labels) {
                            (Some(corners), Some(l)) => {
                                let at = l.pixel((j * w + i) as usize);
                                edge_value(c, corners, fx, fy, at, || {
                                    nearest_on_surface(&l, self.colors, w, (i, j), at)
                                })
                            }
                            _ => bilinear(c, fx, fy),
                        };
                    }
                }
            }
            if !averaged {
                continue;
            }
            // Averaged pixels whose squares this cell overlaps, its closed edges included.
            for j in j0..=(y1 / PIXEL).min(h.saturating_sub(1)) {
                let (ya, yb) = ((j * PIXEL).saturating_sub(HALF).max(cell.y), (j * PIXEL + HALF).min(y1));
                for i in i0..=(x1 / PIXEL).min(w.saturating_sub(1)) {
                    let p = (j * w + i) as usize - self.first;
                    let (xa, xb) = ((i * PIXEL).saturating_sub(HALF).max(cell.x), (i * PIXEL + HALF).min(x1));
                    if self.area[p] == 0 || xb <= xa || yb <= ya {
                        continue;
                    }
                    let a = (xb - xa) * (yb - ya);
                    let fx = ((xa + xb) as f32 * 0.5 - cell.x as f32) * inv;
                    let fy = ((ya + yb) as f32 * 0.5 - cell.y as f32) * inv;
                    self.sum[p] += bilinear(c, fx, fy) * a as f32;
                    self.area[p] += a;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cells::{CellSize, PointKey};
    use crate::edges::{Label, NO_POINT, UNPROBED};
    use glam::Vec2;

    fn ramp(p: Vec2) -> Vec3 {
        Vec3::new(0.25 * p.x + 1.0, 2.0 - 0.125 * p.y, 0.01 * (p.x + p.y))
    }

    fn colors(cells: &Cells, f: impl Fn(Vec2) -> Vec3) -> Vec<Vec3> {
        (0..cells.points_len() as u32).map(|p| f(cells.film_position(p))).collect()
    }

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).abs().max_element() <= 1e-5 * b.abs().max_element().max(1.0)
    }

    use crescendo_testkit::Rng;

    /// Splits random leaves no smaller than `min`.
    fn random_tree(w: u32, h: u32, root: &str, min: u32, splits: usize, seed: u64) -> Cells {
        let mut cells = Cells::new(w, h, root.parse().unwrap());
        let mut rng = Rng::new(seed);
        for _ in 0..splits {
            let leaves: Vec<_> = cells.leaves().filter(|&l| cells.cell(l).size > min).collect();
            if leaves.is_empty() {
                break;
            }
            cells.split(leaves[rng.below(leaves.len())]);
        }
        cells
    }

    /// The rules pixel by pixel, each looking at every leaf: the reference.
    fn brute_force(cells: &Cells, colors: &[Vec3], labels: Option<Labels>) -> Vec<Vec3> {
        let (w, h) = (cells.width(), cells.height());
        let leaves: Vec<Cell> = cells.leaves().map(|id| *cells.cell(id)).collect();
        let corners = |c: &Cell| c.corners.map(|p| colors[p as usize]);
        let mut out = Vec::with_capacity(w as usize * h as usize);
        for j in 0..h {
            for i in 0..w {
                // The pixel's centre and square on the lattice (none left of the first centre).
                let (cx, cy) = (i * PIXEL, j * PIXEL);
                let (x0, x1, y0, y1) = (cx.saturating_sub(HALF), cx + HALF, cy.saturating_sub(HALF), cy + HALF);
                let inside = |c: &&Cell| c.x >= x0 && c.x + c.size <= x1 && c.y >= y0 && c.y + c.size <= y1;
                if !leaves.iter().filter(inside).any(|c| c.size < PIXEL) {
                    let c = leaves
                        .iter()
                        .find(|c| c.x <= cx && cx < c.x + c.size && c.y <= cy && cy < c.y + c.size)
                        .expect("every pixel centre is in a leaf");
                    let f = |v: u32, at: u32| (v - at) as f32 / c.size as f32;
                    let (fx, fy) = (f(cx, c.x), f(cy, c.y));
                    out.push(match labels.map(|l| (l.corners(c), l.pixel((j * w + i) as usize))) {
                        Some((k, at)) if is_mixed(k) => edge_value(corners(c), k, fx, fy, at, || {
                            nearest_on_surface(&labels.unwrap(), colors, w, (i, j), at)
                        }),
                        _ => bilinear(corners(c), fx, fy),
                    });
                    continue;
                }
                let (mut sum, mut area) = (Vec3::ZERO, 0.0);
                for c in &leaves {
                    let (xa, xb) = (x0.max(c.x), x1.min(c.x + c.size));
                    let (ya, yb) = (y0.max(c.y), y1.min(c.y + c.size));
                    if xb <= xa || yb <= ya {
                        continue;
                    }
                    let a = ((xb - xa) * (yb - ya)) as f32;
                    let k = corners(c);
                    sum += a * match c.size < PIXEL {
                        true => (k[0] + k[1] + k[2] + k[3]) * 0.25,
                        false => {
                            let f = |lo: u32, hi: u32, at: u32| ((lo + hi) as f32 * 0.5 - at as f32) / c.size as f32;
                            bilinear(k, f(xa, xb, c.x), f(ya, yb, c.y))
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
    fn bands_in_parallel_give_the_rules_image_on_any_thread_count() {
        let mut rng = Rng::new(5);
        for (root, min, seed) in [("1/2", 1, 1), ("1", 1, 2), ("2", 2, 3), ("16", 1, 4), ("4", 8, 5)] {
            let cells = random_tree(45, 37, root, min, 900, seed);
            let colors: Vec<Vec3> = (0..cells.points_len()).map(|_| rng.vec3(0.0, 1.0)).collect();
            // Three surfaces, and a few pixels not probed.
            let points: Vec<Label> = (0..cells.points_len()).map(|_| rng.below(3) as Label).collect();
            let pixels: Vec<Label> = (0..45 * 37).map(|_| [0, 1, 2, UNPROBED][rng.below(4)]).collect();
            let centres: Vec<u32> = (0..45 * 37)
                .map(|p| cells.point_at(PointKey::pixel_centre(p % 45, p / 45)).unwrap_or(NO_POINT))
                .collect();
            let labels = Labels { points: &points, pixels: &pixels, centres: &centres };
            for rule in [Rule::Bilinear, Rule::Edges(labels)] {
                let edges = matches!(rule, Rule::Edges(_));
                let reference = brute_force(&cells, &colors, edges.then_some(labels));
                let on = |threads| {
                    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                    let mut out = vec![Vec3::ZERO; 45 * 37];
                    pool.install(|| reconstruct_with(&cells, &colors, rule, &mut out));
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

    fn split_all_to(cells: &mut Cells, size: u32) {
        let mut work: Vec<_> = cells.leaves().collect();
        while let Some(id) = work.pop() {
            if cells.cell(id).size > size {
                work.extend(cells.split(id).unwrap().children);
            }
        }
    }

    #[test]
    fn placed_edges_draw_a_two_colour_disc_exactly_where_bilinear_blurs_it() {
        // A red disc on blue: every pixel centre's surface known, colours flat per surface.
        let (w, h) = (40, 40);
        let inside = |p: Vec2| (p - Vec2::new(17.3, 21.6)).length() < 9.0;
        let color = |inside: bool| if inside { Vec3::X } else { Vec3::Z };
        let cells = Cells::new(w, h, CellSize::pixels(8).unwrap());
        let points: Vec<Label> =
            (0..cells.points_len() as u32).map(|p| inside(cells.film_position(p)) as Label).collect();
        let colors: Vec<Vec3> = points.iter().map(|&l| color(l == 1)).collect();
        let pixels: Vec<Label> =
            (0..w * h).map(|p| inside(Vec2::new((p % w) as f32 + 0.5, (p / w) as f32 + 0.5)) as Label).collect();
        let truth: Vec<Vec3> = pixels.iter().map(|&l| color(l == 1)).collect();
        let mut edges = vec![Vec3::ZERO; (w * h) as usize];
        let centres: Vec<u32> =
            (0..w * h).map(|p| cells.point_at(PointKey::pixel_centre(p % w, p / w)).unwrap_or(NO_POINT)).collect();
        let labels = Labels { points: &points, pixels: &pixels, centres: &centres };
        reconstruct_with(&cells, &colors, Rule::Edges(labels), &mut edges);
        let bilinear = reconstruct(&cells, &colors);
        // Exact wherever a corner shares the pixel's surface (a cell the disc lies
        // wholly inside of, no corner on it, keeps bilinear's background).
        let wrong = |image: &[Vec3]| image.iter().zip(&truth).filter(|(a, b)| (**a - **b).length() > 1e-6).count();
        assert_eq!(wrong(&edges), 0);
        assert!(wrong(&bilinear) > 100, "{}", wrong(&bilinear));
    }

    #[test]
    fn bilinear_is_exact_at_corners() {
        let c = [
            Vec3::new(0.1, 0.2, 0.3),
            Vec3::new(0.7, 0.3, 0.9),
            Vec3::new(1e-7, 3.0, 0.5),
            Vec3::new(0.3, 0.3, 1.0 / 3.0),
        ];
        for (k, (fx, fy)) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)].into_iter().enumerate() {
            assert_eq!(bilinear(c, fx, fy), c[k]);
        }
    }

    #[test]
    fn a_linear_ramp_is_reproduced_at_every_cell_size() {
        for (w, h, root) in [(37, 21, "16"), (64, 64, "8"), (5, 3, "4")] {
            let mut cells = Cells::new(w, h, root.parse().unwrap());
            let image = reconstruct(&cells, &colors(&cells, ramp));
            for (p, c) in image.iter().enumerate() {
                let centre = Vec2::new((p as u32 % w) as f32 + 0.5, (p as u32 / w) as f32 + 0.5);
                assert!(close(*c, ramp(centre)), "root cells, pixel {p}: {c} vs {}", ramp(centre));
            }
            // Mixed sizes, sub-pixel included: the ramp's mean over a pixel square is
            // its value at the centre, except on the first row and column, averaged over
            // the covered part only.
            cells = random_tree(w, h, root, 1, 3000, w as u64);
            assert!(cells.leaves().any(|l| cells.cell(l).size < 8));
            let image = reconstruct(&cells, &colors(&cells, ramp));
            for (p, c) in image.iter().enumerate() {
                let (i, j) = (p as u32 % w, p as u32 / w);
                let centre = Vec2::new(i as f32 + 0.5, j as f32 + 0.5);
                if i > 0 && j > 0 {
                    assert!(close(*c, ramp(centre)), "mixed cells, pixel ({i}, {j}): {c} vs {}", ramp(centre));
                }
            }
        }
    }

    #[test]
    fn one_pixel_cells_give_exactly_the_pixel_centre_render() {
        let (w, h) = (45, 19);
        let mut cells = Cells::new(w, h, "16".parse().unwrap());
        split_all_to(&mut cells, 8);
        // Every pixel centre is a point, and each pixel is that point's colour, exactly.
        let mut rng = Rng::new(99);
        let random: Vec<Vec3> = (0..cells.points_len())
            .map(|_| {
                Vec3::new(rng.below(1000) as f32 / 999.0, rng.below(7) as f32 / 7.0, 1.0 / (1 + rng.below(5)) as f32)
            })
            .collect();
        let image = reconstruct(&cells, &random);
        for j in 0..h {
            for i in 0..w {
                let p = cells.point_at(PointKey::pixel_centre(i, j)).expect("pixel centre is a point");
                assert_eq!(cells.film_position(p), Vec2::new(i as f32 + 0.5, j as f32 + 0.5));
                assert_eq!(image[(j * w + i) as usize], random[p as usize], "pixel ({i}, {j})");
            }
        }
    }

    #[test]
    fn sub_pixel_cells_average_their_corners() {
        let (w, h) = (6, 5);
        let mut cells = Cells::new(w, h, CellSize::pixels(2).unwrap());
        split_all_to(&mut cells, 4);
        let mut rng = Rng::new(5);
        let random: Vec<Vec3> = (0..cells.points_len()).map(|_| Vec3::splat(rng.below(256) as f32 / 255.0)).collect();
        let image = reconstruct(&cells, &random);
        for j in 0..h {
            for i in 0..w {
                // The half-pixel cells inside pixel (i, j)'s square.
                let (mut sum, mut n) = (Vec3::ZERO, 0);
                for id in cells.leaves() {
                    let c = cells.cell(id);
                    let (cx, cy) = (c.x + 2, c.y + 2);
                    if cx + 4 > 8 * i && cx < 8 * i + 4 && cy + 4 > 8 * j && cy < 8 * j + 4 {
                        sum += c.corners.iter().map(|&p| random[p as usize]).sum::<Vec3>() / 4.0;
                        n += 1;
                    }
                }
                let expected_cells = if i == 0 { 2 } else { 4 } / if j == 0 { 2 } else { 1 };
                assert_eq!(n, expected_cells, "cells in pixel ({i}, {j})");
                assert!(close(image[(j * w + i) as usize], sum / n as f32), "pixel ({i}, {j})");
            }
        }
    }

    #[test]
    fn eighth_pixel_cells_converge_to_a_supersampled_render() {
        // A disc edge: the 1/8 cells' pixel is the mean over 8 x 8 cells.
        let disc = |p: Vec2| if (p - Vec2::new(3.3, 2.7)).length() < 2.0 { Vec3::ONE } else { Vec3::ZERO };
        let mut cells = Cells::new(8, 6, CellSize::pixels(2).unwrap());
        split_all_to(&mut cells, 1);
        let image = reconstruct(&cells, &colors(&cells, disc));
        for j in 1..6u32 {
            for i in 1..8u32 {
                // Reference: the same 9 x 9 lattice of samples, trapezoid-weighted.
                let mut s = 0.0;
                for b in 0..=8u32 {
                    for a in 0..=8u32 {
                        let wgt = if a == 0 || a == 8 { 0.5 } else { 1.0 } * if b == 0 || b == 8 { 0.5 } else { 1.0 };
                        s += wgt * disc(Vec2::new(i as f32 + a as f32 / 8.0, j as f32 + b as f32 / 8.0)).x;
                    }
                }
                let got = image[(j * 8 + i) as usize].x;
                assert!((got - s / 64.0).abs() < 1e-5, "pixel ({i}, {j}): {got} vs {}", s / 64.0);
            }
        }
    }

    #[test]
    fn a_pixel_partly_in_sub_pixel_cells_averages_the_coarse_part_too() {
        // Split one 1-px cell into halves: the four pixels whose squares it overlaps
        // are averaged, the rest point-sampled; a ramp still comes out right.
        let mut cells = Cells::new(8, 8, CellSize::pixels(2).unwrap());
        split_all_to(&mut cells, 8);
        let id = cells.leaf_at(PointKey::pixel_centre(3, 3)).unwrap();
        cells.split(id);
        let image = reconstruct(&cells, &colors(&cells, ramp));
        for j in 0..8u32 {
            for i in 0..8u32 {
                let centre = Vec2::new(i as f32 + 0.5, j as f32 + 0.5);
                assert!(close(image[(j * 8 + i) as usize], ramp(centre)), "pixel ({i}, {j})");
            }
        }
    }
}
