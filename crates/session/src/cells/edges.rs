//! Placing the edges of mixed leaves (`reconstruct=edges`, [`crescendo_refine::edges`]):
//! which pixels were probed, and what they met.
//!
//! Probes are eye rays (the first hit only) and are counted among the step's eye
//! rays. A leaf is probed when its side is at least a pixel and below
//! [`PROBE_BELOW`]: the coarse leaves of the first images are drawn from their
//! corners alone, as a plain render at a coarser resolution would be, so that an
//! image's cost stays proportional to its points; by the time leaves are a few
//! pixels wide, an edge through them is worth its probes. Probes are made when a
//! step begins and whenever the session hands back control (the end of a step, a
//! viewer's frame), not at every batch, since most mixed leaves are split again
//! before anyone looks; a pixel is probed once, and its label kept.
use crate::control::PixelRect;
use crate::store::{PackedHit, PointStore};
use crescendo_refine::edges::{BACKGROUND, Found, Label, Surfaces, UNPROBED, is_mixed, label_leaf};
use crescendo_refine::{Bits, LATTICE_PER_PIXEL, Lattice};
use crescendo_tracer::{CameraRays, Tracer};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::OnceLock;

/// Leaves this wide or wider are drawn from their corners, never probed: 8 pixels.
pub(crate) const PROBE_BELOW: u32 = 8 * LATTICE_PER_PIXEL;

/// The scene's surfaces, their per-object table made into `made` the first time.
pub(crate) fn surfaces_of<'a>(tracer: &'a Tracer, made: &'a OnceLock<Vec<u32>>) -> Surfaces<'a> {
    let of_object = made.get_or_init(|| crescendo_accel::surfaces(tracer.scene));
    Surfaces { aggregate: tracer.aggregate, of_object }
}

/// The label of what a traced point's eye ray met.
pub(crate) fn label_of(surfaces: &Surfaces, hit: PackedHit) -> Label {
    match hit.prim() {
        Some(prim) => surfaces.of_prim(prim),
        None if hit.is_known() => BACKGROUND,
        None => UNPROBED,
    }
}

/// A mixed leaf to label: its top-left pixel, its side in pixels, its corners' labels.
type MixedLeaf = ((u32, u32), u32, [Label; 4]);

/// Per pixel, what a probe (or the probes around it) found its eye ray meets.
#[derive(Default, Serialize, Deserialize)]
pub(crate) struct PixelLabels {
    /// Row-major; empty until the first probe.
    #[serde(with = "crate::checkpoint::pod")]
    labels: Vec<Label>,
    /// Whether a pixel's label is a probe's, not taken from the corners of a block
    /// around it ([`label_leaf`]): a pixel's probe is made once.
    probed: Bits,
    /// The tiles whose leaves changed since they were last looked at.
    pending: Bits,
    /// Per tile, about how many probes its mixed leaves want; and their sum.
    #[serde(with = "crate::checkpoint::pod")]
    wanted: Vec<u32>,
    wanted_sum: u64,
}

/// About how many probes [`label_leaf`] makes in a mixed leaf `side` pixels wide:
/// every other pixel of a narrow one, a few a pixel of edge in a wider one.
fn probes_wanted(side: u32) -> u32 {
    (side * side - 1).min(3 * side)
}

impl PixelLabels {
    /// What the reconstruction reads: a label a pixel, or none before the first probe.
    pub fn labels(&self) -> &[Label] {
        &self.labels
    }

    pub fn agrees(&self, lattice: &Lattice) -> bool {
        let pixels = lattice.width() as usize * lattice.height() as usize;
        let tiles = lattice.tile_count() as usize;
        (self.labels.is_empty() || self.labels.len() == pixels)
            && self.probed.len() == self.labels.len()
            && (self.pending.is_empty() || self.pending.len() == tiles)
            && (self.wanted.is_empty() || self.wanted.len() == tiles)
            && self.wanted_sum == self.wanted.iter().map(|&w| w as u64).sum::<u64>()
    }

    /// About how many probes the next [`PixelLabels::probe`] makes, as far as
    /// [`PixelLabels::estimate`] was told of the leaves.
    pub fn pending_probes(&self) -> u64 {
        self.wanted_sum
    }

    /// Works out again how many probes the mixed leaves of `tiles` want.
    pub fn estimate(&mut self, tiles: &[u32], lattice: &Lattice, store: &PointStore, surfaces: &Surfaces) {
        if self.wanted.is_empty() {
            self.wanted = vec![0; lattice.tile_count() as usize];
        }
        let slots = store.slots().expect("cell mode keeps its points in slots");
        let wanted: Vec<u32> = tiles
            .par_iter()
            .map(|&t| {
                let mut n = 0;
                lattice.for_each_leaf(t, |leaf| {
                    let (x, y, size) = lattice.square(leaf);
                    if !(2 * LATTICE_PER_PIXEL..PROBE_BELOW).contains(&size) {
                        return;
                    }
                    let labels = lattice.corners(leaf).map(|s| label_of(surfaces, slots.hits[s as usize]));
                    // A leaf labelled before has its second pixel labelled (the first is its corner).
                    let (i, j) = (x / LATTICE_PER_PIXEL + 1, y / LATTICE_PER_PIXEL);
                    let w = lattice.width();
                    let labelled = i < w && self.labels.get((j * w + i) as usize).is_some_and(|&l| l != UNPROBED);
                    if is_mixed(labels) && !labelled {
                        n += probes_wanted(size / LATTICE_PER_PIXEL);
                    }
                });
                n
            })
            .collect();
        for (&t, n) in tiles.iter().zip(wanted) {
            let w = &mut self.wanted[t as usize];
            self.wanted_sum = self.wanted_sum - *w as u64 + n as u64;
            *w = n;
        }
    }

