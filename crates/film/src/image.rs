use crescendo_scene::{Color, Encoding};

/// The most pixels an image may have: 16384 x 16384. A conventional render holds 15
/// bytes a pixel, a session over 40, so beyond this the memory runs out before the
/// image is done; better to say so before any work (and to refuse a checkpoint
/// that claims more).
pub const MAX_PIXELS: u64 = 1 << 28;

/// A linear-RGB image, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Linear RGB per pixel, row-major from the top-left.
    pub pixels: Vec<Color>,
}

impl Image {
    /// A black image of `width` by `height`.
    pub fn new(width: u32, height: u32) -> Self {
        Image { width, height, pixels: vec![Color::ZERO; width as usize * height as usize] }
    }

    /// The colour of pixel `(x, y)`.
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
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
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
        Encoding::Srgb => {
            let table = SrgbTable::get();
            let values: &[f32] = bytemuck::cast_slice(colors);
            for (byte, &v) in out.iter_mut().zip(values) {
                *byte = table.byte(v);
            }
        }
    }
}

/// The sRGB curve's 8-bit values by table, the same bytes as
/// `quantize_with(.., srgb)` without a `powf` a channel (a third of a frame's
/// time in the viewer). The byte is a step function of the value: it rises by one
/// at each of 255 thresholds. The floats in `[0, 1]` fall into buckets by their
/// top bits (exponent and 8 bits of mantissa), narrow enough that each holds at
/// most one threshold: so a value's byte is its bucket's first byte, plus one if
/// it reaches the next threshold.
struct SrgbTable {
    /// The byte of each bucket's first float.
    first: Vec<u8>,
    /// The smallest float whose byte is `k`, for `k` in `0..=255`; then infinity.
    threshold: [f32; 257],
}

/// Bits dropped from a float to name its bucket.
const BUCKET_SHIFT: u32 = 15;

impl SrgbTable {
    fn get() -> &'static SrgbTable {
        static TABLE: std::sync::OnceLock<SrgbTable> = std::sync::OnceLock::new();
        TABLE.get_or_init(SrgbTable::new)
    }

    fn new() -> SrgbTable {
        let byte = |bits: u32| srgb_byte(f32::from_bits(bits));
        let one = 1.0f32.to_bits();
        let mut threshold = [f32::INFINITY; 257];
        threshold[0] = 0.0;
        for (k, t) in threshold.iter_mut().enumerate().take(256).skip(1) {
            // The first float in [0, 1] whose byte reaches k, by bisection over
            // the bits (non-negative floats order as their bits do).
            let (mut lo, mut hi) = (0u32, one);
            while lo < hi {
                let mid = lo + (hi - lo) / 2;
                if byte(mid) as usize >= k { hi = mid } else { lo = mid + 1 }
            }
            *t = f32::from_bits(lo);
        }
        let first = (0..=one >> BUCKET_SHIFT).map(|b| byte(b << BUCKET_SHIFT)).collect();
        SrgbTable { first, threshold }
    }

    #[inline(always)]
    fn byte(&self, v: f32) -> u8 {
        // `max` turns NaN into 0.
        #[allow(clippy::manual_clamp)] // `clamp` would keep NaN
        let v = v.max(0.0).min(1.0);
        let first = self.first[(v.to_bits() >> BUCKET_SHIFT) as usize];
        first + (v >= self.threshold[first as usize + 1]) as u8
    }
}

/// One value through the sRGB curve to 8 bits, as [`quantize_with`] rounds.
fn srgb_byte(v: f32) -> u8 {
    let mut out = [0u8; 3];
    quantize_with(&[Color::splat(v)], &mut out, srgb);
    out[0]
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
    fn the_srgb_table_gives_the_curves_bytes() {
        let table = SrgbTable::get();
        let one = 1.0f32.to_bits();
        // Each bucket holds at most one threshold, or the lookup could not be right.
        for b in 0..one >> BUCKET_SHIFT {
            let (lo, hi) = (b << BUCKET_SHIFT, ((b + 1) << BUCKET_SHIFT) - 1);
            assert!(srgb_byte(f32::from_bits(hi)) - srgb_byte(f32::from_bits(lo)) <= 1, "bucket {b}");
        }
        // Every float within 4096 of a threshold and 16 of a bucket's edge, and every
        // 997th float in [0, 1]: the byte can only come out of order next to a
        // threshold, where the curve's rounding decides it.
        let near = |bits: u32, by: u32| bits.saturating_sub(by)..(bits + by).min(one + 1);
        let thresholds = table.threshold[1..256].iter().flat_map(|t| near(t.to_bits(), 4096));
        let buckets = (0..=one >> BUCKET_SHIFT).flat_map(|b| near(b << BUCKET_SHIFT, 16));
        for bits in thresholds.chain(buckets).chain((0..=one).step_by(997)) {
            let v = f32::from_bits(bits);
            assert_eq!(table.byte(v), srgb_byte(v), "{v:e}");
        }
        for v in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -0.0, -1.0, 2.0, f32::MIN_POSITIVE] {
            assert_eq!(table.byte(v), srgb_byte(v), "{v}");
        }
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
