//! Files written past the system's page cache where the file system allows it
//! (Linux's `O_DIRECT`: ext4 and XFS do, and tmpfs on recent kernels): a large output that
//! nothing reads back soon (a checkpoint) then costs the disk's time rather
//! than the processor's. On the benchmark machine
//! copying a gigabyte into the cache and flushing it took 2-3 s of system time,
//! against 0.1 s for the disk's own transfer (`docs/performance.md`,
//! 2026-12-24). Such a file's writes come from memory aligned to [`ALIGN`], in
//! whole blocks at block offsets; elsewhere a file is written as any other.
use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::path::Path;

/// The alignment of the memory a direct write comes from, and of its offsets
/// and lengths.
pub const ALIGN: usize = 4096;

/// A file open to read and write, past the cache where it could be.
pub struct DirectFile {
    file: File,
    block: usize,
}

impl DirectFile {
    /// Opens `path` past the cache where the file system allows it, through it
    /// elsewhere; `fresh` makes it anew, empty.
    pub fn open(path: &Path, fresh: bool) -> io::Result<DirectFile> {
        #[cfg(target_os = "linux")]
        {
            use std::os::unix::fs::OpenOptionsExt;
            match options(fresh).custom_flags(libc::O_DIRECT).open(path) {
                Ok(file) => return Ok(DirectFile { file, block: ALIGN }),
                // A file system without direct writes refuses the flag.
                Err(e) if e.kind() == io::ErrorKind::InvalidInput => {}
                Err(e) => return Err(e),
            }
        }
        DirectFile::cached(path, fresh)
    }

    /// Opens `path` to be written through the cache.
    pub fn cached(path: &Path, fresh: bool) -> io::Result<DirectFile> {
        Ok(DirectFile { file: options(fresh).open(path)?, block: 1 })
    }

    /// What every write's offset and length must be a multiple of: [`ALIGN`]
    /// past the cache, 1 through it.
    pub fn block(&self) -> usize {
        self.block
    }

    /// Waits until what was written is on disk.
    pub fn sync(&self) -> io::Result<()> {
        self.file.sync_data()
    }

    /// Cuts or extends the file to `length` bytes.
    pub fn set_len(&self, length: u64) -> io::Result<()> {
        self.file.set_len(length)
    }
}

fn options(fresh: bool) -> std::fs::OpenOptions {
    let mut o = std::fs::OpenOptions::new();
    o.read(true).write(true).create(fresh).truncate(fresh);
    o
}

impl Write for DirectFile {
    fn write(&mut self, bytes: &[u8]) -> io::Result<usize> {
        self.file.write(bytes)
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Seek for DirectFile {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        self.file.seek(to)
    }
}

/// A buffer of `length` bytes aligned to [`ALIGN`], zeroed: `memory` holds it
/// at `offset`.
pub struct Aligned {
    memory: Vec<u8>,
    offset: usize,
    length: usize,
}

impl Aligned {
    /// A buffer of `length` zeros.
    pub fn new(length: usize) -> Aligned {
        let memory = vec![0; length + ALIGN];
        let offset = memory.as_ptr().align_offset(ALIGN);
        Aligned { memory, offset, length }
    }
}

impl std::ops::Deref for Aligned {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        &self.memory[self.offset..self.offset + self.length]
    }
}

impl std::ops::DerefMut for Aligned {
    fn deref_mut(&mut self) -> &mut [u8] {
        &mut self.memory[self.offset..self.offset + self.length]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_written_past_the_cache_read_back_and_the_file_cuts_to_its_length() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f");
        let mut file = DirectFile::open(&path, true).unwrap();
        let mut buffer = Aligned::new(2 * ALIGN);
        buffer.iter_mut().enumerate().for_each(|(i, b)| *b = (i * 7 % 251) as u8);
        let length = buffer.len().next_multiple_of(file.block());
        file.write_all(&buffer[..length]).unwrap();
        file.sync().unwrap();
        file.set_len(5000).unwrap();
        assert!(std::fs::read(&path).unwrap() == buffer[..5000]);
        // Opened again, not made anew: the bytes stay.
        assert_eq!(DirectFile::open(&path, false).unwrap().seek(SeekFrom::End(0)).unwrap(), 5000);
    }
}
