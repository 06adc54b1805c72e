use crescendo_scene::{Color, Encoding};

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
        let encode = |v: f32| -> u8 {
            let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
            let v = match encoding {
                Encoding::Linear => v,
                Encoding::Srgb => srgb(v),
            };
            (v * 255.0 + 0.5) as u8
        };
        // Sized once and written in place: a push per byte costs more than the encoding.
        out.resize(self.pixels.len() * 3, 0);
        for (rgb, c) in out.chunks_exact_mut(3).zip(&self.pixels) {
            rgb.copy_from_slice(&[encode(c.x), encode(c.y), encode(c.z)]);
        }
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
}
