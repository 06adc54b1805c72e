//! The aggregate: all primitives of a scene under one eight-wide BVH.
use crate::leaf::Leaf;
use crate::leaf_packets::LeafPackets;
use crate::nodes::{BOX_TMIN, Node, PAD};
use crate::packet;
use crate::polygon::triangulate;
use crate::shapes::{Cone, Prim, Sidedness, Sphere, Triangle};
use crate::traversal::{self, Kernel};
use crescendo_scene::{Material, Object, Scene, Shape};
use glam::{Vec3, Vec3A};
use obvhs::bvh2::reinsertion::ReinsertionOptimizer;
use obvhs::cwbvh::{CwBvh, bvh2_to_cwbvh::bvh2_to_cwbvh};
use obvhs::{Boundable, ray::Ray};
use std::borrow::Borrow;
use std::time::{Duration, Instant};

/// What shading needs of a primitive, kept apart from the hot intersection data.
#[derive(Clone, Copy, Debug)]
struct Shading {
    material: u32,
    /// Index into `Aggregate::normals`, or `u32::MAX` for flat shading.
    normals: u32,
}

/// The closest hit of a ray: enough to rebuild the surface with [`Aggregate::surface`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// The ray's distance to the hit, in units of its direction.
    pub t: f32,
    /// The primitive hit (BVH order; [`Aggregate::object_of`] names its object).
    pub prim: u32,
}

/// A hit point with its normals and material.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceHit {
    /// The hit, on the surface up to the rounding of its coordinates.
    pub point: Vec3A,
    /// How far, per coordinate, a ray that leaves `point` must start from it: a
    /// bound on each coordinate's distance from the true surface (as pbrt's
    /// `pError`), and no less than the padding of the BVH's boxes, so that the
    /// ray starts outside the flat boxes of the surface's coplanar neighbours
    /// (inside, it would enter every one of them it passes over).
    pub error: Vec3A,
    /// Unit normal of the front (outward) face.
    pub geometric_normal: Vec3A,
    /// Unit shading normal (interpolated on smooth triangles), on the front side.
    pub shading_normal: Vec3A,
    /// The material's index in the scene.
    pub material: u32,
    /// The ray arrived at the front face.
    pub front_face: bool,
}

/// A primitive's surface, for bounding the rays it sends on ([`Aggregate::surface_shape`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SurfaceShape {
    /// A triangle shaded with its own unit normal.
    Flat {
        /// The triangle's unit normal.
        normal: Vec3A,
    },
    /// A triangle shaded with normals interpolated from its vertices' (unit, or
    /// zero where a vertex has none usable; the shading falls back on `normal`).
    Smooth {
        /// The triangle's unit geometric normal.
        normal: Vec3A,
        /// Its vertices' shading normals.
        vertex_normals: [Vec3A; 3],
    },
    /// A sphere, shaded with its radial normal.
    Sphere {
        /// The sphere's centre.
        center: Vec3A,
        /// The sphere's radius.
        radius: f32,
    },
    /// A cone or cylinder: never a cell's covering object.
    Curved,
}

#[derive(Clone, Copy, Debug, Default)]
/// What a built aggregate holds and what it cost: `crescendo info` prints it.
pub struct AggregateInfo {
    /// Triangles, polygons' included once triangulated.
    pub triangles: usize,
    /// Spheres.
    pub spheres: usize,
    /// Cones and cylinders.
    pub cones: usize,
    /// BVH nodes.
    pub nodes: usize,
    /// Bytes the BVH, its leaves (and their packets) and the shading data take.
    pub bytes: usize,
    /// How long building took.
    pub build_time: Duration,
    /// The least corner of the scene's bounds.
    pub bounds_min: Vec3,
    /// The greatest corner of the scene's bounds.
    pub bounds_max: Vec3,
}