    pub fn bytes(&self) -> u64 {
        std::mem::size_of_val(&self.labels[..]) as u64 + self.probed.bytes() + self.pending.bytes()
    }

    /// Marks `tiles` to be looked at again.
    pub fn look_again(&mut self, tiles: &[u32]) {
        if !self.pending.is_empty() {
            for &t in tiles {
                self.pending.set(t as usize);
            }
        }
    }

    /// After the tiles were laid out anew ([`super::CellMode::refine_slots`]): every
    /// tile looked at again.
    pub fn forget_tiles(&mut self, lattice: &Lattice) {
        if !self.pending.is_empty() {
            self.pending = Bits::new(lattice.tile_count() as usize);
            self.pending.set_all();
        }
    }

    /// Labels the pixels of the mixed leaves of the tiles that changed, probing
    /// along their edges ([`label_leaf`]); returns how many probes it made, the
    /// rectangle of the pixels whose label changed, and those pixels.
    pub fn probe(
        &mut self,
        lattice: &Lattice,
        store: &PointStore,
        surfaces: &Surfaces,
        camera: &CameraRays,
    ) -> (u64, PixelRect, Vec<(u32, u32)>) {
        let (width, height) = (lattice.width(), lattice.height());
        let pixels = width as usize * height as usize;
        if self.labels.is_empty() {
            self.labels = vec![UNPROBED; pixels];
            self.probed = Bits::new(pixels);
            self.pending = Bits::new(lattice.tile_count() as usize);
            self.pending.set_all();
        }
        let slots = store.slots().expect("cell mode keeps its points in slots");
        let tiles: Vec<usize> = self.pending.ones().collect();
        // Per tile, its mixed leaves; a tile whose points are not all traced (a
        // first walk stopped part-way) waits.
        let mixed: Vec<(usize, Vec<MixedLeaf>, bool)> = tiles
            .par_iter()
            .map(|&t| {
                let (mut leaves, mut whole) = (Vec::new(), true);
                lattice.for_each_leaf(t as u32, |leaf| {
                    // A leaf narrower than two pixels has no pixel to label but its corner.
                    let (x, y, size) = lattice.square(leaf);
                    if !(2 * LATTICE_PER_PIXEL..PROBE_BELOW).contains(&size) {
                        return;
                    }
                    let corners = lattice.corners(leaf);
                    if corners.iter().any(|&s| !store.is_traced(s as usize)) {
                        whole = false;
                        return;
                    }
                    let labels = corners.map(|s| label_of(surfaces, slots.hits[s as usize]));
                    if is_mixed(labels) {
                        leaves.push(((x / LATTICE_PER_PIXEL, y / LATTICE_PER_PIXEL), size / LATTICE_PER_PIXEL, labels));
                    }
                });
                (t, leaves, whole)
            })
            .collect();
        // Each leaf reads the probes made before this call, so what it finds does
        // not depend on the order the leaves are done in.
        let this = &*self;
        let found: Vec<(Vec<Found>, u64)> = mixed
            .par_iter()
            .flat_map_iter(|(_, leaves, _)| leaves.iter())
            .map(|&(origin, size, corners)| {
                let known = |i: u32, j: u32| {
                    let p = (j * width + i) as usize;
                    this.probed.get(p).then(|| this.labels[p])
                };
                let probe = |i: u32, j: u32| surfaces.of_ray(&camera.ray(i as f32 + 0.5, j as f32 + 0.5));
                let mut out = Vec::new();
                let probes = label_leaf(origin, size, (width, height), corners, known, probe, &mut out);
                (out, probes)
            })
            .collect();
        let (mut probes, mut rect, mut labelled) = (0, PixelRect::EMPTY, Vec::new());
        for (out, n) in found {
            probes += n;
            for Found { pixel: (x, y), label, probed } in out {
                let p = (y * width + x) as usize;
                // A probe's label stands; one a neighbour's probe found stays too.
                if probed {
                    self.probed.set(p);
                } else if self.probed.get(p) {
                    continue;
                }
                if self.labels[p] != label {
                    self.labels[p] = label;
                    rect = rect.union(PixelRect { x0: x, y0: y, x1: x + 1, y1: y + 1 });
                    labelled.push((x, y));
                }
            }
        }
        for (t, _, whole) in mixed {
            if whole {
                self.pending.clear(t);
                if let Some(w) = self.wanted.get_mut(t) {
                    self.wanted_sum -= *w as u64;
                    *w = 0;
                }
            }
        }
        (probes, rect, labelled)
    }
}
