//! The scene: what a scene file describes, independent of how it is traced.
//!
//! A [`Scene`] is plain data — a camera, lights, materials and shapes — read from
//! NFF ([`nff`]) or crescendo's native TOML format ([`native`], which can pull in
//! Wavefront OBJ meshes through [`obj`]). Any of these may be gzip-compressed
//! (`scene.nff.gz`). The acceleration structure and the tracer only see this model.

mod error;
mod geometry;
mod model;
pub mod native;
pub mod nff;
pub mod obj;

pub use error::{Location, SceneError};
pub use model::*;

use std::io::Read;
use std::path::Path;

/// Loads a scene file, choosing the reader by extension (ignoring a final `.gz`):
/// `.toml` is the native format, anything else is read as NFF.
pub fn load(path: &Path) -> Result<Scene, SceneError> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("").to_ascii_lowercase();
    let name = name.strip_suffix(".gz").unwrap_or(&name);
    if name.ends_with(".toml") { native::load(path) } else { nff::load(path) }
}

/// Reads a whole text file, inflating it first when its name ends in `.gz`.
pub fn read_text(path: &Path) -> Result<String, SceneError> {
    let bytes = std::fs::read(path).map_err(|e| SceneError::file(path, format!("cannot read: {e}")))?;
    let bytes = if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("gz")) {
        let mut out = Vec::new();
        flate2::read::GzDecoder::new(&bytes[..])
            .read_to_end(&mut out)
            .map_err(|e| SceneError::file(path, format!("not a valid gzip file: {e}")))?;
        out
    } else {
        bytes
    };
    String::from_utf8(bytes).map_err(|e| {
        let upto = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        let line = upto.iter().filter(|&&b| b == b'\n').count() + 1;
        let column = upto.iter().rev().take_while(|&&b| b != b'\n').count() + 1;
        SceneError::at(path, line, column, "expected UTF-8 text, found invalid bytes")
    })
}
