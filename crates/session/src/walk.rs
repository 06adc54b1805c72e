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
//! The points are a range of indices (pixel mode: every pixel) or an ascending list
//! of them (cell mode: the lattice's slots that hold points, or those a batch of
//! splits made). The pool hands its vectors to a batch's pieces in their order
//! before the batch runs and takes them back after it, so which vector a piece
//! fills, and with it what a vector's capacity is and whether a chunk fits the
//! budget, never depends on the threads' timing.
use crate::control::Flow;
use crate::kept_rays::RAY_BYTES;
use crate::store::{Layout, PackedHit, Point, PointStore, Record, encode_level, pixel_centre};
use crescendo_accel::PyramidContents;
use crescendo_film::{Encoding, quantize};
use crescendo_refine::Lattice;
use crescendo_scene::Color;
use crescendo_tracer::{CameraRays, Eye, LevelWalk, PendingRay, RayCounts, SampleWalk, ShadowCache, Tracer};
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

/// Which points a walk shades.
#[derive(Clone)]
pub(crate) enum Points<'w> {
    /// Every index of the range (pixel mode).
    Range(Range<usize>),
    /// The indices listed, ascending (cell mode).
    List(&'w [u32]),
}

impl Points<'_> {
    fn len(&self) -> usize {
        match self {
            Points::Range(r) => r.len(),
            Points::List(l) => l.len(),
        }
    }

    /// The `k`th point.
    fn at(&self, k: usize) -> usize {
        match self {
            Points::Range(r) => r.start + k,
            Points::List(l) => l[k] as usize,
        }
    }

    /// The positions in it of the points of `indices`.
    fn between(&self, indices: Range<usize>) -> Range<usize> {
        match self {
            Points::Range(r) => {
                indices.start.clamp(r.start, r.end) - r.start..indices.end.clamp(r.start, r.end) - r.start
            }
            Points::List(l) => {
                l.partition_point(|&p| (p as usize) < indices.start)..l.partition_point(|&p| (p as usize) < indices.end)
            }
        }
    }
}

/// Where a walk's points lie on the film.
#[derive(Clone, Copy)]
pub(crate) enum Position<'w> {
    /// Point `i` is pixel `i`'s centre.
    Pixels { width: u32 },
    /// Point `i` is the lattice's slot `i`.
    Lattice(&'w Lattice),
}

impl Position<'_> {
    #[inline]
    fn of(&self, p: usize) -> [f32; 2] {
        match self {
            Position::Pixels { width } => pixel_centre(p, *width),
            Position::Lattice(l) => l.slot_film(p as u32).to_array(),
        }
    }
}

/// What to shade: levels `from..=to` of `points`.
///
/// Deepening (`from > 1`) walks every point from a chunk boundary on (all of them,
/// or those past a [`crate::store::Frontier`]). A walk from the eye covers new
/// points, which may share their chunks with older points: a chunk kept with the
/// older points' rays takes theirs in too; a chunk that was not kept stays unkept
/// (its older points have no rays there).
pub(crate) struct Walk<'w> {
    pub points: Points<'w>,
    pub position: Position<'w>,
    pub from: u32,
    pub to: u32,
    /// Bytes of rays to keep for the next level, at most (`reuse`).
    pub budget: u64,
    /// Parallel to `points`: the candidates an eye ray can only hit.
    pub within: Option<&'w [Option<&'w PyramidContents>]>,
    /// The kept 8-bit image of pixel-mode points, to rewrite as they deepen.
    pub display: Option<(&'w mut [u8], Encoding)>,
}

/// What a walk did: it covered its points up to index `end` (exclusive, a chunk
/// boundary), and all of them unless the caller stopped it.
pub(crate) struct Walked {
    pub counts: RayCounts,
    pub skipped: u64,
    pub end: usize,
    /// Every point was walked.
    pub done: bool,
}

