//! `crescendo bench-rays`: the kernel's throughput on exactly the rays that
//! `embree-bench` (shared/bench/embree-bench) traces, so the two can be compared.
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
//! and shadow in chunks of 4096 rays. Each runs `--reps` times; the median is reported.
//! All arithmetic that makes rays is scalar `f32` in embree-bench's order, so the
//! primary rays are bit-identical to its rays.
use crate::args::BenchRaysArgs;
use crescendo_accel::{Aggregate, Ray};
use crescendo_scene::{Material, Object, Scene, Shape};
use glam::{Vec3, Vec3A};
use rayon::prelude::*;
use std::f32::consts::PI;
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

const TILE: u32 = 16;
const CHUNK: usize = 4096;
const MISS: u32 = u32::MAX;

pub fn run(args: BenchRaysArgs) -> Result<(), String> {
    if args.reps == 0 {
        return Err("--reps must be at least 1".into());
    }
    if let Some(fov) = args.fov
        && !(fov > 0.0 && fov < 180.0)
    {
        return Err(format!("--fov must be between 0 and 180 degrees, found {fov}"));
    }
    let input = load_input(&args.scene)?;
    let reps = args.reps as usize;

    // The BVH, built `reps` times like embree-bench's scene; the median is reported.
    let mut build_ms = Vec::with_capacity(reps);
    let mut aggregate = None;
    for _ in 0..reps {
        drop(aggregate.take());
        let start = Instant::now();
        let a = Aggregate::build(&input.scene);
        build_ms.push(start.elapsed().as_secs_f64() * 1e3);
        aggregate = Some(a);
    }
    let aggregate = aggregate.expect("reps >= 1");
    let build_ms = median(&mut build_ms);

    let (lo, hi) = match input.bounds {
        Some(b) => b,
        None => {
            let i = aggregate.info();
            (V::from(i.bounds_min), V::from(i.bounds_max))
        }
    };
    let center = (lo + hi) * 0.5;
    let mut radius = 0.5 * (hi - lo).len();
    if radius.is_nan() || radius <= 0.0 {
        radius = 1.0;
    }
    let cam_default = input.camera.as_ref();
    let eye = args.eye.map(V::from).or(cam_default.map(|c| c.eye)).unwrap_or(center + V(0.0, 0.0, 2.5 * radius));
    let at = args.at.map(V::from).or(cam_default.map(|c| c.at)).unwrap_or(center);
    let up = args.up.map(V::from).or(cam_default.map(|c| c.up)).unwrap_or(V(0.0, 1.0, 0.0));
    let fov = args.fov.or(cam_default.map(|c| c.fov)).unwrap_or(45.0);
    let light = args.light.map(V::from).or(input.light).unwrap_or(center + V(0.0, 2.0 * radius, 0.0));
    let (width, height) = args.size;
    let cam = Cam::new(eye, at, up, fov, width, height);
    if !cam.is_valid() {
        return Err(format!(
            "the camera has no direction (eye {}, at {}, up {}, fov {fov})",
            eye.show(),
            at.show(),
            up.show()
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
            let ray = Ray::new(eye.a(), d.a(), 0.0, f32::INFINITY);
            let Some(hit) = aggregate.intersect(&ray) else { continue };
            ref_prim[i] = hit.prim;
            let mut n = V::from(aggregate.surface(&ray, hit).geometric_normal).norm();
            if n.dot(d) > 0.0 {
                n = n * -1.0;
            }
            let p = (eye + d * hit.t) + n * eps;
            let mut s = args.seed.wrapping_mul(0x100000001B3) ^ i as u64;
            let r1 = rnd01(&mut s);
            let r2 = rnd01(&mut s);
            let phi = 2.0 * PI * r1;
            let rr = r2.sqrt();
            let (t, b) = onb(n);
            let sd = ((t * (rr * phi.cos())) + (b * (rr * phi.sin())) + n * (1.0 - r2).max(0.0).sqrt()).norm();
            sec.push(RayIn::new(p, sd, f32::INFINITY));
            let l = light - p;
            let dist = l.len();
            shd.push(RayIn::new(p, l * (1.0 / dist), dist * (1.0 - 1e-4)));
        }
    }
    let nhit = sec.len();

    // Timed modes.
    let agg = &aggregate;
    let cam = &cam;
    let mut out = vec![MISS; npix];
    let primary_1t = measure(reps, npix, || primary_rect(agg, cam, 0, 0, width, height, &mut out))?;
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
    })?;
    mismatch.add("primary_nt", count_diff(&untile(&tiled, width, height, tiles_x), &ref_prim));

    let mut sec_1t = vec![MISS; nhit];
    let secondary_1t = measure(reps, nhit, || secondary_range(agg, &sec, &mut sec_1t))?;
    let mut sec_nt = vec![MISS; nhit];
    let secondary_nt = measure(reps, nhit, || {
        sec_nt.par_chunks_mut(CHUNK).zip(sec.par_chunks(CHUNK)).map(|(o, r)| secondary_range(agg, r, o)).sum()
    })?;
    mismatch.add("secondary_nt", count_diff(&sec_nt, &sec_1t));

    let mut shd_1t = vec![0u32; nhit];
    let shadow_1t = measure(reps, nhit, || shadow_range(agg, &shd, &mut shd_1t))?;
    let mut shd_nt = vec![0u32; nhit];
    let shadow_nt = measure(reps, nhit, || {
        shd_nt.par_chunks_mut(CHUNK).zip(shd.par_chunks(CHUNK)).map(|(o, r)| shadow_range(agg, r, o)).sum()
    })?;
    mismatch.add("shadow_nt", count_diff(&shd_nt, &shd_1t));

    for (name, m) in [("primary_1t", &primary_1t), ("primary_nt", &primary_nt)] {
        if m.hits != nhit as u64 {
            mismatch.notes.push(format!("{name}: {} hits, the reference pass has {nhit}", m.hits));
        }
    }
    for (name, m) in [
        ("primary_1t", &primary_1t),
        ("primary_nt", &primary_nt),
        ("secondary_1t", &secondary_1t),
        ("secondary_nt", &secondary_nt),
        ("shadow_1t", &shadow_1t),
        ("shadow_nt", &shadow_nt),
    ] {
        if !m.stable {
            mismatch.notes.push(format!("{name}: the hit count changed between repetitions"));
        }
    }
    let ok = mismatch.notes.is_empty();

    if args.json {
        let json = serde_json::json!({
            "primary_1t": round3(primary_1t.median),
            "shadow_1t": round3(shadow_1t.median),
            "secondary_1t": round3(secondary_1t.median),
            "primary_nt": round3(primary_nt.median),
            "shadow_nt": round3(shadow_nt.median),
            "secondary_nt": round3(secondary_nt.median),
            "scene": args.scene.display().to_string(),
            "triangles": input.triangles,
            "primitives": aggregate.info().triangles + aggregate.info().spheres + aggregate.info().cones,
            "skipped_faces": input.skipped,
            "width": width,
            "height": height,
            "threads": threads,
            "reps": reps,
            "seed": args.seed,
            "eye": eye.arr(),
            "at": at.arr(),
            "up": up.arr(),
            "fov": fov,
            "light": light.arr(),
            "radius": radius,
            "build_ms": round3(build_ms),
            "rays": npix,
            "secondary_rays": nhit,
            "primary_hits": primary_1t.hits,
            "secondary_hits": secondary_1t.hits,
            "shadow_occluded": shadow_1t.hits,
            "mismatch": mismatch.total,
            "check": if ok { "OK" } else { "FAILED" },
        });
        println!("{json}");
    } else {
        let i = aggregate.info();
        println!("scene      {}", args.scene.display());
        match input.triangles {
            Some(t) => println!("mesh       {t} triangles, {} faces skipped, all two-sided", input.skipped),
            None => println!(
                "contents   {} primitives (triangles {}, spheres {}, cones {}), all two-sided",
                i.triangles + i.spheres + i.cones,
                i.triangles,
                i.spheres,
                i.cones
            ),
        }
        println!("bounds     lo {} hi {} centre {} radius {radius}", lo.show(), hi.show(), center.show());
        println!("camera     eye {} at {} up {} fov {fov} size {width}x{height}", eye.show(), at.show(), up.show());
        println!("light      {}", light.show());
        println!("threads    {threads} (the _nt modes), reps {reps}, seed {}", args.seed);
        println!("build      {build_ms:.2} ms (median of {reps}), {} nodes", i.nodes);
        println!(
            "{:<14} {:>9} {:>10} {:>10} {:>7} {:>9} {:>9}",
            "mode", "Mrays/s", "rays", "hits", "threads", "min", "max"
        );
        for (name, m, n, t) in [
            ("primary_1t", &primary_1t, npix, 1),
            ("primary_nt", &primary_nt, npix, threads),
            ("secondary_1t", &secondary_1t, nhit, 1),
            ("secondary_nt", &secondary_nt, nhit, threads),
            ("shadow_1t", &shadow_1t, nhit, 1),
            ("shadow_nt", &shadow_nt, nhit, threads),
        ] {
            println!("{name:<14} {:>9.3} {n:>10} {:>10} {t:>7} {:>9.3} {:>9.3}", m.median, m.hits, m.min, m.max);
        }
        println!("(shadow hits are occluded rays; secondary and shadow rays: one per primary hit)");
        println!("check      {}", if ok { "OK" } else { "FAILED" });
    }
    if ok { Ok(()) } else { Err(format!("check failed: {}", mismatch.notes.join("; "))) }
}

