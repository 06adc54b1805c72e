//! The last blocker of each light's shadow rays, tried before the BVH.
//!
//! Neighbouring points' shadow rays towards one light are mostly blocked by the
//! same object, so testing that one object first settles many shadow rays
//! without a traversal (the shadow cache of Haines and Greenberg's light buffer
//! paper; POV-Ray keeps one too). Whether a ray is blocked does not depend on
//! which blocker says so, and a cache serves one run of samples traced in order
//! (an image row, a piece of a session's points), so images and ray counts are
//! the same with it, without it, and for any thread count.
use crescendo_accel::{Aggregate, Ray};

/// Levels with a slot of their own; deeper ones share the last. The points of
/// one level of neighbouring samples lie close together, those of different
/// levels do not.
const LEVELS: usize = 8;
/// Slots in all: (light, level) pairs beyond it share slots, which only costs hits.
const SLOTS: usize = 256;
const EMPTY: u32 = u32::MAX;

/// The last primitive found blocking a shadow ray, per light and tree level.
pub struct ShadowCache {
    blockers: [u32; SLOTS],
}

impl Default for ShadowCache {
    fn default() -> Self {
        ShadowCache { blockers: [EMPTY; SLOTS] }
    }
}

impl ShadowCache {
    /// Whether the blocker cached for `light` and `level` blocks `ray`: `false`
    /// leaves the ray to the BVH.
    #[inline]
    pub(crate) fn settles(&self, aggregate: &Aggregate, light: usize, level: u32, ray: &Ray) -> bool {
        let slot = self.blockers[Self::slot(light, level)];
        slot != EMPTY && aggregate.blocks(slot, ray)
    }

    /// Keeps `found`, what the BVH found blocking a shadow ray toward `light` from
    /// level `level`, for the next rays.
    #[inline]
    pub(crate) fn found(&mut self, light: usize, level: u32, found: Option<u32>) {
        if let Some(prim) = found {
            self.blockers[Self::slot(light, level)] = prim;
        }
    }

    fn slot(light: usize, level: u32) -> usize {
        (light * LEVELS + (level.max(1) as usize - 1).min(LEVELS - 1)) % SLOTS
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crescendo_scene::{Material, Object, Scene, Shape};
    use glam::{Vec3, Vec3A};

    #[test]
    fn a_cached_blocker_that_misses_falls_back_to_the_bvh() {
        // Two spheres between the points and the light, side by side: a row of
        // shadow rays is blocked by one, then by the other, then by neither.
        let sphere = |x: f32| Object {
            shape: Shape::Sphere { center: Vec3::new(x, 0.0, 5.0), radius: 1.0, inside: false },
            material: 0,
        };
        let scene = Scene {
            materials: vec![Material::default()],
            objects: vec![sphere(-2.0), sphere(2.0)],
            ..Scene::default()
        };
        let aggregate = Aggregate::build(&scene);
        let mut cache = ShadowCache::default();
        let mut blocked = 0;
        for i in 0..=80 {
            let x = -4.0 + 0.1 * i as f32;
            let ray = Ray::new(Vec3A::new(x, 0.0, 0.0), Vec3A::Z, 0.0, 10.0);
            let expected = aggregate.occluded(&ray);
            let settled = cache.settles(&aggregate, 0, 1, &ray);
            let found = if settled { None } else { aggregate.occluder(&ray) };
            cache.found(0, 1, found);
            assert_eq!(settled || found.is_some(), expected, "ray from x = {x}");
            blocked += expected as u32;
        }
        // Both spheres block some of the row, so the cache changed blockers and
        // was asked about a ray its blocker misses.
        assert!(blocked > 20 && blocked < 60, "{blocked} of 81 rays blocked");
        // A light short of the spheres: nothing blocks, whatever is cached.
        let short = Ray::new(Vec3A::new(-2.0, 0.0, 0.0), Vec3A::Z, 0.0, 3.0);
        assert!(!cache.settles(&aggregate, 0, 1, &short));
    }
}
