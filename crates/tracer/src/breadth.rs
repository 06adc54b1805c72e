//! Whole shading trees of a run of samples, level by level: the coherent path
//! of the conventional render.
//!
//! A level's rays of every sample in the run are traced together, and so are the
//! shadow rays of its hits, through the aggregate's packets
//! ([`crescendo_accel::Aggregate::intersect_all`]). Eye rays of neighbouring
//! pixels, their shadow rays toward one light and their mirror rays run side by
//! side through the same nodes, which one ray at a time would fetch and decide on
//! again and again.
//!
//! The colours are [`Tracer::trace_eye`]'s, bit for bit: each ray finds what it
//! finds alone, a node is shaded by the same arithmetic, and each level's
//! contributions are added in node order (the order the depth-first walk meets
//! them in), then the levels in level order.
use crate::counts::{RayCounts, RayKind};
use crate::levels::MAX_DEPTH;
use crate::shade::ShadingPoint;
use crate::shadow_cache::ShadowCache;
use crate::tracer::Tracer;
use crescendo_accel::Ray;
use crescendo_scene::Color;

/// A ray of the level under way: its sample, its node in the sample's tree
/// (numbered as [`crate::LevelWalk`] numbers them) and its weight.
#[derive(Clone, Copy)]
struct TreeRay {
    kind: RayKind,
    sample: u32,
    node: u32,
    weight: f32,
}

/// What a level's hit leaves to the shading pass: the ray's index in the level,
/// and the hit as shading sees it.
struct Shaded {
    index: usize,
    point: ShadingPoint,
}

/// The buffers a run's levels reuse.
#[derive(Default)]
struct Level {
    rays: Vec<Ray>,
    trees: Vec<TreeRay>,
    hits: Vec<Option<crescendo_accel::Hit>>,
    shaded: Vec<Shaded>,
    shadow_rays: Vec<Ray>,
    /// Per shadow ray, its light, then whether it is blocked.
    shadow_lights: Vec<u32>,
    blocked: Vec<bool>,
    /// The shadow rays the cache did not settle, and their indices.
    open_rays: Vec<Ray>,
    open_index: Vec<u32>,
    blockers: Vec<Option<u32>>,
}

