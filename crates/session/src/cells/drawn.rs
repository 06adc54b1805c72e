//! The image of cell mode, kept between the times it is asked for and drawn again
//! only in the blocks of pixels that may have changed ([`reconstruct_blocks`]); and
//! its 8-bit form, quantized again only there.
use super::PixelLabels;
use super::edges::label_of;
use crate::control::PixelRect;
use crate::params::Reconstruction;
use crate::store::PointStore;
use crescendo_film::{Encoding, quantize};
use crescendo_refine::edges::{Labels, Surfaces};
use crescendo_refine::reconstruct::{BLOCK, blocks};
use crescendo_refine::{Bits, Lattice, Rule, Slot, reconstruct_blocks};
use crescendo_scene::Color;
use rayon::prelude::*;

/// The pixels as last drawn, what they were drawn at, and the blocks to draw again.
pub(crate) struct Drawn {
    width: u32,
    height: u32,
    pixels: Vec<Color>,
    /// The depth and rule the pixels show; `None` before the first drawing.
    shows: Option<(u32, Reconstruction)>,
    dirty: Bits,
    /// The blocks with a pixel that took the nearest points on its surface, whose
    /// value points up to [`crescendo_refine::edges::SEARCH_RADIUS`] pixels away change.
    orphans: Bits,
    /// The pixels quantized, in `encoding`, and the blocks drawn since.
    bytes: Vec<u8>,
    encoding: Option<Encoding>,
    requantize: Bits,
}

impl Drawn {
    pub fn new(lattice: &Lattice) -> Drawn {
        let (w, h) = (lattice.width(), lattice.height());
        let (bx, by) = blocks(w, h);
        Drawn {
            width: w,
            height: h,
            pixels: vec![Color::ZERO; w as usize * h as usize],
            shows: None,
            dirty: Bits::new((bx * by) as usize),
            orphans: Bits::new((bx * by) as usize),
            bytes: Vec::new(),
            encoding: None,
            requantize: Bits::new((bx * by) as usize),
        }
    }

    pub fn pixels(&self) -> &[Color] {
        &self.pixels
    }

    /// Marks the blocks that meet `rect` to be drawn again.
    pub fn touch(&mut self, rect: PixelRect) {
        self.touch_if(rect, false);
    }

    /// Marks the blocks that meet `rect` (pixels around new points) to be drawn
    /// again where they have pixels whose value those points may change: those
    /// that took the nearest points on their surface.
    pub fn touch_near(&mut self, rect: PixelRect) {
        self.touch_if(rect, true);
    }

    fn touch_if(&mut self, rect: PixelRect, orphans: bool) {
        if rect.is_empty() {
            return;
        }
        let bx = blocks(self.width, self.height).0;
        for j in rect.y0 / BLOCK..rect.y1.div_ceil(BLOCK) {
            for i in rect.x0 / BLOCK..rect.x1.div_ceil(BLOCK) {
                let b = (j * bx + i) as usize;
                if !orphans || self.orphans.get(b) {
                    self.dirty.set(b);
                }
            }
        }
    }

    pub fn touch_all(&mut self) {
        self.shows = None;
    }

    /// Draws again what changed, at depth `shown` by `rule`.
    pub fn update(
        &mut self,
        lattice: &Lattice,
        store: &PointStore,
        labels: &PixelLabels,
        surfaces: &Surfaces,
        shown: u32,
        rule: Reconstruction,
    ) {
        let all = self.shows != Some((shown, rule));
        if !all && !self.dirty.any_in(0..self.dirty.len()) {
            return;
        }
        let color = store.color_at(shown);
        let color = |s: Slot| color(s as usize);
        let slots = store.slots().expect("cell mode keeps its points in slots");
        let point = |s: Slot| label_of(surfaces, slots.hits[s as usize]);
        let drawn_by = match rule {
            Reconstruction::Bilinear => Rule::Bilinear,
            Reconstruction::Edges => Rule::Edges(Labels { point: &point, used: &slots.used, pixels: labels.labels() }),
        };
        let orphans = reconstruct_blocks(lattice, &color, drawn_by, (!all).then_some(&self.dirty), &mut self.pixels);
        if all {
            self.requantize.set_all();
            self.orphans.clear_all();
        } else {
            for b in self.dirty.ones() {
                self.requantize.set(b);
                self.orphans.clear(b);
            }
        }
        for b in orphans {
            self.orphans.set(b as usize);
        }
        self.dirty.clear_all();
        self.shows = Some((shown, rule));
    }

    /// The pixels quantized to 8 bits a channel in `encoding` (after [`Drawn::update`]).
    pub fn rgb8(&mut self, encoding: Encoding) -> &[u8] {
        let (w, h) = (self.width as usize, self.height as usize);
        if self.encoding != Some(encoding) {
            self.bytes.resize(w * h * 3, 0);
            self.requantize.set_all();
            self.encoding = Some(encoding);
        }
        let bx = blocks(self.width, self.height).0 as usize;
        let b = BLOCK as usize;
        let (pixels, requantize) = (&self.pixels, &self.requantize);
        self.bytes.par_chunks_mut(b * w * 3).enumerate().for_each(|(by, band)| {
            for i in 0..bx {
                if !requantize.get(by * bx + i) {
                    continue;
                }
                let (x0, x1) = (i * b, ((i + 1) * b).min(w));
                for j in 0..band.len() / (w * 3) {
                    let p = (by * b + j) * w;
                    quantize(&pixels[p + x0..p + x1], encoding, &mut band[(j * w + x0) * 3..(j * w + x1) * 3]);
                }
            }
        });
        self.requantize.clear_all();
        &self.bytes
    }
}
