//! The shading trees of a run of samples, level by level: the conventional
//! render and depth refinement (the paper's section 2) alike.
//!
//! A level's rays, of every sample of the run, are traced together, and so are
//! the shadow rays of its hits, through the aggregate's coherent path
//! ([`crescendo_accel::Aggregate::intersect_all`]): eye rays of neighbouring
//! pixels, their shadow rays toward one light and their mirror rays run side by
//! side through the same nodes. Each ray finds what it finds alone, and a
//! level's contributions are added to their sample in node order, then the
//! levels in level order, so a sample's colour does not depend on the run it is
//! traced in.
//!
//! To shade levels `from..=to` of a sample whose levels `1..from` are already in
//! its colour, the ancestors are traced again only to find where they go: they
//! are counted as [`RayKind::Retraced`], not shaded, and cast no shadow rays.
//! Or, when the rays left pending at level `from` were kept, the walk resumes
//! from them and nothing is re-traced.
//!
//! Tree nodes are numbered as in a binary heap: the eye ray is 1, and node `i`'s
//! reflected and transmitted rays are `2i` and `2i + 1`. A walk records in a
//! 32-bit map which of the first five levels' nodes still have open branches
//! below them, so the next walk re-traces only the ancestors of open branches.
use crate::counts::{RayCounts, RayKind};
use crate::shade::ShadingPoint;
use crate::shadow_cache::ShadowCache;
use crate::tracer::Tracer;
use crescendo_accel::{CornerHit, Hit, Ray};
use crescendo_scene::Color;
use glam::Vec3;

/// A ray spawned at the deepest level shaded, not yet traced: what depth
/// refinement keeps between steps instead of re-tracing. 36 bytes.
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct PendingRay {
    /// Where the ray starts.
    pub origin: Vec3,
    /// Its direction (unit length).
    pub direction: Vec3,
    /// Product of the reflection/transmission weights from the eye down to this ray.
    pub weight: f32,
    /// The sample (pixel or point) whose tree it belongs to.
    pub sample: u32,
    /// The ray's node number in its tree (odd: transmitted).
    pub node: u32,
}

/// The deepest level a tree is traced to: node numbers must fit in 32 bits.
pub const MAX_DEPTH: u32 = 32;

/// Levels whose nodes have a bit in [`SampleWalk::open_paths`]: nodes 1 to 31.
pub const TRACKED_LEVELS: u32 = 5;

impl PendingRay {
    /// Reflected or transmitted, as its node number says.
    pub fn kind(&self) -> RayKind {
        if self.node & 1 == 1 { RayKind::Transmitted } else { RayKind::Reflected }
    }
    fn ray(&self) -> Ray {
        // Rebuilt exactly as `spawn` built it, so resuming equals re-tracing bit for bit.
        Ray::new(self.origin.into(), self.direction.into(), 0.0, f32::INFINITY)
    }
}

/// What a sample's eye ray met first.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum EyeHit {
    /// Not known: the walk did not start at the eye.
    #[default]
    Unknown,
    /// Nothing: the background.
    Background,
    /// An object: where the eye ray met it.
    Object(CornerHit),
}

impl EyeHit {
    /// The object met, if the ray met one.
    pub fn object(self) -> Option<CornerHit> {
        match self {
            EyeHit::Object(hit) => Some(hit),
            EyeHit::Unknown | EyeHit::Background => None,
        }
    }
}

/// Where a walk of levels `from..=to` starts and what it keeps: what every
/// sample of a run shares.
pub struct LevelWalk<'w> {
    /// The first level shaded (1: the eye ray).
    pub from: u32,
    /// The last level shaded.
    pub to: u32,
    /// The rays the walk casts, added in.
    pub counts: &'w mut RayCounts,
    /// Shared by the runs a thread traces in order (see [`ShadowCache`]).
    pub shadows: &'w mut ShadowCache,
    /// Where rays spawned below `to` go when they are to be kept, in sample
    /// order and, within a sample, in node order.
    pub pending: Option<&'w mut Vec<PendingRay>>,
}

