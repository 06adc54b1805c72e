//! `crescendo surfaces`: the surfaces `reconstruct=edges` keeps an edge between,
//! as an image: to see why a cell is mixed, and for studies of the rule
//! (`bench/oracle-split.py --surfaces`).
use crate::args::{BounceArg, SurfacesArgs};
use crate::load::{check_memory, image_size, load_scene, memory_limit};
use crescendo_accel::Aggregate;
use crescendo_film::{Rgb8Image, png_bytes, write_atomically};
use crescendo_refine::edges::{BACKGROUND, Label, Surfaces, UNPROBED};
use crescendo_tracer::{CameraRays, Meets, TraceOptions, Tracer};
use rayon::prelude::*;

pub fn run(args: SurfacesArgs) -> Result<(), String> {
    if !args.output.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) {
        return Err(format!("{}: expected an output ending in .png", args.output.display()));
    }
    let loaded = load_scene(&args.scene)?;
    let (width, height) = image_size(args.size, &loaded)?;
    // A label, its colour, and the encoded PNG at most as large again.
    check_memory((width, height), memory_limit(None), |w, h| w as u64 * h as u64 * (4 + 3 + 3))?;
    let aggregate = Aggregate::build(&loaded.scene);
    let tracer = Tracer::new(&loaded.scene, &aggregate, TraceOptions::default());
    let of_object = crescendo_accel::surfaces(&loaded.scene);
    let surfaces = Surfaces { aggregate: &aggregate, of_object: &of_object };
    let camera = CameraRays::new(&loaded.scene.camera, width, height);
    let ray = |x: u32, y: u32| camera.ray(x as f32 + 0.5, y as f32 + 0.5);
    let labels = match args.bounce {
        None => label_pixels((width, height), |x, y| surfaces.of_ray(&ray(x, y))),
        Some(what) => {
            let (lights, mirrors) = match what {
                BounceArg::All => (true, true),
                BounceArg::Shadows => (true, false),
                BounceArg::Mirrors => (false, true),
            };
            label_pixels((width, height), |x, y| bounce_label(&tracer, &surfaces, &ray(x, y), lights, mirrors))
        }
    };
    let distinct = labels.iter().copied().collect::<std::collections::HashSet<_>>().len();
    let bytes = labels.iter().flat_map(|&l| colour(l)).collect();
    let png = png_bytes(&Rgb8Image { width, height, bytes })
        .map_err(|e| format!("{}: cannot encode: {e}", args.output.display()))?;
    write_atomically(&args.output, |tmp| std::fs::write(tmp, &png))
        .map_err(|e| format!("{}: cannot write: {e}", args.output.display()))?;
    eprintln!("{}: {width}x{height}, {distinct} surfaces seen -> {}", loaded.name, args.output.display());
    Ok(())
}

/// Per pixel (row-major), `label` of it, the rows in parallel.
fn label_pixels((width, height): (u32, u32), label: impl Fn(u32, u32) -> Label + Sync) -> Vec<Label> {
    (0..height).into_par_iter().flat_map_iter(|y| (0..width).map(move |x| (x, y))).map(|(x, y)| label(x, y)).collect()
}

/// Like the eye ray's surface, but telling apart also the lights its hit sees
/// (`lights`) and the surfaces its reflected and transmitted rays meet (`mirrors`)
/// ([`crescendo_tracer::Bounce`]): a study of edges that are shadows and
/// reflections. Labels are hashes, so two of them may, rarely, be one.
fn bounce_label(
    tracer: &Tracer,
    surfaces: &Surfaces,
    ray: &crescendo_accel::Ray,
    lights: bool,
    mirrors: bool,
) -> Label {
    let Some(hit) = tracer.aggregate.intersect(ray) else { return BACKGROUND };
    let bounce = tracer.bounce(ray, hit);
    // No ray, and a ray that met nothing, are told apart.
    let of = |meets: Meets| match (mirrors, meets) {
        (false, _) => 0,
        (true, Meets::NoRay) => u64::MAX,
        (true, Meets::Nothing) => 0,
        (true, Meets::Prim(p)) => surfaces.of_prim(p) as u64,
    };
    let seen = if lights { bounce.lights } else { 0 };
    let key = [surfaces.of_prim(hit.prim) as u64, seen, of(bounce.reflected), of(bounce.transmitted)];
    let bytes: Vec<u8> = key.iter().flat_map(|k| k.to_le_bytes()).collect();
    (xxhash_rust::xxh3::xxh3_64(&bytes) as u32).clamp(1, UNPROBED - 1)
}

/// A label as a colour: its low 24 bits times an odd number, modulo 2^24, which
/// is one to one (neighbouring surfaces get far-apart colours) and keeps the
/// background (0) black. Labels past 2^24 share colours with lower ones.
fn colour(label: u32) -> [u8; 3] {
    let c = (label & 0xff_ffff).wrapping_mul(0x9e_3779) & 0xff_ffff;
    [(c >> 16) as u8, (c >> 8) as u8, c as u8]
}

#[cfg(test)]
mod tests {
    use super::colour;

    #[test]
    fn distinct_labels_get_distinct_colours_and_the_background_is_black() {
        assert_eq!(colour(0), [0, 0, 0]);
        let mut seen = std::collections::HashSet::new();
        assert!((0..1 << 16).all(|l| seen.insert(colour(l))));
    }
}
