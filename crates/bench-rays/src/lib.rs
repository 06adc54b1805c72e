//! The kernel's throughput on exactly the rays that `embree-bench`
//! (shared/bench/embree-bench) traces, so the two can be compared: what
//! `crescendo bench-rays` runs.
//!
//! The recipe, as embree-bench's README gives it:
//!
//! - **Mesh**: an OBJ's `v` and `f` lines only, polygons fan-triangulated; faces with
//!   fewer than three vertices or bad indices are skipped. Every triangle is two-sided
//!   (Embree does not cull). A scene file is loaded as `render` loads it, then made
//!   two-sided.
//! - **Bounds**: the AABB of the vertices that triangles use (of all primitives for a
//!   scene file); `radius` is half its diagonal.
//! - **Camera**: `dir = normalize(fwd + right·(2(x+0.5)/W − 1)·tx + u·(1 − 2(y+0.5)/H)·ty)`
//!   with `right = normalize(fwd × up)`, `u = right × fwd`, `ty = tan(fov/2)`, `tx = ty·W/H`;
//!   y = 0 is the top row.
//! - **Reference pass** (untimed): one closest-hit query per pixel, giving `t` and the
//!   geometric normal, flipped to face the ray.
//! - **Secondary rays**, one per primary hit in scanline order, from
//!   `p = eye + t·dir + n·(1e-4·radius)`: cosine-weighted about `n`, with splitmix64
//!   seeded by `seed·0x100000001B3 ^ pixel`, 24-bit floats and Duff et al.'s basis.
//! - **Shadow rays**, from the same `p` to the light, `tmax = |light − p|·(1 − 1e-4)`,
//!   any-hit, with no N·L culling.
//!
//! Timed modes: `primary_1t` (scanline order, one thread, ray generation included),
//! `secondary_1t`, `shadow_1t` (precomputed 32-byte rays turned into `Ray`s, traced,
//! result stored), and the same on the rayon pool: primary in 16×16 tiles, secondary
//! and shadow in chunks of 4096 rays. The `_packets` modes trace the same rays by
//! the coherent path (`Aggregate::intersect_all`, `occluder_all`): primary rays by
//! 16×16 tiles, each tile's in 4×4 blocks (embree-bench's `primary_16` packets),
//! secondary and shadow rays in chunks of 4096, in their order. Each runs `--reps`
//! times; the median is reported. Every mode's results are checked against the
//! single rays'.
//! All arithmetic that makes rays is scalar `f32` in embree-bench's order, so the
//! primary rays are bit-identical to its rays.
//!
//! The recipe's arithmetic is its own on purpose: the camera is embree-bench's, not
//! the tracer's, and the OBJ reader is embree-bench's (every face fan-triangulated,
//! degenerate triangles kept, bad faces skipped), not the scene crate's.
#![warn(missing_docs)]

mod input;
mod kernels;
mod recipe;

use crescendo_accel::Ray;
use glam::Vec3;
use input::load_input;
use kernels::{
    MISS, Measure, Mismatch, Scratch, TILE, count_diff, measure, median, primary_packets, primary_rect,
    secondary_packets, secondary_range, shadow_packets, shadow_range, untile,
};
use rayon::prelude::*;
use recipe::{Cam, RayIn, onb, rnd01};
use std::f32::consts::PI;
use std::path::PathBuf;
use std::time::Instant;

/// Rays a parallel task of the secondary and shadow modes traces.
const CHUNK: usize = 4096;

/// What to measure: the scene and embree-bench's parameters.
#[derive(Clone, Debug)]
pub struct Options {
    /// The scene file or OBJ mesh.
    pub scene: PathBuf,
    /// The eye; `None`: the scene's camera's, or in front of its bounds.
    pub eye: Option<[f32; 3]>,
    /// The point looked at; `None`: the camera's, or the bounds' centre.
    pub at: Option<[f32; 3]>,
    /// The up direction; `None`: the camera's, or +y.
    pub up: Option<[f32; 3]>,
    /// Vertical field of view in degrees.
    pub fov: Option<f32>,
    /// The shadow rays' light; `None`: the scene's, or above its bounds.
    pub light: Option<[f32; 3]>,
    /// Image width and height: one primary ray a pixel.
    pub size: (u32, u32),
    /// Times each mode (and the build) runs; the median is reported.
    pub reps: u32,
    /// Seeds the secondary rays' directions.
    pub seed: u64,
}

