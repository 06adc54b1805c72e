//! The scene: what a scene file describes, independent of how it is traced.
//!
//! A [`Scene`] is plain data — a camera, lights, materials and shapes — read from
//! NFF ([`nff`]) or crescendo's native TOML format ([`native`], which can pull in
//! Wavefront OBJ meshes through [`obj`]). Any of these may be gzip-compressed
//! (`scene.nff.gz`). The acceleration structure and the tracer only see this model.
#![warn(missing_docs)]

mod error;
mod geometry;
mod model;
pub mod native;
mod native_writer;
pub mod nff;
pub mod obj;

pub use error::{Location, SceneError, without_excerpt};
pub use geometry::MAX_REACH;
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

/// Reads a whole text file, inflating it first when its name ends in `.gz`
/// (every member of a multi-member gzip, as `cat a.gz b.gz`, bgzip and `gzip
/// -c >>` make). A leading UTF-8 byte-order mark is dropped.
pub fn read_text(path: &Path) -> Result<String, SceneError> {
    read_text_within(path, MAX_FILE_BYTES)
}

/// The longest line [`TextLines`] reads: a longer one (a binary file without line
/// ends) is refused rather than held whole.
pub const MAX_LINE_BYTES: usize = 1 << 20;

/// A text file read a line at a time, with [`read_text`]'s checks (its size limit,
/// gzip, UTF-8 without NUL, a leading byte-order mark dropped): for a reader that
/// needs each line once, so that a big file is never held whole.
pub struct TextLines {
    source: std::io::BufReader<Box<dyn Read>>,
    path: std::path::PathBuf,
    gz: bool,
    line: usize,
    read: u64,
    buffer: Vec<u8>,
}

/// Opens `path` to be read line by line (see [`TextLines`]).
pub fn read_lines(path: &Path) -> Result<TextLines, SceneError> {
    let (source, gz) = open_text(path, MAX_FILE_BYTES)?;
    Ok(TextLines {
        source: std::io::BufReader::with_capacity(PIECE, source),
        path: path.to_owned(),
        gz,
        line: 0,
        read: 0,
        buffer: Vec::new(),
    })
}

impl TextLines {
    /// The file being read.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The next line, without its `\n` or `\r\n`, and its number (from 1); `None`
    /// after the last.
    pub fn next_line(&mut self) -> Result<Option<(usize, &str)>, SceneError> {
        use std::io::BufRead;
        self.buffer.clear();
        let limit = MAX_LINE_BYTES as u64 + 1;
        let n = loop {
            match (&mut self.source).take(limit).read_until(b'\n', &mut self.buffer) {
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                other => break other,
            }
        };
        let n = n.map_err(|e| read_failed(&self.path, self.gz, e))?;
        if n == 0 {
            return Ok(None);
        }
        self.line += 1;
        self.read += n as u64;
        if self.read > MAX_FILE_BYTES {
            return Err(too_large(&self.path, MAX_FILE_BYTES));
        }
        let mut bytes = &self.buffer[..];
        if let Some(rest) = bytes.strip_suffix(b"\n") {
            bytes = rest.strip_suffix(b"\r").unwrap_or(rest);
        } else if n as u64 == limit {
            let message = format!("a line longer than {MAX_LINE_BYTES} bytes (not a text file?)");
            return Err(SceneError::at(&self.path, self.line, 1, message));
        }
        if self.line == 1 {
            bytes = bytes.strip_prefix("\u{feff}".as_bytes()).unwrap_or(bytes);
        }
        match valid_prefix(bytes, true) {
            Ok(_) => Ok(Some((self.line, std::str::from_utf8(bytes).expect("checked")))),
            Err(at) => {
                let line = not_text(&self.path, bytes, at);
                let column = line.location.as_ref().map_or(1, |l| l.column);
                Err(SceneError::at(&self.path, self.line, column, line.message))
            }
        }
    }
}

fn too_large(path: &Path, most: u64) -> SceneError {
    SceneError::file(path, format!("larger than the {most} bytes crescendo reads from a scene file"))
}

/// `path` opened to be read, through gzip when its name ends in `.gz`, and
/// whether it is: a plain file larger than `most` is refused before any of it is
/// read (a gzip file's size says nothing of what it inflates to).
fn open_text(path: &Path, most: u64) -> Result<(Box<dyn Read>, bool), SceneError> {
    let file = std::fs::File::open(path).map_err(|e| SceneError::file(path, format!("cannot read: {e}")))?;
    let gz = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("gz"));
    if !gz && file.metadata().is_ok_and(|m| m.is_file() && m.len() > most) {
        return Err(too_large(path, most));
    }
    let source: Box<dyn Read> = if gz { Box::new(flate2::read::MultiGzDecoder::new(file)) } else { Box::new(file) };
    Ok((source, gz))
}

/// A read of `path` that failed: a gzip file's error is most likely its data's.
fn read_failed(path: &Path, gz: bool, e: std::io::Error) -> SceneError {
    match gz {
        true => SceneError::file(path, format!("not a valid gzip file: {e}")),
        false => SceneError::file(path, format!("cannot read: {e}")),
    }
}

/// What is read at a time: invalid UTF-8 or a NUL byte (a binary file,
/// `/dev/zero`, a bomb of zeros) is refused in the piece it is found in, before
/// the rest is read.
const PIECE: usize = 1 << 16;

