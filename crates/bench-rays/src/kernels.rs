//! The timed kernels, and how their times and results are gathered.
use crate::recipe::{Cam, RayIn};
use crescendo_accel::{Aggregate, Hit, Ray};
use std::hint::black_box;
use std::time::Instant;

/// Side of the primary modes' parallel tiles, in pixels.
pub(crate) const TILE: u32 = 16;
/// A ray that hit nothing.
pub(crate) const MISS: u32 = u32::MAX;

/// A hit's primitive (or `MISS`), counting the hits.
#[inline(always)]
fn prim_of(hit: Option<Hit>, hits: &mut u64) -> u32 {
    *hits += hit.is_some() as u64;
    hit.map_or(MISS, |h| h.prim)
}

/// Primary rays over `[x0, x1) x [y0, y1)` in scanline order; `out` gets each ray's
/// primitive (or `MISS`) in that order.
#[inline(never)]
pub(crate) fn primary_rect(agg: &Aggregate, cam: &Cam, x0: u32, y0: u32, x1: u32, y1: u32, out: &mut [u32]) -> u64 {
    let mut hits = 0;
    let mut k = 0;
    for y in y0..y1 {
        for x in x0..x1 {
            let ray = Ray::new(cam.eye, cam.dir(x, y).into(), 0.0, f32::INFINITY);
            let prim = prim_of(agg.intersect(&ray), &mut hits);
            out[k] = prim;
            k += 1;
        }
    }
    black_box(out);
    hits
}

/// The rays of a batch and their hits, kept from batch to batch.
pub(crate) type Scratch = (Vec<Ray>, Vec<Option<Hit>>);

/// Side of a primary packet's block of pixels: 4 x 4 rays, as embree-bench's `primary_16`.
const BLOCK: u32 = 4;

/// [`primary_rect`] by the coherent path: the rect's (`[x0, y0, x1, y1]`) rays in 4 x 4 blocks (blocks
/// in scanline order), traced together; `out` gets each ray's primitive in the
/// rect's scanline order.
#[inline(never)]
pub(crate) fn primary_packets(
    agg: &Aggregate,
    cam: &Cam,
    [x0, y0, x1, y1]: [u32; 4],
    (rays, found): &mut Scratch,
    out: &mut [u32],
) -> u64 {
    rays.clear();
    for by in (y0..y1).step_by(BLOCK as usize) {
        for bx in (x0..x1).step_by(BLOCK as usize) {
            for y in by..(by + BLOCK).min(y1) {
                for x in bx..(bx + BLOCK).min(x1) {
                    rays.push(Ray::new(cam.eye, cam.dir(x, y).into(), 0.0, f32::INFINITY));
                }
            }
        }
    }
    found.resize(rays.len(), None);
    agg.intersect_all(rays, found);
    let width = (x1 - x0) as usize;
    let mut hits = 0;
    let mut k = 0;
    for by in (y0..y1).step_by(BLOCK as usize) {
        for bx in (x0..x1).step_by(BLOCK as usize) {
            for y in by..(by + BLOCK).min(y1) {
                for x in bx..(bx + BLOCK).min(x1) {
                    let prim = prim_of(found[k], &mut hits);
                    out[(y - y0) as usize * width + (x - x0) as usize] = prim;
                    k += 1;
                }
            }
        }
    }
    black_box(out);
    hits
}

/// [`secondary_range`] by the coherent path: the rays traced together.
#[inline(never)]
pub(crate) fn secondary_packets(agg: &Aggregate, rays: &[RayIn], out: &mut [u32]) -> u64 {
    let rays: Vec<Ray> = rays.iter().map(RayIn::ray).collect();
    let mut found = vec![None; rays.len()];
    agg.intersect_all(&rays, &mut found);
    let mut hits = 0;
    for (f, o) in found.iter().zip(out.iter_mut()) {
        *o = prim_of(*f, &mut hits);
    }
    black_box(out);
    hits
}

/// [`shadow_range`] by the coherent path: the rays traced together.
#[inline(never)]
pub(crate) fn shadow_packets(agg: &Aggregate, rays: &[RayIn], out: &mut [u32]) -> u64 {
    let rays: Vec<Ray> = rays.iter().map(RayIn::ray).collect();
    let mut found = vec![None; rays.len()];
    agg.occluder_all(&rays, &mut found);
    let mut occluded = 0;
    for (f, o) in found.iter().zip(out.iter_mut()) {
        occluded += f.is_some() as u64;
        *o = f.is_some() as u32;
    }
    black_box(out);
    occluded
}