/// One sample's walk: what the previous walk found, and what this one finds.
#[derive(Clone, Copy, Debug)]
pub struct SampleWalk {
    /// The sample, as [`PendingRay::sample`] records it.
    pub sample: u32,
    /// Open branches found by the previous walk (bit `i`: node `i`); a
    /// re-traced node's child whose bit is clear had ended, and is not traced.
    /// All ones when nothing is known.
    pub known_open: u32,
    /// Nodes with a ray spawned below level `to` somewhere under them; bit 1
    /// (the eye ray) says whether the sample's tree goes on at all.
    pub open_paths: u32,
    /// Sum of the weights of the rays spawned below level `to`: how much light
    /// the next level may add, as a fraction of what those rays will find.
    pub open_weight: f32,
    /// What the eye ray met first, for the inclusion test: a cell's corners are
    /// sample points already traced.
    pub eye_hit: EyeHit,
}

impl SampleWalk {
    /// A walk of `sample` that knows nothing of earlier walks.
    pub fn new(sample: u32) -> SampleWalk {
        SampleWalk { sample, known_open: u32::MAX, open_paths: 0, open_weight: 0.0, eye_hit: EyeHit::Unknown }
    }

    /// Whether the walk spawned a ray below level `to`: the sample's tree goes on, and a deeper step must walk it.
    pub fn is_open(&self) -> bool {
        self.open_paths & 2 != 0
    }

    /// Marks node `i` and its ancestors as leading to an open branch.
    fn mark_open(&mut self, mut node: u32) {
        while node >= 32 {
            node >>= 1;
        }
        while node >= 1 {
            self.open_paths |= 1 << node;
            node >>= 1;
        }
    }
}

/// A sample's eye ray, and what it meets first when the caller found that
/// (among a cell's candidate objects:
/// [`crescendo_accel::Aggregate::intersect_candidates`]).
#[derive(Clone, Copy, Debug)]
pub enum Eye {
    /// The walk finds what the ray meets.
    Trace(Ray),
    /// The ray meets this (`None`: nothing).
    Met(Ray, Option<Hit>),
}

impl Eye {
    fn ray(&self) -> Ray {
        match self {
            Eye::Trace(ray) | Eye::Met(ray, _) => *ray,
        }
    }
}

/// Shadow rays toward one light traced together between two looks at the
/// cache: a packet's worth, so that the cache keeps up with the blockers found.
const SHADOW_BATCH: usize = 64;

/// A ray of the level under way: the sample it belongs to (its index in the
/// run), its node in the sample's tree and its weight.
#[derive(Clone, Copy)]
struct TreeRay {
    kind: RayKind,
    run: u32,
    node: u32,
    weight: f32,
}

/// The buffers of a run's levels, reused from level to level, and from run to
/// run on a thread ([`Level::spare`]).
#[derive(Default)]
struct Level {
    rays: Vec<Ray>,
    trees: Vec<TreeRay>,
    /// The next level's rays, filled as this one is shaded.
    next_rays: Vec<Ray>,
    next_trees: Vec<TreeRay>,
    hits: Vec<Option<Hit>>,
    /// The level's hits as shading sees them, in ray order.
    points: Vec<ShadingPoint>,
    shadow_rays: Vec<Ray>,
    shadow_lights: Vec<u32>,
    /// The shadow rays' indices, light by light, each light's in point order.
    by_light: Vec<u32>,
    blocked: Vec<bool>,
    /// The shadow rays the cache did not settle, their indices and what blocks them.
    open_rays: Vec<Ray>,
    open_index: Vec<u32>,
    blockers: Vec<Option<u32>>,
}

thread_local! {
    /// The buffers a thread's last run used. A run (a row of pixels, a piece of
    /// a session's points) fills some megabytes; allocated afresh for each, they
    /// went back to the system and came again as new pages, and the page faults
    /// took a tenth of a render's time on one thread.
    static SPARE: std::cell::Cell<Level> = std::cell::Cell::new(Level::default());
}

impl Level {
    /// The thread's spare buffers, empty (fresh ones if a walk on this thread
    /// holds them).
    fn spare() -> Level {
        SPARE.take()
    }