impl PointStore {
    /// Walks `walk`'s levels over its points, calling `after_batch` after each batch
    /// with the store, the indices the batch covered and the rays cast so far; stops
    /// there when it says so. In cell mode a walk from the eye records each point's
    /// eye hit.
    pub fn walk(
        &mut self,
        tracer: &Tracer,
        camera: &CameraRays,
        walk: Walk,
        after_batch: &mut dyn FnMut(&PointStore, Range<usize>, RayCounts) -> Flow,
    ) -> Walked {
        let Walk { points, position, from, to, budget, within, display } = walk;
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
            position,
            encoding,
            // No announced step goes deeper than the plan: rays below it would never be used.
            collect: budget > 0 && (self.planned_depth == 0 || to < self.planned_depth),
        };
        let mut walked = Walked { counts: RayCounts::default(), skipped: 0, end: 0, done: true };
        if points.len() == 0 {
            return walked;
        }
        let n = self.points.len();
        let chunk_range = |c: usize| c * CHUNK..((c + 1) * CHUNK).min(n);
        for chunks in batches(&points, budget, walker.collect) {
            let span = chunk_range(chunks[0]).start.max(points.at(0))..chunk_range(chunks[chunks.len() - 1]).end;
            let at = points.between(span.clone());
            // Per chunk, whether it held no traced point before (a walk from the eye).
            let fresh: Vec<bool> = match (&self.layout, from) {
                (Layout::Slots(s), 1) => chunks
                    .iter()
                    .map(|&c| s.used.count_in(chunk_range(c)) == points.between(chunk_range(c)).len())
                    .collect(),
                _ => chunks.iter().map(|&c| c * CHUNK >= points.at(0)).collect(),
            };
            let mut old: Vec<Option<Vec<PendingRay>>> = chunks.iter().map(|&c| self.kept.take(c)).collect();
            let piece_len = if at.len() >= WHOLE_CHUNK_PIECES * CHUNK { CHUNK } else { PIECE };
            // Deepening walks every point of a chunk: a piece of a whole chunk then owns its kept rays.
            let mut whole = if from > 1 && piece_len == CHUNK { std::mem::take(&mut old) } else { Vec::new() };
            let shown = if display.is_empty() { 0 } else { span.len() * 3 };
            let (batch_display, rest) = std::mem::take(&mut display).split_at_mut(shown);
            display = rest;
            let mut pieces = self.slice(
                &points,
                at,
                span.start,
                &chunks,
                piece_len,
                stride,
                within,
                batch_display,
                &old,
                &mut whole,
            );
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
            }
            if walker.collect {
                self.join(&mut pool, &chunks, &fresh, from, results, old, budget);
            }
            walked.end = span.end;
            let last = chunks[chunks.len() - 1] == points.at(points.len() - 1) / CHUNK;
            if after_batch(self, span, walked.counts) == Flow::Stop && !last {
                walked.done = false;
                break;
            }
        }
        // What the pool still holds stays a spare, as far as the budget allows.
        for rays in pool {
            self.kept.recycle(rays, budget);
        }
        walked
    }

    /// Cuts the points at positions `at` of `points` (the batch: its `chunks`, the
    /// display's pixels from index `start`) into pieces of at most `piece_len`
    /// points that never cross a chunk, each with its share of every per-point
    /// array and the kept rays of its own points: borrowed from `old`, or owned
    /// when `whole` has its chunk's (both by the chunk's place in `chunks`).
    #[allow(clippy::too_many_arguments)] // the batch's share of each per-point array
    fn slice<'p>(
        &'p mut self,
        points: &Points<'p>,
        at: Range<usize>,
        start: usize,
        chunks: &[usize],
        piece_len: usize,
        stride: usize,
        within: Option<&'p [Option<&'p PyramidContents>]>,
        display: &'p mut [u8],
        old: &'p [Option<Vec<PendingRay>>],
        whole: &mut [Option<Vec<PendingRay>>],
    ) -> Vec<Piece<'p>> {
        // Each piece: its points' positions in `points`, and the indices it owns.
        let mut bounds: Vec<(Range<usize>, Range<usize>)> = Vec::new();
        let mut k = at.start;
        while k < at.end {
            let (p, chunk) = (points.at(k), points.at(k) / CHUNK);
            let chunk_end = ((chunk + 1) * CHUNK).min(self.points.len());
            let in_chunk = points.between(p..chunk_end).end;
            let end = (k + piece_len).min(in_chunk).min(at.end);
            // A piece owns its chunk's indices from its first point (the chunk's
            // start for the first piece) to the next piece's first point.
            let lo =
                if bounds.last().is_some_and(|(_, b)| b.end > chunk * CHUNK) { p } else { (chunk * CHUNK).max(start) };
            let hi = if end < in_chunk { points.at(end) } else { chunk_end };
            bounds.push((k..end, lo..hi));
            k = end;
        }
        let owned: Vec<Range<usize>> = bounds.iter().map(|(_, b)| b.clone()).collect();
        let shown = if display.is_empty() { 0 } else { 3 };
        let displays = carve(display, &owned, shown, start);
        let hits = match &mut self.layout {
            Layout::Slots(s) => carve(&mut s.hits, &owned, 1, 0),
            Layout::Pixels { .. } => owned.iter().map(|_| &mut [][..]).collect(),
        };
        let all = carve(&mut self.points, &owned, 1, 0);
        let levels = carve(&mut self.levels, &owned, stride, 0);
        let mut pieces = Vec::with_capacity(bounds.len());
        for ((((positions, b), point), level), (display, hits)) in
            bounds.into_iter().zip(all).zip(levels).zip(displays.into_iter().zip(hits))
        {
            let chunk = b.start / CHUNK;
            let place = chunks.binary_search(&chunk).expect("a piece's chunk is the batch's");
            let owned = whole.get_mut(place).and_then(Option::take);
            let kept = match owned {
                Some(_) => None,
                None => old.get(place).and_then(|rays| rays.as_deref()).map(|rays| {
                    let lo = rays.partition_point(|r| (r.sample as usize) < b.start);
                    let hi = rays.partition_point(|r| (r.sample as usize) < b.end);
                    &rays[lo..hi]
                }),
            };
            let within = within.map(|w| &w[positions.clone()]);
            pieces.push(Piece {
                chunk,
                first: b.start,
                indices: match points {
                    Points::Range(_) => {
                        Points::Range(points.at(positions.start)..points.at(positions.start) + positions.len())
                    }
                    Points::List(l) => Points::List(&l[positions]),
                },
                points: point,
                levels: level,
                display,
                hits,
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
    /// holds the chunks' previous rays, unless their pieces owned them; `fresh`,
    /// per chunk, whether it held no traced point before the walk.
    #[allow(clippy::too_many_arguments)]
    fn join(
        &mut self,
        pool: &mut Vec<Vec<PendingRay>>,
        chunks: &[usize],
        fresh: &[bool],
        from: u32,
        results: Vec<(usize, PieceResult)>,
        mut old: Vec<Option<Vec<PendingRay>>>,
        budget: u64,
    ) {
        let mut results = results.into_iter().peekable();
        // The chunks walked whole gave their kept rays to the pool already.
        old.resize_with(chunks.len(), || None);
        for ((&c, old), &fresh) in chunks.iter().zip(old).zip(fresh) {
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
            if from > 1 || fresh {
                // The walk's rays are all the chunk's: the old ones are spent.
                if let Some(refused) = self.kept.offer(c, rays, budget) {
                    give_back(pool, refused);
                }
                if let Some(old) = old {
                    give_back(pool, old);
                }
            } else if let Some(kept) = old {
                // Older points of this chunk keep their rays; the new ones go
                // among them, in sample order.
                let merged = merge_by_sample(&kept, &rays, pool.pop().unwrap_or_default());
                give_back(pool, rays);
                give_back(pool, kept);
                if let Some(refused) = self.kept.offer(c, merged, budget) {
                    give_back(pool, refused);
                }
            } else {
                give_back(pool, rays);
            }
        }
    }
}

/// `a` and `b` (each in sample order, no sample in both) merged into `out`.
fn merge_by_sample(a: &[PendingRay], b: &[PendingRay], mut out: Vec<PendingRay>) -> Vec<PendingRay> {
    out.clear();
    out.reserve(a.len() + b.len());
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        if a[i].sample <= b[j].sample {
            out.push(a[i]);
            i += 1;
        } else {
            out.push(b[j]);
            j += 1;
        }
    }
    out.extend_from_slice(&a[i..]);
    out.extend_from_slice(&b[j..]);
    out
}

/// The batches a walk of `points` goes in, each the chunks that hold its points, in
/// order. A batch's rays wait beside the kept ones until the batch is decided: at
/// one ray a point they take at most a quarter of the budget. A sparse list's
/// batches hold as many points as a dense one's, at most.
fn batches(points: &Points, budget: u64, collect: bool) -> Vec<Vec<usize>> {
    let most = if collect {
        (budget / (4 * CHUNK as u64 * RAY_BYTES)).max(MIN_BATCH_CHUNKS as u64).min(MAX_BATCH_CHUNKS as u64) as usize
    } else {
        MAX_BATCH_CHUNKS
    };
    let mut out = Vec::new();
    let (mut batch, mut held) = (Vec::new(), 0);
    let mut k = 0;
    while k < points.len() {
        let chunk = points.at(k) / CHUNK;
        let in_chunk = points.between(chunk * CHUNK..(chunk + 1) * CHUNK).end - k;
        if !batch.is_empty() && (batch.len() == most || held + in_chunk > most * CHUNK) {
            out.push(std::mem::take(&mut batch));
            held = 0;
        }
        batch.push(chunk);
        held += in_chunk;
        k += in_chunk;
    }
    out.push(batch);
    out
}

/// Empties a vector of kept rays into the pool, for a later piece to fill.
fn give_back(pool: &mut Vec<Vec<PendingRay>>, mut rays: Vec<PendingRay>) {
    rays.clear();
    pool.push(rays);
}

/// Splits `items`, `per` of them a point, into the disjoint, increasing index
/// ranges `bounds` (the rest dropped), `items` starting at index `start` (`per`
/// 0: an empty slice each).
fn carve<'x, T>(mut items: &'x mut [T], bounds: &[Range<usize>], per: usize, start: usize) -> Vec<&'x mut [T]> {
    let mut at = start;
    bounds
        .iter()
        .map(|b| {
            let (_, rest) = std::mem::take(&mut items).split_at_mut((b.start - at) * per);
            let (piece, rest) = rest.split_at_mut(b.len() * per);
            items = rest;
            at = b.end;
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
    position: Position<'s>,
    /// How the kept 8-bit image is encoded, when a piece has its pixels.
    encoding: Encoding,
    collect: bool,
}

/// Points of one chunk, walked as one task. Its per-point slices cover the indices
/// from `first` to the next piece's first point.
struct Piece<'p> {
    chunk: usize,
    /// The first index its slices cover.
    first: usize,
    /// Its points (absolute indices).
    indices: Points<'p>,
    points: &'p mut [Point],
    levels: &'p mut [Record],
    /// Their pixels of the kept 8-bit image, to rewrite; empty when there is none.
    display: &'p mut [u8],
    /// Their eye hits, to record (cell mode); empty in pixel mode.
    hits: &'p mut [PackedHit],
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
    /// The kept rays the piece owned, emptied, for the pool.
    spent: Option<Vec<PendingRay>>,
}

