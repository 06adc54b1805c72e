use crescendo_accel::Aggregate;
use crescendo_scene::Scene;

/// How deep and how far the shading tree grows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceOptions {
    /// Deepest level traced, from 1 (the eye ray) to [`crate::MAX_DEPTH`]. SPD's rule is 5.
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
    /// The scene traced.
    pub scene: &'a Scene,
    /// The scene's primitives under their BVH.
    pub aggregate: &'a Aggregate,
    /// How deep the trees grow.
    pub options: TraceOptions,
}

impl<'a> Tracer<'a> {
    /// A tracer of `scene` through `aggregate`, its trees grown as `options` say.
    pub fn new(scene: &'a Scene, aggregate: &'a Aggregate, options: TraceOptions) -> Self {
        Tracer { scene, aggregate, options }
    }
}