// --- Input ----------------------------------------------------------------------------

struct Input {
    scene: Scene,
    /// The used vertices' AABB for an OBJ; `None` for a scene file (the BVH's bounds).
    bounds: Option<(V, V)>,
    /// Triangles of an OBJ mesh (degenerate ones included, as Embree gets them).
    triangles: Option<usize>,
    skipped: usize,
    camera: Option<CamSpec>,
    light: Option<V>,
}

struct CamSpec {
    eye: V,
    at: V,
    up: V,
    fov: f32,
}

fn load_input(path: &Path) -> Result<Input, String> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("").to_ascii_lowercase();
    let stem = name.strip_suffix(".gz").unwrap_or(&name);
    if stem.ends_with(".obj") {
        let text = crescendo_scene::read_text(path).map_err(|e| e.to_string())?;
        let mesh = parse_obj(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        if mesh.triangles.is_empty() {
            return Err(format!("{}: the mesh has no triangles", path.display()));
        }
        let (mut lo, mut hi) =
            (V(f32::INFINITY, f32::INFINITY, f32::INFINITY), V(-f32::INFINITY, -f32::INFINITY, -f32::INFINITY));
        for t in &mesh.triangles {
            for &k in t {
                let p = mesh.vertices[k as usize];
                lo = V(lo.0.min(p[0]), lo.1.min(p[1]), lo.2.min(p[2]));
                hi = V(hi.0.max(p[0]), hi.1.max(p[1]), hi.2.max(p[2]));
            }
        }
        let material = Material { name: "bench".into(), two_sided: true, ..Material::default() };
        let objects = mesh
            .triangles
            .iter()
            .map(|t| Object {
                shape: Shape::Triangle { vertices: t.map(|k| Vec3::from(mesh.vertices[k as usize])), normals: None },
                material: 0,
            })
            .collect();
        let scene = Scene { materials: vec![material], objects, ..Scene::default() };
        Ok(Input {
            scene,
            bounds: Some((lo, hi)),
            triangles: Some(mesh.triangles.len()),
            skipped: mesh.skipped,
            camera: None,
            light: None,
        })
    } else {
        let mut scene = crescendo_scene::load(path).map_err(|e| e.to_string())?;
        if scene.objects.is_empty() {
            return Err(format!("{}: the scene has no primitives", path.display()));
        }
        scene.make_two_sided();
        let c = &scene.camera;
        let camera = Some(CamSpec { eye: c.from.into(), at: c.at.into(), up: c.up.into(), fov: c.fov_deg });
        let light = scene.lights.first().map(|l| V::from(l.position));
        let skipped = scene.skipped;
        Ok(Input { scene, bounds: None, triangles: None, skipped, camera, light })
    }
}