fn read_text_within(path: &Path, most: u64) -> Result<String, SceneError> {
    let (mut source, gz) = open_text(path, most)?;
    let mut bytes = Vec::new();
    // Bytes before `checked` are valid UTF-8 without NUL.
    let mut checked = 0;
    loop {
        let start = bytes.len();
        bytes.resize(start + PIECE, 0);
        let n = loop {
            match source.read(&mut bytes[start..]) {
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                other => break other,
            }
        };
        let n = n.map_err(|e| read_failed(path, gz, e))?;
        bytes.truncate(start + n);
        if bytes.len() as u64 > most {
            return Err(too_large(path, most));
        }
        checked += valid_prefix(&bytes[checked..], n == 0).map_err(|at| not_text(path, &bytes, checked + at))?;
        if n == 0 {
            break;
        }
    }
    let text = String::from_utf8(bytes).expect("checked piece by piece");
    Ok(match text.strip_prefix('\u{feff}') {
        Some(rest) => rest.to_owned(),
        None => text,
    })
}

/// How many of `bytes` are valid UTF-8 without NUL, leaving out a character cut
/// at the end unless `last`; `Err` with the offset of the first bad byte.
fn valid_prefix(bytes: &[u8], last: bool) -> Result<usize, usize> {
    let upto = match std::str::from_utf8(bytes) {
        Ok(_) => bytes.len(),
        Err(e) if e.error_len().is_none() && !last => e.valid_up_to(),
        Err(e) => return Err(first_nul(&bytes[..e.valid_up_to()]).unwrap_or(e.valid_up_to())),
    };
    match first_nul(&bytes[..upto]) {
        Some(at) => Err(at),
        None => Ok(upto),
    }
}

fn first_nul(bytes: &[u8]) -> Option<usize> {
    bytes.iter().position(|&b| b == 0)
}

/// The error for a bad byte at `at`: its line and column.
fn not_text(path: &Path, bytes: &[u8], at: usize) -> SceneError {
    let upto = &bytes[..at];
    let line = upto.iter().filter(|&&b| b == b'\n').count() + 1;
    let line_start = upto.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let column = String::from_utf8_lossy(&upto[line_start..]).chars().count() + 1;
    let found = if bytes[at] == 0 { "a NUL byte (a binary file?)" } else { "invalid bytes" };
    SceneError::at(path, line, column, format!("expected UTF-8 text, found {found}"))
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

    fn gzip(text: &[u8]) -> Vec<u8> {
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        gz.write_all(text).unwrap();
        gz.finish().unwrap()
    }

    #[test]
    fn every_member_of_a_multi_member_gzip_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("two.nff.gz");
        std::fs::write(&path, [gzip(b"first\n"), gzip(b"second\n")].concat()).unwrap();
        assert_eq!(read_text(&path).unwrap(), "first\nsecond\n");
    }

    #[test]
    fn binary_input_is_refused_where_it_starts_without_reading_on() {
        let dir = tempfile::tempdir().unwrap();
        // A gzip of 64 MiB of zeros: refused within the first piece (the limit
        // here, 1 MiB, is never reached).
        let zeros = dir.path().join("zeros.nff.gz");
        std::fs::write(&zeros, gzip(&vec![0u8; 64 << 20])).unwrap();
        let e = read_text_within(&zeros, 1 << 20).unwrap_err().to_string();
        assert!(e.ends_with("zeros.nff.gz:1:1: expected UTF-8 text, found a NUL byte (a binary file?)"), "{e}");
        #[cfg(unix)]
        {
            let e = read_text(Path::new("/dev/zero")).unwrap_err().to_string();
            assert_eq!(e, "/dev/zero:1:1: expected UTF-8 text, found a NUL byte (a binary file?)");
        }
        let bad = dir.path().join("bad.nff");
        let mut text = b"v\nfrom \xc3\xa9 ".to_vec();
        text.extend(b"\xff more");
        std::fs::write(&bad, &text).unwrap();
        assert!(
            read_text(&bad).unwrap_err().to_string().ends_with("bad.nff:2:8: expected UTF-8 text, found invalid bytes")
        );
        // A character cut by a piece's end is not invalid.
        let mut long = vec![b'#'; PIECE - 1];
        long.extend("é\n".as_bytes());
        let cut = dir.path().join("cut.nff");
        std::fs::write(&cut, &long).unwrap();
        assert!(read_text(&cut).unwrap().ends_with("é\n"));
    }

    #[test]
    fn a_byte_order_mark_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bom.nff");
        std::fs::write(&path, "\u{feff}v\n").unwrap();
        assert_eq!(read_text(&path).unwrap(), "v\n");
    }

    #[test]
    fn lines_are_read_one_at_a_time_with_the_whole_files_checks() {
        let dir = tempfile::tempdir().unwrap();
        let all = |path: &Path| -> Result<Vec<(usize, String)>, String> {
            let mut lines = read_lines(path).map_err(|e| e.to_string())?;
            let mut out = Vec::new();
            while let Some((n, line)) = lines.next_line().map_err(|e| e.to_string())? {
                out.push((n, line.to_owned()));
            }
            Ok(out)
        };
        let path = dir.path().join("a.obj.gz");
        std::fs::write(&path, [gzip("\u{feff}v 1\r\n\n".as_bytes()), gzip(b"f 1")].concat()).unwrap();
        let expected = vec![(1, "v 1".to_owned()), (2, String::new()), (3, "f 1".to_owned())];
        assert_eq!(all(&path).unwrap(), expected);
        let bad = dir.path().join("bad.obj");
        std::fs::write(&bad, b"v\nfrom \xc3\xa9 \xff more\n").unwrap();
        assert!(all(&bad).unwrap_err().ends_with("bad.obj:2:8: expected UTF-8 text, found invalid bytes"));
        #[cfg(unix)]
        {
            let e = all(Path::new("/dev/zero")).unwrap_err();
            assert_eq!(e, format!("/dev/zero:1:1: a line longer than {MAX_LINE_BYTES} bytes (not a text file?)"));
        }
    }
}
