//! What a pyramid query finds ([`crate::Pyramid`]): the primitives that may lie
//! in a cell's pyramid, and what the eye rays through its corners met.

/// What the eye ray through one corner of a cell met first: what the inclusion test
/// needs of each corner (the tracer records it when it traces the eye ray).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CornerHit {
    /// The primitive hit (`Hit::prim`).
    pub prim: u32,
    /// The hit distance along the corner ray, in units of the corner direction given
    /// to the [`crate::Pyramid`] (`Hit::t` for a ray along it).
    pub t: f32,
    /// The hit hides what lies behind it: a front face (`SurfaceHit::front_face`) of a
    /// material that transmits nothing.
    pub occludes: bool,
}

/// A primitive that may lie in a cell's pyramid.
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct Candidate {
    /// Primitive id, as in [`crate::Hit::prim`].
    pub prim: u32,
    /// The scene object it belongs to (index into `Scene::objects`): a polygon gives
    /// several triangles of one object.
    pub object: u32,
    /// A lower bound on the depth (along the pyramid's axis) of the primitive's points;
    /// negative when it reaches behind the eye. Candidates are sorted by it.
    pub near: f32,
    /// The BVH node and child slot of the leaf that holds it (`u32::MAX` when found
    /// by brute force), so [`crate::Aggregate::intersect_candidates`] can cull by the same
    /// box as the BVH does.
    pub(crate) leaf: [u32; 2],
}

impl Candidate {
    /// `(prim, object, near)`: the candidate without where the BVH keeps it.
    pub fn key(&self) -> (u32, u32, f32) {
        (self.prim, self.object, self.near)
    }
}

/// The candidates of one pyramid query, sorted by [`Candidate::near`]. Reuse one per
/// thread: the query refills it without allocating once it has grown.
#[derive(Clone, Debug, Default)]
pub struct PyramidContents {
    pub(crate) candidates: Vec<Candidate>,
    pub(crate) stack: Vec<(u32, u8)>,
}

impl PyramidContents {
    /// No candidates yet: a buffer for [`crate::Aggregate::query_pyramid`] to fill.
    pub fn new() -> Self {
        Self::default()
    }

    /// Contents made of candidates found before (sorted by [`Candidate::near`]),
    /// such as a saved session's.
    pub fn from_candidates(candidates: Vec<Candidate>) -> Self {
        PyramidContents { candidates, stack: Vec::new() }
    }

    /// The candidate primitives, nearest bound first.
    pub fn candidates(&self) -> &[Candidate] {
        &self.candidates
    }

    /// Whether no primitive may lie in the pyramid.
    pub fn is_empty(&self) -> bool {
        self.candidates.is_empty()
    }

    /// How many candidate primitives there are.
    pub fn len(&self) -> usize {
        self.candidates.len()
    }

    /// The candidates' primitives, in order: the list as a cell keeps it
    /// ([`crate::Aggregate::query_prims_within`] makes it candidates again).
    pub fn prims(&self) -> Vec<u32> {
        self.candidates.iter().map(|c| c.prim).collect()
    }

    /// Keeps the candidates `keep` accepts, in order.
    pub fn retain(&mut self, keep: impl FnMut(&Candidate) -> bool) {
        self.candidates.retain(keep);
    }

    /// Keeps the candidates of the objects `keep` accepts, in order.
    pub fn retain_objects(&mut self, mut keep: impl FnMut(u32) -> bool) {
        self.candidates.retain(|c| keep(c.object));
    }

    /// The distinct objects among the candidates, ascending.
    pub fn objects(&self) -> Vec<u32> {
        let mut o: Vec<u32> = self.candidates.iter().map(|c| c.object).collect();
        o.sort_unstable();
        o.dedup();
        o
    }

    /// The candidate primitive ids, ascending (for comparisons in tests).
    #[cfg(test)]
    pub fn sorted_prims(&self) -> Vec<u32> {
        let mut p: Vec<u32> = self.candidates.iter().map(|c| c.prim).collect();
        p.sort_unstable();
        p
    }

    /// Sorts the candidates a query found, nearest bound first.
    pub(crate) fn finish(&mut self) {
        self.candidates.sort_unstable_by(|a, b| a.near.total_cmp(&b.near).then(a.prim.cmp(&b.prim)));
    }
}
