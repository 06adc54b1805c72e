//! The final image and how far the session is from it: the conventional render,
//! made between the session's slices once the page asks for it ("compute final"),
//! the paper's scaled difference against it (its images 2 and 5), and the samples of
//! the page's quality chart.
use crescendo_accel::Aggregate;
use crescendo_film::Window;
use crescendo_film::compare::{Comparison, compare_rgb8, psnr_rgb8};
use crescendo_film::{Encoding, Image};
use crescendo_scene::Scene;
use crescendo_tracer::{RayCounts, SampleGrid, TraceOptions, Tracer, render_window};
use serde::Serialize;
use std::time::{Duration, Instant};

/// The conventional render at one depth, a band of rows at a time.
pub(crate) struct FinalRender<'a> {
    tracer: Tracer<'a>,
    depth: u32,
    size: (u32, u32),
    rows_done: u32,
    pixels: Vec<crescendo_scene::Color>,
    rays: RayCounts,
    elapsed: Duration,
}

/// The final image, done.
pub(crate) struct Final {
    pub depth: u32,
    /// As the page shows it, 8 bits a channel.
    pub rgb: Vec<u8>,
    pub rays: RayCounts,
    pub elapsed: Duration,
}

impl<'a> FinalRender<'a> {
    pub fn start(scene: &'a Scene, aggregate: &'a Aggregate, depth: u32, size: (u32, u32)) -> FinalRender<'a> {
        let options = TraceOptions { max_depth: depth, ..TraceOptions::default() };
        FinalRender {
            tracer: Tracer::new(scene, aggregate, options),
            depth,
            size,
            rows_done: 0,
            pixels: Vec::with_capacity(size.0 as usize * size.1 as usize),
            rays: RayCounts::default(),
            elapsed: Duration::ZERO,
        }
    }

    pub fn depth(&self) -> u32 {
        self.depth
    }

    /// The share of rows rendered, `0` to `1`.
    pub fn done(&self) -> f64 {
        self.rows_done as f64 / self.size.1.max(1) as f64
    }

    /// Renders rows for about `budget` (at least one); hands back the final image
    /// once the last row is done. The rows are the whole frame's, bit for bit
    /// ([`Window`]), so the result is `crescendo render`'s image.
    pub fn advance(&mut self, budget: Duration, encoding: Encoding) -> Option<Final> {
        let (width, height) = self.size;
        // Rows at the pace of the rows so far; four to begin with.
        let per_row = (self.rows_done > 0).then(|| self.elapsed / self.rows_done);
        let rows = per_row.map_or(4, |r| (budget.as_secs_f64() / r.as_secs_f64().max(1e-7)) as u32);
        let rows = rows.clamp(1, height - self.rows_done);
        let started = Instant::now();
        let window = Window { frame: self.size, origin: (0, self.rows_done), size: (width, rows) };
        let (band, rays) = render_window(&self.tracer, &window, SampleGrid::PixelCentres, &|_| {});
        self.pixels.extend_from_slice(&band.pixels);
        self.rays += rays;
        self.rows_done += rows;
        self.elapsed += started.elapsed();
        (self.rows_done == height).then(|| {
            let image = Image { width, height, pixels: std::mem::take(&mut self.pixels) };
            Final { depth: self.depth, rgb: image.to_rgb8(encoding), rays: self.rays, elapsed: self.elapsed }
        })
    }
}

/// The difference overlay's scale, as `crescendo diff`'s default.
pub(crate) const DIFFERENCE_SCALE: f32 = 4.0;

/// One point of the quality chart.
#[derive(Clone, Copy, Debug, Serialize)]
pub(crate) struct Sample {
    /// Time the session has refined, in milliseconds.
    pub t_ms: f64,
    /// Rays so far, of every kind.
    pub rays: u64,
    /// Traced points over pixels.
    pub points: f64,
    /// [`crescendo_session::Session::estimated_error`].
    pub estimate: Option<f64>,
    /// Against the final image, when it is known at the depth in force; in JSON an
    /// infinite PSNR (equal images) is the string `"inf"`.
    #[serde(serialize_with = "finite_or_inf")]
    pub psnr: Option<f64>,
    pub flip: Option<f64>,
}

fn finite_or_inf<S: serde::Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match v {
        Some(v) if v.is_infinite() => s.serialize_str("inf"),
        v => v.serialize(s),
    }
}

/// The chart's samples of one session.
pub(crate) struct Quality {
    samples: Vec<Sample>,
    /// When the last sample was taken, on the chart's clock.
    last: Option<f64>,
    /// FLIP is next computed no sooner than this, on the chart's clock.
    next_flip: f64,
}

/// The fewest milliseconds between two samples.
const SAMPLE_EVERY_MS: f64 = 100.0;
/// Samples kept; past this every other one is dropped, so the chart's spacing stays even.
const MOST_SAMPLES: usize = 256;
/// FLIP takes at most this share of the time: after one that took `d`, the next
/// waits `d` times this.
const FLIP_SPACING: f64 = 10.0;

