//! Image cells: a quadtree of square cells over the film, whose corners are the
//! sample points (see the crate docs for the lattice and its half-pixel offset).
//!
//! Longer than most files: the quadtree, its shared corner points and edge lookups
//! are one structure, and a quarter of the file is its tests.
use glam::Vec2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::ops::Range;
use std::str::FromStr;

/// Lattice units per pixel: points sit on a grid of 1/8 pixel, the smallest cell.
pub const LATTICE_PER_PIXEL: u32 = 8;

/// A sample point's position on the lattice, in 1/8 pixel from the centre of pixel
/// `(0, 0)`: film position `(x / 8 + 0.5, y / 8 + 0.5)` (see [`PointKey::film`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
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
#[derive(Clone, Copy, Debug, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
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
    leaves: usize,
    /// Per cell, its position in the group [`Cells::split_all`] is splitting, or
    /// `NOT_IN_GROUP`: which of two neighbours split together makes their midpoint.
    group: Vec<u32>,
}

const NOT_IN_GROUP: u32 = u32::MAX;

/// Root cells across and down over a `width x height` image: `None` when their
/// corners' lattice keys would not fit in 32 bits.
fn root_grid(width: u32, height: u32, root: CellSize) -> Option<(u32, u32)> {
    let r = root.lattice() as u64;
    let span = |n: u32| (n as u64 * LATTICE_PER_PIXEL as u64).div_ceil(r).max(1);
    let (x, y) = (span(width), span(height));
    ((x + 1) * r <= u32::MAX as u64 && (y + 1) * r <= u32::MAX as u64).then_some((x as u32, y as u32))
}

/// Where a split finds the midpoint of one of its edges.
#[derive(Clone, Copy, Debug)]
enum Midpoint {
    /// Made before the group: this point.
    Known(u32),
    /// Made by this split.
    New,
    /// Made by the split at this position in the group, earlier than this one.
    Earlier(u32),
}

/// One split of a group, planned against the quadtree as it was before the group.
#[derive(Clone, Copy, Debug)]
struct Plan {
    /// Top, right, bottom, left.
    midpoints: [Midpoint; 4],
    touched: [CellId; 4],
    touched_len: u8,
}

impl Plan {
    fn new_points(&self) -> u32 {
        1 + self.midpoints.iter().filter(|m| matches!(m, Midpoint::New)).count() as u32
    }

    /// The id of the midpoint of `side`, made by this split, whose points start at `first`.
    fn own(&self, side: usize, first: u32) -> u32 {
        debug_assert!(matches!(self.midpoints[side], Midpoint::New));
        first + self.midpoints[..side].iter().filter(|m| matches!(m, Midpoint::New)).count() as u32
    }
}

