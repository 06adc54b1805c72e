//! Image cells: a quadtree of square cells over the film, whose corners are the
//! sample points (see the crate docs for the lattice and its half-pixel offset).
//!
//! Longer than most files: the quadtree, its shared corner points and edge lookups
//! are one structure, and a quarter of the file is its tests.
use glam::Vec2;
use std::collections::HashMap;
use std::fmt;
use std::hash::{BuildHasherDefault, Hash, Hasher};
use std::ops::Range;
use std::str::FromStr;

/// Lattice units per pixel: points sit on a grid of 1/8 pixel, the smallest cell.
pub const LATTICE_PER_PIXEL: u32 = 8;

/// A sample point's position on the lattice, in 1/8 pixel from the centre of pixel
/// `(0, 0)`: film position `(x / 8 + 0.5, y / 8 + 0.5)` (see [`PointKey::film`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct PointKey {
    pub x: u32,
    pub y: u32,
}

impl PointKey {
    pub const fn new(x: u32, y: u32) -> Self {
        PointKey { x, y }
    }

    /// The key at the centre of pixel `(i, j)`.
    pub const fn pixel_centre(i: u32, j: u32) -> Self {
        PointKey { x: i * LATTICE_PER_PIXEL, y: j * LATTICE_PER_PIXEL }
    }

    /// The film position (continuous pixels, `(0, 0)` the image's top-left corner,
    /// y down), exactly `(i + 0.5, j + 0.5)` for the centre of pixel `(i, j)`: the same
    /// `f32` the conventional per-pixel render gives the camera.
    #[inline]
    pub fn film(self) -> Vec2 {
        Vec2::new(self.x as f32 * 0.125 + 0.5, self.y as f32 * 0.125 + 0.5)
    }
}

impl Hash for PointKey {
    #[inline]
    fn hash<H: Hasher>(&self, state: &mut H) {
        state.write_u64(((self.x as u64) << 32) | self.y as u64);
    }
}

/// A fast hasher for [`PointKey`]: one 64-bit mix (MurmurHash3's finaliser), enough
/// for lattice coordinates whose low bits are mostly zero, and far cheaper than SipHash.
#[derive(Default, Clone, Copy)]
pub struct KeyHasher(u64);

impl Hasher for KeyHasher {
    #[inline]
    fn write_u64(&mut self, v: u64) {
        let mut h = v ^ self.0;
        h = (h ^ (h >> 33)).wrapping_mul(0xff51_afd7_ed55_8ccd);
        h = (h ^ (h >> 33)).wrapping_mul(0xc4ce_b9fe_1a85_ec53);
        self.0 = h ^ (h >> 33);
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    #[inline]
    fn finish(&self) -> u64 {
        self.0
    }
}

type PointMap = HashMap<PointKey, u32, BuildHasherDefault<KeyHasher>>;

/// A cell side: a power of two of lattice units, from 1/8 pixel up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct CellSize(u32);

impl CellSize {
    pub const PIXEL: CellSize = CellSize(LATTICE_PER_PIXEL);
    pub const EIGHTH: CellSize = CellSize(1);

    /// `units` lattice units (1/8 pixel each); `None` unless a power of two.
    pub fn from_lattice(units: u32) -> Option<Self> {
        units.is_power_of_two().then_some(CellSize(units))
    }

    /// `n` whole pixels; `None` unless a power of two (and not absurdly large).
    pub fn pixels(n: u32) -> Option<Self> {
        Self::from_lattice(n.checked_mul(LATTICE_PER_PIXEL)?)
    }

    /// The side in lattice units.
    pub fn lattice(self) -> u32 {
        self.0
    }

    /// The side in pixels (0.125 to ...).
    pub fn in_pixels(self) -> f32 {
        self.0 as f32 / LATTICE_PER_PIXEL as f32
    }
}

/// Parses `16`, `1`, `1/2`, `1/4`, `1/8` (any power of two of pixels down to 1/8).
impl FromStr for CellSize {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("cell size `{s}`: expected a power of two of pixels, or 1/2, 1/4, 1/8");
        let s = s.trim();
        let (num, den) = match s.split_once('/') {
            Some((n, d)) => (n.trim().parse::<u32>().map_err(|_| bad())?, d.trim().parse::<u32>().map_err(|_| bad())?),
            None => (s.parse::<u32>().map_err(|_| bad())?, 1),
        };
        let units = num.checked_mul(LATTICE_PER_PIXEL).ok_or_else(bad)?;
        if den == 0 || units % den != 0 {
            return Err(bad());
        }
        CellSize::from_lattice(units / den).ok_or_else(bad)
    }
}

