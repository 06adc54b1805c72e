//! The decision of the object-inclusion test (the paper's section 3.2, figure 1), on
//! top of the accel crate's pyramid query.
//!
//! A cell the homogeneity test accepted is split anyway when an object may lie in its
//! pyramid, since the corners could have missed it, unless that object is the one
//! covering the whole cell (figure 1.d): then it puts no edge inside the cell. A convex
//! object hit by all four corner rays covers the cell: every ray between them passes
//! through the convex hull of the four hit points, which lies in the object.
//!
//! Going a little further than the paper, objects *behind* a covering object are
//! ignored too, when it is opaque and the corner rays met its front faces: each ray
//! of the cell enters the object no deeper than the deepest corner hit (the hull
//! argument again), so a candidate whose part inside the pyramid lies deeper than that
//! is hidden. Without this, a ball standing on a floor would be split wherever the
//! floor runs behind it.
use crescendo_accel::{Aggregate, CornerHit, Pyramid, PyramidContents};

/// The verdict of the inclusion test for one cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Inclusion {
    /// No object may lie in the pyramid.
    Empty,
    /// One convex object covers the cell; any other candidate is hidden behind it.
    Covered {
        /// The covering object (an index into the scene's objects).
        object: u32,
    },
    /// `object` may lie in the cell without showing at its corners: split the cell.
    Split {
        /// The first candidate found that may show inside the cell (an index into
        /// the scene's objects).
        object: u32,
    },
}

impl Inclusion {
    /// Whether the verdict is to split the cell.
    pub fn splits(self) -> bool {
        matches!(self, Inclusion::Split { .. })
    }
}

/// The convex object all four corner rays hit, if there is one: it covers the cell
/// (figure 1.d).
pub fn covering_object(aggregate: &Aggregate, corners: &[Option<CornerHit>; 4]) -> Option<u32> {
    let [Some(a), Some(b), Some(c), Some(d)] = corners else { return None };
    let object = aggregate.object_of(a.prim);
    let same = [b, c, d].iter().all(|h| aggregate.object_of(h.prim) == object);
    (same && aggregate.is_convex_object(object)).then_some(object)
}

