//! What the page may show instead of the image alone: the paper's pictures of
//! where the session looked (the traced sample points, its images 4), of the
//! cells it made, and of how far it is from the final image (its images 2 and 5).
use crate::quality::{Final, difference};
use crescendo_film::{Encoding, Image, Rgb8Image};
use crescendo_scene::Color;
use crescendo_session::Session;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Overlay {
    /// The image.
    #[default]
    Image,
    /// The image dimmed, every traced point a white pixel over it.
    Points,
    /// The image with the leaf cells' top and left edges drawn, cells a pixel
    /// wide or more.
    Cells,
    /// `|final - image|`, scaled by [`crate::quality::DIFFERENCE_SCALE`], once the
    /// final image is known at the depth in force; the image until then.
    Difference,
}

/// The image the page shows with `overlay`, in 8 bits, into `out`; `image` is the
/// session's image as the page shows it, `final_image` the final one at the depth
/// in force, if known.
pub fn draw(
    session: &Session,
    overlay: Overlay,
    encoding: Encoding,
    image: &Rgb8Image,
    final_image: Option<&Final>,
    out: &mut Rgb8Image,
) {
    out.resize(image.width, image.height);
    let drawn = match (overlay, final_image) {
        (Overlay::Image, _) | (Overlay::Difference, None) => return out.bytes.copy_from_slice(&image.bytes),
        (Overlay::Difference, Some(f)) => return out.bytes = difference(f, &image.bytes, (image.width, image.height)),
        (Overlay::Points, _) => session.points_image(&session.image()),
        (Overlay::Cells, _) => {
            let mut drawn = session.image();
            if let Some(lattice) = session.lattice() {
                draw_cells(&mut drawn, lattice);
            }
            drawn
        }
    };
    drawn.to_rgb8_into(encoding, &mut out.bytes);
}

fn draw_cells(image: &mut Image, lattice: &crescendo_refine::Lattice) {
    let (w, h) = (image.width as i64, image.height as i64);
    let line = Color::new(1.0, 0.84, 0.3);
    for leaf in lattice.leaves() {
        let (lo, hi) = lattice.film_rect(leaf);
        if hi.x - lo.x < 1.0 {
            continue;
        }
        let (x0, y0, x1, y1) = (lo.x.floor() as i64, lo.y.floor() as i64, hi.x.floor() as i64, hi.y.floor() as i64);
        for x in x0.max(0)..x1.min(w) {
            if (0..h).contains(&y0) {
                image.pixels[(y0 * w + x) as usize] = line;
            }
        }
        for y in y0.max(0)..y1.min(h) {
            if (0..w).contains(&x0) {
                image.pixels[(y * w + x0) as usize] = line;
            }
        }
    }
}
