//! Shading levels of the store's points: in batches of chunks, each batch planned,
//! sliced into pieces walked in parallel, and joined.
//!
//! - *Plan*: the points go in batches of whole chunks, in point order, so that the
//!   rays kept for the next level are decided in that order whatever the thread
//!   count, never exceed the budget, and a caller may stop between two batches.
//! - *Slice*: a batch is cut into pieces that never cross a chunk, and each piece
//!   gets its share of every per-point array and the kept rays of its own points.
//! - *Join*: each chunk's pieces' new rays are joined in point order and offered to
//!   the kept rays; emptied vectors go back to a pool for the next batch's pieces.
//!
//! The pool hands its vectors to a batch's pieces in their order before the batch
//! runs and takes them back after it, so which vector a piece fills, and with it
//! what a vector's capacity is and whether a chunk fits the budget, never depends
//! on the threads' timing.
use crate::control::Flow;
use crate::kept_rays::RAY_BYTES;
use crate::store::{Layout, Point, PointStore, Record, encode_level, pixel_centre};
use crescendo_accel::PyramidContents;
use crescendo_film::{Encoding, quantize};
use crescendo_scene::Color;
use crescendo_tracer::{CameraRays, EyeHit, LevelWalk, MAX_DEPTH, PendingRay, RayCounts, ShadowCache, Tracer};
use rayon::prelude::*;
use std::ops::Range;

/// Points per unit of kept rays (all of a chunk's rays are kept, or none).
pub(crate) const CHUNK: usize = 4096;
/// Chunks walked in parallel between two decisions on what to keep, at least.
const MIN_BATCH_CHUNKS: usize = 16;
/// Chunks walked between two chances to stop, at most: 131 072 points, about 70 ms of
/// a depth-5 walk on two cores, so that a control acts within a frame or two.
#[cfg(not(test))]
const MAX_BATCH_CHUNKS: usize = 32;
/// One chunk a batch, so that the unit tests' small images stop part-way through a walk.
#[cfg(test)]
const MAX_BATCH_CHUNKS: usize = 1;
/// Points per parallel task, at most, in a batch of fewer than
/// `WHOLE_CHUNK_PIECES` chunks' points.
const PIECE: usize = 256;
/// Chunks' worth of points from which a batch's tasks are its whole chunks.
const WHOLE_CHUNK_PIECES: usize = 4;

/// What to shade: levels `from..=to` of the points in `range`.
///
/// Deepening (`from > 1`) walks a suffix of the points that starts at a chunk
/// boundary (every point, or those past a [`crate::store::Frontier`]). A walk from
/// the eye covers the newest points (a suffix), which may share their first chunk
/// with older points: that chunk's kept rays are then extended with theirs, or, if
/// it was not kept, it stays unkept (its older points have no rays there).
pub(crate) struct Walk<'w> {
    pub range: Range<usize>,
    pub from: u32,
    pub to: u32,
    /// Bytes of rays to keep for the next level, at most (`reuse`).
    pub budget: u64,
    /// Indexed from `range.start`: the candidates an eye ray can only hit.
    pub within: Option<&'w [Option<&'w PyramidContents>]>,
    /// A walk from the eye appends every point's eye hit here, if given.
    pub eye_hits: Option<&'w mut Vec<EyeHit>>,
    /// The kept 8-bit image of pixel-mode points, to rewrite as they deepen.
    pub display: Option<(&'w mut [u8], Encoding)>,
}

/// What a walk did: it covered `range.start..end`, and `end` is `range.end` unless
/// the caller stopped it.
pub(crate) struct Walked {
    pub counts: RayCounts,
    pub skipped: u64,
    pub end: usize,
}