/// The inclusion test of one cell: `contents` from
/// [`Aggregate::query_pyramid`] for `pyramid`, and the first hit of each corner ray
/// (`None` for a ray that met nothing), corners in the pyramid's order.
pub fn inclusion_test(
    aggregate: &Aggregate,
    pyramid: &Pyramid,
    contents: &PyramidContents,
    corners: &[Option<CornerHit>; 4],
) -> Inclusion {
    let Some(first) = contents.candidates().first() else { return Inclusion::Empty };
    let Some(object) = covering_object(aggregate, corners) else { return Inclusion::Split { object: first.object } };
    // How deep the covering object's front surface can be inside the pyramid.
    let hides = corners.iter().all(|h| h.is_some_and(|h| h.occludes));
    let deepest = (0..4).map(|i| pyramid.corner_depth(i, corners[i].unwrap().t)).fold(f32::MIN, f32::max);
    for c in contents.candidates() {
        if c.object == object {
            continue;
        }
        if !hides {
            return Inclusion::Split { object: c.object };
        }
        if c.near > deepest {
            // Sorted by `near`: every later candidate is behind as well.
            break;
        }
        match aggregate.depth_in_pyramid(c.prim, pyramid) {
            Some(depth) if depth <= deepest => return Inclusion::Split { object: c.object },
            _ => {}
        }
    }
    Inclusion::Covered { object }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crescendo_accel::Ray;
    use crescendo_scene::{Material, Object, Scene, Shape};
    use glam::{Vec3, Vec3A, vec3a};

    fn scene(shapes: Vec<Shape>, transmittance: f32) -> Scene {
        Scene {
            materials: vec![Material { transmittance, ..Material::default() }],
            objects: shapes.into_iter().map(|shape| Object { shape, material: 0 }).collect(),
            ..Scene::default()
        }
    }

    fn sphere(x: f32, y: f32, z: f32, r: f32) -> Shape {
        Shape::Sphere { center: Vec3::new(x, y, z), radius: r, inside: false }
    }

    /// Eye at the origin looking down -z; the cell spans x, y in [-1, 1] at z = -10.
    const CORNERS: [Vec3A; 4] =
        [vec3a(-0.1, 0.1, -1.0), vec3a(0.1, 0.1, -1.0), vec3a(0.1, -0.1, -1.0), vec3a(-0.1, -0.1, -1.0)];

    /// Traces the corners as a session would and runs the test.
    fn verdict(shapes: Vec<Shape>, transmittance: f32) -> Inclusion {
        let scene = scene(shapes, transmittance);
        let aggregate = Aggregate::build(&scene);
        let pyramid = Pyramid::new(Vec3A::ZERO, CORNERS);
        let mut contents = PyramidContents::new();
        aggregate.query_pyramid(&pyramid, &mut contents);
        let corners = CORNERS.map(|d| {
            let ray = Ray::new(Vec3A::ZERO, d, 0.0, f32::INFINITY);
            aggregate.intersect(&ray).map(|hit| {
                let surface = aggregate.surface(&ray, hit);
                let material = &scene.materials[surface.material as usize];
                CornerHit { prim: hit.prim, t: hit.t, occludes: surface.front_face && !material.is_transmitting() }
            })
        });
        inclusion_test(&aggregate, &pyramid, &contents, &corners)
    }

    fn quad(z: f32, half: f32) -> Shape {
        Shape::Polygon {
            vertices: vec![
                Vec3::new(-half, -half, z),
                Vec3::new(half, -half, z),
                Vec3::new(half, half, z),
                Vec3::new(-half, half, z),
            ],
        }
    }

    #[test]
    fn figure_1_cases() {
        // (a) wholly inside, corners see only the background.
        assert_eq!(verdict(vec![sphere(0.2, 0.1, -10.0, 0.2)], 0.0), Inclusion::Split { object: 0 });
        // (b) partly inside, without reaching a corner.
        assert_eq!(verdict(vec![sphere(1.3, 0.0, -10.0, 0.5)], 0.0), Inclusion::Split { object: 0 });
        // (c) clearly outside.
        assert_eq!(verdict(vec![sphere(5.0, 0.0, -10.0, 0.5)], 0.0), Inclusion::Empty);
        // (d) one object covering the cell: no split.
        assert_eq!(verdict(vec![sphere(0.0, 0.0, -10.0, 5.0)], 0.0), Inclusion::Covered { object: 0 });
        assert_eq!(verdict(vec![quad(-10.0, 3.0)], 0.0), Inclusion::Covered { object: 0 }, "a convex polygon");
        // (e) outside but straddling two planes: split, the accepted cost.
        assert_eq!(verdict(vec![sphere(1.5, 1.5, -10.0, 0.6)], 0.0), Inclusion::Split { object: 0 });
    }

    #[test]
    fn only_a_convex_object_proves_cover() {
        // A cylinder across the view, its side filling the cell: all four corners hit
        // it, but it is not convex, so the cell splits.
        let cylinder = Shape::Cone {
            base: Vec3::new(-20.0, 0.0, -10.0),
            base_radius: 4.0,
            apex: Vec3::new(20.0, 0.0, -10.0),
            apex_radius: 4.0,
            inside: false,
        };
        assert_eq!(verdict(vec![cylinder], 0.0), Inclusion::Split { object: 0 });
        // Corners on two different objects: split.
        let left = Shape::Polygon {
            vertices: vec![
                Vec3::new(-3., -3., -10.),
                Vec3::new(0., -3., -10.),
                Vec3::new(0., 3., -10.),
                Vec3::new(-3., 3., -10.),
            ],
        };
        let right = Shape::Polygon {
            vertices: vec![
                Vec3::new(0., -3., -10.),
                Vec3::new(3., -3., -10.),
                Vec3::new(3., 3., -10.),
                Vec3::new(0., 3., -10.),
            ],
        };
        assert!(verdict(vec![left, right], 0.0).splits());
    }

    #[test]
    fn objects_behind_an_opaque_cover_are_hidden_but_not_in_front_or_through_glass() {
        let cover = sphere(0.0, 0.0, -10.0, 5.0);
        let behind = sphere(0.0, 0.0, -30.0, 0.3);
        let in_front = sphere(0.0, 0.0, -3.0, 0.1);
        assert_eq!(verdict(vec![cover.clone(), behind.clone()], 0.0), Inclusion::Covered { object: 0 });
        assert_eq!(verdict(vec![cover.clone(), in_front], 0.0), Inclusion::Split { object: 1 });
        assert_eq!(
            verdict(vec![cover, behind], 0.5),
            Inclusion::Split { object: 1 },
            "seen through a transparent cover"
        );
        // A floor running from under the eye to behind a covering ball: its part in
        // the pyramid is behind the ball, though its bounds start at the eye.
        let floor = Shape::Triangle {
            vertices: [Vec3::new(-50.0, -5.0, 0.0), Vec3::new(50.0, -5.0, 0.0), Vec3::new(0.0, -5.0, -500.0)],
            normals: None,
        };
        assert_eq!(verdict(vec![sphere(0.0, 0.0, -10.0, 5.0), floor], 0.0), Inclusion::Covered { object: 0 });
    }
}