struct ObjMesh {
    vertices: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
    skipped: usize,
}

/// embree-bench's reader: `v x y z` and `f a b c ...` (each `i`, `i/t`, `i//n` or `i/t/n`,
/// 1-based, negative counting back from the last vertex read), fan-triangulated.
/// Faces with fewer than three vertices or bad indices are skipped and counted;
/// everything else in the file is ignored.
fn parse_obj(text: &str) -> Result<ObjMesh, String> {
    let mut m = ObjMesh { vertices: Vec::new(), triangles: Vec::new(), skipped: 0 };
    let mut poly: Vec<i64> = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let mut c = [0.0f32; 3];
                for x in &mut c {
                    *x = words.next().and_then(|w| w.parse::<f32>().ok()).filter(|x| x.is_finite()).ok_or_else(
                        || {
                            format!(
                                "line {}: expected `v x y z` with finite numbers, found `{}`",
                                line_no + 1,
                                line.trim()
                            )
                        },
                    )?;
                }
                m.vertices.push(c);
            }
            Some("f") => {
                poly.clear();
                let nv = m.vertices.len() as i64;
                let mut bad = false;
                for w in words {
                    if w.starts_with('#') {
                        break;
                    }
                    match w.split('/').next().unwrap_or("").parse::<i64>() {
                        Ok(i) if i > 0 && i <= u32::MAX as i64 => poly.push(i - 1),
                        Ok(i) if i < 0 && nv + i >= 0 => poly.push(nv + i),
                        _ => {
                            bad = true;
                            break;
                        }
                    }
                }
                if bad || poly.len() < 3 {
                    m.skipped += 1;
                    continue;
                }
                for j in 1..poly.len() - 1 {
                    m.triangles.push([poly[0] as u32, poly[j] as u32, poly[j + 1] as u32]);
                }
            }
            _ => {}
        }
    }
    // Positive indices may point forward; drop triangles beyond the last vertex.
    let nv = m.vertices.len() as u32;
    let before = m.triangles.len();
    m.triangles.retain(|t| t.iter().all(|&k| k < nv));
    m.skipped += before - m.triangles.len();
    Ok(m)
}

