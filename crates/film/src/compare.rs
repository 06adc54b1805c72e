//! How far one image is from another: RMSE, PSNR and NVIDIA's FLIP, and the
//! scaled difference image the paper shows (its images 2 and 5).
use crate::image::Image;
use crescendo_scene::{Color, Encoding};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Differences over 8-bit displayed values, as a person would see the two images.
/// In JSON an infinite PSNR is the string `"inf"`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// Root mean square error over all channels, in `[0, 1]` units.
    pub rmse: f64,
    /// Peak signal-to-noise ratio in dB (infinite for equal images).
    #[serde(serialize_with = "finite_or_inf", deserialize_with = "finite_or_inf_back")]
    pub psnr: f64,
    /// Mean of FLIP's per-pixel error map, `0` equal, `1` as different as can be.
    pub flip: f64,
}

/// JSON has no infinity: `"inf"` stands for it where the format is human-readable;
/// others (a checkpoint's postcard) take the `f64` as it is.
fn finite_or_inf<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_finite() || !s.is_human_readable() { s.serialize_f64(*v) } else { s.serialize_str("inf") }
}

/// [`finite_or_inf`]'s value read back.
fn finite_or_inf_back<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    if !d.is_human_readable() {
        return f64::deserialize(d);
    }
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Json {
        Number(f64),
        Name(String),
    }
    match Json::deserialize(d)? {
        Json::Number(v) => Ok(v),
        Json::Name(name) if name == "inf" => Ok(f64::INFINITY),
        Json::Name(name) => Err(serde::de::Error::custom(format!("expected a number or \"inf\", found \"{name}\""))),
    }
}

/// Compares `test` against `reference`, both 8-bit RGB of the same size.
pub fn compare_rgb8(reference: &[u8], test: &[u8], width: u32, height: u32) -> Comparison {
    let mse = mse_rgb8(reference, test);
    Comparison { rmse: mse.sqrt(), psnr: psnr_of(mse), flip: flip_rgb8(reference, test, width, height) }
}

/// The PSNR of `test` against `reference`, both 8-bit RGB of the same size: a pass
/// over the bytes, where FLIP ([`compare_rgb8`]) costs far more.
pub fn psnr_rgb8(reference: &[u8], test: &[u8]) -> f64 {
    psnr_of(mse_rgb8(reference, test))
}

/// The mean of FLIP's per-pixel error map of `test` against `reference`.
fn flip_rgb8(reference: &[u8], test: &[u8], width: u32, height: u32) -> f64 {
    let map = nv_flip::flip(
        nv_flip::FlipImageRgb8::with_data(width, height, reference),
        nv_flip::FlipImageRgb8::with_data(width, height, test),
        nv_flip::DEFAULT_PIXELS_PER_DEGREE,
    );
    let errors = map.to_vec();
    errors.iter().map(|&e| e as f64).sum::<f64>() / errors.len().max(1) as f64
}

/// Mean squared error over all channels, in `[0, 1]` units.
fn mse_rgb8(reference: &[u8], test: &[u8]) -> f64 {
    assert_eq!(reference.len(), test.len());
    let sum: f64 = reference
        .iter()
        .zip(test)
        .map(|(&a, &b)| {
            let d = (a as f64 - b as f64) / 255.0;
            d * d
        })
        .sum();
    sum / reference.len().max(1) as f64
}

fn psnr_of(mse: f64) -> f64 {
    if mse == 0.0 { f64::INFINITY } else { 10.0 * (1.0 / mse).log10() }
}

/// Compares two linear images as they would be written with `encoding`.
pub fn compare(reference: &Image, test: &Image, encoding: Encoding) -> Comparison {
    compare_rgb8(&reference.to_rgb8(encoding), &test.to_rgb8(encoding), reference.width, reference.height)
}

/// How many pixels of two 8-bit RGB images differ by more than `threshold` in
/// some channel.
pub fn pixels_off(a: &[u8], b: &[u8], threshold: u8) -> usize {
    a.chunks_exact(3)
        .zip(b.chunks_exact(3))
        .filter(|(p, q)| p.iter().zip(*q).any(|(x, y)| x.abs_diff(*y) > threshold))
        .count()
}

/// `|a - b| * scale` per channel, from 8-bit values, as an image to look at.
pub fn difference_rgb8(a: &[u8], b: &[u8], width: u32, height: u32, scale: f32) -> Image {
    let mut image = Image::new(width, height);
    for (px, (p, q)) in image.pixels.iter_mut().zip(a.chunks_exact(3).zip(b.chunks_exact(3))) {
        let d = |k: usize| (p[k] as f32 - q[k] as f32).abs() / 255.0 * scale;
        *px = Color::new(d(0), d(1), d(2));
    }
    image
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixels_off_counts_pixels_whose_largest_channel_difference_exceeds_the_threshold() {
        let a = [10, 10, 10, 10, 10, 10, 10, 10, 10];
        let b = [18, 10, 10, 10, 1, 10, 10, 10, 10];
        assert_eq!(pixels_off(&a, &b, 8), 1);
        assert_eq!(pixels_off(&a, &b, 7), 2);
        assert_eq!(pixels_off(&a, &a, 0), 0);
    }

    #[test]
    fn equal_images_have_no_error_and_different_ones_do() {
        let a: Vec<u8> = (0..32 * 32 * 3).map(|i| (i % 251) as u8).collect();
        let same = compare_rgb8(&a, &a, 32, 32);
        assert_eq!((same.rmse, same.flip), (0.0, 0.0));
        assert!(same.psnr.is_infinite());
        let mut b = a.clone();
        for v in b.iter_mut().step_by(7) {
            *v = v.wrapping_add(64);
        }
        let c = compare_rgb8(&a, &b, 32, 32);
        assert!(c.rmse > 0.0 && c.psnr < 30.0 && c.flip > 0.0 && c.flip <= 1.0, "{c:?}");
    }

    #[test]
    fn psnr_of_a_uniform_offset_is_exact() {
        let a = vec![100u8; 16 * 16 * 3];
        let b = vec![110u8; 16 * 16 * 3];
        let c = compare_rgb8(&a, &b, 16, 16);
        assert!((c.rmse - 10.0 / 255.0).abs() < 1e-12);
        assert!((c.psnr - 20.0 * (255.0f64 / 10.0).log10()).abs() < 1e-9);
    }

    #[test]
    fn difference_is_scaled() {
        let d = difference_rgb8(&[10, 20, 30], &[20, 20, 0], 1, 1, 4.0);
        assert!((d.pixels[0] - Color::new(40.0 / 255.0, 0.0, 120.0 / 255.0)).abs().max_element() < 1e-6);
    }
}
