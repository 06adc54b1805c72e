//! What crescendo's tests share: seeded random numbers, so that randomized
//! tests are reproducible, and the repository's scenes.
#![warn(missing_docs)]
use crescendo_scene::Scene;
use glam::Vec3;
use std::path::PathBuf;

/// A 64-bit linear congruential generator (Knuth's MMIX constants), read from
/// its high bits.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator whose sequence `seed` fixes.
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    /// The next 32 bits.
    fn bits(&mut self) -> u32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 32) as u32
    }

    /// Uniform in `[0, 1)`, on a grid of 2^-24.
    pub fn uniform(&mut self) -> f32 {
        (self.bits() >> 8) as f32 / (1u32 << 24) as f32
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.uniform()
    }

    /// Each coordinate uniform in `[lo, hi)`.
    pub fn vec3(&mut self, lo: f32, hi: f32) -> Vec3 {
        Vec3::new(self.range(lo, hi), self.range(lo, hi), self.range(lo, hi))
    }

    /// Uniform in `0..n`; `n` must not be 0.
    pub fn below(&mut self, n: usize) -> usize {
        ((self.bits() as u64 * n as u64) >> 32) as usize
    }
}

/// [`Rng::uniform`] as a closure.
pub fn numbers(seed: u64) -> impl FnMut() -> f32 {
    let mut rng = Rng::new(seed);
    move || rng.uniform()
}

/// A unit vector, uniform over directions, from uniform numbers in `[0, 1)`
/// (rejection from the cube, short vectors left out).
pub fn unit_vector(next: &mut impl FnMut() -> f32) -> Vec3 {
    loop {
        let v = Vec3::new(next(), next(), next()) * 2.0 - 1.0;
        if v.length_squared() > 0.01 && v.length_squared() < 1.0 {
            return v.normalize();
        }
    }
}

/// A file of the repository's `scenes/` folder.
pub fn scene_path(relative: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenes").join(relative)
}

/// A scene of the repository's `scenes/` folder, loaded; panics (it is a test's
/// own file) if it does not load.
pub fn scene(relative: &str) -> Scene {
    let path = scene_path(relative);
    crescendo_scene::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The root mean square difference of two images' pixels, over their channels.
pub fn rmse(a: &[crescendo_scene::Color], b: &[crescendo_scene::Color]) -> f64 {
    assert_eq!(a.len(), b.len(), "images of one size");
    let sum: f64 = a.iter().zip(b).map(|(p, q)| (*p - *q).length_squared() as f64).sum();
    (sum / (3 * a.len()) as f64).sqrt()
}
