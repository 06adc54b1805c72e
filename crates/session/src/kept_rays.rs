//! The rays kept between steps (the `reuse` budget) so the next level starts where the last one
//! stopped (the paper's future work: recover processed levels instead of
//! re-tracing them). Kept per chunk of sample points, all or nothing, within a
//! byte budget.
use crescendo_tracer::PendingRay;
use serde::{Deserialize, Serialize};

#[derive(Default, Serialize, Deserialize)]
pub struct KeptRays {
    /// `Some` for a chunk whose every pending ray is kept; `None` must be re-traced.
    #[serde(with = "crate::checkpoint::with_room")]
    chunks: Vec<Option<Vec<PendingRay>>>,
    held: u64,
    /// Emptied vectors whose rays were walked from, for the next walk to fill:
    /// reusing their memory spares faulting in fresh pages. Their capacity counts
    /// against the budget too, and they are the first to go when kept rays need it.
    spares: Spares,
    spare_bytes: u64,
}

/// The spare vectors, after the capacities of those not made yet (recycled
/// before them, so oldest first either way): a checkpoint
/// keeps the spares' capacities alone (the vectors a walk fills, hence the bytes
/// held, depend on them), and a session read from one makes them when a walk
/// asks, once the checkpoint's checks ([`KeptRays::spares_agree`]) have passed.
#[derive(Default)]
struct Spares {
    made: Vec<Vec<PendingRay>>,
    rooms: Vec<usize>,
}

impl Serialize for Spares {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        // Oldest first, as recycled: those not made yet came first.
        let rooms: Vec<usize> = self.rooms.iter().copied().chain(self.made.iter().map(Vec::capacity)).collect();
        rooms.serialize(s)
    }
}

impl<'de> Deserialize<'de> for Spares {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Spares { made: Vec::new(), rooms: Deserialize::deserialize(d)? })
    }
}

pub const RAY_BYTES: u64 = std::mem::size_of::<PendingRay>() as u64;

impl KeptRays {
    /// Bytes the kept rays' vectors take (at most twice the rays').
    /// Spares take at most what the budget leaves beside them.
    pub fn held(&self) -> u64 {
        self.held
    }

    /// Hands over a chunk's rays (if kept), releasing their bytes.
    pub fn take(&mut self, chunk: usize) -> Option<Vec<PendingRay>> {
        let taken = self.chunks.get_mut(chunk).and_then(Option::take);
        if let Some(r) = &taken {
            self.held -= room(r);
        }
        taken
    }

    /// Keeps a chunk's rays if they fit in `budget` beside what is held; the
    /// caller must have taken the chunk's previous rays first. Rays not kept
    /// are handed back.
    #[must_use]
    pub fn offer(&mut self, chunk: usize, mut rays: Vec<PendingRay>, budget: u64) -> Option<Vec<PendingRay>> {
        // A vector filled well is kept as it is, to be filled again without
        // growing; one filled little gives its room back first.
        if rays.capacity() > 2 * rays.len() {
            rays.shrink_to_fit();
        }
        let b = room(&rays);
        if self.chunks.len() <= chunk {
            self.chunks.resize_with(chunk + 1, || None);
        }
        if self.held + b <= budget {
            self.held += b;
            self.release_spares(budget);
            self.chunks[chunk] = Some(rays);
            None
        } else {
            Some(rays)
        }
    }

    /// Keeps an emptied vector for [`KeptRays::take_spares`] if its capacity fits
    /// in `budget` beside everything held.
    pub fn recycle(&mut self, mut rays: Vec<PendingRay>, budget: u64) {
        rays.clear();
        let b = room(&rays);
        if b > 0 && self.held + self.spare_bytes + b <= budget {
            self.spare_bytes += b;
            self.spares.made.push(rays);
        }
    }

    /// Hands over every spare, for a walk to fill.
    pub fn take_spares(&mut self) -> Vec<Vec<PendingRay>> {
        self.spare_bytes = 0;
        let Spares { made, rooms } = std::mem::take(&mut self.spares);
        rooms.into_iter().map(Vec::with_capacity).chain(made).collect()
    }

