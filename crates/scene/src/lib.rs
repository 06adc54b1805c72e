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
mod native_writer;
pub mod nff;
pub mod obj;

pub use error::{Location, SceneError};
pub use model::*;
pub use native_writer::to_native;

use std::io::Read;
use std::path::Path;

/// Loads a scene file, choosing the reader by extension (ignoring a final `.gz`):
/// `.toml` is the native format, anything else is read as NFF.
pub fn load(path: &Path) -> Result<Scene, SceneError> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("").to_ascii_lowercase();
    let name = name.strip_suffix(".gz").unwrap_or(&name);
    if name.ends_with(".toml") { native::load(path) } else { nff::load(path) }
}

/// The largest scene file read (once inflated): 1 GiB, some 30 million primitives.
/// A larger one, or a small `.gz` that inflates past it, is refused before it
/// is read whole.
pub const MAX_FILE_BYTES: u64 = 1 << 30;

/// Reads a whole text file, inflating it first when its name ends in `.gz`.
pub fn read_text(path: &Path) -> Result<String, SceneError> {
    read_text_within(path, MAX_FILE_BYTES)
}

fn read_text_within(path: &Path, most: u64) -> Result<String, SceneError> {
    let file = std::fs::File::open(path).map_err(|e| SceneError::file(path, format!("cannot read: {e}")))?;
    let too_large =
        || SceneError::file(path, format!("larger than the {most} bytes crescendo reads from a scene file"));
    let gz = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("gz"));
    let mut bytes = Vec::new();
    let read = if gz {
        flate2::read::GzDecoder::new(file).take(most + 1).read_to_end(&mut bytes)
    } else {
        if file.metadata().is_ok_and(|m| m.len() > most) {
            return Err(too_large());
        }
        (&file).take(most + 1).read_to_end(&mut bytes)
    };
    read.map_err(|e| match gz {
        true => SceneError::file(path, format!("not a valid gzip file: {e}")),
        false => SceneError::file(path, format!("cannot read: {e}")),
    })?;
    if bytes.len() as u64 > most {
        return Err(too_large());
    }
    String::from_utf8(bytes).map_err(|e| {
        let upto = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        let line = upto.iter().filter(|&&b| b == b'\n').count() + 1;
        let column = upto.iter().rev().take_while(|&&b| b != b'\n').count() + 1;
        SceneError::at(path, line, column, "expected UTF-8 text, found invalid bytes")
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn a_file_or_a_gzip_inflating_past_the_limit_is_refused_before_it_is_read_whole() {
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("big.nff");
        std::fs::write(&plain, vec![b'#'; 5000]).unwrap();
        let bomb = dir.path().join("bomb.nff.gz");
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        gz.write_all(&vec![b' '; 1 << 20]).unwrap();
        std::fs::write(&bomb, gz.finish().unwrap()).unwrap();
        assert!(std::fs::metadata(&bomb).unwrap().len() < 4096, "a small file");
        for path in [&plain, &bomb] {
            let e = read_text_within(path, 4096).unwrap_err().to_string();
            assert!(e.contains("larger than the 4096 bytes crescendo reads"), "{e}");
            assert!(read_text_within(path, 1 << 21).is_ok());
        }
    }
}