impl fmt::Display for CellSize {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        if self.0 >= LATTICE_PER_PIXEL {
            write!(f, "{}", self.0 / LATTICE_PER_PIXEL)
        } else {
            write!(f, "1/{}", LATTICE_PER_PIXEL / self.0)
        }
    }
}

/// Index of a cell in [`Cells`]; stable for the life of the quadtree.
pub type CellId = u32;

const NO_CHILDREN: u32 = u32::MAX;

/// Corner order, around the cell (what a [`crescendo_accel::Pyramid`] wants).
pub const TOP_LEFT: usize = 0;
pub const TOP_RIGHT: usize = 1;
pub const BOTTOM_RIGHT: usize = 2;
pub const BOTTOM_LEFT: usize = 3;

/// One square cell. 32 bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cell {
    /// Lattice key of the top-left corner.
    pub x: u32,
    pub y: u32,
    /// Side in lattice units (a power of two).
    pub size: u32,
    /// Point ids of the corners: top-left, top-right, bottom-right, bottom-left.
    pub corners: [u32; 4],
    /// First of four consecutive children, in reading order (top-left, top-right,
    /// bottom-left, bottom-right), or `NO_CHILDREN` for a leaf.
    first_child: u32,
}

impl Cell {
    pub fn is_leaf(&self) -> bool {
        self.first_child == NO_CHILDREN
    }

    /// The four children in reading order (top-left, top-right, bottom-left,
    /// bottom-right), if the cell was split.
    pub fn children(&self) -> Option<[CellId; 4]> {
        let c = self.first_child;
        (c != NO_CHILDREN).then(|| [c, c + 1, c + 2, c + 3])
    }

    pub fn key(&self, corner: usize) -> PointKey {
        let (dx, dy) = [(0, 0), (1, 0), (1, 1), (0, 1)][corner];
        PointKey::new(self.x + dx * self.size, self.y + dy * self.size)
    }

    /// The film rectangle between its corner points: `(min, max)` in pixels.
    pub fn film_rect(&self) -> (Vec2, Vec2) {
        (self.key(TOP_LEFT).film(), self.key(BOTTOM_RIGHT).film())
    }
}

/// What [`Cells::split`] did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Split {
    pub children: [CellId; 4],
    /// Points created by the split (up to 5: the edge midpoints nobody had yet and the
    /// centre), ids consecutive and appended after every earlier point.
    pub new_points: Range<u32>,
    touched: [CellId; 4],
    touched_len: u8,
}

impl Split {
    /// The leaves across the split cell's edges that gained a boundary point (an
    /// edge midpoint that was new): their homogeneity must be re-tested. Finer
    /// neighbours had those points already; their boundary did not change.
    pub fn touched(&self) -> &[CellId] {
        &self.touched[..self.touched_len as usize]
    }
}

/// The quadtree of cells over a `width x height` image, and the sample points they
/// share (see the crate docs).
#[derive(Clone, Debug)]
pub struct Cells {
    width: u32,
    height: u32,
    root: u32,
    roots_x: u32,
    roots_y: u32,
    cells: Vec<Cell>,
    keys: Vec<PointKey>,
    index: PointMap,
    leaves: usize,
}