impl PointStore {
    /// Walks `walk`'s levels over its points, calling `after_batch` after each batch
    /// with the store, the batch's points and the rays cast so far; stops there when
    /// it says so.
    pub fn walk(
        &mut self,
        tracer: &Tracer,
        camera: &CameraRays,
        walk: Walk,
        after_batch: &mut dyn FnMut(&PointStore, Range<usize>, RayCounts) -> Flow,
    ) -> Walked {
        let Walk { range, from, to, budget, within, mut eye_hits, display } = walk;
        debug_assert!(from == 1 || range.start % CHUNK == 0, "a deepening starts at a chunk");
        debug_assert!(from == 1 || range.end == self.points.len(), "a deepening walks to the newest point");
        debug_assert_eq!(range.end, self.points.len(), "a walk ends with the newest point");
        debug_assert!(from == 1 || eye_hits.is_none(), "only a walk from the eye meets the eye hits");
        let stride = self.stride();
        // Emptied vectors for the pieces to fill: the spares, then each vector of
        // kept rays once a batch has walked from it, so that a step's rays mostly
        // go where the last step's were instead of into fresh pages.
        let mut pool = self.kept.take_spares();
        let (mut display, encoding) = match display {
            Some((bytes, encoding)) => (bytes, encoding),
            None => (&mut [][..], Encoding::Linear),
        };
        let walker = PieceWalker {
            tracer,
            camera,
            from,
            to,
            stride,
            width: match self.layout {
                Layout::Pixels { width } => width,
                Layout::Film(_) => 0,
            },
            encoding,
            // No announced step goes deeper than the plan: rays below it would never be used.
            collect: budget > 0 && (self.planned_depth == 0 || to < self.planned_depth),
            eye_hits: eye_hits.is_some(),
        };
        let mut walked = Walked { counts: RayCounts::default(), skipped: 0, end: range.start };
        for chunks in batches(&range, budget, walker.collect) {
            let span = (chunks.start * CHUNK).max(range.start)..(chunks.end * CHUNK).min(range.end);
            let mut old: Vec<Option<Vec<PendingRay>>> = chunks.clone().map(|c| self.kept.take(c)).collect();
            let piece_len = if span.len() >= WHOLE_CHUNK_PIECES * CHUNK { CHUNK } else { PIECE };
            // Deepening walks every point of a chunk: a piece of a whole chunk then owns its kept rays.
            let mut whole = if from > 1 && piece_len == CHUNK { std::mem::take(&mut old) } else { Vec::new() };
            let shown = if display.is_empty() { 0 } else { span.len() * 3 };
            let (batch_display, rest) = std::mem::take(&mut display).split_at_mut(shown);
            display = rest;
            let within = within.map(|w| &w[span.start - range.start..span.end - range.start]);
            let mut pieces = self.slice(&span, piece_len, stride, within, batch_display, &old, &mut whole);
            if walker.collect {
                for piece in &mut pieces {
                    piece.fill = pool.pop().unwrap_or_default();
                }
            }
            let mut results: Vec<(usize, PieceResult)> =
                pieces.into_par_iter().map(|piece| (piece.chunk, walker.walk_piece(piece))).collect();
            for (_, r) in &mut results {
                if let Some(spent) = r.spent.take() {
                    give_back(&mut pool, spent);
                }
                walked.counts += r.counts;
                walked.skipped += r.skipped;
                if let Some(hits) = eye_hits.as_deref_mut() {
                    hits.extend_from_slice(&r.eye_hits);
                }
            }
            if walker.collect {
                self.join(&mut pool, chunks, range.start, results, old, budget);
            }
            walked.end = span.end;
            if after_batch(self, span, walked.counts) == Flow::Stop {
                break;
            }
        }
        // What the pool still holds stays a spare, as far as the budget allows.
        for rays in pool {
            self.kept.recycle(rays, budget);
        }
        walked
    }