impl PieceWalker<'_, '_> {
    /// Walks the points of one piece.
    fn walk_piece(&self, piece: Piece) -> PieceResult {
        let Piece { first, indices, points, levels, display, hits, kept, owned, within, fill, .. } = piece;
        let mut pending = fill;
        // A fresh vector gets room for a ray a point (most trees spawn fewer, and the
        // pages it does not fill are never touched); one from the pool grows from
        // its room, if it must.
        if self.collect && pending.capacity() == 0 {
            pending.reserve(indices.len());
        }
        let mut result = PieceResult { counts: RayCounts::default(), skipped: 0, pending, spent: None };
        let span = (self.to - self.from + 1) as usize;
        let mut shadows = ShadowCache::default();
        let mut walk = LevelWalk {
            from: self.from,
            to: self.to,
            counts: &mut result.counts,
            shadows: &mut shadows,
            pending: self.collect.then_some(&mut result.pending),
        };
        // The piece's points walked as one run (a walk's sample is its point's index).
        let (samples, contributions) = match owned.as_deref().or(kept) {
            // The kept rays, in sample order, belong to exactly the points whose
            // tree goes on: the others are skipped without being read.
            Some(rays) if self.from > 1 => {
                let mut samples: Vec<SampleWalk> = rays
                    .chunk_by(|a, b| a.sample == b.sample)
                    .map(|group| {
                        let sample = group[0].sample;
                        SampleWalk { known_open: points[sample as usize - first].open_paths, ..SampleWalk::new(sample) }
                    })
                    .collect();
                let mut contributions = vec![Color::ZERO; samples.len() * span];
                self.tracer.walk_kept(&mut walk, rays, &mut samples, &mut contributions);
                (samples, contributions)
            }
            _ => {
                let (mut eyes, mut samples) = (Vec::new(), Vec::new());
                for n in 0..indices.len() {
                    let p = indices.at(n);
                    let point = &points[p - first];
                    if self.from > 1 && !point.is_open() {
                        continue;
                    }
                    let [x, y] = self.position.of(p);
                    let ray = self.camera.ray(x, y);
                    eyes.push(match within.and_then(|w| w[n]) {
                        Some(c) => Eye::Met(ray, self.tracer.aggregate.intersect_candidates(&ray, c)),
                        None => Eye::Trace(ray),
                    });
                    samples.push(SampleWalk { known_open: point.open_paths, ..SampleWalk::new(p as u32) });
                }
                let mut contributions = vec![Color::ZERO; samples.len() * span];
                self.tracer.walk_eyes(&mut walk, &eyes, &mut samples, &mut contributions);
                (samples, contributions)
            }
        };
        result.skipped = (indices.len() - samples.len()) as u64;
        for (sample, levels_found) in samples.iter().zip(contributions.chunks_exact(span)) {
            let k = sample.sample as usize - first;
            let record = &mut levels[k * self.stride..(k + 1) * self.stride];
            self.record(sample, &mut points[k], record, levels_found);
            if self.from == 1 && !hits.is_empty() {
                hits[k] = PackedHit::pack(sample.eye_hit);
            }
            self.show(display, k, points[k].sum);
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

    /// Adds what a point's walk found, `contributions` (a colour a level
    /// `from..=to`), to the point and its records.
    fn record(&self, walk: &SampleWalk, point: &mut Point, record: &mut [Record], contributions: &[Color]) {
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

/// What [`PointStore::deepen`] did.
pub(crate) struct Deepened {
    pub counts: RayCounts,
    pub skipped: u64,
    /// What the caller said after the last batch.
    pub flow: Flow,
}

impl PointStore {
    /// Shades levels `computed+1..=to` of every point of `points` whose tree goes
    /// on, or, after a deepening to `to` stopped part-way, of the points it had not
    /// reached; calls `after_batch` after each batch. `display` is the kept 8-bit
    /// image of pixel-mode points, from the first of them.
    #[allow(clippy::too_many_arguments)]
    pub fn deepen(
        &mut self,
        tracer: &Tracer,
        camera: &CameraRays,
        points: Points,
        position: Position,
        to: u32,
        budget: u64,
        display: Option<(&mut [u8], Encoding)>,
        after_batch: &mut dyn FnMut(&PointStore, Range<usize>, RayCounts) -> Flow,
    ) -> Deepened {
        let from = self.computed + 1;
        let (start, mut counts) = match self.frontier {
            Some(f) => {
                debug_assert_eq!(f.to, to, "a stopped deepening is finished first");
                (f.done, f.counts)
            }
            None => {
                self.widen_for(to);
                // From here on the records are laid out for `to`.
                self.frontier = Some(crate::store::Frontier { to, done: 0, counts: RayCounts::default() });
                (0, RayCounts::default())
            }
        };
        let rest = match points {
            Points::Range(r) => Points::Range(start.max(r.start)..r.end),
            Points::List(l) => Points::List(&l[l.partition_point(|&p| (p as usize) < start)..]),
        };
        let display = display.map(|(bytes, e)| (&mut bytes[start * 3..], e));
        let mut flow = Flow::Continue;
        let walk = Walk { points: rest, position, from, to, budget, within: None, display };
        let walked = self.walk(tracer, camera, walk, &mut |store, span, so_far| {
            flow = after_batch(store, span, so_far);
            flow
        });
        counts += walked.counts;
        if walked.done {
            self.finish_levels(from, to, counts);
        } else {
            self.frontier = Some(crate::store::Frontier { to, done: walked.end, counts });
        }
        Deepened { counts: walked.counts, skipped: walked.skipped, flow }
    }
}
