//! A session's checkpoint file: a journal the checkpoints are appended to, each
//! writing only the parts of the session's state that changed since the one before.
//!
//! The state's bytes (the payload, [`super::File`] in postcard) are cut into
//! pieces of at most [`CHUNK`] bytes: each array of plain values at least
//! [`BIG`] bytes long from its own start, so that its pieces stay in place when
//! it grows at its end, and the small values between them together. A checkpoint
//! appends a *chunk* record for each piece the last commit does not already hold
//! (by its XXH3-128), then a *commit* record: the list of the payload's pieces,
//! each the chunk record holding it. A piece unchanged since the last checkpoint
//! is named, not written again. A commit names a chunk record at most once, so
//! that a payload is never longer than its file.
//!
//! Layout, little-endian: [`MAGIC`], [`FORMAT`] (`u32`), then records, each a
//! kind (`u32`: 1 a chunk, 2 a commit, 3 a pad), the body's length (`u64`), the
//! body's XXH3-128 (`u128`) and the body. A chunk's body is the piece's bytes; a
//! commit's, the payload's length (`u64`), then for each piece the offset of the
//! chunk record that holds it (`u64`), its length (`u32`) and its XXH3-128
//! (`u128`); a pad's, zeros to the end of a block, for a file written past the
//! cache ([`JournalFile::block`]).
//!
//! A write cut short leaves a record cut short at the end, so the reader walks
//! the records to the last whole one, and takes up the last commit whose
//! pieces all read back and match their hashes (an earlier one if a later one's
//! chunks were damaged). The chunks are flushed to disk before the commit that
//! names them, and the commit is flushed before the checkpoint counts as written.
use super::CheckpointError;
use crescendo_film::direct::{ALIGN, Aligned, DirectFile};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::io::{self, Read, Seek, SeekFrom, Write};
use xxhash_rust::xxh3::xxh3_128;

/// The first bytes of every session checkpoint.
pub const MAGIC: &[u8; 8] = b"crescKPT";
/// The file's layout; a reader refuses any other.
pub const FORMAT: u32 = 9;
/// The magic bytes and the format.
const HEADER: u64 = 12;
/// The most bytes a piece holds.
pub const CHUNK: usize = 16 << 10;
/// Arrays at least this long are pieces of their own, cut from their own start.
const BIG: usize = 4 << 10;
/// A record's kind, body length and hash.
const RECORD: u64 = 28;
/// A commit's line for each piece: offset, length, hash.
const LINE: usize = 28;
const CHUNK_RECORD: u32 = 1;
const COMMIT_RECORD: u32 = 2;
/// Zeros up to a block's end, after a commit.
const PAD_RECORD: u32 = 3;

/// A checkpoint committed to a file: where its commit lies, where the file then
/// ends, its payload and its pieces, and how many bytes its write added. What
/// the next append needs.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Committed {
    /// The commit record's offset.
    pub at: u64,
    /// The file's length once the commit was written.
    pub end: u64,
    /// The payload's length in bytes: the session's state.
    pub payload: u64,
    /// The bytes this checkpoint wrote (0 for one read back).
    pub written: u64,
    pieces: Vec<Piece>,
}

impl Committed {
    /// Whether the journal holds more than twice the state it keeps: the next
    /// checkpoint is better written whole, to a new file.
    pub fn outgrown(&self) -> bool {
        self.end > 2 * self.payload.max(CHUNK as u64)
    }
}

/// What a checkpoint journal is kept in: a [`DirectFile`], or memory (for tests).
pub trait JournalFile: Write + Seek {
    /// Waits until what was written is on disk.
    fn sync(&mut self) -> io::Result<()>;
    /// Cuts the file to `length` bytes.
    fn cut(&mut self, length: u64) -> io::Result<()>;
    /// What every write's offset and length must be a multiple of: 1, or the
    /// block of a file written past the system's cache ([`DirectFile`]), whose
    /// writes come from memory aligned to [`ALIGN`]. Each checkpoint then ends at
    /// a block's end, padded.
    fn block(&self) -> usize {
        1
    }
}