    /// Cuts the batch `span` into pieces of at most `piece_len` points that never
    /// cross a chunk, each with its share of every per-point array and the kept rays
    /// of its own points: borrowed from `old`, or owned when `whole` has its chunk's.
    #[allow(clippy::too_many_arguments)] // the batch's share of each per-point array
    fn slice<'p>(
        &'p mut self,
        span: &Range<usize>,
        piece_len: usize,
        stride: usize,
        within: Option<&'p [Option<&'p PyramidContents>]>,
        display: &'p mut [u8],
        old: &'p [Option<Vec<PendingRay>>],
        whole: &mut [Option<Vec<PendingRay>>],
    ) -> Vec<Piece<'p>> {
        let first_chunk = span.start / CHUNK;
        let mut bounds = Vec::new();
        let mut at = span.start;
        while at < span.end {
            let end = (at + piece_len).min((at / CHUNK + 1) * CHUNK).min(span.end);
            bounds.push(at..end);
            at = end;
        }
        let mut positions: &[[f32; 2]] = match &self.layout {
            Layout::Film(xy) => &xy[span.clone()],
            Layout::Pixels { .. } => &[],
        };
        let shown = if display.is_empty() { 0 } else { 3 };
        let points = carve(&mut self.points[span.clone()], &bounds, 1);
        let levels = carve(&mut self.levels[span.start * stride..span.end * stride], &bounds, stride);
        let displays = carve(display, &bounds, shown);
        let mut pieces = Vec::with_capacity(bounds.len());
        for (((b, points), levels), display) in bounds.iter().zip(points).zip(levels).zip(displays) {
            let chunk = b.start / CHUNK;
            let (xy, rest) = positions.split_at(if positions.is_empty() { 0 } else { b.len() });
            positions = rest;
            let owned = whole.get_mut(chunk - first_chunk).and_then(Option::take);
            let kept = match owned {
                Some(_) => None,
                None => old.get(chunk - first_chunk).and_then(|rays| rays.as_deref()).map(|rays| {
                    let lo = rays.partition_point(|r| (r.sample as usize) < b.start);
                    let hi = rays.partition_point(|r| (r.sample as usize) < b.end);
                    &rays[lo..hi]
                }),
            };
            let within = within.map(|w| &w[b.start - span.start..b.end - span.start]);
            pieces.push(Piece {
                chunk,
                first: b.start,
                points,
                positions: xy,
                levels,
                display,
                kept,
                owned,
                within,
                fill: Vec::new(),
            });
        }
        pieces
    }

    /// Joins each chunk's pieces' new rays in point order and offers them to the kept
    /// rays; the rays of a chunk walked as one piece are moved, not copied. `old`
    /// holds the chunks' previous rays, unless their pieces owned them.
    fn join(
        &mut self,
        pool: &mut Vec<Vec<PendingRay>>,
        chunks: Range<usize>,
        walk_start: usize,
        results: Vec<(usize, PieceResult)>,
        mut old: Vec<Option<Vec<PendingRay>>>,
        budget: u64,
    ) {
        let mut results = results.into_iter().peekable();
        // The chunks walked whole gave their kept rays to the pool already.
        old.resize_with(chunks.len(), || None);
        for (c, old) in chunks.zip(old) {
            let mut rays: Option<Vec<PendingRay>> = None;
            while let Some((_, r)) = results.next_if(|(chunk, _)| *chunk == c) {
                match rays.as_mut() {
                    None => rays = Some(r.pending),
                    Some(joined) => {
                        joined.extend_from_slice(&r.pending);
                        give_back(pool, r.pending);
                    }
                }
            }
            let rays = rays.unwrap_or_default();
            if c * CHUNK >= walk_start {
                if let Some(refused) = self.kept.offer(c, rays, budget) {
                    give_back(pool, refused);
                }
                if let Some(old) = old {
                    give_back(pool, old);
                }
            } else if let Some(mut kept) = old {
                // Older points of this chunk keep their rays; the new ones follow
                // them, in sample order.
                kept.extend_from_slice(&rays);
                give_back(pool, rays);
                if let Some(refused) = self.kept.offer(c, kept, budget) {
                    give_back(pool, refused);
                }
            }
        }
    }
}