/// One timed mode: Mrays/s over the repetitions, and what the rays found.
#[derive(Clone, Copy, Debug)]
pub struct Mode {
    /// The mode's name, as the report prints it.
    pub name: &'static str,
    /// Median Mrays/s over the repetitions.
    pub median: f64,
    /// Slowest repetition, in Mrays/s.
    pub min: f64,
    /// Fastest repetition, in Mrays/s.
    pub max: f64,
    /// Hits (occluded rays for the shadow modes).
    pub hits: u64,
    /// Rays a repetition casts.
    pub rays: usize,
    /// Threads it ran on.
    pub threads: usize,
}

/// What a run measured, and the set-up it measured it in.
#[derive(Clone, Debug)]
pub struct Report {
    /// The modes, in the order they are printed.
    pub modes: Vec<Mode>,
    /// Triangles of an OBJ mesh (degenerate ones included); `None` for a scene file.
    pub triangles: Option<usize>,
    /// OBJ faces dropped while reading (not triangles, or no area).
    pub skipped_faces: usize,
    /// What the BVH holds and what it cost.
    pub info: crescendo_accel::AggregateInfo,
    /// The scene's bounds: least and greatest corners.
    pub bounds: (Vec3, Vec3),
    /// Half the bounds' diagonal (1 for an empty scene).
    pub radius: f32,
    /// The eye the primary rays start from.
    pub eye: Vec3,
    /// The point they look at.
    pub at: Vec3,
    /// The up direction.
    pub up: Vec3,
    /// Vertical field of view, in degrees.
    pub fov: f32,
    /// Where the shadow rays go.
    pub light: Vec3,
    /// Threads the parallel modes ran on.
    pub threads: usize,
    /// Median build time of the BVH, in milliseconds.
    pub build_ms: f64,
    /// Rays that found something other than the reference pass (0 when all is well).
    pub mismatch: usize,
    /// What failed the check: a mode's rays disagreeing with the reference pass, or
    /// its hit count changing between repetitions. Empty when the check passes.
    pub problems: Vec<String>,
}

impl Report {
    /// The mode named `name`.
    pub fn mode(&self, name: &str) -> &Mode {
        self.modes.iter().find(|m| m.name == name).expect("one of the six modes")
    }
}