impl Quality {
    pub fn new() -> Quality {
        Quality { samples: Vec::new(), last: None, next_flip: 0.0 }
    }

    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }

    /// Takes a sample at `t_ms` if the last is old enough, or always when `force`
    /// (a step finished, the final image arrived): `image` is the session's
    /// image as the page shows it, `compared` the final image when it is at the
    /// depth in force. Hands back the whole comparison when it made one (FLIP's
    /// turn, or `force`).
    pub fn sample(
        &mut self,
        mut sample: Sample,
        image: &[u8],
        compared: Option<&Final>,
        size: (u32, u32),
        force: bool,
    ) -> Option<Comparison> {
        if !force && self.last.is_some_and(|t| sample.t_ms - t < SAMPLE_EVERY_MS) {
            return None;
        }
        let mut comparison = None;
        if let Some(f) = compared {
            if force || sample.t_ms >= self.next_flip {
                let started = Instant::now();
                let c = compare_rgb8(&f.rgb, image, size.0, size.1);
                self.next_flip = sample.t_ms + started.elapsed().as_secs_f64() * 1e3 * FLIP_SPACING;
                (sample.psnr, sample.flip) = (Some(c.psnr), Some(c.flip));
                comparison = Some(c);
            } else {
                sample.psnr = Some(psnr_rgb8(&f.rgb, image));
            }
        }
        self.last = Some(sample.t_ms);
        if self.samples.len() == MOST_SAMPLES {
            let mut k = 0;
            self.samples.retain(|_| {
                k += 1;
                k % 2 == 1
            });
        }
        self.samples.push(sample);
        comparison
    }
}

/// `|final - image|` times [`DIFFERENCE_SCALE`], 8 bits a channel.
pub(crate) fn difference(final_image: &Final, image: &[u8], size: (u32, u32)) -> Vec<u8> {
    crescendo_film::compare::difference_rgb8(&final_image.rgb, image, size.0, size.1, DIFFERENCE_SCALE)
        .to_rgb8(Encoding::Linear)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_final_image_in_bands_is_the_conventional_render() {
        let scene = crescendo_scene::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scenes/spd/balls-s2.nff.gz"
        )))
        .unwrap();
        let aggregate = Aggregate::build(&scene);
        let (w, h) = (40, 30);
        let mut job = FinalRender::start(&scene, &aggregate, 3, (w, h));
        // A budget of nothing still renders a row a call.
        let mut calls = 0;
        let done = loop {
            calls += 1;
            if let Some(f) = job.advance(Duration::ZERO, Encoding::Srgb) {
                break f;
            }
        };
        assert!(calls >= 2 && calls <= h as usize, "{calls} calls");
        let tracer = Tracer::new(&scene, &aggregate, TraceOptions { max_depth: 3, ..TraceOptions::default() });
        let (whole, rays) = crescendo_tracer::render(&tracer, w, h, SampleGrid::PixelCentres, &|_| {});
        assert_eq!(done.rgb, whole.to_rgb8(Encoding::Srgb));
        assert_eq!(done.rays, rays);
        assert_eq!(done.depth, 3);
    }

    #[test]
    fn samples_are_spaced_and_bounded_and_flip_is_rationed() {
        let size = (8, 8);
        let image = vec![100u8; 8 * 8 * 3];
        let final_image =
            Final { depth: 5, rgb: vec![110u8; 8 * 8 * 3], rays: RayCounts::default(), elapsed: Duration::ZERO };
        let sample = |t_ms| Sample { t_ms, rays: 0, points: 0.0, estimate: None, psnr: None, flip: None };
        let mut q = Quality::new();
        q.sample(sample(0.0), &image, Some(&final_image), size, false);
        q.sample(sample(50.0), &image, Some(&final_image), size, false);
        assert_eq!(q.samples().len(), 1, "too soon after the last");
        let forced = q.sample(sample(60.0), &image, Some(&final_image), size, true);
        assert_eq!(q.samples().len(), 2, "forced");
        assert_eq!(forced.map(|c| (Some(c.psnr), Some(c.flip))), Some((q.samples()[1].psnr, q.samples()[1].flip)));
        let s = q.samples()[0];
        assert!((s.psnr.unwrap() - 20.0 * (255.0f64 / 10.0).log10()).abs() < 1e-9, "{s:?}");
        assert!(s.flip.unwrap() > 0.0);
        for k in 0..1000 {
            q.sample(sample(200.0 + 100.0 * k as f64), &image, None, size, false);
        }
        assert!(q.samples().len() <= MOST_SAMPLES);
        assert!(q.samples().len() > MOST_SAMPLES / 2);
        assert!(q.samples().iter().all(|s| s.psnr.is_none() || s.t_ms < 100.0));
    }
}
