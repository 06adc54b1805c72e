//! The rays kept between steps so the next level starts where the last one
//! stopped (the paper's future work: recover processed levels instead of
//! re-tracing them). Kept per chunk of sample points, all or nothing, within a
//! byte budget.
use crescendo_tracer::PendingRay;

#[derive(Default)]
pub struct PendingChunks {
    /// `Some` for a chunk whose every pending ray is kept; `None` must be re-traced.
    chunks: Vec<Option<Vec<PendingRay>>>,
    held: u64,
}

pub const RAY_BYTES: u64 = std::mem::size_of::<PendingRay>() as u64;

impl PendingChunks {
    /// Bytes held by kept rays.
    pub fn held(&self) -> u64 {
        self.held
    }

    /// Hands over a chunk's rays (if kept), releasing their bytes.
    pub fn take(&mut self, chunk: usize) -> Option<Vec<PendingRay>> {
        let taken = self.chunks.get_mut(chunk).and_then(Option::take);
        if let Some(r) = &taken {
            self.held -= bytes(r);
        }
        taken
    }

    /// Keeps a chunk's rays if they fit in `budget` beside what is held; the
    /// caller must have taken the chunk's previous rays first.
    pub fn offer(&mut self, chunk: usize, mut rays: Vec<PendingRay>, budget: u64) {
        rays.shrink_to_fit();
        let b = bytes(&rays);
        if self.chunks.len() <= chunk {
            self.chunks.resize_with(chunk + 1, || None);
        }
        if self.held + b <= budget {
            self.held += b;
            self.chunks[chunk] = Some(rays);
        }
    }

    /// Drops chunks from the last one back until what is held fits `budget`.
    pub fn shrink_to(&mut self, budget: u64) {
        for chunk in (0..self.chunks.len()).rev() {
            if self.held <= budget {
                break;
            }
            self.take(chunk);
        }
    }
}

fn bytes(rays: &[PendingRay]) -> u64 {
    rays.len() as u64 * RAY_BYTES
}
