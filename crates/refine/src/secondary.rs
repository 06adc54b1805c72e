//! The secondary inclusion test: what the rays a covered cell's surface sends on
//! may meet, beyond the paper's test of what the eye rays may meet.
//!
//! A cell the eye test clears because one convex object covers it (figure 1.d) can
//! still hide an edge: the shadow of a small object on that surface, or a small
//! object seen in it as in a mirror. Neither lies in the eye's pyramid, so the
//! paper's test cannot see them. This test bounds the surface *patch* the cell shows,
//! then the rays the patch sends on, each family by one pyramid queried against the
//! BVH like the eye's:
//!
//! - **The patch.** On a triangle it is exactly the quadrilateral of the four corner
//!   hits (a plane cut by the eye's pyramid). On a sphere it lies in the eye's
//!   pyramid between the nearest and deepest depths of the ball inside it
//!   ([`Pyramid::ball_depths`]; for front faces of an opaque sphere, no deeper than the
//!   deepest corner hit, the eye test's hull argument): the eight corners of that
//!   slab stand for it, their convex hull holding it.
//! - **Shadows.** For each light, the pyramid from the light through the patch,
//!   cut at its farthest point: exactly the triangle's quadrilateral
//!   ([`Pyramid::through`]), or a pyramid enclosing the sphere's slab
//!   ([`Pyramid::enclosing`]). Every shadow ray of the patch lies in it, and any
//!   object in it other than the covering one may shadow part of the cell. A patch
//!   facing away from a light sends it no shadow ray (SPD's rule) and is skipped
//!   for it: a flat one with the light behind its plane, a sphere's with its slab
//!   beyond the plane of the terminator.
//! - **Reflections**, on a flat triangle: the reflected rays are those from the
//!   mirror image of the eye through the patch, beyond the mirror's plane: an exact
//!   pyramid. On a sphere or a smoothly shaded triangle they leave a ball around the
//!   patch (centre `o`, radius `rho`) in directions within `theta` of the reflected
//!   centre direction, where `theta` adds the eye's pyramid's half-angle and twice
//!   the spread of the patch's normals (reflecting about normals `alpha` apart
//!   turns a direction by at most `2 alpha`). A pyramid of half-angle
//!   `theta' > theta` whose apex sits `rho / sin theta'` behind `o` holds the ball,
//!   and a ray that starts inside it with such a direction never leaves it. When the
//!   spread is too wide for that (over some 75 degrees) there is no bound.
//! - **Refractions** get no bound: a covering object that transmits, at a depth
//!   that traces refracted rays, has the cell split.
//!
//! An object found in a pyramid splits the cell unless it cannot put an edge there:
//! when one sphere meets all four corner rays of a shadow pyramid before the patch
//! (the whole patch is in its shadow), or one convex object meets all four corner
//! rays of a reflection pyramid beyond the patch with the rest behind it (the eye
//! test's figure 1.d, on the reflected rays); or when what it could change, a
//! light's share of the surface's colour or the reflection's weight times the
//! brightest colour a ray can bring, could not make the cell's boundary fail the
//! homogeneity test.
//!
//! Like the eye test's, the bounds are conservative, never missing an object that
//! can be met. What the test finds ([`Reach`]) depends on geometry alone (and on
//! which rays the depth traces), so a caller may keep it, and test it against the
//! cell's colours again as they change; it bounds what a child of the cell finds.
use crate::homogeneity::{ColorRange, within_tolerance};
use crate::inclusion::{Inclusion, covering_object, inclusion_test};
use crescendo_accel::{Aggregate, CornerHit, Pyramid, PyramidContents, Ray, SurfaceShape};
use glam::{Vec3, Vec3A};
use serde::{Deserialize, Serialize};

/// The lights and materials, as the secondary test sees them.
#[derive(Clone, Copy, Debug)]
pub struct Lighting<'a> {
    /// Point lights' positions.
    pub positions: &'a [Vec3A],
    /// Their colours.
    pub colors: &'a [Vec3],
    /// Per material, whether it transmits nothing.
    pub opaque: &'a [bool],
    /// A bound on the colour any ray can bring back, per channel: what an object
    /// seen in a mirror can add to it at most.
    pub radiance: Vec3,
}

