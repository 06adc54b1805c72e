//! Whole images: every sample traced to the full tree depth, rows in parallel.
use crate::camera::CameraRays;
use crate::counts::RayCounts;
use crate::shadow_cache::ShadowCache;
use crate::tracer::Tracer;
use crescendo_accel::Ray;
use crescendo_film::Image;
use crescendo_film::Window;
use crescendo_scene::Color;
use rayon::prelude::*;

/// Where the eye rays go.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleGrid {
    /// One ray through each pixel centre.
    PixelCentres,
    /// SPD's procedure: one ray at each pixel corner ((W+1) x (H+1) rays), a
    /// pixel being the average of its four corners.
    PixelCorners,
}

/// Traces eye rays on a `columns x rows` grid of film positions, given by
/// `position(i, j)`, calling `progress` with each finished row count.
pub fn trace_grid(
    tracer: &Tracer,
    camera: &CameraRays,
    columns: u32,
    rows: u32,
    position: impl Fn(u32, u32) -> (f32, f32) + Sync,
    progress: &(dyn Fn(u64) + Sync),
) -> (Vec<Color>, RayCounts) {
    // Zeroed by the allocator: the pages are first touched by the parallel rows.
    let mut values: Vec<Color> = bytemuck::zeroed_vec(columns as usize * rows as usize);
    let counts: RayCounts = values
        .par_chunks_mut(columns as usize)
        .enumerate()
        .map(|(j, row)| {
            let mut counts = RayCounts::default();
            let eyes: Vec<Ray> = (0..columns)
                .map(|i| {
                    let (x, y) = position(i, j as u32);
                    camera.ray(x, y)
                })
                .collect();
            tracer.trace_eyes(&eyes, row, &mut counts, &mut ShadowCache::default());
            progress(1);
            counts
        })
        .collect::<Vec<_>>()
        .into_iter()
        .sum();
    (values, counts)
}

/// The conventional final image: every pixel, the whole shading tree.
pub fn render(
    tracer: &Tracer,
    width: u32,
    height: u32,
    grid: SampleGrid,
    progress: &(dyn Fn(u64) + Sync),
) -> (Image, RayCounts) {
    render_window(tracer, &Window::whole(width, height), grid, progress)
}

/// [`render()`] of a window of the frame: the whole frame's pixels there.
pub fn render_window(
    tracer: &Tracer,
    window: &Window,
    grid: SampleGrid,
    progress: &(dyn Fn(u64) + Sync),
) -> (Image, RayCounts) {
    let camera = CameraRays::window(&tracer.scene.camera, window);
    let (width, height) = window.size;
    match grid {
        SampleGrid::PixelCentres => {
            let (pixels, counts) =
                trace_grid(tracer, &camera, width, height, |i, j| (i as f32 + 0.5, j as f32 + 0.5), progress);
            (Image { width, height, pixels }, counts)
        }
        SampleGrid::PixelCorners => {
            let (corners, counts) =
                trace_grid(tracer, &camera, width + 1, height + 1, |i, j| (i as f32, j as f32), progress);
            let stride = width as usize + 1;
            let mut image = Image::new(width, height);
            for (k, p) in image.pixels.iter_mut().enumerate() {
                let (x, y) = (k % width as usize, k / width as usize);
                let c = |dx: usize, dy: usize| corners[(y + dy) * stride + x + dx];
                *p = (c(0, 0) + c(1, 0) + c(0, 1) + c(1, 1)) * 0.25;
            }
            (image, counts)
        }
    }
}