/// Builds the BVH, makes the recipe's rays and times every mode.
pub fn run(options: &Options) -> Result<Report, String> {
    if options.reps == 0 {
        return Err("reps must be at least 1".into());
    }
    if let Some(fov) = options.fov
        && !(fov > 0.0 && fov < 180.0)
    {
        return Err(format!("fov must be between 0 and 180 degrees, found {fov}"));
    }
    let mut input = load_input(&options.scene)?;
    let reps = options.reps as usize;

    // The BVH, built `reps` times like embree-bench's scene; the median is reported.
    let mut build_ms = Vec::with_capacity(reps);
    let mut aggregate = None;
    for rep in 0..reps {
        drop(aggregate.take());
        let start = Instant::now();
        let a = input.build(rep + 1 == reps);
        build_ms.push(start.elapsed().as_secs_f64() * 1e3);
        aggregate = Some(a);
    }
    let aggregate = aggregate.expect("reps >= 1");
    let build_ms = median(&mut build_ms);

    let (lo, hi) = input.bounds.unwrap_or((aggregate.info().bounds_min, aggregate.info().bounds_max));
    let center = (lo + hi) * 0.5;
    let mut radius = 0.5 * (hi - lo).length();
    if radius.is_nan() || radius <= 0.0 {
        radius = 1.0;
    }
    let camera = input.camera.as_ref();
    let pick = |given: Option<[f32; 3]>, scene: Option<Vec3>, default: Vec3| {
        given.map(Vec3::from).or(scene).unwrap_or(default)
    };
    let eye = pick(options.eye, camera.map(|c| c.eye), center + Vec3::new(0.0, 0.0, 2.5 * radius));
    let at = pick(options.at, camera.map(|c| c.at), center);
    let up = pick(options.up, camera.map(|c| c.up), Vec3::Y);
    let fov = options.fov.or(camera.map(|c| c.fov)).unwrap_or(45.0);
    let light = pick(options.light, input.light, center + Vec3::new(0.0, 2.0 * radius, 0.0));
    let (width, height) = options.size;
    let cam = Cam::new(eye, at, up, fov, width, height);
    if !cam.is_valid() {
        let show = |v: Vec3| format!("{},{},{}", v.x, v.y, v.z);
        return Err(format!(
            "the camera has no direction (eye {}, at {}, up {}, fov {fov})",
            show(eye),
            show(at),
            show(up)
        ));
    }
    let threads = rayon::current_num_threads();

    // Untimed reference pass, and the secondary and shadow rays made from it.
    let npix = width as usize * height as usize;
    let mut ref_prim = vec![MISS; npix];
    let mut sec = Vec::new();
    let mut shd = Vec::new();
    let eps = 1e-4 * radius;
    for y in 0..height {
        for x in 0..width {
            let i = y as usize * width as usize + x as usize;
            let d = cam.dir(x, y);
            let ray = Ray::new(eye.into(), d.into(), 0.0, f32::INFINITY);
            let Some(hit) = aggregate.intersect(&ray) else { continue };
            ref_prim[i] = hit.prim;
            let mut n = recipe::normalize(Vec3::from(aggregate.surface(&ray, hit).geometric_normal));
            if n.dot(d) > 0.0 {
                n = -n;
            }
            let p = (eye + d * hit.t) + n * eps;
            let mut s = options.seed.wrapping_mul(0x100000001B3) ^ i as u64;
            let r1 = rnd01(&mut s);
            let r2 = rnd01(&mut s);
            let phi = 2.0 * PI * r1;
            let rr = r2.sqrt();
            let (t, b) = onb(n);
            let sd =
                recipe::normalize((t * (rr * phi.cos())) + (b * (rr * phi.sin())) + n * (1.0 - r2).max(0.0).sqrt());
            sec.push(RayIn::new(p, sd, f32::INFINITY));
            let l = light - p;
            let dist = l.length();
            shd.push(RayIn::new(p, l * (1.0 / dist), dist * (1.0 - 1e-4)));
        }
    }
    let nhit = sec.len();

    // Timed modes.
    let agg = &aggregate;
    let cam = &cam;
    let mut out = vec![MISS; npix];
    let primary_1t = measure(reps, npix, || primary_rect(agg, cam, 0, 0, width, height, &mut out));
    let mut mismatch = Mismatch::default();
    mismatch.add("primary_1t", count_diff(&out, &ref_prim));

    let tiles_x = width.div_ceil(TILE);
    let tiles_y = height.div_ceil(TILE);
    let tile_len = (TILE * TILE) as usize;
    let mut tiled = vec![MISS; (tiles_x * tiles_y) as usize * tile_len];
    let primary_nt = measure(reps, npix, || {
        tiled
            .par_chunks_mut(tile_len)
            .enumerate()
            .map(|(k, o)| {
                let (tx, ty) = (k as u32 % tiles_x, k as u32 / tiles_x);
                let (x0, y0) = (tx * TILE, ty * TILE);
                primary_rect(agg, cam, x0, y0, (x0 + TILE).min(width), (y0 + TILE).min(height), o)
            })
            .sum()
    });
    mismatch.add("primary_nt", count_diff(&untile(&tiled, width, height, tiles_x), &ref_prim));
    let tile_rect = |k: usize| {
        let (x0, y0) = ((k as u32 % tiles_x) * TILE, (k as u32 / tiles_x) * TILE);
        [x0, y0, (x0 + TILE).min(width), (y0 + TILE).min(height)]
    };
    let mut scratch = Scratch::default();
    let primary_packets_1t = measure(reps, npix, || {
        let mut hits = 0;
        for (k, o) in tiled.chunks_mut(tile_len).enumerate() {
            hits += primary_packets(agg, cam, tile_rect(k), &mut scratch, o);
        }
        hits
    });
    mismatch.add("primary_packets_1t", count_diff(&untile(&tiled, width, height, tiles_x), &ref_prim));
    let primary_packets_nt = measure(reps, npix, || {
        tiled
            .par_chunks_mut(tile_len)
            .enumerate()
            .map_init(Scratch::default, |scratch, (k, o)| primary_packets(agg, cam, tile_rect(k), scratch, o))
            .sum()
    });
    mismatch.add("primary_packets_nt", count_diff(&untile(&tiled, width, height, tiles_x), &ref_prim));

    let mut sec_1t = vec![MISS; nhit];
    let secondary_1t = measure(reps, nhit, || secondary_range(agg, &sec, &mut sec_1t));
    let mut sec_nt = vec![MISS; nhit];
    let secondary_nt = measure(reps, nhit, || {
        sec_nt.par_chunks_mut(CHUNK).zip(sec.par_chunks(CHUNK)).map(|(o, r)| secondary_range(agg, r, o)).sum()
    });
    mismatch.add("secondary_nt", count_diff(&sec_nt, &sec_1t));
    let secondary_packets_1t = measure(reps, nhit, || {
        sec_nt.chunks_mut(CHUNK).zip(sec.chunks(CHUNK)).map(|(o, r)| secondary_packets(agg, r, o)).sum()
    });
    mismatch.add("secondary_packets_1t", count_diff(&sec_nt, &sec_1t));

    let mut shd_1t = vec![0u32; nhit];
    let shadow_1t = measure(reps, nhit, || shadow_range(agg, &shd, &mut shd_1t));
    let mut shd_nt = vec![0u32; nhit];
    let shadow_nt = measure(reps, nhit, || {
        shd_nt.par_chunks_mut(CHUNK).zip(shd.par_chunks(CHUNK)).map(|(o, r)| shadow_range(agg, r, o)).sum()
    });
    mismatch.add("shadow_nt", count_diff(&shd_nt, &shd_1t));
    let shadow_packets_1t = measure(reps, nhit, || {
        shd_nt.chunks_mut(CHUNK).zip(shd.chunks(CHUNK)).map(|(o, r)| shadow_packets(agg, r, o)).sum()
    });
    mismatch.add("shadow_packets_1t", count_diff(&shd_nt, &shd_1t));

    let modes = [
        ("primary_1t", primary_1t, npix, 1),
        ("primary_nt", primary_nt, npix, threads),
        ("primary_packets_1t", primary_packets_1t, npix, 1),
        ("primary_packets_nt", primary_packets_nt, npix, threads),
        ("secondary_1t", secondary_1t, nhit, 1),
        ("secondary_nt", secondary_nt, nhit, threads),
        ("secondary_packets_1t", secondary_packets_1t, nhit, 1),
        ("shadow_1t", shadow_1t, nhit, 1),
        ("shadow_nt", shadow_nt, nhit, threads),
        ("shadow_packets_1t", shadow_packets_1t, nhit, 1),
    ];
    for (name, m, _, _) in &modes[..4] {
        if m.hits != nhit as u64 {
            mismatch.notes.push(format!("{name}: {} hits, the reference pass has {nhit}", m.hits));
        }
    }
    for (name, m, _, _) in &modes {
        if !m.stable {
            mismatch.notes.push(format!("{name}: the hit count changed between repetitions"));
        }
    }
    let modes = modes
        .into_iter()
        .map(|(name, m, rays, threads): (&'static str, Measure, usize, usize)| Mode {
            name,
            median: m.median,
            min: m.min,
            max: m.max,
            hits: m.hits,
            rays,
            threads,
        })
        .collect();
    Ok(Report {
        modes,
        triangles: input.triangles,
        skipped_faces: input.skipped,
        info: *aggregate.info(),
        bounds: (lo, hi),
        radius,
        eye,
        at,
        up,
        fov,
        light,
        threads,
        build_ms,
        mismatch: mismatch.total,
        problems: mismatch.notes,
    })
}
