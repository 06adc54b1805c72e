//! Cutting a frame into tiles of even cost.
use crate::cost::CostMap;
use serde::{Deserialize, Serialize};

/// The pixels of the frame one tile holds, and what the coarse pass measured
/// they would cost.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Tile {
    /// Whole rows of the frame: `first`, `first + every`, `first + 2 every`, ...
    /// Tiles of every `every`-th row each sample the whole frame, so they cost
    /// the same however the cost is spread over it.
    Rows {
        /// The tile's first row.
        first: u32,
        /// The distance between its rows: the frame's tile count.
        every: u32,
        /// Estimated rays ([`crate::CostMap`]).
        cost: u64,
    },
    /// A rectangle of whole blocks: what a session's tile must be, since a
    /// session refines the cells at its edges with less around them to go by.
    Rect {
        /// The tile's top-left pixel in the frame.
        origin: (u32, u32),
        /// The tile's width and height in pixels.
        size: (u32, u32),
        /// Estimated rays ([`crate::CostMap`]).
        cost: u64,
    },
}

impl Tile {
    /// Estimated rays.
    pub fn cost(&self) -> u64 {
        match *self {
            Tile::Rows { cost, .. } | Tile::Rect { cost, .. } => cost,
        }
    }
}

/// Why a frame cannot be cut into the tiles asked for: there are none, or more
/// than its rows or blocks.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TilingError {
    /// The frame's size.
    pub frame: (u32, u32),
    /// The tiles asked for.
    pub tiles: usize,
    /// The most tiles it can be cut into.
    pub most: usize,
    /// What it is cut along: rows, or blocks of a side.
    pub unit: String,
}

impl std::fmt::Display for TilingError {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        let TilingError { frame: (w, h), tiles, most, unit } = self;
        write!(f, "cannot cut a {w}x{h} frame into {tiles} tiles of whole {unit}: it has {most}")
    }
}

impl std::error::Error for TilingError {}

/// Cuts the frame `frame` into `n` tiles of interleaved whole rows, tile `k`
/// taking rows `k, k + n, k + 2n, ...`: their row counts differ by one at most,
/// and each row's neighbours go to the other tiles, so their costs follow the
/// rows' and not the estimate's errors. Each knows its estimated cost.
pub fn interleave(map: &CostMap, frame: (u32, u32), n: usize) -> Result<Vec<Tile>, TilingError> {
    let h = frame.1;
    if n == 0 || n > h as usize {
        return Err(TilingError { frame, tiles: n, most: h as usize, unit: "rows".into() });
    }
    // A row's share of its row of blocks' cost.
    let row_cost = |y: u32| {
        let b = y / map.block;
        let rows_in = map.block.min(h - b * map.block) as u64;
        let at = (b * map.columns) as usize;
        map.costs[at..at + map.columns as usize].iter().sum::<u64>() / rows_in.max(1)
    };
    let every = n as u32;
    Ok((0..every).map(|first| Tile::Rows { first, every, cost: (first..h).step_by(n).map(row_cost).sum() }).collect())
}

/// Cuts the frame `frame` into `n` rectangles of whole blocks of `map`, in two
/// recursively: each cut goes across the rectangle (either way) where the tiles
/// of the costlier part cost least, each part holding as many of the `n` tiles
/// as its share of the cost asks. Tiles come first part first
/// (top-left first); each knows its measured cost.
pub fn balance(map: &CostMap, frame: (u32, u32), n: usize) -> Result<Vec<Tile>, TilingError> {
    let blocks = map.columns as usize * map.rows as usize;
    if n == 0 || n > blocks {
        let unit = format!("{}-pixel blocks", map.block);
        return Err(TilingError { frame, tiles: n, most: blocks, unit });
    }
    let sums = Sums::new(map);
    let mut tiles = Vec::with_capacity(n);
    cut(&sums, map, frame, Rect { x0: 0, y0: 0, x1: map.columns, y1: map.rows }, n, &mut tiles);
    Ok(tiles)
}

/// A rectangle of blocks, `[x0, x1) x [y0, y1)`.
#[derive(Clone, Copy, Debug)]
struct Rect {
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
}

impl Rect {
    fn blocks(&self) -> usize {
        (self.x1 - self.x0) as usize * (self.y1 - self.y0) as usize
    }
}

fn cut(sums: &Sums, map: &CostMap, frame: (u32, u32), r: Rect, n: usize, out: &mut Vec<Tile>) {
    if n == 1 {
        let px = |b: u32, limit: u32| (b * map.block).min(limit);
        let origin = (px(r.x0, frame.0), px(r.y0, frame.1));
        let size = (px(r.x1, frame.0) - origin.0, px(r.y1, frame.1) - origin.1);
        out.push(Tile::Rect { origin, size, cost: sums.cost(r) });
        return;
    }
    // Across either side, where the tiles of the costlier part cost least, each
    // part holding as many tiles as its share of the cost asks (and fits).
    let xs = (r.x0 + 1..r.x1).map(|k| (Rect { x1: k, ..r }, Rect { x0: k, ..r }));
    let ys = (r.y0 + 1..r.y1).map(|k| (Rect { y1: k, ..r }, Rect { y0: k, ..r }));
    let mut best: Option<(f64, Rect, Rect, usize)> = None;
    for (first, second) in xs.chain(ys) {
        let (c1, c2) = (sums.cost(first) as f64, sums.cost(second) as f64);
        let (low, high) = (n.saturating_sub(second.blocks()).max(1), (n - 1).min(first.blocks()));
        let share = n as f64 * c1 / (c1 + c2).max(1.0);
        for a in [share.floor() as usize, share.ceil() as usize] {
            let a = a.clamp(low, high);
            let worst = (c1 / a as f64).max(c2 / (n - a) as f64);
            if best.is_none_or(|(b, ..)| worst < b) {
                best = Some((worst, first, second, a));
            }
        }
    }
    let Some((_, first, second, a)) = best else { unreachable!("a rectangle of at least {n} > 1 blocks has a cut") };
    cut(sums, map, frame, first, a, out);
    cut(sums, map, frame, second, n - a, out);
}

