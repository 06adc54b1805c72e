//! What the page may show instead of the image alone: the paper's pictures of
//! where the session looked (the traced sample points, its images 4) and of the
//! cells it made.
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
}

/// The image the page shows with `overlay`, in 8 bits.
pub fn draw(session: &mut Session, overlay: Overlay, encoding: Encoding, out: &mut Rgb8Image) {
    let image = match overlay {
        Overlay::Image => return session.rgb8_into(encoding, out),
        Overlay::Points => session.points_image(&session.image()),
        Overlay::Cells => {
            let mut image = session.image();
            if let Some(cells) = session.cells() {
                draw_cells(&mut image, cells);
            }
            image
        }
    };
    out.resize(image.width, image.height);
    image.to_rgb8_into(encoding, &mut out.bytes);
}

fn draw_cells(image: &mut Image, cells: &crescendo_refine::Cells) {
    let (w, h) = (image.width as i64, image.height as i64);
    let line = Color::new(1.0, 0.84, 0.3);
    for id in cells.leaves() {
        let (lo, hi) = cells.cell(id).film_rect();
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
