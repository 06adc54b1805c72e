//! Whitted's shading at one tree node: local illumination and the rays it spawns.
use crate::counts::{RayCounts, RayKind};
use crate::shadow_cache::ShadowCache;
use crate::tracer::Tracer;
use crescendo_accel::{Ray, SurfaceHit};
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
pub struct Node {
    pub point: Vec3A,
    /// Geometric and shading normals, both on the side the ray came from.
    pub ng: Vec3A,
    pub ns: Vec3A,
    /// The ray entered the front (outside) face.
    pub entering: bool,
    pub material: u32,
    /// Unit direction of the incoming ray.
    pub incoming: Vec3A,
}

impl Node {
    pub fn new(ray: &Ray, s: &SurfaceHit) -> Node {
        let flip = if s.front_face { 1.0 } else { -1.0 };
        Node {
            point: s.point,
            ng: s.geometric_normal * flip,
            ns: s.shading_normal * flip,
            entering: s.front_face,
            material: s.material,
            incoming: ray.direction,
        }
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
    /// A ray leaving `p`, started a scene-relative distance off the surface on
    /// the side it heads to, so it cannot hit the surface it starts on.
    #[inline]
    pub(crate) fn spawn(&self, p: Vec3A, ng: Vec3A, dir: Vec3A, tmax: f32) -> Ray {
        let eps = self.epsilon * (1.0 + p.abs().max_element());
        let side = if dir.dot(ng) >= 0.0 { eps } else { -eps };
        Ray::new(p + ng * side, dir, 0.0, tmax)
    }

    /// Ambient, then diffuse and Phong highlight from each light the point sees.
    /// SPD's rule: no shadow ray towards a light the shading normal faces away from.
    /// `level` is the node's level in its tree, for `shadows`.
    pub fn local(&self, node: &Node, level: u32, counts: &mut RayCounts, shadows: &mut ShadowCache) -> Color {
        let m = &self.scene.materials[node.material as usize];
        let base = m.color * m.kd;
        let mut c = self.scene.ambient * base;
        let view = -node.incoming;
        for (index, light) in self.scene.lights.iter().enumerate() {
            let to_light = Vec3A::from(light.position) - node.point;
            let dist = to_light.length();
            let l = to_light / dist;
            let ndl = node.ns.dot(l);
            if ndl <= 0.0 {
                continue;
            }
            counts.add(RayKind::Shadow);
            let shadow = self.spawn(node.point, node.ng, l, dist * (1.0 - 1e-5));
            if shadows.occluded(self.aggregate, index, level, &shadow) {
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
    pub fn children(&self, node: &Node, m: &Material) -> [Option<Child>; 2] {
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
                        ray: self.spawn(node.point, node.ng, t, f32::INFINITY),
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
        out[0] = Some(Child {
            ray: self.spawn(node.point, node.ng, r, f32::INFINITY),
            weight: reflect_weight,
            kind: RayKind::Reflected,
        });
        out
    }
}