impl Cells {
    /// Root cells of side `root` tile the image from the centre of pixel `(0, 0)`:
    /// `ceil(width / root)` by `ceil(height / root)` of them (one for an empty image),
    /// so every pixel centre lies in one and cells may reach past the right and
    /// bottom edges. Their corners are the first points, in row-major order.
    pub fn new(width: u32, height: u32, root: CellSize) -> Cells {
        let r = root.lattice();
        let (roots_x, roots_y) = root_grid(width, height, root).expect("image too large for the lattice");
        let keys = (0..=roots_y).flat_map(|j| (0..=roots_x).map(move |i| PointKey::new(i * r, j * r))).collect();
        let id = |i: u32, j: u32| j * (roots_x + 1) + i;
        let cells: Vec<Cell> = (0..roots_y)
            .flat_map(|j| {
                (0..roots_x).map(move |i| Cell {
                    x: i * r,
                    y: j * r,
                    size: r,
                    corners: [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)],
                    first_child: NO_CHILDREN,
                })
            })
            .collect();
        Cells { width, height, root: r, roots_x, roots_y, leaves: cells.len(), cells, keys, group: Vec::new() }
    }

    /// The quadtree as plain arrays, to be saved: every cell ever made, and every
    /// point's lattice key. [`Cells::from_parts`] makes it again.
    pub fn parts(&self) -> (&[Cell], &[PointKey]) {
        (&self.cells, &self.keys)
    }

    /// The quadtree whose [`Cells::parts`] these are, over a `width x height`
    /// image with roots of side `root`; refused when they cannot be its.
    pub fn from_parts(
        width: u32,
        height: u32,
        root: CellSize,
        cells: Vec<Cell>,
        keys: Vec<PointKey>,
    ) -> Result<Cells, &'static str> {
        // What `new` would make, worked out before it is made: an image too large
        // for the lattice, or more roots than the parts hold, cannot be theirs.
        let fits = |(rx, ry): (u32, u32)| (rx as u64 + 1) * (ry as u64 + 1) <= keys.len() as u64;
        if !root_grid(width, height, root).is_some_and(fits) {
            return Err("the image and its root cells do not fit the parts");
        }
        let roots = Cells::new(width, height, root);
        let (n, points) = (cells.len(), keys.len());
        let same_root = |(c, r): (&Cell, &Cell)| (c.x, c.y, c.size, c.corners) == (r.x, r.y, r.size, r.corners);
        if n < roots.cells.len() || points < roots.keys.len() || !cells.iter().zip(&roots.cells).all(same_root) {
            return Err("the root cells are not this image's");
        }
        let sound = |c: &Cell| {
            c.corners.iter().all(|&p| (p as usize) < points)
                && (c.first_child == NO_CHILDREN || (c.first_child as usize) < n.saturating_sub(3))
                && c.size.is_power_of_two()
        };
        if !cells.iter().all(sound) {
            return Err("a cell names a point or a child that does not exist");
        }
        let leaves = cells.iter().filter(|c| c.is_leaf()).count();
        Ok(Cells { cells, keys, leaves, group: Vec::new(), ..roots })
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

    /// The point at a lattice position, if one was made: a corner of one of the
    /// leaves around it (a cell's corner stays the corner of one of its leaves).
    pub fn point_at(&self, key: PointKey) -> Option<u32> {
        [(0, 0), (1, 0), (0, 1), (1, 1)].into_iter().find_map(|(dx, dy)| {
            let leaf = self.descend(key.x.checked_sub(dx)?, key.y.checked_sub(dy)?, 1)?;
            let cell = &self.cells[leaf as usize];
            (0..4).find(|&c| cell.key(c) == key).map(|c| cell.corners[c])
        })
    }

    /// How many points [`Cells::split`] would make for this cell: its centre, and
    /// the edge midpoints no neighbour has made yet.
    pub fn split_cost(&self, id: CellId) -> u32 {
        let cell = &self.cells[id as usize];
        1 + SIDES.iter().filter(|&&side| self.known_midpoint(cell, side).is_none()).count() as u32
    }

    /// The midpoint of the cell's edge on `side`, if the cell across it, of the same
    /// size, was split (no other split makes that point).
    fn known_midpoint(&self, cell: &Cell, side: Side) -> Option<u32> {
        let n = &self.cells[self.across(cell, side)? as usize];
        (n.size == cell.size && !n.is_leaf()).then(|| self.side_midpoint(n, side.opposite()))
    }

    /// The midpoint of a split cell's edge on `side`: a corner of its children.
    fn side_midpoint(&self, cell: &Cell, side: Side) -> u32 {
        let c = cell.first_child as usize;
        match side {
            Side::Top => self.cells[c].corners[TOP_RIGHT],
            Side::Right => self.cells[c + 1].corners[BOTTOM_RIGHT],
            Side::Bottom => self.cells[c + 2].corners[BOTTOM_RIGHT],
            Side::Left => self.cells[c].corners[BOTTOM_LEFT],
        }
    }

    /// Splits a leaf into four, making the points it needs that no neighbour has
    /// made yet. `None` for a cell already split or of 1/8 pixel (the lattice's step).
    pub fn split(&mut self, id: CellId) -> Option<Split> {
        let cell = self.cells[id as usize];
        if !cell.is_leaf() || cell.size == 1 {
            return None;
        }
        self.split_all(&[id]).pop()
    }

    /// Splits every cell of `ids` (distinct leaves larger than 1/8 pixel), making the
    /// same cells and points, with the same ids, as [`Cells::split`] on each in
    /// turn, but planned and built in parallel. A split's [`Split::touched`] names
    /// the leaves as they were before the group: one split later in the group (or
    /// earlier, when larger) is named instead of its child; a caller keeps the leaves.
    pub fn split_all(&mut self, ids: &[CellId]) -> Vec<Split> {
        self.group.resize(self.cells.len(), NOT_IN_GROUP);
        for (k, &id) in ids.iter().enumerate() {
            let cell = &self.cells[id as usize];
            assert!(cell.is_leaf() && cell.size > 1, "cell {id}: a leaf larger than 1/8 pixel is split once");
            assert_eq!(self.group[id as usize], NOT_IN_GROUP, "cell {id} is split once");
            self.group[id as usize] = k as u32;
        }
        let plans: Vec<Plan> = ids.par_iter().enumerate().map(|(k, &id)| self.plan(k as u32, id)).collect();
        for &id in ids {
            self.group[id as usize] = NOT_IN_GROUP;
        }
        let mut firsts = Vec::with_capacity(ids.len());
        let mut next = self.keys.len() as u32;
        for plan in &plans {
            firsts.push(next);
            next += plan.new_points();
        }
        let first_cell = self.cells.len() as u32;
        let parents: Vec<Cell> = ids.iter().map(|&id| self.cells[id as usize]).collect();
        for (k, &id) in ids.iter().enumerate() {
            self.cells[id as usize].first_child = first_cell + 4 * k as u32;
        }
        self.cells.par_extend((0..4 * ids.len()).into_par_iter().map(|i| {
            let k = i / 4;
            child(&parents[k], i % 4, &midpoints(k, &plans, &firsts), firsts[k] + plans[k].new_points() - 1)
        }));
        for (parent, plan) in parents.iter().zip(&plans) {
            let (x, y, s, h) = (parent.x, parent.y, parent.size, parent.size / 2);
            let sides = [(x + h, y), (x + s, y + h), (x + h, y + s), (x, y + h)];
            for (side, (mx, my)) in plan.midpoints.iter().zip(sides) {
                if matches!(side, Midpoint::New) {
                    self.keys.push(PointKey::new(mx, my));
                }
            }
            self.keys.push(PointKey::new(x + h, y + h));
        }
        self.leaves += 3 * ids.len();
        (0..ids.len())
            .map(|k| {
                let first_child = first_cell + 4 * k as u32;
                let end = firsts.get(k + 1).copied().unwrap_or(next);
                Split {
                    children: [first_child, first_child + 1, first_child + 2, first_child + 3],
                    new_points: firsts[k]..end,
                    touched: plans[k].touched,
                    touched_len: plans[k].touched_len,
                }
            })
            .collect()
    }

    /// Where the split at position `k` of the group finds each edge midpoint.
    fn plan(&self, k: u32, id: CellId) -> Plan {
        let cell = &self.cells[id as usize];
        let mut plan = Plan { midpoints: [Midpoint::New; 4], touched: [0; 4], touched_len: 0 };
        for side in SIDES {
            let Some(n) = self.across(cell, side) else { continue };
            let across = &self.cells[n as usize];
            let midpoint = if across.size != cell.size {
                Midpoint::New
            } else if !across.is_leaf() {
                Midpoint::Known(self.side_midpoint(across, side.opposite()))
            } else {
                match self.group[n as usize] {
                    j if j < k => Midpoint::Earlier(j),
                    _ => Midpoint::New,
                }
            };
            // A new edge midpoint lies on the boundary of the leaf across, as large or
            // larger: its homogeneity must be tested again.
            if matches!(midpoint, Midpoint::New) {
                plan.touched[plan.touched_len as usize] = n;
                plan.touched_len += 1;
            }
            plan.midpoints[side as usize] = midpoint;
        }
        plan
    }

    /// Every point on a leaf's boundary, once each, walking around it from the
    /// top-left corner (clockwise on screen): its corners and the points that finer
    /// cells across its edges made — what the homogeneity test compares.
    ///
    /// A point strictly inside a leaf's edge was made by a split of a cell across it,
    /// of the same size or smaller: the subtree of the same-size cell across holds
    /// them all, each a corner where two of its cells along the edge meet.
    pub fn boundary_points(&self, id: CellId, out: &mut Vec<u32>) {
        out.clear();
        let cell = &self.cells[id as usize];
        debug_assert!(cell.is_leaf(), "a split cell's own children make points on its edges too");
        for side in SIDES {
            out.push(cell.corners[side as usize]);
            if let Some(n) = self.across(cell, side)
                && self.cells[n as usize].size == cell.size
            {
                self.edge_points(n, side.opposite(), out);
            }
        }
    }

    /// The points strictly inside the edge on `side` of cell `id`, walked
    /// counter-clockwise around it (clockwise around the cell across).
    fn edge_points(&self, id: CellId, side: Side, out: &mut Vec<u32>) {
        let cell = &self.cells[id as usize];
        let Some(c) = cell.children() else { return };
        let (first, second) = match side {
            Side::Top => (c[1], c[0]),
            Side::Right => (c[3], c[1]),
            Side::Bottom => (c[2], c[3]),
            Side::Left => (c[0], c[2]),
        };
        self.edge_points(first, side, out);
        out.push(self.side_midpoint(cell, side));
        self.edge_points(second, side, out);
    }

    /// The leaves that share a stretch of edge with the cell (not just a corner), each
    /// once: the cells whose boundaries change when this one's do.
    pub fn neighbours(&self, id: CellId, out: &mut Vec<CellId>) {
        out.clear();
        let cell = self.cells[id as usize];
        for side in SIDES {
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

/// The ids of the edge midpoints (top, right, bottom, left) of the split at
/// position `k` of a group, whose new points start at `firsts[k]`: the new edge
/// midpoints in that order, then the centre.
fn midpoints(k: usize, plans: &[Plan], firsts: &[u32]) -> [u32; 4] {
    let mut made = 0;
    SIDES.map(|side| match plans[k].midpoints[side as usize] {
        Midpoint::Known(p) => p,
        Midpoint::New => {
            made += 1;
            firsts[k] + made - 1
        }
        Midpoint::Earlier(j) => plans[j as usize].own(side.opposite() as usize, firsts[j as usize]),
    })
}

/// Child `which` (reading order) of `parent`, given its edge midpoints and centre.
fn child(parent: &Cell, which: usize, mid: &[u32; 4], centre: u32) -> Cell {
    let h = parent.size / 2;
    let [top, right, bottom, left] = *mid;
    let [tl, tr, br, bl] = parent.corners;
    let (dx, dy, corners) = match which {
        0 => (0, 0, [tl, top, centre, left]),
        1 => (h, 0, [top, tr, right, centre]),
        2 => (0, h, [left, centre, bottom, bl]),
        _ => (h, h, [centre, right, br, bottom]),
    };
    Cell { x: parent.x + dx, y: parent.y + dy, size: h, corners, first_child: NO_CHILDREN }
}

/// A side of a cell, in the order of its corners' edges (clockwise from the top).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Side {
    Top,
    Right,
    Bottom,
    Left,
}

const SIDES: [Side; 4] = [Side::Top, Side::Right, Side::Bottom, Side::Left];

impl Side {
    fn opposite(self) -> Side {
        SIDES[(self as usize + 2) % 4]
    }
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
    fn a_group_splits_as_its_cells_one_by_one() {
        let mut rng = Rng::new(11);
        let mut grouped = Cells::new(70, 40, size("8"));
        for round in 0..12 {
            let leaves: Vec<CellId> = grouped.leaves().filter(|&l| grouped.cell(l).size > 1).collect();
            // A random half of the leaves, neighbours split together among them.
            let mut ids: Vec<CellId> = leaves.into_iter().filter(|_| rng.below(2) == 0).collect();
            if round % 3 == 0 {
                ids.reverse();
            }
            let mut serial = grouped.clone();
            let one_by_one: Vec<Split> = ids.iter().map(|&id| serial.split(id).unwrap()).collect();
            let together = grouped.split_all(&ids);
            assert_eq!(grouped.cells, serial.cells, "round {round}");
            assert_eq!(grouped.keys, serial.keys);
            assert_eq!(grouped.leaf_count(), serial.leaf_count());
            let leaves_to_test = |splits: &[Split]| {
                let mut v: Vec<CellId> = splits
                    .iter()
                    .flat_map(|s| s.touched().iter().chain(&s.children).copied())
                    .filter(|&c| grouped.cell(c).is_leaf())
                    .collect();
                v.sort_unstable();
                v.dedup();
                v
            };
            assert_eq!(leaves_to_test(&together), leaves_to_test(&one_by_one));
            for (a, b) in together.iter().zip(&one_by_one) {
                assert_eq!((a.children, &a.new_points), (b.children, &b.new_points));
            }
        }
        assert!(grouped.leaf_count() > 2000);
    }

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
