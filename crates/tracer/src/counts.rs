use std::ops::AddAssign;

/// What a ray was cast for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RayKind {
    /// From the eye through a pixel.
    Eye,
    /// Off a reflecting surface.
    Reflected,
    /// Through a transmitting surface.
    Transmitted,
    /// Towards a light, to tell whether it lights the hit.
    Shadow,
    /// Cast again only to find where an already-shaded ancestor goes (depth refinement).
    Retraced,
}

/// Rays cast, by kind. Integer counts, so sums over threads are exact and
/// the same for any thread count.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RayCounts {
    /// Eye rays cast.
    pub eye: u64,
    /// Eye rays that hit an object.
    pub eye_hit: u64,
    /// Eye rays that only found the surface they meet first, to place an edge
    /// (the session's edge-aware reconstruction): no shading, no other ray. Among
    /// `eye`, not among `eye_hit`.
    pub probes: u64,
    /// Reflected rays cast.
    pub reflected: u64,
    /// Transmitted rays cast.
    pub transmitted: u64,
    /// Shadow rays cast.
    pub shadow: u64,
    /// Rays cast again to reach a kept level ([`RayKind::Retraced`]).
    pub retraced: u64,
}

impl RayCounts {
    #[inline]
    /// Counts one ray of `kind`.
    pub fn add(&mut self, kind: RayKind) {
        match kind {
            RayKind::Eye => self.eye += 1,
            RayKind::Reflected => self.reflected += 1,
            RayKind::Transmitted => self.transmitted += 1,
            RayKind::Shadow => self.shadow += 1,
            RayKind::Retraced => self.retraced += 1,
        }
    }

    /// Every ray cast, of every kind.
    pub fn total(&self) -> u64 {
        self.eye + self.reflected + self.transmitted + self.shadow + self.retraced
    }
}

impl AddAssign for RayCounts {
    fn add_assign(&mut self, o: Self) {
        self.eye += o.eye;
        self.eye_hit += o.eye_hit;
        self.probes += o.probes;
        self.reflected += o.reflected;
        self.transmitted += o.transmitted;
        self.shadow += o.shadow;
        self.retraced += o.retraced;
    }
}

impl std::iter::Sum for RayCounts {
    fn sum<I: Iterator<Item = Self>>(iter: I) -> Self {
        iter.fold(RayCounts::default(), |mut a, b| {
            a += b;
            a
        })
    }
}
