//! What a BVH leaf holds: one primitive and the faces rays may hit, read by the
//! traversal one at a time and by the leaf packets eight at a time.
use crate::shapes::{Cone, Prim, Sidedness, Sphere, Triangle};
use crate::traversal::Kernel;
use glam::Vec3A;
use obvhs::{Boundable, aabb::Aabb, ray::Ray};

/// A primitive with the faces rays may hit; what the BVH leaves point to.
///
/// Kept as nine floats and a tag (40 bytes) rather than as a [`Prim`] (whose
/// `Vec3A`s and tag take 80 with the sides): a big mesh's leaves are the largest
/// array but one, and `prim` rebuilds the same values, so every test computes
/// what it would on the `Prim`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Leaf {
    /// A triangle's first vertex and edges; a sphere's centre and radius; a cone's
    /// base, axis, height, base radius and slope.
    data: [f32; 9],
    kind: Kind,
    sides: Sidedness,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Triangle,
    Sphere,
    Cone,
}

impl Leaf {
    pub(crate) fn new(prim: Prim, sides: Sidedness) -> Leaf {
        let v = |v: Vec3A| [v.x, v.y, v.z];
        let join = |a: [f32; 3], b: [f32; 3], c: [f32; 3]| [a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2]];
        let (data, kind) = match prim {
            Prim::Triangle(t) => (join(v(t.v0), v(t.e1), v(t.e2)), Kind::Triangle),
            Prim::Sphere(s) => (join(v(s.center), [s.radius, 0.0, 0.0], [0.0; 3]), Kind::Sphere),
            Prim::Cone(c) => (join(v(c.base), v(c.axis), [c.height, c.base_radius, c.slope]), Kind::Cone),
        };
        Leaf { data, kind, sides }
    }

    /// The primitive, as it was given to [`Leaf::new`].
    #[inline(always)]
    pub(crate) fn prim(&self) -> Prim {
        let d = &self.data;
        let v = |i: usize| Vec3A::new(d[i], d[i + 1], d[i + 2]);
        match self.kind {
            Kind::Triangle => Prim::Triangle(Triangle { v0: v(0), e1: v(3), e2: v(6) }),
            Kind::Sphere => Prim::Sphere(Sphere { center: v(0), radius: d[3] }),
            Kind::Cone => Prim::Cone(Cone { base: v(0), axis: v(3), height: d[6], base_radius: d[7], slope: d[8] }),
        }
    }

    /// The faces rays may hit.
    #[inline(always)]
    pub(crate) fn sides(&self) -> Sidedness {
        self.sides
    }
}

impl Kernel for Leaf {
    #[inline(always)]
    fn distance(&self, ray: &Ray) -> f32 {
        self.prim().intersect(ray, self.sides)
    }
}

impl Boundable for Leaf {
    fn aabb(&self) -> Aabb {
        self.prim().aabb()
    }
}