/// Which rays the covering object's surface sends on at the depth in force, and
/// how much they can change its colour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sends {
    /// Shadow rays towards the lights.
    pub shadows: bool,
    /// Reflected rays (the depth traces a second level, and the material reflects).
    pub reflections: bool,
    /// Refracted rays (the depth traces a second level, and the material transmits).
    pub refractions: bool,
    /// Per unit of a light's colour, the most that light adds to the surface's
    /// colour: `kd * color + ks` (the diffuse and highlight terms at most).
    pub response: Vec3,
    /// The weight of the reflected ray's colour (`ks`, plus `kt` for total internal
    /// reflection).
    pub reflectance: f32,
}

/// What the rays a covered cell's surface sends on may meet, as far as it can
/// change the cell's colours: the geometric answer of the secondary test, which
/// holds for the cell whatever its colours, and for its children as a bound.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Reach {
    /// Nothing but the covering object, or nothing that can put an edge there.
    Clear,
    /// Something may be in the way: it could take up to `darker` off the colours
    /// seen in the cell and add up to `brighter`, per channel (the sum over the
    /// lights it may block, and the reflection).
    Changes {
        /// The most it could take off each channel, in colour units.
        darker: Vec3,
        /// The most it could add to each channel, in colour units.
        brighter: Vec3,
    },
    /// The rays could not be bounded (a refraction, or a curved patch whose normals
    /// spread too wide): split.
    Unbounded,
}

impl Reach {
    /// Whether the cell is split: what may be in the way could make its boundary,
    /// whose colours span `seen`, fail the homogeneity test at `tolerance`.
    pub fn splits(self, seen: ColorRange, tolerance: f32) -> bool {
        match self {
            Reach::Clear => false,
            Reach::Unbounded => true,
            Reach::Changes { darker, brighter } => {
                !within_tolerance(seen.widened(darker, brighter).measure(), tolerance)
            }
        }
    }
}

/// Widest reflected spread a pyramid is built for, in radians (75 degrees).
const WIDEST: f32 = 1.309;

/// What one of a cell's pyramids held besides the covering object.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Held {
    /// The test did not look (not asked, or no bound).
    #[default]
    Unknown,
    /// Nothing: no ray goes there (the patch faces away from the light), or no
    /// other object's part in it is not provably empty.
    Nothing,
    /// At least this primitive.
    Some(u32),
}

/// What a cell's secondary test found in its pyramids: per light, and in its
/// reflected rays. A child's pyramids lie in its parent's: where its parent's held
/// nothing, so does its own, and where they held a primitive, the child looks at
/// that one first, and walks the BVH only if it is not in its own
/// ([`secondary_test`]'s `within`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Obstacles {
    /// What each light's shadow pyramid held, by light (empty when the surface sends
    /// no shadow rays).
    pub shadows: Vec<Held>,
    /// What the pyramid of the reflected rays held.
    pub reflections: Held,
}