// --- Ray recipes ----------------------------------------------------------------------

/// A scalar vector whose operations run in embree-bench's order, so rays match bit for bit.
#[derive(Clone, Copy, Debug, PartialEq)]
struct V(f32, f32, f32);

impl V {
    fn dot(self, o: V) -> f32 {
        self.0 * o.0 + self.1 * o.1 + self.2 * o.2
    }
    fn cross(self, o: V) -> V {
        V(self.1 * o.2 - self.2 * o.1, self.2 * o.0 - self.0 * o.2, self.0 * o.1 - self.1 * o.0)
    }
    fn len(self) -> f32 {
        self.dot(self).sqrt()
    }
    fn norm(self) -> V {
        let l = self.len();
        if l > 0.0 { self * (1.0 / l) } else { self }
    }
    fn a(self) -> Vec3A {
        Vec3A::new(self.0, self.1, self.2)
    }
    fn arr(self) -> [f32; 3] {
        [self.0, self.1, self.2]
    }
    fn show(self) -> String {
        format!("{},{},{}", self.0, self.1, self.2)
    }
}

impl std::ops::Add for V {
    type Output = V;
    fn add(self, o: V) -> V {
        V(self.0 + o.0, self.1 + o.1, self.2 + o.2)
    }
}
impl std::ops::Sub for V {
    type Output = V;
    fn sub(self, o: V) -> V {
        V(self.0 - o.0, self.1 - o.1, self.2 - o.2)
    }
}
impl std::ops::Mul<f32> for V {
    type Output = V;
    fn mul(self, s: f32) -> V {
        V(self.0 * s, self.1 * s, self.2 * s)
    }
}
impl From<[f32; 3]> for V {
    fn from(a: [f32; 3]) -> V {
        V(a[0], a[1], a[2])
    }
}
impl From<Vec3> for V {
    fn from(a: Vec3) -> V {
        V(a.x, a.y, a.z)
    }
}
impl From<Vec3A> for V {
    fn from(a: Vec3A) -> V {
        V(a.x, a.y, a.z)
    }
}

/// embree-bench's pinhole camera.
struct Cam {
    eye: Vec3A,
    fwd: V,
    right: V,
    up: V,
    tanx: f32,
    tany: f32,
    w: f32,
    h: f32,
}

impl Cam {
    fn new(eye: V, at: V, up_in: V, fov_deg: f32, width: u32, height: u32) -> Cam {
        let fwd = (at - eye).norm();
        let right = fwd.cross(up_in).norm();
        let up = right.cross(fwd);
        let tany = (0.5 * fov_deg * PI / 180.0).tan();
        let tanx = tany * width as f32 / height as f32;
        Cam { eye: eye.a(), fwd, right, up, tanx, tany, w: width as f32, h: height as f32 }
    }

    fn is_valid(&self) -> bool {
        let finite = |v: V| v.0.is_finite() && v.1.is_finite() && v.2.is_finite();
        [self.fwd, self.right, self.up].iter().all(|&v| finite(v) && v.len() > 0.5) && self.tanx.is_finite()
    }

    /// The unit direction through the centre of pixel (x, y), y = 0 the top row.
    #[inline(always)]
    fn dir(&self, x: u32, y: u32) -> V {
        let sx = (2.0 * (x as f32 + 0.5) / self.w - 1.0) * self.tanx;
        let sy = (1.0 - 2.0 * (y as f32 + 0.5) / self.h) * self.tany;
        (self.fwd + ((self.right * sx) + (self.up * sy))).norm()
    }
}

fn splitmix64(s: &mut u64) -> u64 {
    *s = s.wrapping_add(0x9E3779B97F4A7C15);
    let mut z = *s;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
    z ^ (z >> 31)
}

fn rnd01(s: &mut u64) -> f32 {
    (splitmix64(s) >> 40) as f32 * (1.0 / 16777216.0)
}