/// Every primitive of a scene under one BVH: closest-hit, shadow and pyramid queries.
pub struct Aggregate {
    /// The BVH, as obvhs builds it but with float child boxes; node 0 is the root.
    pub(crate) nodes: Vec<Node>,
    /// In BVH order, so a leaf's primitive id indexes them directly.
    pub(crate) leaves: Vec<Leaf>,
    /// `leaves` again, in blocks per node; `None` when there are none.
    packets: Option<LeafPackets>,
    /// Per leaf (BVH order), the index of the scene object it came from.
    pub(crate) objects: Vec<u32>,
    /// Per scene object, whether it is convex (see [`Aggregate::is_convex`]).
    pub(crate) convex: Vec<bool>,
    shading: Vec<Shading>,
    normals: Vec<[Vec3A; 3]>,
    info: AggregateInfo,
    /// Per primitive, the BVH node and child slot of the leaf that holds it, made
    /// when first asked for ([`Aggregate::query_prims_within`]).
    pub(crate) leaf_slots: std::sync::OnceLock<Vec<[u32; 2]>>,
}

impl Aggregate {
    /// Builds the BVH over every object of `scene`; polygons become triangles.
    pub fn build(scene: &Scene) -> Aggregate {
        Aggregate::build_from(&scene.materials, &scene.objects)
    }

    /// [`Aggregate::build`] over `objects` (whose materials index `materials`),
    /// taken one at a time: a caller that makes them on the fly (from a mesh) need
    /// not hold them all beside the BVH's own copy, and whatever the iterator owns
    /// is freed once the objects are taken, before the tree is built.
    pub fn build_from<O: Borrow<Object>>(materials: &[Material], objects: impl IntoIterator<Item = O>) -> Aggregate {
        let start = Instant::now();
        let objects = objects.into_iter();
        let (count, _) = objects.size_hint();
        let mut leaves = Vec::with_capacity(count);
        let mut shading = Vec::with_capacity(count);
        let mut normals = Vec::new();
        let mut owners = Vec::with_capacity(count);
        let mut convex = Vec::with_capacity(count);
        for (index, object) in objects.enumerate() {
            let object = object.borrow();
            convex.push(shape_is_convex(&object.shape));
            let material = &materials[object.material as usize];
            let sides = if material.hits_back_faces() { Sidedness::Both } else { Sidedness::Front };
            let flat = Shading { material: object.material, normals: u32::MAX };
            let mut push = |prim, sides, shade| {
                leaves.push(Leaf::new(prim, sides));
                shading.push(shade);
                owners.push(index as u32);
            };
            match &object.shape {
                Shape::Sphere { center, radius, inside } => {
                    let sides = if *inside && sides == Sidedness::Front { Sidedness::Back } else { sides };
                    push(Prim::Sphere(Sphere { center: (*center).into(), radius: *radius }), sides, flat);
                }
                Shape::Cone { base, base_radius, apex, apex_radius, inside } => {
                    let sides = if *inside && sides == Sidedness::Front { Sidedness::Back } else { sides };
                    let cone = Cone::new((*base).into(), *base_radius, (*apex).into(), *apex_radius);
                    push(Prim::Cone(cone), sides, flat);
                }
                Shape::Polygon { vertices } => {
                    for [a, b, c] in triangulate(vertices) {
                        let v = |i: u32| Vec3A::from(vertices[i as usize]);
                        push(Prim::Triangle(Triangle::new(v(a), v(b), v(c))), sides, flat);
                    }
                }
                Shape::Triangle { vertices, normals: vertex_normals } => {
                    let [a, b, c] = vertices.map(Vec3A::from);
                    let mut tri = Triangle::new(a, b, c);
                    let mut shade = flat;
                    if let Some(ns) = vertex_normals {
                        let mut ns = ns.map(|n| Vec3A::from(n).normalize_or_zero());
                        // The front face is where the vertex normals point, whatever the winding.
                        if tri.e1.cross(tri.e2).dot(ns[0] + ns[1] + ns[2]) < 0.0 {
                            tri = Triangle::new(a, c, b);
                            ns.swap(1, 2);
                        }
                        shade.normals = normals.len() as u32;
                        normals.push(ns);
                    }
                    push(Prim::Triangle(tri), sides, shade);
                }
            }
        }

        let mut info = AggregateInfo::default();
        for leaf in &leaves {
            match leaf.prim() {
                Prim::Triangle(_) => info.triangles += 1,
                Prim::Sphere(_) => info.spheres += 1,
                Prim::Cone(_) => info.cones += 1,
            }
        }
        let bvh = build_cwbvh(&leaves);
        // Into BVH order, in place: on big meshes a copy of the leaves beside them
        // would be the peak of the build.
        let order = &bvh.primitive_indices;
        let (mut leaves, mut shading, mut objects) = (leaves, shading, owners);
        permute(&mut leaves, order);
        permute(&mut shading, order);
        permute(&mut objects, order);
        let nodes = Node::from_cwbvh(&bvh, |prim| leaves[prim as usize].prim().aabb());
        let bounds = bvh.total_aabb;
        drop(bvh);
        let packets = LeafPackets::new(&nodes, &leaves);
        info.nodes = nodes.len();
        info.bytes = std::mem::size_of_val(&nodes[..])
            + std::mem::size_of_val(&leaves[..])
            + packets.as_ref().map_or(0, LeafPackets::bytes)
            + std::mem::size_of_val(&shading[..])
            + std::mem::size_of_val(&normals[..]);
        if !leaves.is_empty() {
            info.bounds_min = bounds.min.into();
            info.bounds_max = bounds.max.into();
        }
        info.build_time = start.elapsed();
        Aggregate { nodes, leaves, packets, objects, convex, shading, normals, info, leaf_slots: Default::default() }
    }