impl JournalFile for DirectFile {
    fn sync(&mut self) -> io::Result<()> {
        DirectFile::sync(self)
    }

    fn cut(&mut self, length: u64) -> io::Result<()> {
        self.set_len(length)
    }

    fn block(&self) -> usize {
        DirectFile::block(self)
    }
}

impl JournalFile for io::Cursor<Vec<u8>> {
    fn sync(&mut self) -> io::Result<()> {
        Ok(())
    }

    fn cut(&mut self, length: u64) -> io::Result<()> {
        self.get_mut().truncate(length as usize);
        Ok(())
    }
}

/// A piece of the payload, as a commit names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
struct Piece {
    at: u64,
    length: u32,
    hash: u128,
}

/// Appends a checkpoint to `file`: after `last`'s commit, or as a new journal
/// when there is none. `payload` is written as postcard encodes it. A file
/// that no longer ends where `last` left it is not the one it was written to,
/// and is refused (`InvalidData`) without a byte written. On an error the file
/// is cut back to what it held before.
pub(crate) fn append<F: JournalFile, T: Serialize>(
    file: &mut F,
    last: Option<&Committed>,
    payload: &T,
) -> io::Result<Committed> {
    let block = file.block();
    assert!(block > 0 && ALIGN.is_multiple_of(block), "a block of {block} bytes");
    let start = match last {
        Some(c) if file.seek(SeekFrom::End(0))? != c.end || !c.end.is_multiple_of(block as u64) => {
            return Err(io::Error::new(io::ErrorKind::InvalidData, "the file changed since its last checkpoint"));
        }
        Some(c) => c.end,
        None => 0,
    };
    let known = last.map_or(&[][..], |c| &c.pieces);
    let result = write_after(file, start, known, payload);
    if result.is_err() {
        let _ = file.cut(start);
    }
    result
}

fn write_after<F: JournalFile, T: Serialize>(
    file: &mut F,
    start: u64,
    known: &[Piece],
    payload: &T,
) -> io::Result<Committed> {
    file.cut(start)?;
    let mut out = Out::new(file, start);
    if start == 0 {
        out.put(MAGIC)?;
        out.put(&FORMAT.to_le_bytes())?;
    }
    let mut chunker = Chunker {
        out: &mut out,
        known: known.iter().rev().fold(HashMap::new(), |mut m, p| {
            m.entry((p.hash, p.length)).or_insert_with(Vec::new).push(p.at);
            m
        }),
        pieces: Vec::new(),
        small: Vec::with_capacity(CHUNK),
        length: 0,
        error: None,
    };
    let encoded = postcard::serialize_with_flavor(payload, &mut chunker);
    if let Some(e) = chunker.error.take() {
        return Err(e);
    }
    encoded.map_err(io::Error::other)?;
    chunker.end_small()?;
    let (pieces, length) = (std::mem::take(&mut chunker.pieces), chunker.length);
    // The chunks are on disk before the commit that names them.
    out.flush()?;
    out.file.sync()?;
    let mut body = Vec::with_capacity(8 + LINE * pieces.len());
    body.extend_from_slice(&length.to_le_bytes());
    for p in &pieces {
        body.extend_from_slice(&p.at.to_le_bytes());
        body.extend_from_slice(&p.length.to_le_bytes());
        body.extend_from_slice(&p.hash.to_le_bytes());
    }
    let at = out.at();
    out.record(COMMIT_RECORD, &body)?;
    // Padded to a block's end, for the next checkpoint to start at one.
    let block = out.file.block() as u64;
    let room = (block - out.at() % block) % block;
    if room > 0 {
        let pad = if room < RECORD { room + block } else { room } - RECORD;
        out.record(PAD_RECORD, &vec![0; pad as usize])?;
    }
    out.flush()?;
    out.file.sync()?;
    let end = out.at();
    Ok(Committed { at, end, payload: length, written: end - start, pieces })
}

