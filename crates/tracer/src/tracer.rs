use crate::counts::RayCounts;
use crate::levels::{LevelWalk, MAX_DEPTH};
use crate::shadow_cache::ShadowCache;
use crescendo_accel::{Aggregate, Ray};
use crescendo_scene::{Color, Scene};

/// How deep and how far the shading tree grows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceOptions {
    /// Deepest level traced, from 1 (the eye ray) to [`MAX_DEPTH`]. SPD's rule is 5.
    pub max_depth: u32,
    /// Rays whose accumulated weight falls below this are not spawned.
    /// 0 (the default, as SPD requires) spawns every ray.
    pub min_weight: f32,
    /// Also spawn rays of weight exactly 0 (a reflection off a transmitter with
    /// `Ks = 0`). They cannot change the image, but SPD's rules count them.
    pub weightless_rays: bool,
}

impl Default for TraceOptions {
    fn default() -> Self {
        TraceOptions { max_depth: 5, min_weight: 0.0, weightless_rays: false }
    }
}

impl TraceOptions {
    /// Whether a child of accumulated weight `w` is spawned.
    #[inline]
    pub fn spawns(&self, w: f32) -> bool {
        w >= self.min_weight && (w > 0.0 || self.weightless_rays)
    }
}

/// Traces shading trees through one scene and its aggregate.
pub struct Tracer<'a> {
    pub scene: &'a Scene,
    pub aggregate: &'a Aggregate,
    pub options: TraceOptions,
}

impl<'a> Tracer<'a> {
    pub fn new(scene: &'a Scene, aggregate: &'a Aggregate, options: TraceOptions) -> Self {
        Tracer { scene, aggregate, options }
    }

    /// The colour of an eye ray's whole shading tree, up to `max_depth`: the
    /// sum of its levels, in level order, exactly as depth refinement adds them.
    /// `shadows` carries over from the samples traced before it in the same run.
    pub fn trace_eye(&self, ray: &Ray, counts: &mut RayCounts, shadows: &mut ShadowCache) -> Color {
        let depth = self.options.max_depth.clamp(1, MAX_DEPTH);
        let mut levels = [Color::ZERO; MAX_DEPTH as usize];
        let mut walk = LevelWalk::new((1, depth), 0, &mut levels[..depth as usize], counts, shadows);
        self.walk_from_eye(ray, &mut walk);
        levels[..depth as usize].iter().fold(Color::ZERO, |sum, level| sum + *level)
    }
}
