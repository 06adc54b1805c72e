//! Whitted's shading at one tree node: local illumination and the rays it spawns.
use crate::counts::{RayCounts, RayKind};
use crate::tracer::Tracer;
use crescendo_accel::{Hit, Ray, SurfaceHit};
use crescendo_scene::{Color, Material};
use glam::{Vec3, Vec3A};

/// A ray spawned at a node, with the weight its result is scaled by.
#[derive(Clone, Copy, Debug)]
pub struct Child {
    pub ray: Ray,
    pub weight: f32,
    pub kind: RayKind,
}

/// A shading-tree node's hit, oriented towards the incoming ray.
#[derive(Clone, Copy, Debug)]
pub struct ShadingPoint {
    pub point: Vec3A,
    /// A bound on each coordinate of `point`'s distance from the surface.
    pub error: Vec3A,
    /// Geometric and shading normals, both on the side the ray came from.
    pub ng: Vec3A,
    pub ns: Vec3A,
    /// The ray entered the front (outside) face.
    pub entering: bool,
    pub material: u32,
    /// Unit direction of the incoming ray.
    pub incoming: Vec3A,
}

impl ShadingPoint {
    pub fn new(ray: &Ray, s: &SurfaceHit) -> ShadingPoint {
        let flip = if s.front_face { 1.0 } else { -1.0 };
        ShadingPoint {
            point: s.point,
            error: s.error,
            ng: s.geometric_normal * flip,
            ns: s.shading_normal * flip,
            entering: s.front_face,
            material: s.material,
            incoming: ray.direction,
        }
    }

    /// A ray leaving the point along `dir`, started off the surface on the
    /// side it heads to by twice the point's error bound along the normal, so
    /// that no surface shadows or re-hits itself, at any scale or distance: the
    /// bound is relative to the point's own coordinates. The second half covers
    /// the rounding of the next intersection test; rounding the start itself
    /// takes back at most a tenth of the first (each bound is at least five units
    /// of roundoff of its coordinate, the start's rounding at most one).
    #[inline]
    pub(crate) fn spawn(&self, dir: Vec3A, tmax: f32) -> Ray {
        let reach = 2.0 * self.ng.abs().dot(self.error);
        let side = if dir.dot(self.ng) >= 0.0 { reach } else { -reach };
        Ray::new(self.point + self.ng * side, dir, 0.0, tmax)
    }

    /// The shadow ray towards a light at `light`, with the unit direction to it and
    /// the shading normal's cosine; none where the normal faces away (SPD's rule:
    /// such a light adds nothing and casts no ray).
    #[inline]
    pub(crate) fn shadow_ray(&self, light: Vec3) -> Option<(Ray, Vec3A, f32)> {
        let to_light = Vec3A::from(light) - self.point;
        let dist = to_light.length();
        let l = to_light / dist;
        let ndl = self.ns.dot(l);
        if ndl <= 0.0 {
            return None;
        }
        Some((self.spawn(l, dist * (1.0 - 1e-5)), l, ndl))
    }
}

fn reflect(d: Vec3A, n: Vec3A) -> Vec3A {
    d - 2.0 * d.dot(n) * n
}

/// Snell's law for unit `d` arriving against `n` (`dot(d, n) < 0`), `eta = n1 / n2`;
/// `None` on total internal reflection.
fn refract(d: Vec3A, n: Vec3A, eta: f32) -> Option<Vec3A> {
    let cos_i = -d.dot(n).min(1.0);
    let k = 1.0 - eta * eta * (1.0 - cos_i * cos_i);
    (k >= 0.0).then(|| (eta * d + (eta * cos_i - k.sqrt()) * n).normalize())
}

