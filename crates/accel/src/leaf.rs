//! What a BVH leaf holds: one primitive and the faces rays may hit, read by the
//! traversal one at a time and by the leaf packets eight at a time.
use crate::shapes::{Prim, Sidedness};
use crate::traversal::Kernel;
use obvhs::{Boundable, aabb::Aabb, ray::Ray};

/// A primitive with the faces rays may hit; what the BVH leaves point to.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Leaf {
    pub(crate) prim: Prim,
    pub(crate) sides: Sidedness,
}

impl Kernel for Leaf {
    #[inline(always)]
    fn distance(&self, ray: &Ray) -> f32 {
        self.prim.intersect(ray, self.sides)
    }
}

impl Boundable for Leaf {
    fn aabb(&self) -> Aabb {
        self.prim.aabb()
    }
}
