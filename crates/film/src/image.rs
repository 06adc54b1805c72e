use crescendo_scene::{Color, Encoding};

/// The most pixels an image may have: 16384 x 16384. A conventional render holds 15
/// bytes a pixel, a session over 40, so beyond this the memory runs out before the
/// image is done; better to say so before any work (and to refuse a checkpoint
/// that claims more).
pub const MAX_PIXELS: u64 = 1 << 28;

/// A linear-RGB image, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<Color>,
}

impl Image {
    pub fn new(width: u32, height: u32) -> Self {
        Image { width, height, pixels: vec![Color::ZERO; width as usize * height as usize] }
    }

    pub fn get(&self, x: u32, y: u32) -> Color {
        self.pixels[y as usize * self.width as usize + x as usize]
    }

    /// 8-bit RGB, clamped to `[0, 1]` and rounded.
    pub fn to_rgb8(&self, encoding: Encoding) -> Vec<u8> {
        let mut out = Vec::new();
        self.to_rgb8_into(encoding, &mut out);
        out
    }

    /// [`Image::to_rgb8`] written over `out`, reusing its buffer.
    pub fn to_rgb8_into(&self, encoding: Encoding, out: &mut Vec<u8>) {
        // Sized once and written in place: a push per byte costs more than the encoding.
        out.resize(self.pixels.len() * 3, 0);
        quantize(&self.pixels, encoding, out);
    }
}

/// An image as a PNG holds it: 8-bit RGB, rows top to bottom.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Rgb8Image {
    pub width: u32,
    pub height: u32,
    /// R, G, B of each pixel in turn.
    pub bytes: Vec<u8>,
}

impl Rgb8Image {
    /// Sizes the image, reusing its buffer; the bytes are left to be overwritten.
    pub fn resize(&mut self, width: u32, height: u32) {
        let len = width as usize * height as usize * 3;
        (self.width, self.height) = (width, height);
        if self.bytes.len() != len {
            // A fresh zeroed buffer comes from the allocator untouched: its pages
            // are first written by whoever fills it.
            self.bytes = vec![0; len];
        }
    }
}

/// `colors` clamped to `[0, 1]` and rounded to 8 bits a channel into `out`
/// (three bytes a colour), sRGB-encoded first if asked.
pub fn quantize(colors: &[Color], encoding: Encoding, out: &mut [u8]) {
    assert_eq!(out.len(), colors.len() * 3, "three bytes a colour");
    match encoding {
        Encoding::Linear => quantize_with(colors, out, |v| v),
        Encoding::Srgb => quantize_with(colors, out, srgb),
    }
}

/// Each channel clamped to `[0, 1]` (NaN to 0), through `curve`, rounded to 8 bits:
/// one flat loop with no branch, which the compiler vectorises.
#[inline(always)]
fn quantize_with(pixels: &[Color], out: &mut [u8], curve: impl Fn(f32) -> f32) {
    let values: &[f32] = bytemuck::cast_slice(pixels);
    for (byte, &v) in out.iter_mut().zip(values) {
        // `max` turns NaN into 0, so `x` is in [0.5, 255.5]. Its integer part,
        // plus 2^23, is a float whose low mantissa bits are that integer: the
        // same byte `x as u8` gives, without a conversion that does not vectorise.
        #[allow(clippy::manual_clamp)] // `clamp` would keep NaN
        let x = curve(v.max(0.0).min(1.0)) * 255.0 + 0.5;
        *byte = (x.floor() + 8_388_608.0).to_bits() as u8;
    }
}

/// The sRGB transfer curve (IEC 61966-2-1).
fn srgb(v: f32) -> f32 {
    if v <= 0.003_130_8 { 12.92 * v } else { 1.055 * v.powf(1.0 / 2.4) - 0.055 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_writes_values_straight_and_srgb_brightens_midtones() {
        let mut img = Image::new(2, 1);
        img.pixels[0] = Color::new(0.5, 0.0, 1.0);
        img.pixels[1] = Color::new(2.0, -1.0, f32::NAN);
        assert_eq!(img.to_rgb8(Encoding::Linear), vec![128, 0, 255, 255, 0, 0]);
        assert_eq!(img.to_rgb8(Encoding::Srgb)[0], 188);
    }

    #[test]
    fn the_vectorised_rounding_gives_the_bytes_of_a_plain_conversion() {
        // Every 8-bit boundary and its neighbouring floats, and a dense sweep.
        let mut values: Vec<f32> = (0..=510).map(|k| k as f32 / 510.0).collect();
        values.extend(
            values
                .clone()
                .iter()
                .flat_map(|&v| [f32::from_bits(v.to_bits().saturating_sub(1)), f32::from_bits(v.to_bits() + 1)]),
        );
        values.extend((0..100_000).map(|k| k as f32 / 90_000.0 - 0.05));
        values.extend([f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -0.0]);
        let image =
            Image { width: values.len() as u32, height: 1, pixels: values.iter().map(|&v| Color::splat(v)).collect() };
        for encoding in [Encoding::Linear, Encoding::Srgb] {
            let bytes = image.to_rgb8(encoding);
            for (k, &v) in values.iter().enumerate() {
                let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
                let v = if encoding == Encoding::Srgb { srgb(v) } else { v };
                let expected = (v * 255.0 + 0.5) as u8;
                assert_eq!(bytes[3 * k..3 * k + 3], [expected; 3], "{encoding:?} {}", values[k]);
            }
        }
    }
}