impl Cells {
    /// Root cells of side `root` tile the image from the centre of pixel `(0, 0)`:
    /// `ceil(width / root)` by `ceil(height / root)` of them (one for an empty image),
    /// so every pixel centre lies in one and cells may reach past the right and
    /// bottom edges. Their corners are the first points, in row-major order.
    pub fn new(width: u32, height: u32, root: CellSize) -> Cells {
        let r = root.lattice();
        let span = |n: u32| (n as u64 * LATTICE_PER_PIXEL as u64).div_ceil(r as u64).max(1) as u32;
        let (roots_x, roots_y) = (span(width), span(height));
        assert!(
            (roots_x as u64 + 1) * r as u64 <= u32::MAX as u64 && (roots_y as u64 + 1) * r as u64 <= u32::MAX as u64,
            "image too large for the lattice"
        );
        let mut cells = Cells {
            width,
            height,
            root: r,
            roots_x,
            roots_y,
            cells: Vec::with_capacity(roots_x as usize * roots_y as usize),
            keys: Vec::new(),
            index: PointMap::default(),
            leaves: 0,
        };
        for j in 0..=roots_y {
            for i in 0..=roots_x {
                cells.insert_point(PointKey::new(i * r, j * r));
            }
        }
        let id = |i: u32, j: u32| j * (roots_x + 1) + i;
        for j in 0..roots_y {
            for i in 0..roots_x {
                cells.cells.push(Cell {
                    x: i * r,
                    y: j * r,
                    size: r,
                    corners: [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)],
                    first_child: NO_CHILDREN,
                });
            }
        }
        cells.leaves = cells.cells.len();
        cells
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn root_size(&self) -> CellSize {
        CellSize(self.root)
    }

    /// Root cells across and down.
    pub fn roots(&self) -> (u32, u32) {
        (self.roots_x, self.roots_y)
    }

    pub fn cell(&self, id: CellId) -> &Cell {
        &self.cells[id as usize]
    }

    /// Cells ever made, split ones included (ids are `0..len`; roots first, row-major).
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    pub fn leaf_count(&self) -> usize {
        self.leaves
    }