    /// What the aggregate holds and what it cost to build.
    pub fn info(&self) -> &AggregateInfo {
        &self.info
    }

    /// Number of primitives (triangles after triangulation, spheres, cones): the
    /// range of [`crate::Hit::prim`].
    pub fn prim_count(&self) -> usize {
        self.leaves.len()
    }

    /// The scene object (index into `Scene::objects`) a primitive belongs to.
    pub fn object_of(&self, prim: u32) -> u32 {
        self.objects[prim as usize]
    }

    /// The material of a primitive (index into `Scene::materials`).
    pub fn material_of(&self, prim: u32) -> u32 {
        self.shading[prim as usize].material
    }

    /// The shape of a primitive's surface, as the secondary inclusion test bounds
    /// the rays it sends on.
    pub fn surface_shape(&self, prim: u32) -> SurfaceShape {
        match &self.leaves[prim as usize].prim() {
            Prim::Sphere(s) => SurfaceShape::Sphere { center: s.center, radius: s.radius.abs() },
            Prim::Cone(_) => SurfaceShape::Curved,
            Prim::Triangle(t) => match self.shading[prim as usize].normals {
                u32::MAX => SurfaceShape::Flat { normal: t.normal() },
                i => SurfaceShape::Smooth {
                    normal: t.normal(),
                    vertex_normals: self.normals[i as usize].map(|n| n.normalize_or_zero()),
                },
            },
        }
    }

    /// Whether the object a primitive belongs to is convex (a sphere, a triangle, a
    /// convex polygon; never a cone or cylinder). For such an object, four corner rays
    /// of a cell all hitting it prove it covers the whole cell (figure 1.d).
    pub fn is_convex(&self, prim: u32) -> bool {
        self.convex[self.objects[prim as usize] as usize]
    }

    /// Whether scene object `object` is convex (see [`Aggregate::is_convex`]).
    pub fn is_convex_object(&self, object: u32) -> bool {
        self.convex[object as usize]
    }

