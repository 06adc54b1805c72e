use crate::args::DiffArgs;
use crescendo_film::compare::{compare_rgb8, difference_rgb8};
use crescendo_film::{Encoding, OutputFormat, write_image};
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
    if let Some(out) = &args.output {
        let format = OutputFormat::from_path(out, Encoding::Linear, Default::default())
            .ok_or_else(|| format!("{}: expected an output ending in .png or .exr", out.display()))?;
        let d = difference_rgb8(a.as_raw(), b.as_raw(), w, h, args.scale);
        write_image(&d, out, format).map_err(|e| format!("{}: cannot write: {e}", out.display()))?;
    }
    if args.json {
        let psnr = if c.psnr.is_finite() { serde_json::json!(c.psnr) } else { serde_json::json!("inf") };
        println!("{}", serde_json::json!({ "rmse": c.rmse, "psnr": psnr, "flip": c.flip }));
    } else {
        println!("rmse {:.6}  psnr {:.2} dB  flip {:.6}", c.rmse, c.psnr, c.flip);
    }
    Ok(())
}