#[inline(never)]
pub(crate) fn secondary_range(agg: &Aggregate, rays: &[RayIn], out: &mut [u32]) -> u64 {
    let mut hits = 0;
    for (r, o) in rays.iter().zip(out.iter_mut()) {
        let ray = r.ray();
        *o = prim_of(agg.intersect(&ray), &mut hits);
    }
    black_box(out);
    hits
}

#[inline(never)]
pub(crate) fn shadow_range(agg: &Aggregate, rays: &[RayIn], out: &mut [u32]) -> u64 {
    let mut occluded = 0;
    for (r, o) in rays.iter().zip(out.iter_mut()) {
        let ray = r.ray();
        let hit = agg.occluded(&ray);
        occluded += hit as u64;
        *o = hit as u32;
    }
    black_box(out);
    occluded
}

pub(crate) struct Measure {
    /// Mrays/s.
    pub median: f64,
    pub min: f64,
    pub max: f64,
    pub hits: u64,
    pub stable: bool,
}

pub(crate) fn measure(reps: usize, rays: usize, mut f: impl FnMut() -> u64) -> Measure {
    let mut rates = Vec::with_capacity(reps);
    let mut hits = None;
    let mut stable = true;
    for _ in 0..reps {
        let start = Instant::now();
        let h = black_box(f());
        let secs = start.elapsed().as_secs_f64();
        rates.push(if secs > 0.0 { rays as f64 / secs * 1e-6 } else { 0.0 });
        match hits {
            None => hits = Some(h),
            Some(h0) if h0 != h => stable = false,
            _ => {}
        }
    }
    let hits = hits.unwrap_or(0);
    let min = rates.iter().copied().fold(f64::INFINITY, f64::min);
    let max = rates.iter().copied().fold(0.0, f64::max);
    Measure { median: median(&mut rates), min, max, hits, stable }
}

/// The middle value, as embree-bench takes it (the upper one of an even count).
pub(crate) fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[derive(Default)]
pub(crate) struct Mismatch {
    pub total: usize,
    pub notes: Vec<String>,
}

impl Mismatch {
    pub fn add(&mut self, name: &str, n: usize) {
        if n > 0 {
            self.total += n;
            self.notes.push(format!("{name}: {n} rays differ from the reference"));
        }
    }
}

pub(crate) fn count_diff(a: &[u32], b: &[u32]) -> usize {
    a.iter().zip(b).filter(|(x, y)| x != y).count() + a.len().abs_diff(b.len())
}

/// A tile-major result buffer back in scanline order.
pub(crate) fn untile(tiled: &[u32], width: u32, height: u32, tiles_x: u32) -> Vec<u32> {
    let mut out = vec![MISS; width as usize * height as usize];
    for (k, tile) in tiled.chunks(TILE as usize * TILE as usize).enumerate() {
        let (x0, y0) = ((k as u32 % tiles_x) * TILE, (k as u32 / tiles_x) * TILE);
        let (x1, y1) = ((x0 + TILE).min(width), (y0 + TILE).min(height));
        let mut j = 0;
        for y in y0..y1 {
            for x in x0..x1 {
                out[y as usize * width as usize + x as usize] = tile[j];
                j += 1;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn untile_inverts_tiling() {
        let (w, h) = (20u32, 18u32);
        let tx = w.div_ceil(TILE);
        let mut tiled = vec![MISS; (tx * h.div_ceil(TILE) * TILE * TILE) as usize];
        for (k, t) in tiled.chunks_mut((TILE * TILE) as usize).enumerate() {
            let (x0, y0) = ((k as u32 % tx) * TILE, (k as u32 / tx) * TILE);
            let mut j = 0;
            for y in y0..(y0 + TILE).min(h) {
                for x in x0..(x0 + TILE).min(w) {
                    t[j] = y * w + x;
                    j += 1;
                }
            }
        }
        let out = untile(&tiled, w, h, tx);
        assert!(out.iter().enumerate().all(|(i, &v)| v == i as u32));
    }
}