    /// Empties the buffers, keeping their room, and leaves them for the thread's
    /// next run.
    fn give_back(mut self) {
        let Level {
            rays,
            trees,
            next_rays,
            next_trees,
            hits,
            points,
            shadow_rays,
            shadow_lights,
            by_light,
            blocked,
            open_rays,
            open_index,
            blockers,
        } = &mut self;
        rays.clear();
        trees.clear();
        next_rays.clear();
        next_trees.clear();
        hits.clear();
        points.clear();
        shadow_rays.clear();
        shadow_lights.clear();
        by_light.clear();
        blocked.clear();
        open_rays.clear();
        open_index.clear();
        blockers.clear();
        SPARE.set(self);
    }
}

impl Tracer<'_> {
    /// The colour of an eye ray's whole shading tree, up to `max_depth`: the
    /// sum of its levels, in level order, exactly as depth refinement adds them.
    pub fn trace_eye(&self, ray: &Ray, counts: &mut RayCounts, shadows: &mut ShadowCache) -> Color {
        let mut color = [Color::ZERO];
        self.trace_eyes(std::slice::from_ref(ray), &mut color, counts, shadows);
        color[0]
    }

    /// [`Tracer::trace_eye`] for each ray of `eyes`, as one run: `colors[i]`
    /// gets ray `i`'s colour. Neighbouring pixels' eye rays, in order, run faster
    /// so than one at a time.
    pub fn trace_eyes(&self, eyes: &[Ray], colors: &mut [Color], counts: &mut RayCounts, shadows: &mut ShadowCache) {
        assert_eq!(eyes.len(), colors.len(), "one colour per eye ray");
        let depth = self.options.max_depth.clamp(1, MAX_DEPTH);
        let mut walk = LevelWalk { from: 1, to: depth, counts, shadows, pending: None };
        let eyes: Vec<Eye> = eyes.iter().map(|&ray| Eye::Trace(ray)).collect();
        let mut samples: Vec<SampleWalk> = (0..eyes.len()).map(|i| SampleWalk::new(i as u32)).collect();
        let mut levels = vec![Color::ZERO; eyes.len() * depth as usize];
        self.walk_eyes(&mut walk, &eyes, &mut samples, &mut levels);
        for (color, sample) in colors.iter_mut().zip(levels.chunks_exact(depth as usize)) {
            *color = sample.iter().fold(Color::ZERO, |sum, level| sum + *level);
        }
    }

    /// Walks the trees of a run of samples from their eye rays (`eyes[i]` is
    /// `samples[i]`'s): `levels` gets each sample's contribution of every level
    /// `walk.from..=walk.to`, `to - from + 1` colours a sample, added to what it holds.
    pub fn walk_eyes(&self, walk: &mut LevelWalk, eyes: &[Eye], samples: &mut [SampleWalk], levels: &mut [Color]) {
        assert_eq!(eyes.len(), samples.len(), "one walk per eye ray");
        let mut level = Level::spare();
        level.rays.extend(eyes.iter().map(Eye::ray));
        level.trees.extend((0..eyes.len()).map(|run| TreeRay {
            kind: RayKind::Eye,
            run: run as u32,
            node: 1,
            weight: 1.0,
        }));
        // The hits the caller found, and the others found together.
        level.hits.extend(eyes.iter().map(|eye| match eye {
            Eye::Met(_, hit) => *hit,
            Eye::Trace(_) => None,
        }));
        if eyes.iter().all(|eye| matches!(eye, Eye::Trace(_))) {
            self.aggregate.intersect_all(&level.rays, &mut level.hits);
        } else {
            let traced: Vec<usize> = (0..eyes.len()).filter(|&i| matches!(eyes[i], Eye::Trace(_))).collect();
            let rays: Vec<Ray> = traced.iter().map(|&i| level.rays[i]).collect();
            let mut hits = vec![None; rays.len()];
            self.aggregate.intersect_all(&rays, &mut hits);
            for (&i, hit) in traced.iter().zip(hits) {
                level.hits[i] = hit;
            }
        }
        self.walk_levels(walk, 1, level, samples, levels);
    }

    /// Walks the subtrees of rays kept pending at level `walk.from`, in sample
    /// order: `samples` holds one walk a sample of `kept`, in their order, and
    /// `levels` their contributions as [`Tracer::walk_eyes`] gives them.
    pub fn walk_kept(
        &self,
        walk: &mut LevelWalk,
        kept: &[PendingRay],
        samples: &mut [SampleWalk],
        levels: &mut [Color],
    ) {
        let mut level = Level::spare();
        let mut run = 0;
        for (k, ray) in kept.iter().enumerate() {
            if k > 0 && ray.sample != kept[k - 1].sample {
                run += 1;
            }
            debug_assert_eq!(samples[run].sample, ray.sample, "one walk a sample of the kept rays, in their order");
            level.rays.push(ray.ray());
            level.trees.push(TreeRay { kind: ray.kind(), run: run as u32, node: ray.node, weight: ray.weight });
        }
        level.hits.resize(level.rays.len(), None);
        self.aggregate.intersect_all(&level.rays, &mut level.hits);
        self.walk_levels(walk, walk.from, level, samples, levels);
    }

    /// Walks from `first`, whose rays and hits `level` holds, down to `walk.to`.
    fn walk_levels(
        &self,
        walk: &mut LevelWalk,
        first: u32,
        mut level: Level,
        samples: &mut [SampleWalk],
        levels: &mut [Color],
    ) {
        let span = (walk.to - walk.from + 1) as usize;
        assert_eq!(levels.len(), samples.len() * span, "a colour a level a sample");
        for depth in first..=walk.to {
            if depth > first {
                level.hits.clear();
                level.hits.resize(level.rays.len(), None);
                self.aggregate.intersect_all(&level.rays, &mut level.hits);
            }
            let shaded = depth >= walk.from;
            self.shading_points(&mut level, shaded);
            if shaded {
                self.trace_shadows(&mut level, depth, walk.shadows);
            }
            level.next_rays.clear();
            level.next_trees.clear();
            let mut points = level.points.iter();
            let mut shadow = level.blocked.iter();
            for (index, tree) in level.trees.iter().enumerate() {
                let sample = &mut samples[tree.run as usize];
                let at = tree.run as usize * span + (depth.max(walk.from) - walk.from) as usize;
                walk.counts.add(if shaded { tree.kind } else { RayKind::Retraced });
                let Some(hit) = level.hits[index] else {
                    if depth == 1 {
                        sample.eye_hit = EyeHit::Background;
                    }
                    if shaded {
                        levels[at] += tree.weight * self.scene.background;
                    }
                    continue;
                };
                let point = points.next().expect("a shading point a hit");
                if shaded && tree.kind == RayKind::Eye {
                    walk.counts.eye_hit += 1;
                }
                if shaded {
                    let local = self.local(point, walk.counts, |_, _| *shadow.next().expect("a shadow ray a light"));
                    levels[at] += tree.weight * local;
                }
                let m = &self.scene.materials[point.material as usize];
                if depth == 1 {
                    let occludes = point.entering && !m.is_transmitting();
                    sample.eye_hit = EyeHit::Object(CornerHit { prim: hit.prim, t: hit.t, occludes });
                }
                for (slot, child) in self.children(point, m).into_iter().enumerate() {
                    let Some(child) = child else { continue };
                    let weight = tree.weight * child.weight;
                    if !self.options.spawns(weight) {
                        continue;
                    }
                    // Levels are at most 32, so node numbers fit in 32 bits.
                    let node = tree.node.wrapping_mul(2) + slot as u32;
                    if depth + 1 < walk.from && node < 32 && sample.known_open & (1 << node) == 0 {
                        continue; // this branch ended before the levels now shaded
                    }
                    if depth < walk.to {
                        level.next_rays.push(child.ray);
                        level.next_trees.push(TreeRay { kind: child.kind, run: tree.run, node, weight });
                    } else {
                        sample.mark_open(tree.node);
                        sample.open_weight += weight;
                        if let Some(pending) = walk.pending.as_deref_mut() {
                            pending.push(PendingRay {
                                origin: Vec3::from(child.ray.origin),
                                direction: Vec3::from(child.ray.direction),
                                weight,
                                sample: sample.sample,
                                node,
                            });
                        }
                    }
                }
            }
            std::mem::swap(&mut level.rays, &mut level.next_rays);
            std::mem::swap(&mut level.trees, &mut level.next_trees);
            if level.rays.is_empty() {
                break;
            }
        }
        level.give_back();
    }

    /// The level's hits as shading points and, when the level is shaded, their
    /// shadow rays, light by light.
    fn shading_points(&self, level: &mut Level, shaded: bool) {
        level.points.clear();
        level.shadow_rays.clear();
        level.shadow_lights.clear();
        for (ray, hit) in level.rays.iter().zip(&level.hits) {
            let Some(hit) = *hit else { continue };
            let point = ShadingPoint::new(ray, &self.aggregate.surface(ray, hit));
            if shaded {
                for (light, l) in self.scene.lights.iter().enumerate() {
                    if let Some((shadow, ..)) = point.shadow_ray(l.position) {
                        level.shadow_rays.push(shadow);
                        level.shadow_lights.push(light as u32);
                    }
                }
            }
            level.points.push(point);
        }
    }

    /// Whether each of `level.shadow_rays` is blocked, into `level.blocked`. The
    /// rays go light by light, each light's in point order, a packet's worth at
    /// a time: the cache settles what it can with the blocker last found, the
    /// rest are traced together and leave their last blocker in the cache.
    fn trace_shadows(&self, level: &mut Level, depth: u32, shadows: &mut ShadowCache) {
        level.blocked.clear();
        level.blocked.resize(level.shadow_rays.len(), false);
        // The rays' indices by light, each light's in point order (a counting sort).
        let lights = &level.shadow_lights;
        let mut starts = vec![0u32; self.scene.lights.len() + 1];
        for &light in lights {
            starts[light as usize + 1] += 1;
        }
        for l in 1..starts.len() {
            starts[l] += starts[l - 1];
        }
        level.by_light.clear();
        level.by_light.resize(lights.len(), 0);
        for (k, &light) in lights.iter().enumerate() {
            level.by_light[starts[light as usize] as usize] = k as u32;
            starts[light as usize] += 1;
        }
        for group in level.by_light.chunk_by(|&a, &b| lights[a as usize] == lights[b as usize]) {
            let light = lights[group[0] as usize] as usize;
            // Whether the rays the cache left were mostly blocked, in the chunk before:
            // then the blockers change from ray to ray, and the cache, kept up to date
            // ray by ray, settles more than packets would gain.
            let mut changing = false;
            for chunk in group.chunks(SHADOW_BATCH) {
                let (mut traced, mut blocked) = (0, 0);
                if changing {
                    for &k in chunk {
                        let ray = &level.shadow_rays[k as usize];
                        if shadows.settles(self.aggregate, light, depth, ray) {
                            level.blocked[k as usize] = true;
                            continue;
                        }
                        let found = self.aggregate.occluder(ray);
                        shadows.found(light, depth, found);
                        level.blocked[k as usize] = found.is_some();
                        traced += 1;
                        blocked += found.is_some() as u32;
                    }
                } else {
                    level.open_rays.clear();
                    level.open_index.clear();
                    for &k in chunk {
                        let ray = &level.shadow_rays[k as usize];
                        if shadows.settles(self.aggregate, light, depth, ray) {
                            level.blocked[k as usize] = true;
                        } else {
                            level.open_rays.push(*ray);
                            level.open_index.push(k);
                        }
                    }
                    level.blockers.clear();
                    level.blockers.resize(level.open_rays.len(), None);
                    self.aggregate.occluder_all(&level.open_rays, &mut level.blockers);
                    for (&k, &found) in level.open_index.iter().zip(&level.blockers) {
                        level.blocked[k as usize] = found.is_some();
                        shadows.found(light, depth, found);
                        traced += 1;
                        blocked += found.is_some() as u32;
                    }
                }
                changing = 2 * blocked > traced;
            }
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
    fn a_sample_traced_in_a_run_gets_the_colour_it_gets_alone() {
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
                // A row as one run, its rays in packets, against each ray as a run of its own.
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