/// Writes to a journal file through a buffer aligned to [`ALIGN`], in whole
/// blocks of the file's.
struct Out<'a, F> {
    file: &'a mut F,
    buffer: Aligned,
    filled: usize,
    /// The file offset of the buffer's first byte.
    base: u64,
}

/// The bytes [`Out`] gathers before it writes.
const BUFFER: usize = 4 << 20;

impl<'a, F: JournalFile> Out<'a, F> {
    fn new(file: &'a mut F, base: u64) -> Self {
        Out { file, buffer: Aligned::new(BUFFER), filled: 0, base }
    }

    /// The file offset the next byte goes to.
    fn at(&self) -> u64 {
        self.base + self.filled as u64
    }

    fn put(&mut self, mut bytes: &[u8]) -> io::Result<()> {
        while !bytes.is_empty() {
            let n = bytes.len().min(BUFFER - self.filled);
            self.buffer[self.filled..self.filled + n].copy_from_slice(&bytes[..n]);
            self.filled += n;
            bytes = &bytes[n..];
            if self.filled == BUFFER {
                self.drain()?;
            }
        }
        Ok(())
    }

    fn record(&mut self, kind: u32, body: &[u8]) -> io::Result<()> {
        self.put(&record_header(kind, body))?;
        self.put(body)
    }

    /// Writes the whole blocks gathered, and keeps the rest.
    fn drain(&mut self) -> io::Result<()> {
        let block = self.file.block();
        let whole = self.filled - self.filled % block;
        if whole == 0 {
            return Ok(());
        }
        self.file.seek(SeekFrom::Start(self.base))?;
        self.file.write_all(&self.buffer[..whole])?;
        self.buffer.copy_within(whole..self.filled, 0);
        self.base += whole as u64;
        self.filled -= whole;
        Ok(())
    }

    /// Writes everything gathered: a last part block padded with zeros, and kept
    /// to be written again with what follows it.
    fn flush(&mut self) -> io::Result<()> {
        self.drain()?;
        if self.filled > 0 {
            let padded = self.filled.next_multiple_of(self.file.block());
            self.buffer[self.filled..padded].fill(0);
            self.file.seek(SeekFrom::Start(self.base))?;
            self.file.write_all(&self.buffer[..padded])?;
        }
        self.file.flush()
    }
}

fn record_header(kind: u32, body: &[u8]) -> [u8; RECORD as usize] {
    let mut head = [0; RECORD as usize];
    head[..4].copy_from_slice(&kind.to_le_bytes());
    head[4..12].copy_from_slice(&(body.len() as u64).to_le_bytes());
    head[12..].copy_from_slice(&xxh3_128(body).to_le_bytes());
    head
}

/// A record's kind, body length and body hash.
fn parse_record_header(head: &[u8; RECORD as usize]) -> (u32, u64, u128) {
    let kind = u32::from_le_bytes(head[..4].try_into().expect("4 bytes"));
    let length = u64::from_le_bytes(head[4..12].try_into().expect("8 bytes"));
    let hash = u128::from_le_bytes(head[12..].try_into().expect("16 bytes"));
    (kind, length, hash)
}

/// The body of the commit record at `at`, when it is one and matches its hash.
fn read_commit<R: Read + Seek>(file: &mut R, at: u64) -> io::Result<Option<Vec<u8>>> {
    file.seek(SeekFrom::Start(at))?;
    let mut head = [0; RECORD as usize];
    file.read_exact(&mut head)?;
    let (kind, length, hash) = parse_record_header(&head);
    if kind != COMMIT_RECORD {
        return Ok(None);
    }
    let mut body = Vec::new();
    file.take(length).read_to_end(&mut body)?;
    Ok((body.len() as u64 == length && xxh3_128(&body) == hash).then_some(body))
}