/// The secondary test of a cell the eye test found [`Inclusion::Covered`]: `pyramid`
/// is the cell's eye pyramid, `corners` its corner hits (all on the covering
/// object). [`Reach::splits`] then tells, from the cell's colours, whether to split it.
/// What each pyramid held goes to `found`; `within` is what the pyramids around
/// these held (the cell's parent's, [`Obstacles`]). `contents` is a reused buffer.
///
/// A light whose shadow pyramid holds an object can take its whole share of the
/// surface's colour off; an object in the reflected rays can change the colour by
/// the reflection's weight times the brightest colour a ray can bring.
#[allow(clippy::too_many_arguments)]
pub fn secondary_test(
    aggregate: &Aggregate,
    lighting: &Lighting,
    pyramid: &Pyramid,
    covered: Inclusion,
    corners: &[CornerHit; 4],
    sends: Sends,
    within: Option<&Obstacles>,
    found: &mut Obstacles,
    contents: &mut PyramidContents,
) -> Reach {
    found.shadows.clear();
    found.reflections = Held::Unknown;
    let Inclusion::Covered { object } = covered else { return Reach::Clear };
    if sends.refractions {
        return Reach::Unbounded;
    }
    let eye = pyramid.eye();
    let dirs = pyramid.corners();
    let hits: [Vec3A; 4] = std::array::from_fn(|i| eye + dirs[i] * corners[i].t);
    let shape = aggregate.surface_shape(corners[0].prim);
    // A sphere's patch may bulge between the corners; a triangle's is the quadrilateral.
    let mut slab = [Vec3A::ZERO; 8];
    let patch: &[Vec3A] = match shape {
        SurfaceShape::Flat { .. } | SurfaceShape::Smooth { .. } => &hits,
        SurfaceShape::Sphere { center, radius } => {
            let Some((near, ball_deep)) = pyramid.ball_depths(center, radius) else { return Reach::Unbounded };
            let deep = if corners.iter().all(|h| h.occludes) {
                (0..4).map(|i| pyramid.corner_depth(i, corners[i].t)).fold(f32::MIN, f32::max)
            } else {
                ball_deep
            };
            let axis = pyramid.axis();
            for (i, d) in dirs.iter().enumerate() {
                let along = d.dot(axis);
                slab[i] = eye + *d * (near / along);
                slab[i + 4] = eye + *d * (deep / along);
            }
            &slab
        }
        SurfaceShape::Curved => return Reach::Unbounded,
    };
    // Whether a primitive of another object than the covering one has a part in
    // `volume` that is not provably empty ([`Aggregate::depth_in_pyramid`]): the
    // one `around` names if it does, else the first the BVH walk meets.
    let mut stack = Vec::new();
    let mut held = |volume: &Pyramid, around: Held| {
        if let Held::Some(p) = around
            && aggregate.object_of(p) != object
            && aggregate.depth_in_pyramid(p, volume).is_some()
        {
            return Held::Some(p);
        }
        match aggregate.any_in_pyramid(volume, |p| aggregate.object_of(p) != object, &mut stack) {
            Some(p) => Held::Some(p),
            None => Held::Nothing,
        }
    };
    let (mut darker, mut brighter) = (Vec3::ZERO, Vec3::ZERO);
    if sends.shadows {
        for (index, &light) in lighting.positions.iter().enumerate() {
            let around = within.and_then(|w| w.shadows.get(index).copied()).unwrap_or(Held::Unknown);
            if around == Held::Nothing || faces_away(shape, eye, patch, light) {
                found.shadows.push(Held::Nothing);
                continue;
            }
            let volume = match patch {
                &[a, b, c, d] => Pyramid::through(light, [a, b, c, d]),
                _ => match Pyramid::enclosing(light, patch) {
                    Some(volume) => volume,
                    None => return Reach::Unbounded,
                },
            };
            let found_here = held(&volume, around);
            if found_here != Held::Nothing && !shadowed_whole(aggregate, &volume, patch, object) {
                darker += lighting.colors[index] * sends.response;
            }
            found.shadows.push(found_here);
        }
    }
    if sends.reflections {
        let Some(reflected) = reflected_rays(pyramid, shape, &hits, patch) else { return Reach::Unbounded };
        let around = within.map_or(Held::Unknown, |w| w.reflections);
        found.reflections = if around == Held::Nothing { Held::Nothing } else { held(&reflected.volume, around) };
        if found.reflections != Held::Nothing && !seen_whole(aggregate, &reflected, object, lighting.opaque, contents) {
            let change = lighting.radiance * sends.reflectance;
            darker += change;
            brighter += change;
        }
    }
    if darker == Vec3::ZERO && brighter == Vec3::ZERO { Reach::Clear } else { Reach::Changes { darker, brighter } }
}

/// Whether the patch sends no shadow ray to `light`: every point of it faces away
/// (SPD's rule). For a flat patch, the light is behind its plane as the eye sees
/// it; for a sphere's, every point of the slab's hull lies beyond the plane of the
/// sphere's terminator, `dot(p - c, l - c) = r^2`.
fn faces_away(shape: SurfaceShape, eye: Vec3A, patch: &[Vec3A], light: Vec3A) -> bool {
    match shape {
        SurfaceShape::Flat { normal } => {
            let seen = normal.dot(eye - patch[0]).signum();
            patch.iter().all(|&h| seen * normal.dot(light - h) <= 0.0)
        }
        SurfaceShape::Sphere { center, radius } => {
            let l = light - center;
            let lit = patch.iter().map(|&q| (q - center).dot(l)).fold(f32::MIN, f32::max);
            lit < radius * radius * (1.0 - 1e-4)
        }
        _ => false,
    }
}