impl Tracer<'_> {
    /// [`Tracer::trace_eye`] for each ray of `eyes`: `colors[i]` gets ray `i`'s
    /// colour, the same one, and `counts` the same rays. Neighbouring pixels' eye
    /// rays, in order, run faster so than one at a time.
    pub fn trace_eyes(&self, eyes: &[Ray], colors: &mut [Color], counts: &mut RayCounts, shadows: &mut ShadowCache) {
        assert_eq!(eyes.len(), colors.len(), "one colour per eye ray");
        let depth = self.options.max_depth.clamp(1, MAX_DEPTH) as usize;
        let mut levels = vec![Color::ZERO; eyes.len() * depth];
        let mut level = Level::default();
        level.rays.extend_from_slice(eyes);
        level.trees.extend((0..eyes.len()).map(|sample| TreeRay {
            kind: RayKind::Eye,
            sample: sample as u32,
            node: 1,
            weight: 1.0,
        }));
        for depth_now in 1..=depth {
            if level.rays.is_empty() {
                break;
            }
            self.trace_level(&mut level, depth_now as u32, depth_now < depth, counts, shadows, |sample, c| {
                levels[sample as usize * depth + depth_now - 1] += c;
            });
        }
        for (color, sample) in colors.iter_mut().zip(levels.chunks_exact(depth)) {
            *color = sample.iter().fold(Color::ZERO, |sum, level| sum + *level);
        }
    }

    /// Traces and shades one level's rays (`level.rays`, `level.trees`), adding
    /// each node's contribution to its sample with `add`, in the order of the
    /// rays; leaves the next level's rays in their place when `spawn` is set.
    fn trace_level(
        &self,
        level: &mut Level,
        depth: u32,
        spawn: bool,
        counts: &mut RayCounts,
        shadows: &mut ShadowCache,
        mut add: impl FnMut(u32, Color),
    ) {
        let n = level.rays.len();
        level.hits.clear();
        level.hits.resize(n, None);
        self.aggregate.intersect_all(&level.rays, &mut level.hits);

        // The hits as shading points, and their shadow rays, light by light.
        level.shaded.clear();
        level.shadow_rays.clear();
        level.shadow_lights.clear();
        for (index, (ray, hit)) in level.rays.iter().zip(&level.hits).enumerate() {
            let Some(hit) = *hit else { continue };
            let point = ShadingPoint::new(ray, &self.aggregate.surface(ray, hit));
            for (light, l) in self.scene.lights.iter().enumerate() {
                if let Some((shadow, ..)) = point.shadow_ray(l.position) {
                    level.shadow_rays.push(shadow);
                    level.shadow_lights.push(light as u32);
                }
            }
            level.shaded.push(Shaded { index, point });
        }
        self.trace_shadows(level, depth, shadows);

        // Each ray's contribution, in ray order, and the next level's rays.
        let mut next_rays = Vec::new();
        let mut next_trees = Vec::new();
        let mut shaded = level.shaded.iter().peekable();
        let mut shadow = 0;
        for (index, tree) in level.trees.iter().enumerate() {
            counts.add(tree.kind);
            let Some(s) = shaded.next_if(|s| s.index == index) else {
                add(tree.sample, tree.weight * self.scene.background);
                continue;
            };
            if tree.kind == RayKind::Eye {
                counts.eye_hit += 1;
            }
            let local = self.local_with(&s.point, counts, |_, _| {
                shadow += 1;
                level.blocked[shadow - 1]
            });
            add(tree.sample, tree.weight * local);
            if !spawn {
                continue;
            }
            let m = &self.scene.materials[s.point.material as usize];
            for (slot, child) in self.children(&s.point, m).into_iter().enumerate() {
                let Some(child) = child else { continue };
                let weight = tree.weight * child.weight;
                if self.options.spawns(weight) {
                    next_rays.push(child.ray);
                    let node = tree.node.wrapping_mul(2) + slot as u32;
                    next_trees.push(TreeRay { kind: child.kind, sample: tree.sample, node, weight });
                }
            }
        }
        level.rays = next_rays;
        level.trees = next_trees;
    }

    /// Whether each of `level.shadow_rays` is blocked, into `level.blocked`: the
    /// cache settles what it can, the rest are traced together.
    fn trace_shadows(&self, level: &mut Level, depth: u32, shadows: &mut ShadowCache) {
        level.blocked.clear();
        level.open_rays.clear();
        level.open_index.clear();
        for (k, (ray, &light)) in level.shadow_rays.iter().zip(&level.shadow_lights).enumerate() {
            let settled = shadows.settles(self.aggregate, light as usize, depth, ray);
            level.blocked.push(settled);
            if !settled {
                level.open_rays.push(*ray);
                level.open_index.push(k as u32);
            }
        }
        level.blockers.clear();
        level.blockers.resize(level.open_rays.len(), None);
        self.aggregate.occluder_all(&level.open_rays, &mut level.blockers);
        for (&k, &found) in level.open_index.iter().zip(&level.blockers) {
            level.blocked[k as usize] = found.is_some();
            shadows.found(level.shadow_lights[k as usize] as usize, depth, found);
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::{CameraRays, RayCounts, ShadowCache, TraceOptions, Tracer};
    use crescendo_accel::Aggregate;
    use crescendo_scene::{Camera, Color, Material, Object, PointLight, Scene, Shape};
    use glam::Vec3;

    /// Mirrors, glass and matte spheres over a floor, under three lights: trees of
    /// every shape, with misses at every level.
    fn scene() -> Scene {
        let mut random = crescendo_testkit::numbers(31);
        let materials = vec![
            Material { color: Vec3::new(0.8, 0.6, 0.4), kd: 0.8, ..Material::default() },
            Material { color: Vec3::splat(0.5), kd: 0.3, ks: 0.7, shine: 30.0, ..Material::default() },
            Material { color: Vec3::ONE, kd: 0.1, ks: 0.3, transmittance: 0.6, ior: 1.5, ..Material::default() },
        ];
        let mut objects = vec![Object {
            shape: Shape::Polygon {
                vertices: vec![
                    Vec3::new(-20.0, -2.0, 20.0),
                    Vec3::new(20.0, -2.0, 20.0),
                    Vec3::new(20.0, -2.0, -20.0),
                    Vec3::new(-20.0, -2.0, -20.0),
                ],
            },
            material: 0,
        }];
        for k in 0..40 {
            let center = Vec3::new(random() * 12.0 - 6.0, random() * 5.0 - 1.5, random() * 12.0 - 6.0);
            let shape = Shape::Sphere { center, radius: 0.3 + random() * 0.9, inside: false };
            objects.push(Object { shape, material: k % 3 });
        }
        let lights = [Vec3::new(10.0, 15.0, 5.0), Vec3::new(-8.0, 9.0, 12.0), Vec3::new(0.0, 20.0, -10.0)]
            .map(|position| PointLight { position, color: Color::splat(0.5) })
            .to_vec();
        let camera = Camera { from: Vec3::new(0.0, 3.0, 16.0), width: 96, height: 72, ..Camera::default() };
        Scene { materials, objects, lights, camera, background: Color::new(0.1, 0.2, 0.3), ..Scene::default() }
    }

    #[test]
    fn level_by_level_gives_the_depth_first_colours_and_counts() {
        let scene = scene();
        let aggregate = Aggregate::build(&scene);
        for max_depth in [1, 2, 5, 9] {
            let tracer = Tracer::new(&scene, &aggregate, TraceOptions { max_depth, ..TraceOptions::default() });
            let camera = CameraRays::new(&scene.camera, scene.camera.width, scene.camera.height);
            let (mut one, mut together) = (RayCounts::default(), RayCounts::default());
            let mut shadows = ShadowCache::default();
            for y in 0..scene.camera.height {
                let eyes: Vec<_> =
                    (0..scene.camera.width).map(|x| camera.ray(x as f32 + 0.5, y as f32 + 0.5)).collect();
                let mut colors = vec![Color::ZERO; eyes.len()];
                tracer.trace_eyes(&eyes, &mut colors, &mut together, &mut ShadowCache::default());
                for (eye, color) in eyes.iter().zip(&colors) {
                    let alone = tracer.trace_eye(eye, &mut one, &mut shadows);
                    assert_eq!(alone.to_array().map(f32::to_bits), color.to_array().map(f32::to_bits), "row {y}");
                }
            }
            assert_eq!(one, together, "depth {max_depth}");
            if max_depth >= 5 {
                assert!(one.reflected > 1000 && one.transmitted > 300 && one.shadow > 10_000, "{one:?}");
            }
        }
    }
}