/// A commit's payload length and pieces, when its body has their shape.
fn parse_commit(body: &[u8]) -> Option<(u64, Vec<Piece>)> {
    let (length, lines) = body.split_first_chunk::<8>()?;
    if !lines.len().is_multiple_of(LINE) {
        return None;
    }
    let pieces = lines
        .chunks_exact(LINE)
        .map(|l| Piece {
            at: u64::from_le_bytes(l[..8].try_into().expect("8 bytes")),
            length: u32::from_le_bytes(l[8..12].try_into().expect("4 bytes")),
            hash: u128::from_le_bytes(l[12..].try_into().expect("16 bytes")),
        })
        .collect();
    Some((u64::from_le_bytes(*length), pieces))
}

/// A postcard output that cuts the payload into pieces and appends those not
/// already in the journal. An error of the file is kept, and the encoding
/// stopped, so that it is told as itself.
struct Chunker<'a, 'f, F> {
    out: &'a mut Out<'f, F>,
    /// The chunk records of the last commit's pieces, by hash and length, that
    /// this commit does not name yet (it names each at most once): what need not
    /// be written again.
    known: HashMap<(u128, u32), Vec<u64>>,
    pieces: Vec<Piece>,
    /// The small values since the last piece.
    small: Vec<u8>,
    /// The payload's bytes so far.
    length: u64,
    error: Option<io::Error>,
}

impl<F: JournalFile> postcard::ser_flavors::Flavor for &mut Chunker<'_, '_, F> {
    type Output = ();

    fn try_push(&mut self, data: u8) -> postcard::Result<()> {
        self.try_extend(&[data])
    }

    fn try_extend(&mut self, data: &[u8]) -> postcard::Result<()> {
        self.take(data).map_err(|e| {
            self.error = Some(e);
            postcard::Error::SerializeBufferFull
        })
    }

    fn finalize(self) -> postcard::Result<()> {
        Ok(())
    }
}

impl<F: JournalFile> Chunker<'_, '_, F> {
    /// Takes `data`, the next bytes of the payload.
    fn take(&mut self, data: &[u8]) -> io::Result<()> {
        self.length += data.len() as u64;
        if data.len() >= BIG {
            self.end_small()?;
            return data.chunks(CHUNK).try_for_each(|piece| self.piece(piece));
        }
        let mut rest = data;
        while !rest.is_empty() {
            let n = rest.len().min(CHUNK - self.small.len());
            self.small.extend_from_slice(&rest[..n]);
            rest = &rest[n..];
            if self.small.len() == CHUNK {
                self.end_small()?;
            }
        }
        Ok(())
    }

    /// Makes a piece of the small values gathered.
    fn end_small(&mut self) -> io::Result<()> {
        if self.small.is_empty() {
            return Ok(());
        }
        let small = std::mem::take(&mut self.small);
        let result = self.piece(&small);
        self.small = small;
        self.small.clear();
        result
    }

    /// Names `bytes` by the chunk record that holds them: one of the last
    /// commit's, or one written now.
    fn piece(&mut self, bytes: &[u8]) -> io::Result<()> {
        let (hash, length) = (xxh3_128(bytes), bytes.len() as u32);
        let at = match self.known.get_mut(&(hash, length)).and_then(Vec::pop) {
            Some(at) => at,
            None => {
                let at = self.out.at();
                self.out.record(CHUNK_RECORD, bytes)?;
                at
            }
        };
        self.pieces.push(Piece { at, length, hash });
        Ok(())
    }
}

/// A journal read back: the payload of the last checkpoint in it that reads
/// whole, and what was passed over to reach it.
pub(crate) struct ReadBack {
    pub payload: Vec<u8>,
    pub committed: Committed,
    /// Bytes after that checkpoint's commit: a write cut short, or later
    /// checkpoints that did not read back.
    pub dropped: u64,
    /// Later commits passed over because a piece of theirs was damaged.
    pub damaged: usize,
}

