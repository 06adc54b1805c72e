//! The 8-bit image of cell mode, kept between the times it is asked for and drawn
//! again only in the blocks of pixels that may have changed
//! ([`reconstruct_blocks`]). The float image is drawn whole when asked for: few ask.
use super::PixelLabels;
use super::edges::label_of;
use crate::control::PixelRect;
use crate::params::Reconstruction;
use crate::store::PointStore;
use crescendo_film::{Encoding, quantize};
use crescendo_refine::edges::{Labels, Surfaces};
use crescendo_refine::reconstruct::{BLOCK, Canvas, blocks};
use crescendo_refine::{Bits, Lattice, Rule, Slot, reconstruct_blocks};
use crescendo_scene::Color;

/// The pixels as last drawn, what they were drawn at, and the blocks to draw again.
pub(crate) struct Drawn {
    width: u32,
    height: u32,
    /// Three bytes a pixel, row-major.
    bytes: Vec<u8>,
    /// The depth, rule and encoding the bytes show; `None` before the first drawing.
    shows: Option<(u32, Reconstruction, Encoding)>,
    dirty: Bits,
    /// The blocks with a pixel that took the nearest points on its surface, whose
    /// value points up to [`crescendo_refine::edges::SEARCH_RADIUS`] pixels away change.
    orphans: Bits,
}

/// What a reconstruction reads of the session at depth `shown`, by `rule`.
fn drawing<R>(
    store: &PointStore,
    labels: &PixelLabels,
    surfaces: &Surfaces,
    shown: u32,
    rule: Reconstruction,
    draw: impl FnOnce(&(dyn Fn(Slot) -> Color + Sync), Rule) -> R,
) -> R {
    let color = store.color_at(shown);
    let color = |s: Slot| color(s as usize);
    let slots = store.slots().expect("cell mode keeps its points in slots");
    let point = |s: Slot| label_of(surfaces, slots.hits[s as usize]);
    let rule = match rule {
        Reconstruction::Bilinear => Rule::Bilinear,
        Reconstruction::Edges => Rule::Edges(Labels { point: &point, used: &slots.used, pixels: labels.labels() }),
    };
    draw(&color, rule)
}

/// The whole image of `lattice`'s points at depth `shown`, by `rule`.
pub(crate) fn image(
    lattice: &Lattice,
    store: &PointStore,
    labels: &PixelLabels,
    surfaces: &Surfaces,
    shown: u32,
    rule: Reconstruction,
) -> Vec<Color> {
    let mut pixels = vec![Color::ZERO; lattice.width() as usize * lattice.height() as usize];
    drawing(store, labels, surfaces, shown, rule, |color, rule| {
        reconstruct_blocks(lattice, color, rule, None, Canvas::colors(&mut pixels))
    });
    pixels
}

impl Drawn {
    pub fn new(lattice: &Lattice) -> Drawn {
        let (w, h) = (lattice.width(), lattice.height());
        let (bx, by) = blocks(w, h);
        Drawn {
            width: w,
            height: h,
            bytes: Vec::new(),
            shows: None,
            dirty: Bits::new((bx * by) as usize),
            orphans: Bits::new((bx * by) as usize),
        }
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

    /// The image quantized in `encoding`, at depth `shown` by `rule`, drawn again
    /// where it changed.
    #[allow(clippy::too_many_arguments)]
    pub fn rgb8(
        &mut self,
        lattice: &Lattice,
        store: &PointStore,
        labels: &PixelLabels,
        surfaces: &Surfaces,
        shown: u32,
        rule: Reconstruction,
        encoding: Encoding,
    ) -> &[u8] {
        let all = self.shows != Some((shown, rule, encoding));
        if !all && !self.dirty.any_in(0..self.dirty.len()) {
            return &self.bytes;
        }
        self.bytes.resize(self.width as usize * self.height as usize * 3, 0);
        let write = |row: &[Color], out: &mut [u8]| quantize(row, encoding, out);
        let canvas = Canvas { values: &mut self.bytes[..], per: 3, write: &write };
        let dirty = (!all).then_some(&self.dirty);
        let orphans = drawing(store, labels, surfaces, shown, rule, |color, rule| {
            reconstruct_blocks(lattice, color, rule, dirty, canvas)
        });
        if all {
            self.orphans.clear_all();
        } else {
            for b in self.dirty.ones() {
                self.orphans.clear(b);
            }
        }
        for b in orphans {
            self.orphans.set(b as usize);
        }
        self.dirty.clear_all();
        self.shows = Some((shown, rule, encoding));
        &self.bytes
    }
}
