use crate::counts::{RayCounts, RayKind};
use crate::shade::Node;
use crescendo_accel::{Aggregate, Ray};
use crescendo_scene::{Color, Scene};

/// How deep and how far the shading tree grows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceOptions {
    /// Deepest level traced; the eye ray is level 1. SPD's rule is 5.
    pub max_depth: u32,
    /// Rays whose accumulated weight falls below this are not spawned.
    /// 0 (the default, as SPD requires) spawns every ray.
    pub min_weight: f32,
}

impl Default for TraceOptions {
    fn default() -> Self {
        TraceOptions { max_depth: 5, min_weight: 0.0 }
    }
}

/// Traces shading trees through one scene and its aggregate.
pub struct Tracer<'a> {
    pub scene: &'a Scene,
    pub aggregate: &'a Aggregate,
    pub options: TraceOptions,
    /// Ray-start offset per unit of coordinate magnitude, from the scene's size.
    pub(crate) epsilon: f32,
}

impl<'a> Tracer<'a> {
    pub fn new(scene: &'a Scene, aggregate: &'a Aggregate, options: TraceOptions) -> Self {
        let info = aggregate.info();
        let diagonal = (info.bounds_max - info.bounds_min).length();
        let epsilon = 2e-6 * (1.0 + diagonal.min(1e6));
        Tracer { scene, aggregate, options, epsilon }
    }

    /// The colour of an eye ray's whole shading tree, up to `max_depth`.
    pub fn trace_eye(&self, ray: &Ray, counts: &mut RayCounts) -> Color {
        counts.add(RayKind::Eye);
        self.radiance(ray, 1, 1.0, counts, true)
    }

    fn radiance(&self, ray: &Ray, depth: u32, path_weight: f32, counts: &mut RayCounts, eye: bool) -> Color {
        let Some(hit) = self.aggregate.intersect(ray) else {
            return self.scene.background;
        };
        if eye {
            counts.eye_hit += 1;
        }
        let node = Node::new(ray, &self.aggregate.surface(ray, hit));
        let mut color = self.local(&node, counts);
        if depth >= self.options.max_depth {
            return color;
        }
        let m = &self.scene.materials[node.material as usize];
        for child in self.children(&node, m).into_iter().flatten() {
            let w = path_weight * child.weight;
            if w < self.options.min_weight {
                continue;
            }
            counts.add(child.kind);
            color += child.weight * self.radiance(&child.ray, depth + 1, w, counts, false);
        }
        color
    }
}