    /// The leaves, in creation order (roots row-major, then children as split).
    pub fn leaves(&self) -> impl Iterator<Item = CellId> + '_ {
        self.cells.iter().enumerate().filter(|(_, c)| c.is_leaf()).map(|(i, _)| i as CellId)
    }

    /// Sample points so far; ids are `0..points_len()`, never reused.
    pub fn points_len(&self) -> usize {
        self.keys.len()
    }

    #[cfg(test)]
    pub fn point_key(&self, point: u32) -> PointKey {
        self.keys[point as usize]
    }

    /// The film position of a point: where to trace its eye ray.
    pub fn film_position(&self, point: u32) -> Vec2 {
        self.keys[point as usize].film()
    }

    /// The point at a lattice position, if one was made.
    #[inline]
    pub fn point_at(&self, key: PointKey) -> Option<u32> {
        self.index.get(&key).copied()
    }

    fn insert_point(&mut self, key: PointKey) -> (u32, bool) {
        let next = self.keys.len() as u32;
        let id = *self.index.entry(key).or_insert(next);
        if id == next {
            self.keys.push(key);
        }
        (id, id == next)
    }

    /// How many points [`Cells::split`] would make for this cell: its centre, and
    /// the edge midpoints no neighbour has made yet.
    pub fn split_cost(&self, id: CellId) -> u32 {
        let cell = &self.cells[id as usize];
        let (x, y, s, h) = (cell.x, cell.y, cell.size, cell.size / 2);
        let midpoints = [(x + h, y), (x + s, y + h), (x + h, y + s), (x, y + h)];
        1 + midpoints.iter().filter(|&&(mx, my)| self.point_at(PointKey::new(mx, my)).is_none()).count() as u32
    }

    /// Splits a leaf into four, making the points it needs that no neighbour has
    /// made yet. `None` for a cell already split or of 1/8 pixel (the lattice's step).
    pub fn split(&mut self, id: CellId) -> Option<Split> {
        let cell = self.cells[id as usize];
        if !cell.is_leaf() || cell.size == 1 {
            return None;
        }
        let h = cell.size / 2;
        let (x, y, s) = (cell.x, cell.y, cell.size);
        let first_new = self.keys.len() as u32;
        let (top, top_new) = self.insert_point(PointKey::new(x + h, y));
        let (right, right_new) = self.insert_point(PointKey::new(x + s, y + h));
        let (bottom, bottom_new) = self.insert_point(PointKey::new(x + h, y + s));
        let (left, left_new) = self.insert_point(PointKey::new(x, y + h));
        let (centre, _) = self.insert_point(PointKey::new(x + h, y + h));
        let [tl, tr, br, bl] = cell.corners;
        let first_child = self.cells.len() as u32;
        let child = |x, y, corners| Cell { x, y, size: h, corners, first_child: NO_CHILDREN };
        self.cells.extend([
            child(x, y, [tl, top, centre, left]),
            child(x + h, y, [top, tr, right, centre]),
            child(x, y + h, [left, centre, bottom, bl]),
            child(x + h, y + h, [centre, right, br, bottom]),
        ]);
        self.cells[id as usize].first_child = first_child;
        self.leaves += 3;

        // A new edge midpoint means the cell across that edge was not split at this
        // size: it is one leaf, as large or larger, and the point is on its boundary.
        let mut touched = [0; 4];
        let mut touched_len = 0;
        for (new, side) in
            [(top_new, Side::Top), (right_new, Side::Right), (bottom_new, Side::Bottom), (left_new, Side::Left)]
        {
            if !new {
                continue;
            }
            if let Some(n) = self.across(&cell, side) {
                debug_assert!(self.cells[n as usize].is_leaf());
                touched[touched_len] = n;
                touched_len += 1;
            }
        }
        Some(Split {
            children: [first_child, first_child + 1, first_child + 2, first_child + 3],
            new_points: first_new..self.keys.len() as u32,
            touched,
            touched_len: touched_len as u8,
        })
    }

    /// Every known point on the cell's boundary, once each, walking around it from the
    /// top-left corner (clockwise on screen): its corners and the points that finer
    /// cells on either side of its edges made — what the homogeneity test compares.
    ///
    /// Points on an edge come from splits of same-size cells along it, so they form a
    /// dyadic hierarchy: a point at 1/4 of the edge exists only if the one at 1/2 does.
    /// Each edge is walked by bisection, one map look-up per point found plus one per
    /// gap, so a cell whose neighbours are no finer costs four look-ups.
    pub fn boundary_points(&self, id: CellId, out: &mut Vec<u32>) {
        out.clear();
        let cell = &self.cells[id as usize];
        for corner in 0..4 {
            out.push(cell.corners[corner]);
            self.edge_points(cell.key(corner), cell.key((corner + 1) % 4), out);
        }
    }

    /// Points strictly between `a` and `b` on an axis-aligned edge, in order from `a`.
    fn edge_points(&self, a: PointKey, b: PointKey, out: &mut Vec<u32>) {
        if a.x.abs_diff(b.x) + a.y.abs_diff(b.y) < 2 {
            return;
        }
        // The midpoint of an even-length segment whose ends are lattice points.
        let mid = PointKey::new(a.x.midpoint(b.x), a.y.midpoint(b.y));
        if let Some(p) = self.point_at(mid) {
            self.edge_points(a, mid, out);
            out.push(p);
            self.edge_points(mid, b, out);
        }
    }

    /// The leaves that share a stretch of edge with the cell (not just a corner), each
    /// once: the cells whose boundaries change when this one's do.
    pub fn neighbours(&self, id: CellId, out: &mut Vec<CellId>) {
        out.clear();
        let cell = self.cells[id as usize];
        for side in [Side::Top, Side::Right, Side::Bottom, Side::Left] {
            if let Some(n) = self.across(&cell, side) {
                self.leaves_along(n, side, out);
            }
        }
    }

    /// The deepest cell no smaller than `cell` across its `side`: a leaf (as large or
    /// larger), or a split cell of the same size. `None` past the root grid.
    fn across(&self, cell: &Cell, side: Side) -> Option<CellId> {
        let s = cell.size;
        let (x, y) = match side {
            Side::Top => (cell.x, cell.y.checked_sub(s)?),
            Side::Right => (cell.x + s, cell.y),
            Side::Bottom => (cell.x, cell.y + s),
            Side::Left => (cell.x.checked_sub(s)?, cell.y),
        };
        self.descend(x, y, s)
    }

    /// Leaves of the subtree at `id` that touch its edge facing a cell on its `side`
    /// (so, for `Side::Right` seen from the cell on the left, `id`'s left edge).
    fn leaves_along(&self, id: CellId, side: Side, out: &mut Vec<CellId>) {
        let cell = &self.cells[id as usize];
        match cell.children() {
            None => out.push(id),
            Some(c) => {
                let pair = match side {
                    Side::Top => [c[2], c[3]],
                    Side::Right => [c[0], c[2]],
                    Side::Bottom => [c[0], c[1]],
                    Side::Left => [c[1], c[3]],
                };
                for k in pair {
                    self.leaves_along(k, side, out);
                }
            }
        }
    }

    /// The cell containing lattice square `(x, y)` of side `size` (aligned to it) that
    /// is either a leaf or of that size, descending from its root.
    fn descend(&self, x: u32, y: u32, size: u32) -> Option<CellId> {
        let (rx, ry) = (x / self.root, y / self.root);
        if rx >= self.roots_x || ry >= self.roots_y {
            return None;
        }
        let mut id = ry * self.roots_x + rx;
        loop {
            let cell = &self.cells[id as usize];
            if cell.size <= size || cell.is_leaf() {
                return Some(id);
            }
            let h = cell.size / 2;
            let q = (((y - cell.y) >= h) as u32) * 2 + ((x - cell.x) >= h) as u32;
            id = cell.first_child + q;
        }
    }

    /// The leaf containing a lattice position, cells taken as half-open
    /// (`[x, x + size) x [y, y + size)`); `None` past the root grid.
    #[cfg(test)]
    pub fn leaf_at(&self, key: PointKey) -> Option<CellId> {
        self.descend(key.x, key.y, 1)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Side {
    Top,
    Right,
    Bottom,
    Left,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn size(s: &str) -> CellSize {
        s.parse().unwrap()
    }

    #[test]
    fn cell_sizes_parse_and_print() {
        assert_eq!(size("16").lattice(), 128);
        assert_eq!(size("1").lattice(), 8);
        assert_eq!(size("1/2").lattice(), 4);
        assert_eq!(size("1/8").lattice(), 1);
        assert_eq!(size("2/4").lattice(), 4);
        for bad in ["0", "3", "1/3", "1/16", "-1", "x", "1/0", ""] {
            assert!(bad.parse::<CellSize>().is_err(), "{bad}");
        }
        for s in ["16", "1", "1/2", "1/4", "1/8"] {
            assert_eq!(size(s).to_string(), s);
        }
        assert_eq!(CellSize::pixels(4), Some(size("4")));
        assert_eq!(size("1/4").in_pixels(), 0.25);
    }

    #[test]
    fn roots_tile_the_image_from_the_first_pixel_centre() {
        let c = Cells::new(40, 17, size("16"));
        assert_eq!(c.roots(), (3, 2));
        assert_eq!(c.leaf_count(), 6);
        assert_eq!(c.points_len(), 4 * 3);
        assert_eq!(c.film_position(0), Vec2::new(0.5, 0.5));
        assert_eq!(c.cell(5).film_rect(), (Vec2::new(32.5, 16.5), Vec2::new(48.5, 32.5)));
        // Every pixel centre is in a root.
        for j in 0..17 {
            for i in 0..40 {
                assert!(c.leaf_at(PointKey::pixel_centre(i, j)).is_some());
            }
        }
        assert!(c.leaf_at(PointKey::pixel_centre(48, 0)).is_none());
        assert_eq!(Cells::new(0, 0, size("16")).leaf_count(), 1);
        assert_eq!(Cells::new(16, 16, size("16")).roots(), (1, 1));
    }

    #[test]
    fn split_shares_points_with_neighbours() {
        let mut c = Cells::new(32, 16, size("16"));
        assert_eq!((c.split_cost(0), c.split_cost(1)), (5, 5));
        let first = c.split(0).unwrap();
        assert_eq!(first.new_points.len(), 5);
        assert_eq!(c.split_cost(1), 4, "the split made its left midpoint");
        assert_eq!(first.touched(), &[1], "the right neighbour gained its edge midpoint");
        let kids = first.children;
        assert_eq!(c.cell(kids[0]).corners, [0, 6, 10, 9]);
        assert_eq!(c.cell(kids[3]).key(BOTTOM_RIGHT), PointKey::new(128, 128));
        let second = c.split(1).unwrap();
        assert_eq!(second.new_points.len(), 4, "its left midpoint was made by the first split");
        assert!(second.touched().is_empty());
        assert_eq!(c.cell(second.children[0]).corners[BOTTOM_LEFT], c.cell(kids[1]).corners[BOTTOM_RIGHT]);
        assert_eq!(c.leaf_count(), 8);
        assert!(c.split(0).is_none(), "already split");
        // From 8 pixels down to 1/8 pixel in six splits, then no further.
        let mut id = kids[0];
        for _ in 0..6 {
            id = c.split(id).unwrap().children[3];
        }
        assert_eq!(c.cell(id).size, 1);
        assert!(c.split(id).is_none());
    }

    #[test]
    fn boundary_points_include_what_finer_neighbours_made() {
        let mut c = Cells::new(32, 16, size("16"));
        let mut out = Vec::new();
        c.boundary_points(1, &mut out);
        assert_eq!(out, vec![1, 2, 5, 4], "corners only, clockwise from top-left");
        // Split the left neighbour twice along the shared edge.
        let kids = c.split(0).unwrap().children;
        c.split(kids[1]).unwrap();
        c.split(kids[3]).unwrap();
        c.boundary_points(1, &mut out);
        let keys: Vec<PointKey> = out.iter().map(|&p| c.point_key(p)).collect();
        let on_left_edge = |y| PointKey::new(128, y);
        assert_eq!(
            keys,
            vec![
                PointKey::new(128, 0),
                PointKey::new(256, 0),
                PointKey::new(256, 128),
                PointKey::new(128, 128),
                on_left_edge(96),
                on_left_edge(64),
                on_left_edge(32)
            ]
        );
        // A finer cell sees only its corners and the coarse neighbour contributes none.
        let grandchild = c.cell(kids[1]).children().unwrap()[1];
        c.boundary_points(grandchild, &mut out);
        assert_eq!(out.len(), 4);
    }

    /// Reference: walk every lattice step of the boundary.
    fn boundary_by_walking(c: &Cells, id: CellId) -> Vec<u32> {
        let cell = c.cell(id);
        let mut out = Vec::new();
        for corner in 0..4 {
            let (a, b) = (cell.key(corner), cell.key((corner + 1) % 4));
            let (dx, dy) = ((b.x as i64 - a.x as i64).signum(), (b.y as i64 - a.y as i64).signum());
            for k in 0..cell.size as i64 {
                let key = PointKey::new((a.x as i64 + dx * k) as u32, (a.y as i64 + dy * k) as u32);
                out.extend(c.point_at(key));
            }
        }
        out
    }

    use crescendo_testkit::Rng;

    #[test]
    fn random_quadtrees_agree_with_brute_force_walks() {
        let mut rng = Rng::new(7);
        let mut c = Cells::new(50, 30, size("8"));
        let (mut out, mut around) = (Vec::new(), Vec::new());
        for _ in 0..600 {
            let leaves: Vec<CellId> = c.leaves().collect();
            let id = leaves[rng.below(leaves.len())];
            let before: Vec<(CellId, Vec<u32>)> = leaves
                .iter()
                .map(|&l| {
                    c.boundary_points(l, &mut out);
                    (l, out.clone())
                })
                .collect();
            let Some(split) = c.split(id) else { continue };
            // Exactly the touched leaves (and no other old leaf) gained boundary points.
            for (l, old) in before {
                if l == id {
                    continue;
                }
                c.boundary_points(l, &mut out);
                assert_eq!(out != old, split.touched().contains(&l), "leaf {l} after splitting {id}");
            }
        }
        assert!(c.leaf_count() > 1000);
        let mut total = 0;
        for id in c.leaves().collect::<Vec<_>>() {
            c.boundary_points(id, &mut out);
            assert_eq!(out, boundary_by_walking(&c, id));
            total += out.len();
            // Neighbours: leaves whose half-open square touches a stretch of the edge.
            c.neighbours(id, &mut around);
            let cell = *c.cell(id);
            let mut expected: Vec<CellId> = c
                .leaves()
                .filter(|&o| {
                    let n = c.cell(o);
                    let overlap = |a0: u32, a1: u32, b0: u32, b1: u32| a0.max(b0) < a1.min(b1);
                    let (x1, y1, nx1, ny1) = (cell.x + cell.size, cell.y + cell.size, n.x + n.size, n.y + n.size);
                    ((nx1 == cell.x || n.x == x1) && overlap(cell.y, y1, n.y, ny1))
                        || ((ny1 == cell.y || n.y == y1) && overlap(cell.x, x1, n.x, nx1))
                })
                .collect();
            expected.sort_unstable();
            around.sort_unstable();
            assert_eq!(around, expected, "neighbours of {id}");
        }
        assert!(total > 4 * c.leaf_count(), "some boundaries hold finer points");
        // Every point is where its key says, and the map holds each once.
        for p in 0..c.points_len() as u32 {
            assert_eq!(c.point_at(c.point_key(p)), Some(p));
        }
    }
}