/// Whether one convex object blocks every ray of a shadow pyramid before it reaches
/// the patch: its four corner rays from the light all meet a sphere's outside
/// before the patch's nearest depth. The rays between them cross the hull of the
/// four hits, inside the sphere, so the whole patch is in its shadow and no edge
/// of this light's shadows falls in the cell. (A sphere, since a ray from the
/// patch towards the light meets it from outside too; a one-sided polygon would
/// not stop it.)
fn shadowed_whole(aggregate: &Aggregate, volume: &Pyramid, patch: &[Vec3A], source: u32) -> bool {
    let light = volume.eye();
    let nearest = patch.iter().map(|&p| volume.depth(p)).fold(f32::INFINITY, f32::min);
    let mut blocker = None;
    for (i, d) in volume.corners().into_iter().enumerate() {
        let ray = Ray::new(light, d, 0.0, f32::INFINITY);
        let Some(hit) = aggregate.intersect(&ray) else { return false };
        let o = aggregate.object_of(hit.prim);
        let sphere = matches!(aggregate.surface_shape(hit.prim), SurfaceShape::Sphere { .. });
        if o == source || !sphere || blocker.is_some_and(|b| b != o) || volume.corner_depth(i, hit.t) >= nearest {
            return false;
        }
        if !aggregate.surface(&ray, hit).front_face {
            return false;
        }
        blocker = Some(o);
    }
    true
}

/// Whether one convex object covers every reflected ray, as the eye test's figure
/// 1.d case: the reflection pyramid's corner rays, from where the patch's rays
/// start, all meet it beyond the patch (so every reflected ray, which crosses the
/// hull of those hits, meets it no deeper than they do), and every other object
/// in the pyramid lies behind that ([`inclusion_test`] on the pyramid's candidates
/// less the mirror itself).
fn seen_whole(
    aggregate: &Aggregate,
    reflected: &Reflected,
    source: u32,
    opaque: &[bool],
    contents: &mut PyramidContents,
) -> bool {
    let volume = &reflected.volume;
    let mut corners = [None; 4];
    for (i, d) in volume.corners().into_iter().enumerate() {
        let t0 = reflected.start[i];
        let ray = Ray::new(volume.eye() + d * t0, d, 0.0, f32::INFINITY);
        let Some(hit) = aggregate.intersect(&ray) else { return false };
        let t = t0 + hit.t;
        if aggregate.object_of(hit.prim) == source || volume.corner_depth(i, t) <= reflected.beyond {
            return false;
        }
        let surface = aggregate.surface(&ray, hit);
        corners[i] =
            Some(CornerHit { prim: hit.prim, t, occludes: surface.front_face && opaque[surface.material as usize] });
    }
    // No one convex object under the corners: nothing covers the reflection.
    if covering_object(aggregate, &corners).is_none() {
        return false;
    }
    aggregate.query_pyramid(volume, contents);
    contents.retain_objects(|o| o != source);
    matches!(inclusion_test(aggregate, volume, contents, &corners), Inclusion::Covered { .. })
}

/// A pyramid holding every reflected ray of a patch, where its corner rays start
/// (in units of each corner direction from the apex), and the depth the real rays
/// all start before.
struct Reflected {
    volume: Pyramid,
    start: [f32; 4],
    beyond: f32,
}

