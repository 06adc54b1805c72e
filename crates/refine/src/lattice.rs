//! The lattice: image cells as implicit squares of one dense grid of sample slots.
//!
//! A sample point sits at a lattice position, in units of 1/8 pixel
//! ([`LATTICE_PER_PIXEL`]) from the centre of pixel `(0, 0)` (see the crate docs for
//! why the half-pixel offset). The session's points live in *slots*, one for each
//! position of a grid of spacing `fine` (the smallest cell the session may make):
//! a slot holds a point once a cell that has it as a corner exists.
//!
//! Root cells of side `root` are the *tiles*; `tiles.0 x tiles.1` of them tile the
//! image from the centre of pixel `(0, 0)`, reaching past its right and bottom edges.
//! A cell of level `L` has side `root / 2^L`, and is `(L, i, j)`: column `i` and row
//! `j` of that level's grid. It is implicit: its corners, children, parent and
//! neighbours are index arithmetic; all the lattice keeps of a cell is one byte,
//! whether it was split. A cell exists when it is a root or its parent was split,
//! and is a leaf when it exists and was not split.
//!
//! Both cells and slots are numbered tile by tile, so that a tile's cells, and the
//! slots of its points, are one range each: passes over tiles run in parallel on
//! disjoint ranges, and a tile's points are traced together. A tile's cells are
//! its levels in turn, each row-major; its slots are row-major within it. The slots
//! of the right and bottom edges of the last tiles belong to one more column and
//! row of tiles, of which only those slots are ever used.
use crate::bits::Bits;
use glam::Vec2;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::ops::Range;
use std::str::FromStr;

/// Lattice units per pixel: points sit on a grid of 1/8 pixel, the smallest cell.
pub const LATTICE_PER_PIXEL: u32 = 8;

/// A cell side: a power of two of lattice units, from 1/8 pixel up. Read back
/// (from a checkpoint) only if it is one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "u32")]
pub struct CellSize(u32);

impl TryFrom<u32> for CellSize {
    type Error = String;
    fn try_from(units: u32) -> Result<Self, String> {
        CellSize::from_lattice(units).ok_or_else(|| format!("expected a power of two of lattice units, found {units}"))
    }
}

impl CellSize {
    /// One pixel: [`LATTICE_PER_PIXEL`] units.
    pub const PIXEL: CellSize = CellSize(LATTICE_PER_PIXEL);
    /// 1/8 pixel, one lattice unit: the smallest cell.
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

/// A cell's index among all the lattice's cells: its tile's range, then its level's.
pub type CellId = u32;
/// A slot's index among all the lattice's slots.
pub type Slot = u32;

/// A cell: its level (0 for a root cell, a tile) and its column and row among that
/// level's cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Cell {
    /// 0 for a root cell; each level halves the side.
    pub level: u32,
    /// The column among the level's cells, from the image's left (`0..tiles.0 << level`).
    pub i: u32,
    /// The row among the level's cells, from the image's top (`0..tiles.1 << level`).
    pub j: u32,
}

impl Cell {
    /// The cell it is a quarter of; `None` for a root cell.
    pub fn parent(self) -> Option<Cell> {
        (self.level > 0).then(|| Cell { level: self.level - 1, i: self.i / 2, j: self.j / 2 })
    }

    /// Its quarters in reading order: top-left, top-right, bottom-left, bottom-right.
    pub fn children(self) -> [Cell; 4] {
        let (level, i, j) = (self.level + 1, 2 * self.i, 2 * self.j);
        [
            Cell { level, i, j },
            Cell { level, i: i + 1, j },
            Cell { level, i, j: j + 1 },
            Cell { level, i: i + 1, j: j + 1 },
        ]
    }

    /// The cell of level `level` (at most its own) that contains it.
    pub fn ancestor(self, level: u32) -> Cell {
        let d = self.level - level;
        Cell { level, i: self.i >> d, j: self.j >> d }
    }
}