/// The batches of chunks a walk of `range` goes in. A batch's rays wait beside the
/// kept ones until the batch is decided: at one ray a point they take at most a
/// quarter of the budget.
fn batches(range: &Range<usize>, budget: u64, collect: bool) -> impl Iterator<Item = Range<usize>> {
    let (first, last) = (range.start / CHUNK, range.end.div_ceil(CHUNK));
    let batch = if collect {
        (budget / (4 * CHUNK as u64 * RAY_BYTES)).max(MIN_BATCH_CHUNKS as u64).min(MAX_BATCH_CHUNKS as u64) as usize
    } else {
        MAX_BATCH_CHUNKS
    };
    (first..last).step_by(batch).map(move |b| b..(b + batch).min(last))
}

/// Empties a vector of kept rays into the pool, for a later piece to fill.
fn give_back(pool: &mut Vec<Vec<PendingRay>>, mut rays: Vec<PendingRay>) {
    rays.clear();
    pool.push(rays);
}

/// Splits `items`, `per` of them a point, into the consecutive pieces `bounds`
/// (`per` 0: an empty slice each).
fn carve<'x, T>(mut items: &'x mut [T], bounds: &[Range<usize>], per: usize) -> Vec<&'x mut [T]> {
    bounds
        .iter()
        .map(|b| {
            let (piece, rest) = std::mem::take(&mut items).split_at_mut(b.len() * per);
            items = rest;
            piece
        })
        .collect()
}

/// What every piece of a walk shares.
struct PieceWalker<'s, 'a> {
    tracer: &'s Tracer<'a>,
    camera: &'s CameraRays,
    from: u32,
    to: u32,
    stride: usize,
    /// The image's width, for pixel-mode points' positions; 0 in cell mode.
    width: u32,
    /// How the kept 8-bit image is encoded, when a piece has its pixels.
    encoding: Encoding,
    collect: bool,
    /// Record each point's eye hit ([`PieceResult::eye_hits`]).
    eye_hits: bool,
}

/// Consecutive points of one chunk, walked as one task.
struct Piece<'p> {
    chunk: usize,
    /// Index of the first point.
    first: usize,
    points: &'p mut [Point],
    /// Their film positions; empty in pixel mode ([`pixel_centre`]).
    positions: &'p [[f32; 2]],
    levels: &'p mut [Record],
    /// Their pixels of the kept 8-bit image, to rewrite; empty when there is none.
    display: &'p mut [u8],
    /// The kept rays of these points, if their chunk was kept.
    kept: Option<&'p [PendingRay]>,
    /// Or all of their chunk's kept rays, when the piece is the whole chunk:
    /// emptied into the pool once walked.
    owned: Option<Vec<PendingRay>>,
    /// The vector its new rays go into, from the pool (empty when none are kept).
    fill: Vec<PendingRay>,
    /// The candidates an eye ray can only hit, per point.
    within: Option<&'p [Option<&'p PyramidContents>]>,
}

struct PieceResult {
    counts: RayCounts,
    skipped: u64,
    pending: Vec<PendingRay>,
    /// Each point's eye hit, in point order, when asked for.
    eye_hits: Vec<EyeHit>,
    /// The kept rays the piece owned, emptied, for the pool.
    spent: Option<Vec<PendingRay>>,
}

