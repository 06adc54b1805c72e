//! What the width-refinement building blocks cost on real scenes: the pyramid
//! queries of the 16-pixel cells (through the BVH, by brute force, and from the
//! parent's candidates), the inclusion verdicts, and the eye rays of a cell
//! through the BVH or its candidates.
//!
//! `cargo run --release -p crescendo-refine --example cell_timing -- SCENE...`
//! (default: the repository's `scenes/spd/balls.nff.gz`), 512 x 512, one thread.
use crescendo_accel::{Aggregate, Pyramid, PyramidContents, Ray};
use crescendo_refine::{CellSize, Cells, ColorRange, CornerHit, inclusion_test, reconstruct};
use crescendo_tracer::CameraRays;
use glam::{Vec3, Vec3A};
use std::path::{Path, PathBuf};
use std::time::Instant;

fn main() {
    let mut paths: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    if paths.is_empty() {
        paths.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/spd/balls.nff.gz"));
    }
    let (w, h) = (512u32, 512u32);
    for path in paths {
        let name = path.display();
        let scene = match crescendo_scene::load(&path) {
            Ok(scene) => scene,
            Err(e) => {
                eprintln!("cell_timing: {e}");
                std::process::exit(2);
            }
        };
        let aggregate = Aggregate::build(&scene);
        let camera = CameraRays::new(&scene.camera, w, h);
        let eye = camera.eye();
        let cells = Cells::new(w, h, CellSize::pixels(16).unwrap());
        let roots: Vec<_> = cells.leaves().collect();
        let pyramids: Vec<(Pyramid, [Vec3A; 4])> = roots
            .iter()
            .map(|&id| {
                let c = cells.cell(id);
                let dirs = c.corners.map(|p| {
                    let f = cells.film_position(p);
                    camera.direction(f.x, f.y)
                });
                (Pyramid::new(eye, dirs), dirs)
            })
            .collect();
        let mut contents = PyramidContents::new();
        let (mut total, mut max, mut empty) = (0usize, 0usize, 0usize);
        let reps = 5;
        let start = Instant::now();
        for _ in 0..reps {
            (total, max, empty) = (0, 0, 0);
            for (p, _) in &pyramids {
                aggregate.query_pyramid(p, &mut contents);
                total += contents.len();
                max = max.max(contents.len());
                empty += contents.is_empty() as usize;
            }
        }
        let bvh = start.elapsed().as_secs_f64() / reps as f64;
        let start = Instant::now();
        for (p, _) in pyramids.iter().take(64) {
            aggregate.query_pyramid_brute_force(p, &mut contents);
        }
        let brute = start.elapsed().as_secs_f64() / 64.0 * pyramids.len() as f64;

        // The inclusion verdicts, with corner rays traced by the aggregate alone.
        let start = Instant::now();
        let (mut splits, mut covered) = (0, 0);
        for (p, dirs) in &pyramids {
            aggregate.query_pyramid(p, &mut contents);
            let hits = dirs.map(|d| {
                let ray = Ray::new(eye, d, 0.0, f32::INFINITY);
                aggregate.intersect(&ray).map(|hit| {
                    let s = aggregate.surface(&ray, hit);
                    let opaque = !scene.materials[s.material as usize].is_transmitting();
                    CornerHit { prim: hit.prim, t: hit.t, occludes: s.front_face && opaque }
                })
            });
            match inclusion_test(&aggregate, p, &contents, &hits) {
                v if v.splits() => splits += 1,
                crescendo_refine::Inclusion::Covered { .. } => covered += 1,
                _ => {}
            }
        }
        let verdicts = start.elapsed().as_secs_f64();

        // Primary rays: every pixel centre of each cell, BVH against the cell's candidates.
        let (mut t_bvh, mut t_cand, mut agree, mut rays) = (0.0, 0.0, 0usize, 0usize);
        for (k, &id) in roots.iter().enumerate() {
            let c = cells.cell(id);
            aggregate.query_pyramid(&pyramids[k].0, &mut contents);
            let (i0, j0) = (c.x / 8, c.y / 8);
            let ray_list: Vec<Ray> = (j0..(j0 + 16).min(h))
                .flat_map(|j| (i0..(i0 + 16).min(w)).map(move |i| (i, j)))
                .map(|(i, j)| camera.ray(i as f32 + 0.5, j as f32 + 0.5))
                .collect();
            let s = Instant::now();
            let a: Vec<_> = ray_list.iter().map(|r| aggregate.intersect(r).map(|h| h.t)).collect();
            t_bvh += s.elapsed().as_secs_f64();
            let s = Instant::now();
            let b: Vec<_> =
                ray_list.iter().map(|r| aggregate.intersect_candidates(r, &contents).map(|h| h.t)).collect();
            t_cand += s.elapsed().as_secs_f64();
            agree += a.iter().zip(&b).filter(|(x, y)| x == y).count();
            rays += ray_list.len();
        }

        // The children's queries (8-pixel cells): the BVH, or their parent's candidates.
        let mut split = cells.clone();
        let mut children = Vec::new();
        for (k, &id) in roots.iter().enumerate() {
            for child in split.split(id).unwrap().children {
                let dirs = split.cell(child).corners.map(|p| {
                    let f = split.film_position(p);
                    camera.direction(f.x, f.y)
                });
                children.push((k, Pyramid::new(eye, dirs)));
            }
        }
        let parents: Vec<PyramidContents> =
            pyramids.iter().map(|(p, _)| aggregate.pyramid_objects(p.eye(), p.corners())).collect();
        let s = Instant::now();
        for (_, p) in &children {
            aggregate.query_pyramid(p, &mut contents);
        }
        let t_children_bvh = s.elapsed().as_secs_f64();
        let s = Instant::now();
        for (k, p) in &children {
            aggregate.query_pyramid_within(p, &parents[*k], &mut contents);
        }
        let t_children_within = s.elapsed().as_secs_f64();

        println!(
            "{name}: {} prims; {} cells of 16 px at {w}x{h}: pyramid query {:.3} ms total ({:.2} us/cell; brute force {:.1} ms), \
             candidates mean {:.1} max {max}, empty {empty}; verdicts (query + 4 corner rays + rule) {:.3} ms: split {splits}, covered {covered}; \
             primary rays: BVH {:.2} ms, candidates {:.2} ms ({:.2}x), same t {agree}/{rays}; \
             children's queries: BVH {:.2} ms, parent's candidates {:.2} ms ({:.2}x)",
            aggregate.prim_count(),
            pyramids.len(),
            bvh * 1e3,
            bvh * 1e6 / pyramids.len() as f64,
            brute * 1e3,
            total as f64 / pyramids.len() as f64,
            verdicts * 1e3,
            t_bvh * 1e3,
            t_cand * 1e3,
            t_bvh / t_cand,
            t_children_bvh * 1e3,
            t_children_within * 1e3,
            t_children_bvh / t_children_within,
        );
    }

    // Cell operations at 512 x 512: boundary tests and reconstruction, cell 16 and all 1 px.
    for split_to in [128u32, 8, 4] {
        let mut cells = Cells::new(w, h, CellSize::pixels(16).unwrap());
        let start = Instant::now();
        let mut work: Vec<_> = cells.leaves().collect();
        while let Some(id) = work.pop() {
            if cells.cell(id).size > split_to {
                work.extend(cells.split(id).unwrap().children);
            }
        }
        let split_time = start.elapsed().as_secs_f64();
        let colors: Vec<Vec3> = (0..cells.points_len() as u32)
            .map(|p| {
                let f = cells.film_position(p);
                Vec3::new((f.x * 0.1).sin().abs(), (f.y * 0.07).cos().abs(), 0.5)
            })
            .collect();
        let mut out = Vec::new();
        let start = Instant::now();
        let mut homogeneous = 0;
        for id in cells.leaves() {
            cells.boundary_points(id, &mut out);
            let mut range = ColorRange::EMPTY;
            for &p in &out {
                range.add(colors[p as usize]);
            }
            homogeneous += (range.measure() < 0.01) as usize;
        }
        let test_time = start.elapsed().as_secs_f64();
        let start = Instant::now();
        let image = reconstruct(&cells, &colors);
        let rec_time = start.elapsed().as_secs_f64();
        println!(
            "cells of {} px: {} leaves, {} points; splitting {:.2} ms, boundary + homogeneity of every leaf {:.2} ms ({homogeneous} homogeneous), reconstruct {:.2} ms ({} px)",
            CellSize::from_lattice(split_to).unwrap(),
            cells.leaf_count(),
            cells.points_len(),
            split_time * 1e3,
            test_time * 1e3,
            rec_time * 1e3,
            image.len()
        );
    }
}