// Corner order, around the cell (what a [`crescendo_accel::Pyramid`] wants).
/// The index of a cell's top-left corner among its four ([`Lattice::corners`]).
pub const TOP_LEFT: usize = 0;
/// The index of its top-right corner.
pub const TOP_RIGHT: usize = 1;
/// The index of its bottom-right corner.
pub const BOTTOM_RIGHT: usize = 2;
/// The index of its bottom-left corner.
pub const BOTTOM_LEFT: usize = 3;

/// Why a lattice cannot be laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LatticeError {
    /// Its slots or cells would not be numbered in 32 bits.
    TooLarge,
    /// The finest cell is larger than the root cell.
    FinerRoot,
}

impl fmt::Display for LatticeError {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self {
            LatticeError::TooLarge => write!(f, "the image is too large for the lattice at this finest cell"),
            LatticeError::FinerRoot => write!(f, "the finest cell is larger than the root cell"),
        }
    }
}

impl std::error::Error for LatticeError {}

/// The cells over a `width x height` image, from root cells of side `root` down to
/// cells of side `fine`, and the slots of their corners (see the module docs).
#[derive(Clone, Debug)]
pub struct Lattice {
    width: u32,
    height: u32,
    root: CellSize,
    fine: CellSize,
    /// Levels below the root: `root >> depth == fine`.
    depth: u32,
    tiles: (u32, u32),
    /// Cells a tile holds, all its levels.
    per_tile: u32,
    /// Per cell, whether it was split.
    split: Vec<u8>,
    leaves: u64,
}

/// Cells of levels `0..level` in one tile: `(4^level - 1) / 3`.
const fn level_offset(level: u32) -> u32 {
    ((1u64 << (2 * level)) / 3) as u32
}

impl Lattice {
    /// Root cells of side `root` tile the image from the centre of pixel `(0, 0)`:
    /// `ceil(width / root)` by `ceil(height / root)` of them (one for an empty
    /// image), none split; slots at spacing `fine`.
    pub fn new(width: u32, height: u32, root: CellSize, fine: CellSize) -> Result<Lattice, LatticeError> {
        if fine > root {
            return Err(LatticeError::FinerRoot);
        }
        let depth = (root.0 / fine.0).trailing_zeros();
        let r = root.0 as u64;
        let span = |n: u32| (n as u64 * LATTICE_PER_PIXEL as u64).div_ceil(r).max(1);
        let (tx, ty) = (span(width), span(height));
        let per_tile = level_offset(depth + 1) as u64;
        let slots = ((tx + 1) * (ty + 1)) << (2 * depth);
        let fits = slots <= u32::MAX as u64 && tx * ty * per_tile <= u32::MAX as u64 && (tx + 1) * r <= u32::MAX as u64;
        if !fits || depth >= 16 {
            return Err(LatticeError::TooLarge);
        }
        let cells = (tx * ty * per_tile) as usize;
        Ok(Lattice {
            width,
            height,
            root,
            fine,
            depth,
            tiles: (tx as u32, ty as u32),
            per_tile: per_tile as u32,
            split: vec![0; cells],
            leaves: tx * ty,
        })
    }

