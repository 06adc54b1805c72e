use crate::args::DiffArgs;
use crescendo_film::compare::{compare_rgb8, difference_rgb8, pixels_off};
use crescendo_film::{Encoding, Image, OutputFormat, write_image};
use crescendo_scene::Color;
use std::path::Path;

fn read_rgb8(path: &Path) -> Result<image::RgbImage, String> {
    image::open(path).map(|i| i.to_rgb8()).map_err(|e| format!("{}: cannot read image: {e}", path.display()))
}

pub fn run(args: DiffArgs) -> Result<(), String> {
    let a = read_rgb8(&args.a)?;
    let b = read_rgb8(&args.b)?;
    if a.dimensions() != b.dimensions() {
        return Err(format!(
            "{}: expected an image of {}x{} like {}, found {}x{}",
            args.b.display(),
            a.width(),
            a.height(),
            args.a.display(),
            b.width(),
            b.height()
        ));
    }
    let (w, h) = a.dimensions();
    let c = compare_rgb8(a.as_raw(), b.as_raw(), w, h);
    let off = pixels_off(a.as_raw(), b.as_raw(), args.off);
    let difference = difference_rgb8(a.as_raw(), b.as_raw(), w, h, args.scale);
    if let Some(out) = &args.output {
        let format = OutputFormat::from_path(out, Encoding::Linear, Default::default())
            .ok_or_else(|| format!("{}: expected an output ending in .png or .exr", out.display()))?;
        write_image(&difference, out, format).map_err(|e| format!("{}: cannot write: {e}", out.display()))?;
    }
    if let Some(out) = &args.montage {
        let d = difference.to_rgb8(Encoding::Linear);
        let mut side = image::RgbImage::new(3 * w, h);
        for (k, img) in [a.as_raw(), b.as_raw(), &d].into_iter().enumerate() {
            let part = image::RgbImage::from_raw(w, h, img.to_vec()).expect("sizes match");
            image::imageops::replace(&mut side, &part, (k as u32 * w) as i64, 0);
        }
        let image = Image {
            width: 3 * w,
            height: h,
            pixels: side.pixels().map(|p| Color::new(p[0] as f32, p[1] as f32, p[2] as f32) / 255.0).collect(),
        };
        write_image(&image, out, OutputFormat::Png(Encoding::Linear))
            .map_err(|e| format!("{}: cannot write: {e}", out.display()))?;
    }
    if args.json {
        let mut json = serde_json::to_value(c).expect("a comparison serializes");
        json["off"] = off.into();
        json["off_threshold"] = args.off.into();
        println!("{json}");
    } else {
        println!("rmse {:.6}  psnr {:.2} dB  flip {:.6}  off {off} (> {})", c.rmse, c.psnr, c.flip, args.off);
    }
    Ok(())
}