/// The pyramid of the rays the patch reflects (see the module docs).
fn reflected_rays(eye_pyramid: &Pyramid, shape: SurfaceShape, hits: &[Vec3A; 4], patch: &[Vec3A]) -> Option<Reflected> {
    let eye = eye_pyramid.eye();
    let (centre_normal, spread) = match shape {
        SurfaceShape::Flat { normal } => {
            let front = normal * normal.dot(eye - hits[0]).signum();
            let mirrored = eye - 2.0 * front.dot(eye - hits[0]) * front;
            let corners = hits.map(|h| h - mirrored);
            let volume = Pyramid::new(mirrored, corners).with_near(front, hits[0]);
            // Each corner ray starts at its corner's hit, one corner length out.
            return Some(Reflected { volume, start: [1.0; 4], beyond: f32::NEG_INFINITY });
        }
        SurfaceShape::Smooth { normal, vertex_normals } => {
            // Interpolated normals stay in the cone of the vertex normals; the
            // geometric one is the shading's fallback. A normal's sign does not
            // change a reflection, so each counts by its nearer orientation.
            let mut sum = normal;
            for n in vertex_normals {
                sum += n * n.dot(normal).signum();
            }
            let c = sum.normalize_or_zero();
            let spread = vertex_normals.iter().chain([&normal]).map(|n| line_angle(*n, c)).fold(0.0, f32::max);
            (c, spread)
        }
        SurfaceShape::Sphere { center, .. } => {
            let mean = hits.iter().sum::<Vec3A>() * 0.25;
            let c = (mean - center).normalize_or_zero();
            // The cone of directions from the centre holding the slab's corners
            // holds their hull, hence the patch.
            let mut spread = 0.0f32;
            for &q in patch {
                let r = (q - center).normalize_or_zero();
                if r.dot(c) <= 0.0 {
                    return None;
                }
                spread = spread.max(r.dot(c).min(1.0).acos());
            }
            (c, spread)
        }
        SurfaceShape::Curved => return None,
    };
    if centre_normal == Vec3A::ZERO {
        return None;
    }
    let view = eye_pyramid.axis();
    let half =
        eye_pyramid.corners().iter().map(|d| d.normalize_or_zero().dot(view).min(1.0).acos()).fold(0.0, f32::max);
    let theta = half + 2.0 * spread;
    let wide = theta * 1.01 + 1e-3;
    if wide > WIDEST {
        return None;
    }
    let axis = view - 2.0 * view.dot(centre_normal) * centre_normal;
    let o = patch.iter().sum::<Vec3A>() / patch.len() as f32;
    let rho = patch.iter().map(|&p| (p - o).length()).fold(0.0, f32::max) * (1.0 + 1e-4) + 1e-6 * o.abs().max_element();
    let back = rho / wide.sin();
    let apex = o - axis * back;
    let (u, v) = axis.any_orthonormal_pair();
    let t = wide.tan();
    let at = |x: f32, y: f32| axis + (u * x + v * y) * t;
    let corners = [at(-1.0, -1.0), at(1.0, -1.0), at(1.0, 1.0), at(-1.0, 1.0)];
    let volume = Pyramid::new(apex, corners).with_near(axis, o - axis * rho);
    // Every corner direction has depth 1 per unit along the axis.
    let first = back - rho;
    Some(Reflected { volume, start: [first; 4], beyond: back + rho })
}