    /// The lattice with `split`, one byte a cell, as [`Lattice::split_bytes`]
    /// gave it; refused when it cannot be its.
    pub fn from_parts(
        width: u32,
        height: u32,
        root: CellSize,
        fine: CellSize,
        split: Vec<u8>,
    ) -> Result<Lattice, &'static str> {
        let mut lattice = Lattice::new(width, height, root, fine).map_err(|_| "the lattice cannot be laid out")?;
        if split.len() != lattice.split.len() || split.iter().any(|&s| s > 1) {
            return Err("the cells are not this lattice's");
        }
        lattice.split = split;
        let finest = level_offset(lattice.depth)..lattice.per_tile;
        if (0..lattice.tile_count()).any(|t| {
            let r = lattice.tile_cells(t);
            lattice.split[(r.start + finest.start) as usize..r.end as usize].iter().any(|&s| s != 0)
        }) {
            return Err("a cell of the finest level is split");
        }
        let mut leaves = 0;
        for t in 0..lattice.tile_count() {
            lattice.for_each_leaf(t, |_| leaves += 1);
        }
        // A split cell under a leaf cannot be.
        let split_cells = lattice.split.iter().filter(|&&s| s == 1).count() as u64;
        if leaves != lattice.tile_count() as u64 + 3 * split_cells {
            return Err("a split cell lies below a leaf");
        }
        lattice.leaves = leaves;
        Ok(lattice)
    }

    /// One byte a cell, by id: whether it was split.
    pub fn split_bytes(&self) -> &[u8] {
        &self.split
    }

    /// The image's width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// The image's height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The side of the root cells, the tiles (`cell=`).
    pub fn root(&self) -> CellSize {
        self.root
    }

    /// The finest cell: the spacing of the slots.
    pub fn fine(&self) -> CellSize {
        self.fine
    }

    /// The finest level (cells of side `fine`).
    pub fn depth(&self) -> u32 {
        self.depth
    }

    /// Root cells across and down.
    pub fn tiles(&self) -> (u32, u32) {
        self.tiles
    }

    /// Root cells in all: across times down.
    pub fn tile_count(&self) -> u32 {
        self.tiles.0 * self.tiles.1
    }

    /// Every cell id, split or not, existing or not.
    pub fn cell_count(&self) -> usize {
        self.split.len()
    }

    /// The cell ids of tile `t` (row-major among the tiles).
    pub fn tile_cells(&self, t: u32) -> Range<CellId> {
        t * self.per_tile..(t + 1) * self.per_tile
    }

    /// Cells a tile holds.
    pub fn per_tile(&self) -> u32 {
        self.per_tile
    }

    /// The tile a cell lies in.
    pub fn tile_of(&self, cell: Cell) -> u32 {
        (cell.j >> cell.level) * self.tiles.0 + (cell.i >> cell.level)
    }

    /// A cell's side in slots.
    #[inline]
    pub fn side(&self, level: u32) -> u32 {
        1 << (self.depth - level)
    }

    /// A cell's side in lattice units.
    pub fn size(&self, level: u32) -> CellSize {
        CellSize(self.root.0 >> level)
    }

    /// The level of cells of side `size`, if the lattice has it.
    pub fn level_of(&self, size: CellSize) -> Option<u32> {
        let ratio = self.root.0.checked_div(size.0)?;
        (ratio.is_power_of_two() && size <= self.root && size >= self.fine).then(|| ratio.trailing_zeros())
    }

    /// A cell's id: its tile's range of ids ([`Lattice::tile_cells`]), then its
    /// level's, then row-major within the tile. Defined for every cell of the
    /// lattice's levels, whether it exists or not.
    #[inline]
    pub fn id(&self, cell: Cell) -> CellId {
        let l = cell.level;
        let m = (1 << l) - 1;
        let tile = (cell.j >> l) * self.tiles.0 + (cell.i >> l);
        tile * self.per_tile + level_offset(l) + ((cell.j & m) << l | (cell.i & m))
    }

    /// The cell whose [`Lattice::id`] is `id` (below [`Lattice::cell_count`]).
    pub fn cell(&self, id: CellId) -> Cell {
        let (tile, r) = (id / self.per_tile, id % self.per_tile);
        let mut level = 0;
        while level_offset(level + 1) <= r {
            level += 1;
        }
        let local = r - level_offset(level);
        let m = (1 << level) - 1;
        let (ti, tj) = (tile % self.tiles.0, tile / self.tiles.0);
        Cell { level, i: ti << level | (local & m), j: tj << level | local >> level }
    }

    /// Whether the cell was split: it has children and is no leaf.
    #[inline]
    pub fn is_split(&self, cell: Cell) -> bool {
        self.split[self.id(cell) as usize] != 0
    }

    /// Whether the cell is a root or its parent was split.
    pub fn exists(&self, cell: Cell) -> bool {
        cell.parent().is_none_or(|p| self.is_split(p))
    }

    /// Whether the cell exists and was not split: a cell of the image's partition.
    pub fn is_leaf(&self, cell: Cell) -> bool {
        self.exists(cell) && !self.is_split(cell)
    }

    /// Splits a leaf above the finest level into its four children.
    pub fn split(&mut self, cell: Cell) {
        debug_assert!(self.is_leaf(cell) && cell.level < self.depth, "{cell:?}: a leaf above the finest level");
        let id = self.id(cell) as usize;
        self.split[id] = 1;
        self.leaves += 3;
    }

    /// How many leaves there are: each tile is one, each split adds three.
    pub fn leaf_count(&self) -> u64 {
        self.leaves
    }

    /// The top-left corner of a cell, in slots across and down.
    #[inline]
    pub fn origin(&self, cell: Cell) -> (u32, u32) {
        let s = self.side(cell.level);
        (cell.i * s, cell.j * s)
    }

    /// The slot at `x` across and `y` down (slots: the lattice's grid of spacing `fine`).
    #[inline]
    pub fn slot(&self, x: u32, y: u32) -> Slot {
        let k = self.depth;
        let m = (1 << k) - 1;
        let tile = (y >> k) * (self.tiles.0 + 1) + (x >> k);
        tile << (2 * k) | (y & m) << k | (x & m)
    }

    /// Where slot `s` lies, across and down.
    #[inline]
    pub fn xy(&self, s: Slot) -> (u32, u32) {
        let k = self.depth;
        let m = (1 << k) - 1;
        let tile = s >> (2 * k);
        let (ti, tj) = (tile % (self.tiles.0 + 1), tile / (self.tiles.0 + 1));
        (ti << k | (s & m), tj << k | (s >> k & m))
    }

    /// Slots in all, used or not.
    pub fn slot_count(&self) -> usize {
        ((self.tiles.0 as usize + 1) * (self.tiles.1 as usize + 1)) << (2 * self.depth)
    }

    /// Slots across and down that can hold a point.
    pub fn slots(&self) -> (u32, u32) {
        (self.tiles.0 * self.side(0) + 1, self.tiles.1 * self.side(0) + 1)
    }

    /// The film position of slot `(x, y)` (pixels, `(0, 0)` the image's top-left
    /// corner, y down): exactly `(i + 0.5, j + 0.5)` for the centre of pixel
    /// `(i, j)`, the same `f32` the conventional per-pixel render gives the camera.
    #[inline]
    pub fn film(&self, x: u32, y: u32) -> Vec2 {
        let f = self.fine.0;
        Vec2::new((x * f) as f32 * 0.125 + 0.5, (y * f) as f32 * 0.125 + 0.5)
    }

    /// The film position of slot `s`.
    pub fn slot_film(&self, s: Slot) -> Vec2 {
        let (x, y) = self.xy(s);
        self.film(x, y)
    }

    /// The slot at the centre of pixel `(i, j)`, when the lattice has one there
    /// (the pixel is in the image, and its centre on the grid of slots).
    pub fn pixel_slot(&self, i: u32, j: u32) -> Option<Slot> {
        let (x, y, f) = (i * LATTICE_PER_PIXEL, j * LATTICE_PER_PIXEL, self.fine.0);
        (i < self.width && j < self.height && x % f == 0 && y % f == 0).then(|| self.slot(x / f, y / f))
    }

    /// The leaf containing lattice position `(x, y)` (lattice units), cells half-open.
    pub fn leaf_at_lattice(&self, x: u32, y: u32) -> Cell {
        self.leaf_at(x / self.fine.0, y / self.fine.0)
    }

    /// The slots of the cell's corners: top-left, top-right, bottom-right, bottom-left.
    #[inline]
    pub fn corners(&self, cell: Cell) -> [Slot; 4] {
        let (x, y) = self.origin(cell);
        let s = self.side(cell.level);
        [self.slot(x, y), self.slot(x + s, y), self.slot(x + s, y + s), self.slot(x, y + s)]
    }

    /// The slots a split of the cell gives points to: its centre, then the
    /// midpoints of its top, right, bottom and left edges (some may hold points
    /// already, made by the cell across).
    pub fn split_sites(&self, cell: Cell) -> [Slot; 5] {
        let (x, y) = self.origin(cell);
        let (s, h) = (self.side(cell.level), self.side(cell.level) / 2);
        [
            self.slot(x + h, y + h),
            self.slot(x + h, y),
            self.slot(x + s, y + h),
            self.slot(x + h, y + s),
            self.slot(x, y + h),
        ]
    }

    /// Every slot on the cell's boundary, its corners included: where the points
    /// of its own and of finer neighbours along its edges can be.
    pub fn boundary(&self, cell: Cell, mut f: impl FnMut(Slot)) {
        let (x0, y0) = self.origin(cell);
        let s = self.side(cell.level);
        let (x1, y1) = (x0 + s, y0 + s);
        for x in x0..=x1 {
            f(self.slot(x, y0));
            f(self.slot(x, y1));
        }
        for y in y0 + 1..y1 {
            f(self.slot(x0, y));
            f(self.slot(x1, y));
        }
    }

    /// The leaf that contains slot position `(x, y)`, cells taken half-open
    /// (`[x0, x0 + side)`); `(x, y)` inside the tiles.
    pub fn leaf_at(&self, x: u32, y: u32) -> Cell {
        let mut cell = Cell { level: 0, i: x >> self.depth, j: y >> self.depth };
        while cell.level < self.depth && self.is_split(cell) {
            let k = self.depth - cell.level - 1;
            cell = Cell { level: cell.level + 1, i: 2 * cell.i + (x >> k & 1), j: 2 * cell.j + (y >> k & 1) };
        }
        cell
    }

    /// The leaf that holds the square of `cell`: the cell itself, or the ancestor
    /// that exists; `None` when the cell was split (the square holds finer leaves)
    /// or lies outside the tiles.
    pub fn leaf_over(&self, cell: Cell) -> Option<Cell> {
        let (tx, ty) = self.tiles;
        if cell.i >> cell.level >= tx || cell.j >> cell.level >= ty {
            return None;
        }
        let mut c = cell;
        while !self.exists(c) {
            c = c.parent().expect("a root exists");
        }
        (c != cell || !self.is_split(c) || c.level == self.depth).then_some(c)
    }

    /// The root cell of tile `t`.
    pub fn tile_root(&self, t: u32) -> Cell {
        Cell { level: 0, i: t % self.tiles.0, j: t / self.tiles.0 }
    }

    /// The leaves of tile `t`, depth first, quarters in reading order.
    pub fn for_each_leaf(&self, t: u32, mut f: impl FnMut(Cell)) {
        let mut stack = vec![self.tile_root(t)];
        while let Some(cell) = stack.pop() {
            if cell.level < self.depth && self.is_split(cell) {
                let [a, b, c, d] = cell.children();
                stack.extend([d, c, b, a]);
            } else {
                f(cell);
            }
        }
    }

    /// Every leaf, tile by tile.
    pub fn leaves(&self) -> Vec<Cell> {
        let mut out = Vec::with_capacity(self.leaves as usize);
        for t in 0..self.tile_count() {
            self.for_each_leaf(t, |c| out.push(c));
        }
        out
    }

    /// The cell's square on the lattice, in lattice units from the centre of pixel
    /// `(0, 0)`: `(x0, y0, side)`.
    pub fn square(&self, cell: Cell) -> (u32, u32, u32) {
        let (x, y) = self.origin(cell);
        (x * self.fine.0, y * self.fine.0, self.root.0 >> cell.level)
    }

    /// The film rectangle between its corner points: `(min, max)` in pixels.
    pub fn film_rect(&self, cell: Cell) -> (Vec2, Vec2) {
        let (x, y) = self.origin(cell);
        let s = self.side(cell.level);
        (self.film(x, y), self.film(x + s, y + s))
    }

    /// The same cells over slots `2^more` times finer: the lattice a smaller
    /// `min-cell` needs. [`Lattice::slot_in_finer`] maps the slots.
    pub fn finer(&self, more: u32) -> Result<Lattice, LatticeError> {
        let fine = CellSize::from_lattice(self.fine.0 >> more).filter(|f| f.0 << more == self.fine.0);
        let mut finer = Lattice::new(self.width, self.height, self.root, fine.ok_or(LatticeError::TooLarge)?)?;
        for t in 0..self.tile_count() {
            for level in 0..=self.depth {
                let old = (t * self.per_tile + level_offset(level)) as usize;
                let new = (t * finer.per_tile + level_offset(level)) as usize;
                let n = 1usize << (2 * level);
                finer.split[new..new + n].copy_from_slice(&self.split[old..old + n]);
            }
        }
        finer.leaves = self.leaves;
        Ok(finer)
    }

    /// Where slot `s` of this lattice lies in `finer` ([`Lattice::finer`]).
    pub fn slot_in_finer(&self, finer: &Lattice, s: Slot) -> Slot {
        let (x, y) = self.xy(s);
        let more = finer.depth - self.depth;
        finer.slot(x << more, y << more)
    }

    /// The slots of the corners of every leaf, marked in `bits` (a bit a slot).
    pub fn mark_corners(&self, bits: &mut Bits) {
        for t in 0..self.tile_count() {
            self.for_each_leaf(t, |c| {
                for s in self.corners(c) {
                    bits.set(s as usize);
                }
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice(w: u32, h: u32, root: &str, fine: &str) -> Lattice {
        Lattice::new(w, h, root.parse().unwrap(), fine.parse().unwrap()).unwrap()
    }

    #[test]
    fn cell_sizes_parse_in_pixels_and_fractions() {
        assert_eq!("16".parse::<CellSize>().unwrap().lattice(), 128);
        assert_eq!("1/8".parse::<CellSize>().unwrap(), CellSize::EIGHTH);
        assert_eq!(CellSize::pixels(1), Some(CellSize::PIXEL));
        assert!("3".parse::<CellSize>().is_err() && "1/16".parse::<CellSize>().is_err());
        assert_eq!(CellSize::from_lattice(2).unwrap().to_string(), "1/4");
    }

    #[test]
    fn ids_and_slots_go_both_ways() {
        let l = lattice(45, 37, "8", "1/2");
        assert_eq!(l.tiles(), (6, 5));
        assert_eq!(l.depth(), 4);
        for id in 0..l.cell_count() as CellId {
            assert_eq!(l.id(l.cell(id)), id);
        }
        let (sx, sy) = l.slots();
        let mut seen = Bits::new(l.slot_count());
        for y in 0..sy {
            for x in 0..sx {
                let s = l.slot(x, y);
                assert_eq!(l.xy(s), (x, y));
                assert!(seen.insert(s as usize), "one slot a position");
            }
        }
        // A tile's cells are one range, its levels in turn.
        let c = Cell { level: 2, i: 9, j: 6 };
        assert_eq!(l.tile_of(c), 6 + 2);
        assert!(l.tile_cells(8).contains(&l.id(c)));
    }

    #[test]
    fn pixel_centres_are_slots_with_the_conventional_film_positions() {
        let l = lattice(10, 7, "4", "1");
        for j in 0..7 {
            for i in 0..10 {
                let s = l.pixel_slot(i, j).unwrap();
                assert_eq!(l.slot_film(s), Vec2::new(i as f32 + 0.5, j as f32 + 0.5));
            }
        }
        let coarse = lattice(10, 7, "4", "2");
        assert!(coarse.pixel_slot(1, 0).is_none());
        assert_eq!(coarse.slot_film(coarse.pixel_slot(2, 4).unwrap()), Vec2::new(2.5, 4.5));
    }

    #[test]
    fn splits_make_leaves_whose_corners_and_sites_are_shared() {
        let mut l = lattice(32, 32, "16", "1");
        assert_eq!((l.tiles(), l.leaf_count()), ((2, 2), 4));
        let root = Cell { level: 0, i: 0, j: 0 };
        l.split(root);
        assert_eq!(l.leaf_count(), 7);
        let [a, b, _, d] = root.children();
        assert!(l.is_leaf(a) && !l.is_leaf(root) && l.exists(d));
        // The centre is a corner of all four children; the right midpoint of the
        // root is the top-right child's bottom-right corner.
        let sites = l.split_sites(root);
        assert_eq!(l.corners(a)[BOTTOM_RIGHT], sites[0]);
        assert_eq!(l.corners(b)[BOTTOM_RIGHT], sites[2]);
        assert_eq!(l.corners(Cell { level: 0, i: 1, j: 0 })[TOP_LEFT], l.corners(root)[TOP_RIGHT]);
        // The leaf over a square: the cell, or the ancestor that exists.
        assert_eq!(l.leaf_over(a), Some(a));
        assert_eq!(l.leaf_over(Cell { level: 2, i: 5, j: 0 }), Some(Cell { level: 0, i: 1, j: 0 }));
        assert_eq!(l.leaf_over(root), None, "split: finer leaves");
        assert_eq!(l.leaf_over(Cell { level: 1, i: 4, j: 0 }), None, "outside the tiles");
        // Leaves by position: the half-open cells.
        assert_eq!(l.leaf_at(7, 7), a);
        assert_eq!(l.leaf_at(8, 7), b);
        assert_eq!(l.leaf_at(16, 0), Cell { level: 0, i: 1, j: 0 });
        let mut leaves = Vec::new();
        l.for_each_leaf(0, |c| leaves.push(c));
        assert_eq!(leaves, root.children().to_vec());
        // The boundary: every slot of the edges, once.
        let mut boundary = Vec::new();
        l.boundary(a, |s| boundary.push(s));
        boundary.sort();
        boundary.dedup();
        assert_eq!(boundary.len(), 4 * 8);
    }

    #[test]
    fn a_finer_lattice_keeps_the_splits_and_maps_the_slots() {
        let mut l = lattice(20, 12, "8", "1");
        l.split(Cell { level: 0, i: 1, j: 1 });
        l.split(Cell { level: 1, i: 3, j: 2 });
        let f = l.finer(2).unwrap();
        assert_eq!((f.depth(), f.leaf_count()), (5, l.leaf_count()));
        assert_eq!(f.leaves(), l.leaves());
        let s = l.corners(Cell { level: 2, i: 7, j: 4 })[BOTTOM_RIGHT];
        assert_eq!(f.slot_film(l.slot_in_finer(&f, s)), l.slot_film(s));
        let back = Lattice::from_parts(20, 12, l.root(), l.fine(), l.split_bytes().to_vec()).unwrap();
        assert_eq!(back.leaves(), l.leaves());
        let mut bad = l.split_bytes().to_vec();
        bad[l.id(Cell { level: 2, i: 0, j: 0 }) as usize] = 1;
        assert!(Lattice::from_parts(20, 12, l.root(), l.fine(), bad).is_err(), "a split cell under a leaf");
    }

    #[test]
    fn a_lattice_too_large_for_32_bits_is_refused() {
        assert_eq!(
            Lattice::new(1 << 20, 1 << 20, CellSize::PIXEL, CellSize::EIGHTH).err(),
            Some(LatticeError::TooLarge)
        );
        assert_eq!(
            Lattice::new(8, 8, CellSize::PIXEL, CellSize::pixels(2).unwrap()).err(),
            Some(LatticeError::FinerRoot)
        );
    }
}
