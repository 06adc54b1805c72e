//! The layout of a plain render's journal: an append-only file of finished
//! rows, each a record with its checksum, read to its longest whole prefix. The
//! render that writes one is `crates/cli/src/journal.rs`; the format is in
//! `docs/checkpoint.md`.
//!
//! Layout (little-endian): `crescJRN`, the format (`u32`), the header's length
//! (`u64`) and XXH3-64 (`u64`), the header (postcard: crescendo's version, the
//! scene's fingerprint, the command line and its directory, the image's size),
//! then records: the row (`u32`), its XXH3-64 (`u64`), its pixels (`width` x 3
//! `f32`).
use crate::checkpoint::VERSION;
use crescendo_scene::Color;
use serde::{Deserialize, Serialize};
use std::ffi::OsString;
use std::io::Read;
use std::path::{Path, PathBuf};
use xxhash_rust::xxh3::xxh3_64;

/// The bytes a journal starts with.
pub const MAGIC: &[u8; 8] = b"crescJRN";
/// The journal layout this crescendo writes and reads: a journal of another is
/// refused.
pub const FORMAT: u32 = 1;
const PREFIX: usize = 28;
const RECORD_HEAD: usize = 12;

/// What a journal says of the render that wrote it.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Header {
    /// The crescendo version that wrote it: only the same version resumes it.
    pub version: String,
    /// The scene's fingerprint ([`crate::scene_fingerprint`]).
    pub scene: u64,
    /// The render's command line, program name first.
    pub args: Vec<OsString>,
    /// The directory it ran in: the relative paths among `args` are relative to it.
    pub dir: PathBuf,
    /// The image's width and height in pixels.
    pub size: (u32, u32),
}

/// A journal read back: its header, the rows it holds, and the bytes of its
/// longest whole prefix.
#[derive(Debug)]
pub struct Journal {
    /// What it says of the render that wrote it.
    pub header: Header,
    /// Each row of the image, top first: its pixels when the journal holds it whole.
    pub rows: Vec<Option<Vec<Color>>>,
    /// The length in bytes of its longest whole prefix: a resumed render cuts the
    /// file back to it and appends from there.
    pub valid: u64,
}

impl Journal {
    /// How many rows it holds.
    pub fn rows_done(&self) -> usize {
        self.rows.iter().filter(|r| r.is_some()).count()
    }
}

/// Whether `path` starts as a journal does (else it is a session's checkpoint).
pub fn is_journal(path: &Path) -> bool {
    let mut magic = [0u8; 8];
    std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut magic)).is_ok() && &magic == MAGIC
}

/// Reads a journal's bytes: its header, checked, and its records up to the
/// first one cut short or damaged.
pub fn decode(bytes: &[u8]) -> Result<Journal, String> {
    if bytes.len() < PREFIX || &bytes[..8] != MAGIC {
        return Err("not a crescendo checkpoint".into());
    }
    let word = |at: usize, n: usize| {
        let mut b = [0u8; 8];
        b[..n].copy_from_slice(&bytes[at..at + n]);
        u64::from_le_bytes(b)
    };
    let format = word(8, 4) as u32;
    if format != FORMAT {
        return Err(format!("journal format {format}, but this crescendo reads format {FORMAT}"));
    }
    let (length, checksum) = (word(12, 8), word(20, 8));
    let end = (PREFIX as u64).checked_add(length).filter(|&e| e <= bytes.len() as u64);
    let Some(end) = end else {
        return Err(format!("truncated: the header promises {length} bytes, the file holds fewer"));
    };
    let head = &bytes[PREFIX..end as usize];
    if xxh3_64(head) != checksum {
        return Err("corrupted: the header does not match its checksum".into());
    }
    let (version, _) = postcard::take_from_bytes::<String>(head).map_err(|e| format!("cannot be decoded ({e})"))?;
    if version != VERSION {
        return Err(format!(
            "written by crescendo {version}, and this is crescendo {VERSION}: resume it with that version"
        ));
    }
    let header: Header = postcard::from_bytes(head).map_err(|e| format!("cannot be decoded ({e})"))?;
    let (width, height) = header.size;
    if width == 0 || height == 0 || width as u64 * height as u64 > crescendo_film::MAX_PIXELS {
        return Err(format!("cannot be decoded (an image of {width}x{height})"));
    }
    let row_bytes = width as usize * 12;
    let mut rows = vec![None; height as usize];
    let mut at = end as usize;
    while let Some(record) = bytes.get(at..at + RECORD_HEAD + row_bytes) {
        let y = u32::from_le_bytes(record[..4].try_into().expect("4 bytes"));
        let sum = u64::from_le_bytes(record[4..12].try_into().expect("8 bytes"));
        let payload = &record[RECORD_HEAD..];
        if y >= height || xxh3_64(payload) != sum {
            break;
        }
        rows[y as usize] = Some(bytemuck::pod_collect_to_vec::<u8, Color>(payload));
        at += record.len();
    }
    Ok(Journal { header, rows, valid: at as u64 })
}

/// Row `y`'s record.
pub fn record(y: u32, row: &[Color]) -> Vec<u8> {
    let payload: &[u8] = bytemuck::cast_slice(row);
    let mut out = Vec::with_capacity(RECORD_HEAD + payload.len());
    out.extend(y.to_le_bytes());
    out.extend(xxh3_64(payload).to_le_bytes());
    out.extend(payload);
    out
}

/// A journal's bytes before its records: the prefix and `header`.
pub fn head(header: &Header) -> Vec<u8> {
    let head = postcard::to_allocvec(header).expect("a header encodes");
    let mut bytes = MAGIC.to_vec();
    bytes.extend(FORMAT.to_le_bytes());
    bytes.extend((head.len() as u64).to_le_bytes());
    bytes.extend(xxh3_64(&head).to_le_bytes());
    bytes.extend(&head);
    bytes
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn header() -> Header {
        Header { version: VERSION.into(), scene: 7, args: vec!["crescendo".into()], dir: "/".into(), size: (3, 4) }
    }

    fn journal(rows: &[u32]) -> Vec<u8> {
        let mut bytes = head(&header());
        for &y in rows {
            bytes.extend(record(y, &[Vec3::splat(y as f32); 3]));
        }
        bytes
    }

    #[test]
    fn the_reader_takes_the_longest_whole_prefix() {
        let bytes = journal(&[2, 0, 3]);
        let j = decode(&bytes).unwrap();
        assert_eq!(j.header, header());
        assert_eq!(j.rows_done(), 3);
        assert_eq!(j.rows[2].as_deref(), Some(&[Vec3::splat(2.0); 3][..]));
        assert_eq!(j.valid, bytes.len() as u64);
        // Cut inside the last record, or a byte of it changed: the two before.
        for damaged in [bytes[..bytes.len() - 5].to_vec(), {
            let mut b = bytes.clone();
            let n = b.len();
            b[n - 3] ^= 1;
            b
        }] {
            let j = decode(&damaged).unwrap();
            assert_eq!(j.rows_done(), 2);
            assert!(j.rows[3].is_none());
            assert_eq!(j.valid, (bytes.len() - RECORD_HEAD - 36) as u64);
        }
        assert!(decode(&bytes[..20]).unwrap_err().contains("not a crescendo checkpoint"));
        let mut header_changed = bytes.clone();
        header_changed[PREFIX + 2] ^= 1;
        assert!(decode(&header_changed).unwrap_err().contains("corrupted"));
    }
}