/// Orthonormal basis around unit `n` (Duff et al. 2017).
fn onb(n: V) -> (V, V) {
    let sign = 1.0f32.copysign(n.2);
    let a = -1.0 / (sign + n.2);
    let b = n.0 * n.1 * a;
    (V(1.0 + sign * n.0 * n.0 * a, sign * b, -sign * n.0), V(b, sign + n.1 * n.1 * a, -n.1))
}

/// A precomputed ray as embree-bench stores it (32 bytes).
#[derive(Clone, Copy)]
#[repr(C)]
struct RayIn {
    org: [f32; 3],
    tnear: f32,
    dir: [f32; 3],
    tfar: f32,
}

impl RayIn {
    fn new(o: V, d: V, tfar: f32) -> RayIn {
        RayIn { org: o.arr(), tnear: 0.0, dir: d.arr(), tfar }
    }

    #[inline(always)]
    fn ray(&self) -> Ray {
        Ray::new(Vec3A::from_array(self.org), Vec3A::from_array(self.dir), self.tnear, self.tfar)
    }
}

// --- Timed kernels --------------------------------------------------------------------

/// Primary rays over `[x0, x1) x [y0, y1)` in scanline order; `out` gets each ray's
/// primitive (or `MISS`) in that order.
#[inline(never)]
fn primary_rect(agg: &Aggregate, cam: &Cam, x0: u32, y0: u32, x1: u32, y1: u32, out: &mut [u32]) -> u64 {
    let mut hits = 0;
    let mut k = 0;
    for y in y0..y1 {
        for x in x0..x1 {
            let ray = Ray::new(cam.eye, cam.dir(x, y).a(), 0.0, f32::INFINITY);
            let prim = match agg.intersect(&ray) {
                Some(h) => {
                    hits += 1;
                    h.prim
                }
                None => MISS,
            };
            out[k] = prim;
            k += 1;
        }
    }
    black_box(out);
    hits
}

#[inline(never)]
fn secondary_range(agg: &Aggregate, rays: &[RayIn], out: &mut [u32]) -> u64 {
    let mut hits = 0;
    for (r, o) in rays.iter().zip(out.iter_mut()) {
        let ray = r.ray();
        *o = match agg.intersect(&ray) {
            Some(h) => {
                hits += 1;
                h.prim
            }
            None => MISS,
        };
    }
    black_box(out);
    hits
}

#[inline(never)]
fn shadow_range(agg: &Aggregate, rays: &[RayIn], out: &mut [u32]) -> u64 {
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

// --- Measuring ------------------------------------------------------------------------

struct Measure {
    /// Mrays/s.
    median: f64,
    min: f64,
    max: f64,
    hits: u64,
    stable: bool,
}

fn measure(reps: usize, rays: usize, mut f: impl FnMut() -> u64) -> Result<Measure, String> {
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
    Ok(Measure { median: median(&mut rates), min, max, hits, stable })
}

/// The middle value, as embree-bench takes it (the upper one of an even count).
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn round3(x: f64) -> f64 {
    (x * 1000.0).round() / 1000.0
}

#[derive(Default)]
struct Mismatch {
    total: usize,
    notes: Vec<String>,
}

impl Mismatch {
    fn add(&mut self, name: &str, n: usize) {
        if n > 0 {
            self.total += n;
            self.notes.push(format!("{name}: {n} rays differ from the reference"));
        }
    }
}

fn count_diff(a: &[u32], b: &[u32]) -> usize {
    a.iter().zip(b).filter(|(x, y)| x != y).count() + a.len().abs_diff(b.len())
}

/// A tile-major result buffer back in scanline order.
fn untile(tiled: &[u32], width: u32, height: u32, tiles_x: u32) -> Vec<u32> {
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
    fn obj_reader_matches_embree_bench() {
        let text = "# c\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1/1/1 2//1 3 4\nf -4 -3 -2\nf 1 2\nf 1 2 9\nf 1 0 2\n";
        let m = parse_obj(text).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 2]]);
        assert_eq!(m.skipped, 3);
        assert!(parse_obj("v 1 x 2\n").is_err());
    }

    #[test]
    fn splitmix_and_basis() {
        let mut s = 0u64;
        assert_eq!(splitmix64(&mut s), 0xE220A8397B1DCDAF);
        for n in [V(0.0, 0.0, 1.0), V(0.0, 0.0, -1.0), V(0.6, 0.0, 0.8), V(0.0, -0.6, -0.8)] {
            let (t, b) = onb(n);
            assert!(t.dot(n).abs() < 1e-6 && b.dot(n).abs() < 1e-6 && t.dot(b).abs() < 1e-6);
            assert!((t.len() - 1.0).abs() < 1e-6 && (b.len() - 1.0).abs() < 1e-6);
        }
    }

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