impl Tracer<'_> {
    /// Ambient, then diffuse and Phong highlight from each light the point sees,
    /// `blocked(light, shadow_ray)` saying whether each shadow ray (one a light
    /// the shading normal faces, in light order) is blocked. SPD's rule: no
    /// shadow ray towards a light the shading normal faces away from.
    #[inline]
    pub(crate) fn local(
        &self,
        node: &ShadingPoint,
        counts: &mut RayCounts,
        mut blocked: impl FnMut(usize, &Ray) -> bool,
    ) -> Color {
        let m = &self.scene.materials[node.material as usize];
        let base = m.color * m.kd;
        let mut c = self.scene.ambient * base;
        let view = -node.incoming;
        for (index, light) in self.scene.lights.iter().enumerate() {
            let Some((shadow, l, ndl)) = node.shadow_ray(light.position) else { continue };
            counts.add(RayKind::Shadow);
            if blocked(index, &shadow) {
                continue;
            }
            let mut term = base * ndl;
            if m.ks > 0.0 {
                let rv = reflect(-l, node.ns).dot(view);
                if rv > 0.0 {
                    term += Vec3::splat(m.ks * rv.powf(m.shine));
                }
            }
            c += light.color * term;
        }
        c
    }

    /// The reflected and transmitted rays of a node: every hit on a reflective or
    /// transmitting surface reflects; transmitting ones refract by Snell's law,
    /// and total internal reflection adds the transmitted weight to the reflection.
    pub fn children(&self, node: &ShadingPoint, m: &Material) -> [Option<Child>; 2] {
        let mut out = [None, None];
        if !m.is_reflective() && !m.is_transmitting() {
            return out;
        }
        let mut reflect_weight = m.ks;
        if m.is_transmitting() {
            let eta = if node.entering { 1.0 / m.ior } else { m.ior };
            match refract(node.incoming, node.ns, eta).or_else(|| refract(node.incoming, node.ng, eta)) {
                Some(t) => {
                    out[1] = Some(Child {
                        ray: node.spawn(t, f32::INFINITY),
                        weight: m.transmittance,
                        kind: RayKind::Transmitted,
                    })
                }
                None => reflect_weight += m.transmittance,
            }
        }
        let mut r = reflect(node.incoming, node.ns);
        if r.dot(node.ng) <= 0.0 {
            // An interpolated normal can tilt the mirror direction under the surface.
            r = reflect(node.incoming, node.ng);
        }
        out[0] = Some(Child { ray: node.spawn(r, f32::INFINITY), weight: reflect_weight, kind: RayKind::Reflected });
        out
    }
}

/// What a hit sends on meets, found without shading: which lights light it, and
/// what its reflected and transmitted rays meet first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Bounce {
    /// Bit `i`: light `i` (of the first 64) lights the hit, as shading finds it.
    pub lights: u64,
    /// What the reflected ray meets first.
    pub reflected: Meets,
    /// What the transmitted ray meets first.
    pub transmitted: Meets,
}

/// What one ray a hit sends on meets first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Meets {
    /// The hit sends no such ray (its material has none, or the depth ends).
    NoRay,
    /// The ray leaves the scene.
    Nothing,
    /// The ray meets this primitive first.
    Prim(u32),
}

impl Meets {
    fn of(hit: Option<u32>) -> Meets {
        hit.map_or(Meets::Nothing, Meets::Prim)
    }
}

