//! The film: a linear-RGB image and how it leaves the program.
//!
//! PNG is 8-bit, either with the values written straight ([`Encoding::Linear`],
//! as SPD's reference images hold them) or sRGB-encoded; EXR is always linear,
//! 16- or 32-bit float. Every file is written atomically: to a temporary file
//! beside the target, then renamed, so a failed or interrupted write never
//! leaves a partial image behind; [`BackgroundWriter`] does it on a thread of its own.
#![warn(missing_docs)]

mod background;
pub mod compare;
pub mod direct;
mod image;
mod tagged;
mod window;
mod write;

pub use crate::image::{Image, MAX_PIXELS, Rgb8Image, quantize};
pub use background::{BackgroundWriter, Written};
pub use crescendo_scene::Encoding;
pub use tagged::{read_tagged_exr, write_tagged_exr};
pub use window::Window;
pub use write::{
    ExrPrecision, OutputFormat, exr_bytes, png_bytes, remove_stale_temporaries, write_atomically, write_atomically_for,
    write_image,
};