    /// Whether the spares' capacities read from a checkpoint add up to their
    /// bytes, and those fit in `budget` beside the kept rays.
    pub fn spares_agree(&self, budget: u64) -> bool {
        let mut rooms = self.spares.made.iter().map(Vec::capacity).chain(self.spares.rooms.iter().copied());
        // No vector of a chunk's rays grows past 2^25 (4096 points' trees at depth 13).
        let room =
            rooms.try_fold(0u64, |sum, r| sum.checked_add((r as u64).checked_mul(RAY_BYTES)?).filter(|_| r <= 1 << 25));
        room == Some(self.spare_bytes)
            && self.held.checked_add(self.spare_bytes).is_some_and(|b| b <= budget.max(self.held))
    }

    /// Drops spares, the last recycled first, until they fit in `budget` beside the kept rays.
    fn release_spares(&mut self, budget: u64) {
        while self.held + self.spare_bytes > budget {
            // Those not made yet were recycled first: only their room counts.
            let bytes = match self.spares.made.pop() {
                Some(rays) => room(&rays),
                None => match self.spares.rooms.pop() {
                    Some(r) => r as u64 * RAY_BYTES,
                    None => break,
                },
            };
            self.spare_bytes -= bytes;
        }
    }

    /// Drops spares, then chunks from the last one back, until what is held fits `budget`.
    pub fn shrink_to(&mut self, budget: u64) {
        self.release_spares(budget);
        for chunk in (0..self.chunks.len()).rev() {
            if self.held <= budget {
                break;
            }
            self.take(chunk);
        }
    }
}

/// The bytes a vector holds whatever its length: what a spare costs.
fn room(rays: &Vec<PendingRay>) -> u64 {
    rays.capacity() as u64 * RAY_BYTES
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rays(n: usize) -> Vec<PendingRay> {
        vec![PendingRay { origin: glam::Vec3::ZERO, direction: glam::Vec3::Z, weight: 1.0, sample: 0, node: 2 }; n]
    }

    #[test]
    fn spares_fit_beside_the_kept_rays_and_give_way_to_them() {
        let budget = 30 * RAY_BYTES;
        let mut pending = KeptRays::default();
        assert!(pending.offer(0, rays(10), budget).is_none());
        assert_eq!(pending.held(), 10 * RAY_BYTES);
        // Twenty-five rays' room does not fit beside the ten kept; fifteen do.
        pending.recycle(Vec::with_capacity(25), budget);
        assert_eq!(pending.spare_bytes, 0);
        pending.recycle(rays(15), budget);
        assert_eq!(pending.spare_bytes, 15 * RAY_BYTES);
        // Kept rays that need the room push the spare out.
        assert!(pending.offer(1, rays(12), budget).is_none());
        assert_eq!((pending.held(), pending.spare_bytes), (22 * RAY_BYTES, 0));
        // Rays that do not fit are not kept, and are handed back.
        assert_eq!(pending.offer(2, rays(9), budget).map(|r| r.len()), Some(9));
        assert_eq!(pending.held(), 22 * RAY_BYTES);
        assert!(pending.chunks[2].is_none());
        assert_eq!(pending.spare_bytes, 0);
        let taken = pending.take(0).unwrap();
        pending.recycle(taken, budget);
        let spares = pending.take_spares();
        assert!(spares.len() == 1 && spares[0].is_empty() && spares[0].capacity() >= 10);
        assert_eq!(pending.spare_bytes, 0);
        assert!(pending.held() + pending.spare_bytes <= budget);
    }

    #[test]
    fn a_kept_vector_counts_its_room_and_gives_back_most_of_it_when_filled_little() {
        let budget = 1000 * RAY_BYTES;
        let mut pending = KeptRays::default();
        let mut well = Vec::with_capacity(100);
        well.extend(rays(60));
        assert!(pending.offer(0, well, budget).is_none());
        assert_eq!(pending.held(), 100 * RAY_BYTES);
        let mut little = Vec::with_capacity(100);
        little.extend(rays(10));
        assert!(pending.offer(1, little, budget).is_none());
        assert!(pending.held() <= 120 * RAY_BYTES);
        assert!(pending.take(1).unwrap().capacity() < 100);
        assert_eq!(pending.take(0).unwrap().capacity(), 100);
        assert_eq!(pending.held(), 0);
    }
}