/// Reads a checkpoint journal: its last commit whose pieces all read back and
/// match their hashes. A payload longer than `most` bytes is refused before it
/// is read.
pub(crate) fn read<R: Read + Seek>(file: &mut R, most: Option<u64>) -> Result<ReadBack, CheckpointError> {
    let io = |e: io::Error| CheckpointError::Unreadable(e.to_string());
    let length = file.seek(SeekFrom::End(0)).map_err(io)?;
    file.seek(SeekFrom::Start(0)).map_err(io)?;
    let mut head = Vec::new();
    (&mut *file).take(HEADER).read_to_end(&mut head).map_err(io)?;
    if head.len() < MAGIC.len() || &head[..8] != MAGIC {
        return Err(CheckpointError::NotACheckpoint);
    }
    let format = head.get(8..12).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")));
    match format {
        Some(FORMAT) => {}
        Some(f) => return Err(CheckpointError::Format(f)),
        None => return Err(CheckpointError::Unfinished),
    }
    // The records to the last whole one: where the chunks lie, and the commits
    // with where each ends (its pad included: where the next checkpoint goes).
    let (mut chunks, mut commits): (_, Vec<(u64, u64)>) = (Vec::new(), Vec::new());
    let mut at = HEADER;
    while at + RECORD <= length {
        file.seek(SeekFrom::Start(at)).map_err(io)?;
        let mut head = [0; RECORD as usize];
        file.read_exact(&mut head).map_err(io)?;
        let (kind, body, _) = parse_record_header(&head);
        if body > length - at - RECORD {
            break;
        }
        match kind {
            CHUNK_RECORD if body <= CHUNK as u64 => chunks.push(at),
            PAD_RECORD => {
                if let Some(commit) = commits.last_mut().filter(|c| c.1 == at) {
                    commit.1 = at + RECORD + body;
                }
            }
            COMMIT_RECORD if read_commit(file, at).map_err(io)?.is_some() => commits.push((at, at + RECORD + body)),
            _ => break,
        }
        at += RECORD + body;
    }
    let mut damaged = 0;
    for &(commit, end) in commits.iter().rev() {
        // Read again (it was whole in the walk): a file changed meanwhile is damage, not a panic.
        let body = read_commit(file, commit).map_err(io)?;
        let Some((payload_length, pieces)) = body.as_deref().and_then(parse_commit) else {
            damaged += 1;
            continue;
        };
        if let Some(most) = most.filter(|&m| payload_length > m) {
            return Err(CheckpointError::TooLarge { promised: payload_length, most });
        }
        match assemble(file, &pieces, payload_length, commit, &chunks).map_err(io)? {
            Some(payload) => {
                let committed = Committed { at: commit, end, payload: payload_length, written: 0, pieces };
                return Ok(ReadBack { payload, committed, dropped: length - end, damaged });
            }
            None => damaged += 1,
        }
    }
    Err(if commits.is_empty() { CheckpointError::Unfinished } else { CheckpointError::Corrupted })
}

/// The payload `pieces` make, each read from the chunk record it names (one of
/// `chunks`, before the commit at `commit`, named once) and checked against its
/// hash; `None` when any is not so, or they do not add up to `length` bytes.
fn assemble<R: Read + Seek>(
    file: &mut R,
    pieces: &[Piece],
    length: u64,
    commit: u64,
    chunks: &[u64],
) -> io::Result<Option<Vec<u8>>> {
    let mut named: Vec<u64> = pieces.iter().map(|p| p.at).collect();
    named.sort_unstable();
    let once = named.windows(2).all(|w| w[0] < w[1]);
    let exist = named.iter().all(|&at| at < commit && chunks.binary_search(&at).is_ok());
    if !once || !exist || pieces.iter().map(|p| p.length as u64).sum::<u64>() != length {
        return Ok(None);
    }
    let mut payload = Vec::with_capacity(length as usize);
    for p in pieces {
        file.seek(SeekFrom::Start(p.at))?;
        let mut head = [0; RECORD as usize];
        file.read_exact(&mut head)?;
        if parse_record_header(&head) != (CHUNK_RECORD, p.length as u64, p.hash) {
            return Ok(None);
        }
        let from = payload.len();
        (&mut *file).take(p.length as u64).read_to_end(&mut payload)?;
        if payload.len() - from != p.length as usize || xxh3_128(&payload[from..]) != p.hash {
            return Ok(None);
        }
    }
    Ok(Some(payload))
}