/// Summed-area table of block costs: any rectangle's cost in four look-ups.
struct Sums {
    stride: usize,
    sums: Vec<u64>,
}

impl Sums {
    fn new(map: &CostMap) -> Sums {
        let (w, h) = (map.columns as usize, map.rows as usize);
        let stride = w + 1;
        let mut sums = vec![0u64; stride * (h + 1)];
        for y in 0..h {
            for x in 0..w {
                sums[(y + 1) * stride + x + 1] =
                    map.costs[y * w + x] + sums[y * stride + x + 1] + sums[(y + 1) * stride + x] - sums[y * stride + x];
            }
        }
        Sums { stride, sums }
    }

    fn cost(&self, r: Rect) -> u64 {
        let at = |x: u32, y: u32| self.sums[y as usize * self.stride + x as usize];
        at(r.x1, r.y1) + at(r.x0, r.y0) - at(r.x0, r.y1) - at(r.x1, r.y0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(columns: u32, rows: u32, cost: impl Fn(u32, u32) -> u64) -> CostMap {
        let costs = (0..rows).flat_map(|y| (0..columns).map(move |x| (x, y))).map(|(x, y)| cost(x, y)).collect();
        CostMap { block: 16, columns, rows, costs }
    }

    /// Every pixel in exactly one tile, every rectangle inside the frame and aligned.
    fn assert_cover(tiles: &[Tile], frame: (u32, u32), block: u32) {
        let mut hits = vec![0u8; frame.0 as usize * frame.1 as usize];
        for t in tiles {
            let Tile::Rect { origin, size, .. } = *t else { panic!("{t:?}") };
            assert!(size.0 > 0 && size.1 > 0 && origin.0 % block == 0 && origin.1 % block == 0, "{t:?}");
            for y in origin.1..origin.1 + size.1 {
                for x in origin.0..origin.0 + size.0 {
                    hits[(y * frame.0 + x) as usize] += 1;
                }
            }
        }
        assert!(hits.iter().all(|&h| h == 1));
    }

    #[test]
    fn any_count_of_tiles_covers_the_frame_once() {
        let frame = (150, 90);
        let m = map(10, 6, |x, y| 1 + (x * 7 + y * 3) as u64 % 5);
        for n in 1..=60 {
            let tiles = balance(&m, frame, n).unwrap();
            assert_eq!(tiles.len(), n);
            assert_cover(&tiles, frame, 16);
            assert_eq!(tiles.iter().map(Tile::cost).sum::<u64>(), m.total());
        }
        assert!(balance(&m, frame, 61).unwrap_err().to_string().contains("it has 60"));
        assert!(balance(&m, frame, 0).is_err());
    }

    #[test]
    fn an_expensive_corner_gets_smaller_tiles() {
        // A corner a hundred times as costly per block as the rest.
        let m = map(32, 32, |x, y| if x < 8 && y < 8 { 100 } else { 1 });
        let tiles = balance(&m, (512, 512), 8).unwrap();
        let most = tiles.iter().map(Tile::cost).max().unwrap();
        let even = m.total() / 8;
        assert!(most * 10 <= even * 13, "the costliest tile {most} is over 1.3x the even share {even}: {tiles:?}");
        let corner =
            tiles.iter().filter(|t| matches!(t, Tile::Rect { origin, .. } if origin.0 < 128 && origin.1 < 128));
        assert!(corner.count() >= 4, "{tiles:?}");
    }

    #[test]
    fn interleaved_rows_take_every_nth_row_and_cost_alike_however_the_cost_lies() {
        // All the cost in the top quarter: rectangles would need the estimate to be right.
        let m = map(8, 16, |_, y| if y < 4 { 1000 } else { 1 });
        let frame = (128, 250);
        for n in [1, 2, 3, 7, 250] {
            let tiles = interleave(&m, frame, n).unwrap();
            let mut rows = vec![0u8; 250];
            for (k, t) in tiles.iter().enumerate() {
                let Tile::Rows { first, every, .. } = *t else { panic!("{t:?}") };
                assert_eq!((first, every), (k as u32, n as u32));
                (first..250).step_by(n).for_each(|y| rows[y as usize] += 1);
            }
            assert!(rows.iter().all(|&r| r == 1), "{n} tiles");
            let (most, least) = (tiles.iter().map(Tile::cost).max(), tiles.iter().map(Tile::cost).min());
            // Apart by a row at most: here a costly row, 8 blocks of 1000 over 16 rows.
            assert!(most.unwrap() - least.unwrap() <= 500, "{n} tiles: {tiles:?}");
        }
        assert!(interleave(&m, frame, 251).unwrap_err().to_string().contains("whole rows: it has 250"));
        assert!(interleave(&m, frame, 0).is_err());
    }
}
