//! Surfaces: the pieces of a scene that shade continuously, so that an image may
//! blend sample points on one of them but must keep an edge between two.
//!
//! A sphere or a cone is a surface of its own. Polygons and triangles of one
//! material that share a vertex (the same coordinates, bit for bit) are one surface,
//! so a mesh whose faces are separate objects (SPD's fractal mountain, any NFF
//! polyhedron) is still one; smooth triangles (vertex normals) of one material
//! are one surface too, their normals being meant to blend across them.
use crescendo_scene::{Scene, Shape};
use std::collections::HashMap;

/// For each object of `scene` (by index), the surface it belongs to: the smallest
/// index of the objects joined with it.
pub fn surfaces(scene: &Scene) -> Vec<u32> {
    let mut parent: Vec<u32> = (0..scene.objects.len() as u32).collect();
    let mut first_at: HashMap<([u32; 3], u32), u32> = HashMap::new();
    let mut smooth: HashMap<u32, u32> = HashMap::new();
    for (i, object) in scene.objects.iter().enumerate() {
        let i = i as u32;
        let vertices: &[glam::Vec3] = match &object.shape {
            Shape::Polygon { vertices } => vertices,
            Shape::Triangle { vertices, normals } => {
                if normals.is_some() {
                    let first = *smooth.entry(object.material).or_insert(i);
                    join(&mut parent, first, i);
                }
                vertices
            }
            Shape::Sphere { .. } | Shape::Cone { .. } => continue,
        };
        for v in vertices {
            let first = *first_at.entry((v.to_array().map(f32::to_bits), object.material)).or_insert(i);
            join(&mut parent, first, i);
        }
    }
    (0..parent.len() as u32).map(|i| root(&mut parent, i)).collect()
}

fn root(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let up = parent[parent[x as usize] as usize];
        parent[x as usize] = up;
        x = up;
    }
    x
}

/// Joins the sets of `a` and `b` under the smaller root, so the result does not
/// depend on the order of the joins.
fn join(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (root(parent, a), root(parent, b));
    let (lo, hi) = (ra.min(rb), ra.max(rb));
    parent[hi as usize] = lo;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crescendo_scene::Object;
    use glam::Vec3;

    #[test]
    fn faces_sharing_a_vertex_and_a_material_are_one_surface() {
        let tri = |a: [f32; 3], b: [f32; 3], c: [f32; 3]| Shape::Polygon {
            vertices: vec![Vec3::from(a), Vec3::from(b), Vec3::from(c)],
        };
        let mut scene = Scene::default();
        let objects = [
            (tri([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), 0),
            (Shape::Sphere { center: Vec3::ZERO, radius: 1.0, inside: false }, 0),
            (tri([5.0, 5.0, 5.0], [6.0, 5.0, 5.0], [5.0, 6.0, 5.0]), 0),
            // Shares (1, 0, 0) with the first, and (6, 5, 5) with the third: joins both.
            (tri([1.0, 0.0, 0.0], [6.0, 5.0, 5.0], [9.0, 9.0, 9.0]), 0),
            // Shares a vertex but not the material.
            (tri([0.0, 0.0, 0.0], [0.0, 0.0, 7.0], [7.0, 0.0, 0.0]), 1),
        ];
        for (shape, material) in objects {
            scene.objects.push(Object { shape, material });
        }
        assert_eq!(surfaces(&scene), vec![0, 1, 0, 0, 4]);
    }
}