impl Tracer<'_> {
    /// The [`Bounce`] of `ray`'s first hit `hit`: 1 shadow ray a light the
    /// surface faces, and one a reflected or transmitted ray.
    pub fn bounce(&self, ray: &Ray, hit: Hit) -> Bounce {
        let node = ShadingPoint::new(ray, &self.aggregate.surface(ray, hit));
        let mut lights = 0;
        for (index, light) in self.scene.lights.iter().enumerate().take(64) {
            if node.shadow_ray(light.position).is_some_and(|(shadow, ..)| !self.aggregate.occluded(&shadow)) {
                lights |= 1 << index;
            }
        }
        let m = &self.scene.materials[node.material as usize];
        let [reflected, transmitted] = self
            .children(&node, m)
            .map(|c| c.map_or(Meets::NoRay, |c| Meets::of(self.aggregate.intersect(&c.ray).map(|h| h.prim))));
        Bounce { lights, reflected, transmitted }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crescendo_accel::Aggregate;
    use crescendo_scene::{Object, Scene, Shape};
    use glam::Vec3;

    /// Rays that leave a sphere, a cone or a triangle never meet it again where
    /// they start, whatever its size, its distance from the world's origin and
    /// the distance the ray that found the hit came from; rays into a sphere meet
    /// its far side.
    #[test]
    fn rays_leaving_a_surface_do_not_meet_it_again() {
        let mut random = crescendo_testkit::numbers(5);
        let unit = crescendo_testkit::unit_vector;
        let mut leaving = 0;
        for k in 0..6000 {
            let size = 10f32.powf(random() * 7.0 - 3.0);
            let centre = Vec3::new(random(), random(), random()) * size * 10f32.powf(random() * 4.0);
            let shape = match k % 3 {
                0 => Shape::Sphere { center: centre, radius: size, inside: false },
                1 => Shape::Cone {
                    base: centre - unit(&mut random) * size,
                    base_radius: size * 0.5,
                    apex: centre + unit(&mut random) * size,
                    apex_radius: size * 0.3,
                    inside: false,
                },
                _ => Shape::Triangle { vertices: [0, 1, 2].map(|_| centre + unit(&mut random) * size), normals: None },
            };
            let scene = Scene {
                // Two-sided, so that a ray's own start is there to be met from either side.
                materials: vec![Material { two_sided: true, ..Material::default() }],
                objects: vec![Object { shape, material: 0 }],
                ..Scene::default()
            };
            let aggregate = Aggregate::build(&scene);
            let origin = centre + unit(&mut random) * size * 10f32.powf(random() * 5.0).max(1.5);
            let towards = (centre + unit(&mut random) * size * 0.5 - origin).normalize();
            let ray = Ray::new(origin.into(), towards.into(), 0.0, f32::INFINITY);
            let Some(hit) = aggregate.intersect(&ray) else { continue };
            let node = ShadingPoint::new(&ray, &aggregate.surface(&ray, hit));
            // Away from the surface on the side the ray came from: a reflection, a shadow ray.
            let mut out = Vec3A::from(unit(&mut random));
            if out.dot(node.ng) < 0.0 {
                out = -out;
            }
            let again = aggregate.intersect(&node.spawn(out, f32::INFINITY));
            // A cone's inside can face a ray that leaves its outside; only its own start counts.
            let near = again.is_some_and(|h| h.t < size * 1e-3);
            assert!(!near && (k % 3 == 1 || again.is_none()), "case {k}: met again at {again:?}, size {size}");
            leaving += 1;
            if k % 3 == 0 && node.entering {
                let inward = node.spawn(-node.ng, f32::INFINITY);
                let far = aggregate.intersect(&inward).map(|h| h.t);
                assert!(far.is_some_and(|t| t > size), "case {k}: into the sphere, met at {far:?}, size {size}");
            }
        }
        assert!(leaving > 3000, "{leaving} rays left a surface");
    }

    /// A bounce sees the lights a point is lit by and what its mirror shows: a
    /// floor under a mirror ball, lit from above.
    #[test]
    fn a_bounce_finds_shadows_and_what_a_mirror_shows() {
        let floor = Object {
            shape: Shape::Sphere { center: Vec3::new(0.0, -1001.0, 0.0), radius: 1000.0, inside: false },
            material: 0,
        };
        let ball = Object {
            shape: Shape::Sphere { center: Vec3::new(0.0, 1.0, 0.0), radius: 0.5, inside: false },
            material: 1,
        };
        let scene = Scene {
            materials: vec![Material::default(), Material { kd: 0.0, ks: 1.0, ..Material::default() }],
            objects: vec![floor, ball],
            lights: vec![crescendo_scene::PointLight { position: Vec3::new(0.0, 10.0, 0.0), color: Vec3::ONE }],
            ..Scene::default()
        };
        let aggregate = Aggregate::build(&scene);
        let tracer = Tracer::new(&scene, &aggregate, crate::TraceOptions::default());
        let bounce = |from: Vec3, to: Vec3| {
            let ray = Ray::new(from.into(), (to - from).normalize().into(), 0.0, f32::INFINITY);
            let hit = aggregate.intersect(&ray).expect("the ray meets the scene");
            (aggregate.object_of(hit.prim), tracer.bounce(&ray, hit))
        };
        let object = |m: Meets| match m {
            Meets::Prim(p) => Meets::Prim(aggregate.object_of(p)),
            other => other,
        };
        let from = Vec3::new(3.0, 3.0, 0.0);
        // The floor under the ball is in its shadow; further out it is lit; it is no mirror.
        let (hit, under) = bounce(from, Vec3::new(0.0, -1.0, 0.0));
        assert_eq!((hit, under.lights, under.reflected, under.transmitted), (0, 0, Meets::NoRay, Meets::NoRay));
        let (hit, out) = bounce(from, Vec3::new(2.0, -1.0, 0.0));
        assert_eq!((hit, out.lights), (0, 1));
        // The ball's underside shows the floor; straight on, the ball shows nothing.
        let (hit, below) = bounce(Vec3::new(0.0, 0.5, -3.0), Vec3::new(0.0, 0.7, 0.0));
        assert_eq!((hit, object(below.reflected), below.transmitted), (1, Meets::Prim(0), Meets::NoRay));
        let (hit, ahead) = bounce(Vec3::new(0.0, 1.0, -3.0), Vec3::new(0.0, 1.0, 0.0));
        assert_eq!((hit, object(ahead.reflected)), (1, Meets::Nothing));
    }
}
