//! The image of cell mode, kept between the times it is asked for and drawn again
//! only in the tiles whose pixels may have changed ([`reconstruct_tiles`]).
use super::PixelLabels;
use super::edges::label_of;
use crate::params::Reconstruction;
use crate::store::PointStore;
use crescendo_refine::edges::{Labels, Surfaces};
use crescendo_refine::{Bits, Lattice, Rule, Slot, reconstruct_tiles};
use crescendo_scene::Color;

/// The pixels as last drawn, what they were drawn at, and the tiles to draw again.
pub(crate) struct Drawn {
    pixels: Vec<Color>,
    /// The depth and rule the pixels show; `None` before the first drawing.
    shows: Option<(u32, Reconstruction)>,
    dirty: Bits,
}

impl Drawn {
    pub fn new(lattice: &Lattice) -> Drawn {
        let pixels = vec![Color::ZERO; lattice.width() as usize * lattice.height() as usize];
        Drawn { pixels, shows: None, dirty: Bits::new(lattice.tile_count() as usize) }
    }

    pub fn pixels(&self) -> &[Color] {
        &self.pixels
    }

    /// Marks `tiles` to be drawn again.
    pub fn touch(&mut self, tiles: &[u32]) {
        for &t in tiles {
            self.dirty.set(t as usize);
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
        if !all && self.dirty.count() == 0 {
            return;
        }
        let color = store.color_at(shown);
        let color = |s: Slot| color(s as usize);
        let slots = store.slots().expect("cell mode keeps its points in slots");
        let point = |s: Slot| label_of(surfaces, slots.hits[s as usize]);
        let rule = match rule {
            Reconstruction::Bilinear => Rule::Bilinear,
            Reconstruction::Edges => Rule::Edges(Labels { point: &point, used: &slots.used, pixels: labels.labels() }),
        };
        reconstruct_tiles(lattice, &color, rule, (!all).then_some(&self.dirty), &mut self.pixels);
        self.dirty.clear_all();
        self.shows = Some((shown, rule_of(rule)));
    }
}

fn rule_of(rule: Rule) -> Reconstruction {
    match rule {
        Rule::Bilinear => Reconstruction::Bilinear,
        Rule::Edges(_) => Reconstruction::Edges,
    }
}
