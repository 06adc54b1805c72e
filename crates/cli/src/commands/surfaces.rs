//! `crescendo surfaces`: the surfaces `reconstruct=edges` keeps an edge between,
//! as an image: to see why a cell is mixed, and for studies of the rule
//! (`bench/oracle-split.py --surfaces`).
use crate::args::{Bounce, SurfacesArgs};
use crate::load::{check_memory, image_size, load_scene, memory_limit};
use crescendo_accel::Aggregate;
use crescendo_film::{Rgb8Image, png_bytes, write_atomically};
use crescendo_session::{BounceParts, Window, bounce_labels, surface_labels};
use crescendo_tracer::{TraceOptions, Tracer};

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
    let window = Window::whole(width, height);
    let labels = match args.bounce {
        None => surface_labels(&tracer, window),
        Some(what) => {
            let (lights, secondary) = match what {
                Bounce::All => (true, true),
                Bounce::Shadows => (true, false),
                Bounce::Mirrors => (false, true),
            };
            bounce_labels(&tracer, window, BounceParts { lights, secondary })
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