    /// The closest accepted hit in `(ray.tmin, ray.tmax)`.
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let packets = self.packets.as_ref()?;
        traversal::closest(&self.nodes, &packets.with(&self.leaves), ray).map(|(t, prim)| Hit { t, prim })
    }

    /// [`Aggregate::intersect`] for each ray of `rays`, traced together: `hits[i]`
    /// gets ray `i`'s hit, the same one. Rays that run the same way through the same
    /// region (a tile's eye rays, the shadow rays of nearby points toward one light)
    /// are faster so than one at a time; any rays may be given.
    pub fn intersect_all(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        assert_eq!(rays.len(), hits.len(), "one hit per ray");
        let Some(packets) = self.packets.as_ref() else {
            hits.fill(None);
            return;
        };
        packet::closest_all(&self.nodes, &packets.with(&self.leaves), rays, |i, found| {
            hits[i] = found.map(|(t, prim)| Hit { t, prim });
        });
    }

    /// [`Aggregate::occluder`] for each ray of `rays`, traced together (as
    /// [`Aggregate::intersect_all`]): `blockers[i]` gets ray `i`'s, the same one.
    pub fn occluder_all(&self, rays: &[Ray], blockers: &mut [Option<u32>]) {
        assert_eq!(rays.len(), blockers.len(), "one answer per ray");
        match self.packets.as_ref() {
            Some(packets) => packet::any_all(&self.nodes, &packets.with(&self.leaves), rays, |i, found| {
                blockers[i] = found;
            }),
            None => blockers.fill(None),
        }
    }

    /// Whether anything blocks `ray` in `(tmin, tmax)`; stops at the first blocker.
    #[inline]
    pub fn occluded(&self, ray: &Ray) -> bool {
        self.occluder(ray).is_some()
    }

    /// A primitive that blocks `ray` in `(tmin, tmax)`, if any: the first found.
    #[inline]
    pub fn occluder(&self, ray: &Ray) -> Option<u32> {
        traversal::any(&self.nodes, &self.packets.as_ref()?.with(&self.leaves), ray)
    }

    /// Whether primitive `prim` blocks `ray` where [`Aggregate::occluder`] would find
    /// it too. The hit must lie inside the primitive's bounds, and inside
    /// `(tmin, tmax)`, by margins that no rounding in the BVH's box tests can cross;
    /// near-tangent and near-end hits answer `false` and are left to the BVH.
    #[inline]
    pub fn blocks(&self, prim: u32, ray: &Ray) -> bool {
        let Some(leaf) = self.leaves.get(prim as usize) else { return false };
        let t = leaf.distance(ray);
        // The BVH's box tests ignore hits nearer than `BOX_TMIN`.
        if !(t > BOX_TMIN && t < ray.tmax * (1.0 - 1e-5)) {
            return false;
        }
        let point = ray.origin + ray.direction * t;
        let bounds = leaf.prim().aabb();
        // The box tests round relative to the coordinates and to the distance travelled.
        let margin = Vec3A::splat(1e-5 * (point.abs().max_element() + t * ray.direction.abs().max_element()));
        // A box flat along an axis gives the same slab bounds on both sides, so
        // only the axes it has extent along need the margin.
        let flat = (bounds.max - bounds.min).cmple(margin * 2.0);
        let inside = point.cmpgt(bounds.min + margin) & point.cmplt(bounds.max - margin);
        (inside | flat).all()
    }

    /// Rebuilds the surface at a hit found by [`Aggregate::intersect`] for `ray`.
    pub fn surface(&self, ray: &Ray, hit: Hit) -> SurfaceHit {
        let leaf = &self.leaves[hit.prim as usize];
        let shade = self.shading[hit.prim as usize];
        let (point, error, geometric_normal, uv) = leaf.prim().surface_at(ray.origin + ray.direction * hit.t);
        let error = error.max(point.abs() * PAD);
        let shading_normal = match (shade.normals, uv) {
            (i, Some((u, v))) if i != u32::MAX => {
                let n = self.normals[i as usize];
                let s = (n[0] * (1.0 - u - v) + n[1] * u + n[2] * v).normalize_or_zero();
                if s == Vec3A::ZERO { geometric_normal } else { s }
            }
            _ => geometric_normal,
        };
        SurfaceHit {
            point,
            error,
            geometric_normal,
            shading_normal,
            material: shade.material,
            front_face: ray.direction.dot(geometric_normal) < 0.0,
        }
    }
}

/// Puts `values` in the order `order` gives (`values[i]` becomes the old
/// `values[order[i]]`), in place, cycle by cycle. `order` is a permutation of
/// `values`'s indices (the BVH's primitive order), else they are copied.
fn permute<T: Copy>(values: &mut Vec<T>, order: &[u32]) {
    if order.len() != values.len() {
        *values = order.iter().map(|&i| values[i as usize]).collect();
        return;
    }
    let mut done = vec![false; values.len()];
    for start in 0..values.len() {
        if done[start] {
            continue;
        }
        let first = values[start];
        let mut i = start;
        loop {
            done[i] = true;
            let from = order[i] as usize;
            // `done[from]` only if `order` repeats an index: stop rather than go round.
            debug_assert!(from == start || !done[from], "the BVH's order repeats primitive {from}");
            if from == start || done[from] {
                values[i] = first;
                break;
            }
            values[i] = values[from];
            i = from;
        }
    }
}