impl PieceWalker<'_, '_> {
    /// Walks consecutive points of one chunk.
    fn walk_piece(&self, piece: Piece) -> PieceResult {
        let Piece { first, points, positions, levels, display, kept, owned, within, fill, .. } = piece;
        let mut pending = fill;
        // A fresh vector gets room for a ray a point (most trees spawn fewer, and the
        // pages it does not fill are never touched); one from the pool grows from
        // its room, if it must.
        if self.collect && pending.capacity() == 0 {
            pending.reserve(points.len());
        }
        let mut result = PieceResult {
            counts: RayCounts::default(),
            skipped: 0,
            pending,
            eye_hits: Vec::with_capacity(if self.eye_hits { points.len() } else { 0 }),
            spent: None,
        };
        let mut contributions = [Color::ZERO; MAX_DEPTH as usize];
        let contributions = &mut contributions[..(self.to - self.from + 1) as usize];
        let mut shadows = ShadowCache::default();
        let stride = self.stride;
        match owned.as_deref().or(kept) {
            // The kept rays, in sample order, belong to exactly the points whose
            // tree goes on: the others are skipped without being read.
            Some(rays) if self.from > 1 => {
                let mut walked = 0;
                for group in rays.chunk_by(|a, b| a.sample == b.sample) {
                    let k = group[0].sample as usize - first;
                    let record = &mut levels[k * stride..(k + 1) * stride];
                    self.walk_point(
                        group[0].sample,
                        &mut points[k],
                        record,
                        contributions,
                        &mut shadows,
                        &mut result,
                        |walk| {
                            for ray in group {
                                self.tracer.walk_from_pending(ray, walk);
                            }
                        },
                    );
                    self.show(display, k, points[k].sum);
                    walked += 1;
                }
                result.skipped = (points.len() - walked) as u64;
            }
            _ => {
                for (k, point) in points.iter_mut().enumerate() {
                    if self.from > 1 && !point.is_open() {
                        result.skipped += 1;
                        continue;
                    }
                    let [x, y] = if positions.is_empty() { pixel_centre(first + k, self.width) } else { positions[k] };
                    let eye = self.camera.ray(x, y);
                    let candidates = within.and_then(|w| w[k]);
                    let record = &mut levels[k * stride..(k + 1) * stride];
                    self.walk_point(
                        (first + k) as u32,
                        point,
                        record,
                        contributions,
                        &mut shadows,
                        &mut result,
                        |walk| match candidates {
                            Some(c) => {
                                let hit = self.tracer.aggregate.intersect_candidates(&eye, c);
                                self.tracer.walk_from_eye_hit(&eye, hit, walk)
                            }
                            None => self.tracer.walk_from_eye(&eye, walk),
                        },
                    );
                    self.show(display, k, point.sum);
                }
            }
        }
        // A walk that keeps no rays (the plan's last) has no vector to refill: it frees them.
        result.spent = owned.filter(|_| self.collect);
        result
    }

    /// Rewrites point `k`'s pixel of the kept 8-bit image, if the piece has its pixels.
    fn show(&self, display: &mut [u8], k: usize, color: Color) {
        if !display.is_empty() {
            quantize(&[color], self.encoding, &mut display[3 * k..3 * k + 3]);
        }
    }

    /// Walks one point's levels `from..=to` with `trace`, and adds what they found
    /// to the point.
    #[allow(clippy::too_many_arguments)] // one point's share of the chunk's state
    fn walk_point(
        &self,
        sample: u32,
        point: &mut Point,
        record: &mut [Record],
        contributions: &mut [Color],
        shadows: &mut ShadowCache,
        result: &mut PieceResult,
        trace: impl FnOnce(&mut LevelWalk),
    ) {
        contributions.fill(Color::ZERO);
        let mut walk = LevelWalk {
            from: self.from,
            to: self.to,
            sample,
            levels: contributions,
            counts: &mut result.counts,
            shadows,
            pending: self.collect.then_some(&mut result.pending),
            known_open: point.open_paths,
            open_paths: 0,
            open_weight: 0.0,
            eye_hit: EyeHit::Unknown,
        };
        trace(&mut walk);
        if self.eye_hits {
            result.eye_hits.push(walk.eye_hit);
        }
        point.open_paths = walk.open_paths;
        point.open_weight = walk.open_weight;
        for (j, c) in contributions.iter().enumerate() {
            point.sum += *c;
            let level = self.from as usize + j;
            // Without records (`stride` 0) the sum is all a point keeps.
            if level >= 2 && !record.is_empty() {
                record[level - 2] = encode_level(*c);
            }
        }
    }
}
