//! The rays kept between steps so the next level starts where the last one
//! stopped (the paper's future work: recover processed levels instead of
//! re-tracing them). Kept per image row, all or nothing, within a byte budget.
use crescendo_tracer::PendingRay;

pub struct PendingRows {
    /// `Some` for a row whose every pending ray is kept; `None` must be re-traced.
    rows: Vec<Option<Vec<PendingRay>>>,
    held: u64,
}

pub const RAY_BYTES: u64 = std::mem::size_of::<PendingRay>() as u64;

impl PendingRows {
    pub fn new(height: u32) -> Self {
        PendingRows { rows: (0..height).map(|_| None).collect(), held: 0 }
    }

    /// Bytes held by kept rays.
    pub fn held(&self) -> u64 {
        self.held
    }

    /// Hands over a row's rays (if kept), releasing their bytes.
    pub fn take(&mut self, row: usize) -> Option<Vec<PendingRay>> {
        let taken = self.rows[row].take();
        if let Some(r) = &taken {
            self.held -= bytes(r);
        }
        taken
    }

    /// Keeps a row's rays if they fit in `budget` beside what is held; the
    /// caller must have taken the row's previous rays first.
    pub fn offer(&mut self, row: usize, mut rays: Vec<PendingRay>, budget: u64) {
        rays.shrink_to_fit();
        let b = bytes(&rays);
        if self.held + b <= budget {
            self.held += b;
            self.rows[row] = Some(rays);
        }
    }

    /// Drops rows from the bottom up until what is held fits `budget`.
    pub fn shrink_to(&mut self, budget: u64) {
        for row in (0..self.rows.len()).rev() {
            if self.held <= budget {
                break;
            }
            self.take(row);
        }
    }
}

fn bytes(rays: &[PendingRay]) -> u64 {
    rays.len() as u64 * RAY_BYTES
}