/// The eight-wide BVH, as obvhs's `build_cwbvh` with `BvhBuildParams::medium_build`
/// makes it, but from [`crate::ploc`]'s tree, which does not stall on degenerate input.
fn build_cwbvh<T: Boundable>(primitives: &[T]) -> CwBvh {
    if primitives.is_empty() {
        return CwBvh::default();
    }
    let mut bvh2 = crate::ploc::build(primitives);
    ReinsertionOptimizer::default().run(&mut bvh2, 0.05, None);
    bvh2_to_cwbvh(&bvh2, 3, true, false)
}

/// Whether a scene shape, taken as a whole object, is convex: all four corner rays of
/// a cell hitting a convex object prove the object covers the whole cell (figure 1.d).
/// Spheres are convex; a triangle and a convex polygon are convex (planar) sets; an
/// open cone or cylinder is not.
fn shape_is_convex(shape: &Shape) -> bool {
    match shape {
        Shape::Sphere { .. } | Shape::Triangle { .. } => true,
        Shape::Cone { .. } => false,
        Shape::Polygon { vertices } => crate::polygon::is_convex(vertices),
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crescendo_scene::{Material, Object};

    /// Spheres, triangles and cones, one- and two-sided, scattered through a cube, some
    /// small and some large, so that leaves hold every mix of kinds.
    pub(crate) fn mixed_scene() -> Scene {
        let mut random = crescendo_testkit::numbers(11);
        let mut point = move |spread: f32| Vec3::new(random(), random(), random()) * spread - spread / 2.0;
        let materials = vec![Material::default(), Material { two_sided: true, ..Material::default() }];
        let mut objects = Vec::new();
        for k in 0..900 {
            let centre = point(20.0);
            let size = if k % 7 == 0 { 3.0 } else { 0.6 };
            let shape = match k % 3 {
                0 => Shape::Sphere { center: centre, radius: size * 0.5, inside: k % 11 == 0 },
                1 => Shape::Triangle {
                    vertices: [centre + point(size), centre + point(size), centre + point(size)],
                    normals: None,
                },
                _ => Shape::Cone {
                    base: centre,
                    base_radius: size * 0.3,
                    apex: centre + point(size),
                    apex_radius: size * 0.1,
                    inside: false,
                },
            };
            objects.push(Object { shape, material: (k % 2) as u32 });
        }
        Scene { materials, objects, ..Scene::default() }
    }

    #[test]
    fn the_bvh_finds_what_testing_every_primitive_finds() {
        let aggregate = Aggregate::build(&mixed_scene());
        let mut random = crescendo_testkit::numbers(12);
        let (mut hits, mut blocked) = (0, 0);
        for k in 0..4000 {
            let origin = Vec3A::new(random(), random(), random()) * 30.0 - 15.0;
            let mut direction = Vec3A::new(random(), random(), random()) * 2.0 - 1.0;
            if k % 7 == 0 {
                // Along an axis: zero components give infinite slab distances.
                direction = Vec3A::ZERO;
                direction[k % 3] = if k % 2 == 0 { 1.0 } else { -1.0 };
            }
            let tmax = if k % 2 == 0 { f32::INFINITY } else { 1.0 + 10.0 * random() };
            // Hits nearer than the box tests' `BOX_TMIN` would be the BVH's to miss.
            let ray = Ray::new(origin, direction.normalize(), 1e-3, tmax);
            let every = aggregate.leaves.iter().map(|leaf| leaf.distance(&ray)).filter(|&t| t < ray.tmax);
            let nearest = every.clone().fold(f32::INFINITY, f32::min);
            let found = aggregate.intersect(&ray);
            assert_eq!(found.map(|h| h.t), (nearest < ray.tmax).then_some(nearest), "ray {k}");
            if let Some(hit) = found {
                assert_eq!(aggregate.leaves[hit.prim as usize].distance(&ray), hit.t);
                hits += 1;
            }
            let any = every.count() > 0;
            assert_eq!(aggregate.occluded(&ray), any, "ray {k}");
            blocked += any as u32;
        }
        assert!(hits > 400 && blocked > 400, "{hits} hits, {blocked} blocked");
    }
}