/// The angle between the lines of two unit vectors, in `[0, pi/2]`.
fn line_angle(a: Vec3A, b: Vec3A) -> f32 {
    a.dot(b).abs().min(1.0).acos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crescendo_scene::{Material, Object, Scene, Shape};
    use glam::{Vec3, vec3a};

    /// A matte floor (material 0) at y = 0, a mirror (material 1) on the plane
    /// z = -20, a chrome ball (material 1), and the extra shapes, as material 0.
    fn scene(extra: Vec<Shape>) -> Scene {
        let quad = |a: Vec3, b: Vec3, c: Vec3, d: Vec3| Shape::Polygon { vertices: vec![a, b, c, d] };
        let floor = quad(
            Vec3::new(-50., 0., 50.),
            Vec3::new(50., 0., 50.),
            Vec3::new(50., 0., -50.),
            Vec3::new(-50., 0., -50.),
        );
        let mirror = quad(
            Vec3::new(-50., -1., -20.),
            Vec3::new(50., -1., -20.),
            Vec3::new(50., 30., -20.),
            Vec3::new(-50., 30., -20.),
        );
        let ball = Shape::Sphere { center: Vec3::new(30.0, 5.0, 0.0), radius: 5.0, inside: false };
        let mut objects: Vec<Object> = [(floor, 0), (mirror, 1), (ball, 1)]
            .into_iter()
            .map(|(shape, material)| Object { shape, material })
            .collect();
        objects.extend(extra.into_iter().map(|shape| Object { shape, material: 0 }));
        Scene {
            materials: vec![Material::default(), Material { kd: 0.1, ks: 0.8, ..Material::default() }],
            objects,
            ..Scene::default()
        }
    }

    fn bead(x: f32, y: f32, z: f32) -> Shape {
        Shape::Sphere { center: Vec3::new(x, y, z), radius: 0.05, inside: false }
    }

    /// The secondary test of a small cell seen from `eye` around `direction`,
    /// which must be covered by one object, with one light at `light`.
    fn verdict(extra: Vec<Shape>, eye: Vec3A, direction: Vec3A, light: Vec3A, tolerance: f32) -> (Reach, bool) {
        let scene = scene(extra);
        let aggregate = Aggregate::build(&scene);
        let (u, v) = direction.any_orthonormal_pair();
        let h = 0.01 * direction.length();
        let dirs = [
            direction - u * h - v * h,
            direction + u * h - v * h,
            direction + u * h + v * h,
            direction - u * h + v * h,
        ];
        let pyramid = Pyramid::new(eye, dirs);
        let mut contents = PyramidContents::new();
        aggregate.query_pyramid(&pyramid, &mut contents);
        let corners = dirs.map(|d| {
            let ray = Ray::new(eye, d, 0.0, f32::INFINITY);
            aggregate.intersect(&ray).map(|hit| CornerHit { prim: hit.prim, t: hit.t, occludes: true })
        });
        let covered = inclusion_test(&aggregate, &pyramid, &contents, &corners);
        assert!(matches!(covered, Inclusion::Covered { .. }), "{covered:?}");
        let hits = corners.map(|h| h.unwrap());
        let m = &scene.materials[aggregate.material_of(hits[0].prim) as usize];
        let sends = Sends {
            shadows: true,
            reflections: m.is_reflective(),
            refractions: m.is_transmitting(),
            response: m.color * m.kd + Vec3::splat(m.ks),
            reflectance: m.ks,
        };
        let lighting =
            Lighting { positions: &[light], colors: &[Vec3::ONE], opaque: &[true, true], radiance: Vec3::ONE };
        // A boundary of one grey: any change the test allows for counts.
        let mut seen = ColorRange::EMPTY;
        seen.add(Vec3::splat(0.5));
        let mut found = Obstacles::default();
        let reach =
            secondary_test(&aggregate, &lighting, &pyramid, covered, &hits, sends, None, &mut found, &mut contents);
        // A quarter of the cell, looking only among what the whole one held, finds
        // what it finds walking the BVH.
        let quarter = [dirs[0], (dirs[0] + dirs[1]) * 0.5, (dirs[0] + dirs[2]) * 0.5, (dirs[0] + dirs[3]) * 0.5];
        let small = Pyramid::new(eye, quarter);
        let corners = quarter.map(|d| {
            let ray = Ray::new(eye, d, 0.0, f32::INFINITY);
            aggregate.intersect(&ray).map(|hit| CornerHit { prim: hit.prim, t: hit.t, occludes: true }).unwrap()
        });
        let (mut alone, mut inherited) = (Obstacles::default(), Obstacles::default());
        let a =
            secondary_test(&aggregate, &lighting, &small, covered, &corners, sends, None, &mut alone, &mut contents);
        let b = secondary_test(
            &aggregate,
            &lighting,
            &small,
            covered,
            &corners,
            sends,
            Some(&found),
            &mut inherited,
            &mut contents,
        );
        assert_eq!(a, b, "a quarter finds the same with its parent's obstacles");
        let nothing =
            |o: &Obstacles| o.shadows.iter().chain([&o.reflections]).map(|h| *h == Held::Nothing).collect::<Vec<_>>();
        assert_eq!(nothing(&alone), nothing(&inherited));
        (reach, reach.splits(seen, tolerance))
    }

    const EYE: Vec3A = vec3a(0.0, 10.0, 10.0);
    /// Towards the floor at the origin.
    const DOWN: Vec3A = vec3a(0.0, -1.0, -1.0);
    const ABOVE: Vec3A = vec3a(0.0, 40.0, 0.0);

    #[test]
    fn a_small_object_between_the_light_and_the_floor_casts_a_shadow_the_eye_test_cannot_see() {
        // Straight above the patch, far outside the eye's pyramid.
        let (v, splits) = verdict(vec![bead(0.0, 20.0, 0.0)], EYE, DOWN, ABOVE, 0.01);
        assert_eq!(v, Reach::Changes { darker: Vec3::ONE, brighter: Vec3::ZERO }, "the light's whole share");
        assert!(splits);
        // Beside the shadow pyramid: clear, for good.
        assert_eq!(verdict(vec![bead(2.0, 20.0, 0.0)], EYE, DOWN, ABOVE, 0.01), (Reach::Clear, false));
        // Behind the light, or under the floor: not in the way.
        assert_eq!(verdict(vec![bead(0.0, 45.0, 0.0)], EYE, DOWN, ABOVE, 0.01), (Reach::Clear, false));
        // A light under the floor sends the patch no shadow ray.
        assert_eq!(verdict(vec![bead(0.0, -20.0, 0.0)], EYE, DOWN, -ABOVE, 0.01), (Reach::Clear, false));
        // A tolerance no shadow can fail (the measure is at most 3): clear, but only
        // for that tolerance.
        assert_eq!(verdict(vec![bead(0.0, 20.0, 0.0)], EYE, DOWN, ABOVE, 3.1), (v, false));
    }

    #[test]
    fn a_patch_wholly_in_one_sphere_s_shadow_has_no_edge_of_it() {
        let big = Shape::Sphere { center: Vec3::new(0.0, 20.0, 0.0), radius: 2.0, inside: false };
        assert_eq!(verdict(vec![big, bead(0.0, 10.0, 0.0)], EYE, DOWN, ABOVE, 0.01), (Reach::Clear, false));
    }

    #[test]
    fn a_flat_mirror_shows_what_lies_in_its_reflected_rays_only() {
        // The eye looks at the mirror's point (0, 10, -20) straight on; the reflected
        // rays come back past the eye to the bead behind it.
        let at_mirror = vec3a(0.0, 0.0, -1.0);
        let no_light = vec3a(0.0, 40.0, 100.0);
        let (v, splits) = verdict(vec![bead(0.0, 10.0, 25.0)], EYE, at_mirror, no_light, 0.01);
        assert!(matches!(v, Reach::Changes { brighter, .. } if brighter.min_element() > 0.0) && splits, "{v:?}");
        assert_eq!(verdict(vec![bead(5.0, 10.0, 25.0)], EYE, at_mirror, no_light, 0.01), (Reach::Clear, false));
        // Behind the mirror: the eye pyramid's own candidate, hidden by the mirror,
        // and out of the reflected rays.
        assert_eq!(verdict(vec![bead(0.0, 10.0, -30.0)], EYE, at_mirror, no_light, 0.01), (Reach::Clear, false));
    }

    #[test]
    fn a_curved_mirror_is_bounded_conservatively() {
        // The eye sees the ball's point (25, 5, 0), normal -x, at 45 degrees; the
        // reflected rays leave along (-1, 0, -1).
        let eye = vec3a(15.0, 5.0, 10.0);
        let at_ball = vec3a(1.0, 0.0, -1.0);
        let light = vec3a(15.0, 40.0, 10.0);
        let seen = bead(25.0 - 7.07, 5.0, -7.07);
        let (v, splits) = verdict(vec![seen], eye, at_ball, light, 0.01);
        assert!(matches!(v, Reach::Changes { brighter, .. } if brighter.min_element() > 0.0) && splits, "{v:?}");
        // Straight behind the point, 45 degrees off the reflection: outside the bound,
        // and the flat mirror the reflected rays meet fills them.
        assert_eq!(verdict(vec![bead(25.0, 5.0, -12.0)], eye, at_ball, light, 0.01), (Reach::Clear, false));
    }

    #[test]
    fn refraction_has_no_bound() {
        let scene = scene(vec![]);
        let aggregate = Aggregate::build(&scene);
        let pyramid =
            Pyramid::new(Vec3A::ZERO, [Vec3A::X, Vec3A::Y, Vec3A::NEG_X, Vec3A::NEG_Y].map(|d| d * 0.01 - Vec3A::Z));
        let hit = CornerHit { prim: 0, t: 1.0, occludes: false };
        let sends =
            Sends { shadows: false, reflections: true, refractions: true, response: Vec3::ONE, reflectance: 1.0 };
        let lighting = Lighting { positions: &[], colors: &[], opaque: &[true, true], radiance: Vec3::ONE };
        let v = secondary_test(
            &aggregate,
            &lighting,
            &pyramid,
            Inclusion::Covered { object: 0 },
            &[hit; 4],
            sends,
            None,
            &mut Obstacles::default(),
            &mut PyramidContents::new(),
        );
        assert_eq!(v, Reach::Unbounded);
        assert!(v.splits(ColorRange::EMPTY, 3.1));
    }
}
