//! A session saved whole, to be taken up again later: what `render --checkpoint`
//! writes and `render --resume` reads (`docs/checkpoint.md`).
//!
//! A checkpoint holds everything the session computed (the points with their
//! colours, level records and depths, the cells, what the inclusion test
//! remembers, the rays kept for the next level, `auto`'s queue, the step under way
//! and how far it got) and an opaque part of the caller's (the command line keeps
//! its arguments and the reports of the steps finished there). A session restored from it goes on as
//! the one saved would have: the same images, the same rays cast. Nothing derived
//! is saved: the camera's rays and the displayed image are made again.
//!
//! The file is a journal (the [`file`] module): each checkpoint appends the parts
//! of [`File`], the payload in [postcard]'s encoding, that changed since the one
//! before, and a commit naming all of its parts. A reader takes up the last
//! commit that reads back whole.
use crate::cells::Ongoing;
use crate::cells::{CellMode, KeptQueue, Memory, PixelLabels};
use crate::params::{DepthParams, WidthParams};
use crate::session::{Mode, Session, SessionMemory};
use crate::store::{Layout, PointStore};
use bytemuck::Pod;
use crescendo_film::Window;
use crescendo_refine::{CellSize, Lattice};
use crescendo_scene::Scene;
use crescendo_tracer::Tracer;
use serde::de::{self, DeserializeOwned, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::io::{self, Read, Seek};
use std::marker::PhantomData;
use xxhash_rust::xxh3::xxh3_64;

mod file;
pub use file::{Committed, FORMAT, JournalFile};

/// The crescendo version that writes and reads checkpoints: a session's state
/// is only taken up by the code that made it.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// Why a checkpoint cannot be taken up.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CheckpointError {
    /// It does not start with the magic bytes.
    NotACheckpoint,
    /// Written in another layout.
    Format(u32),
    /// No checkpoint in it was written whole: its first write was cut short.
    Unfinished,
    /// Every checkpoint in it has a part that does not match its hash.
    Corrupted,
    /// Its last checkpoint's state is longer than the caller may hold.
    TooLarge {
        /// The state's length in bytes, as its commit says.
        promised: u64,
        /// The most the caller may hold.
        most: u64,
    },
    /// The file could not be read.
    Unreadable(String),
    /// Checksum right, but the payload does not decode: written by other code.
    Undecodable(String),
    /// Written by another crescendo version.
    Version(String),
    /// Of another scene (or the same file changed since).
    Scene,
    /// Of another image size, or another tile of the frame.
    Size {
        /// The frame and image the checkpoint was made for.
        saved: Window,
        /// The ones the caller renders.
        asked: Window,
    },
}

impl fmt::Display for CheckpointError {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self {
            CheckpointError::NotACheckpoint => write!(f, "not a crescendo checkpoint"),
            CheckpointError::Format(n) => {
                write!(f, "checkpoint format {n}, but this crescendo reads format {FORMAT}")
            }
            CheckpointError::Unfinished => {
                write!(f, "truncated: no checkpoint in it was written whole (its first write was cut short)")
            }
            CheckpointError::Corrupted => write!(f, "corrupted: no checkpoint in it matches its checksums"),
            CheckpointError::TooLarge { promised, most } => {
                write!(
                    f,
                    "its last checkpoint holds {promised} bytes of state, more than the {most} bytes crescendo may take"
                )
            }
            CheckpointError::Unreadable(e) => write!(f, "cannot read: {e}"),
            CheckpointError::Undecodable(e) => write!(f, "cannot be decoded ({e})"),
            CheckpointError::Version(v) => {
                write!(f, "written by crescendo {v}, and this is crescendo {VERSION}: resume it with that version")
            }
            CheckpointError::Scene => write!(f, "made from another scene, or the scene changed since"),
            CheckpointError::Size { saved, asked } => {
                write!(f, "made at {saved}, not {asked}")
            }
        }
    }
}

impl std::error::Error for CheckpointError {}

/// A 64-bit fingerprint of everything a scene holds (geometry, materials,
/// lights, camera): a checkpoint is taken up only by a session of the same scene.
pub fn scene_fingerprint(scene: &Scene) -> u64 {
    xxh3_64(&postcard::to_allocvec(scene).expect("a scene serialises"))
}

/// The payload: who wrote it, for which scene, the caller's part and the session's.
#[derive(Serialize, Deserialize)]
struct File<C, S> {
    crescendo: String,
    scene: u64,
    caller: C,
    session: S,
}

/// The session's state, moved out of it while it is written.
#[derive(Serialize, Deserialize)]
struct State {
    window: Window,
    params: DepthParams,
    store: PointStore,
    cells: Option<Box<CellMode>>,
    planned_fine: Option<CellSize>,
    candidate_eye_rays: bool,
    ongoing: Option<Ongoing>,
    steps: usize,
}

/// Cell mode as a checkpoint keeps it: its parameters, the lattice's cells, what
/// the tests remember, the pixels' labels, `auto`'s queue. The image drawn is not
/// kept: it is drawn again.
impl Serialize for CellMode {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let l = &self.lattice;
        let lattice = (l.width(), l.height(), l.root(), l.fine(), PodSlice(l.split_bytes()));
        (&self.params, lattice, &self.memory, &self.labels, &self.queue).serialize(s)
    }
}

impl<'de> Deserialize<'de> for CellMode {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        type Parts = (WidthParams, (u32, u32, CellSize, CellSize, PodVec<u8>), Memory, PixelLabels, Option<KeptQueue>);
        let (params, (width, height, root, fine, split), memory, labels, queue): Parts = Deserialize::deserialize(d)?;
        let lattice = Lattice::from_parts(width, height, root, fine, split.0).map_err(de::Error::custom)?;
        if params.cell != root {
            return Err(de::Error::custom("the cells are not of the root cell in force"));
        }
        Ok(CellMode::with(params, lattice, memory, labels, queue))
    }
}

/// A checkpoint read and checked, before its session is made again.
pub struct Checkpoint<C> {
    /// The caller's part, as it gave it to [`Session::append_checkpoint`].
    pub caller: C,
    scene: u64,
    state: State,
    /// Where it lies in its file, and what was passed over to reach it.
    committed: Committed,
    dropped: u64,
    damaged: usize,
}

impl<C: DeserializeOwned> Checkpoint<C> {
    /// Reads a checkpoint file: the last checkpoint in it that reads back whole,
    /// refusing a file of another format or version, or one whose state would
    /// be longer than `most` bytes (checked before it is read).
    pub fn read<R: Read + Seek>(file: &mut R, most: Option<u64>) -> Result<Checkpoint<C>, CheckpointError> {
        let back = file::read(file, most)?;
        let (caller, scene, state) = decode_payload(&back.payload)?;
        Ok(Checkpoint { caller, scene, state, committed: back.committed, dropped: back.dropped, damaged: back.damaged })
    }

    /// [`Checkpoint::read`] of a file's bytes.
    pub fn decode(bytes: &[u8]) -> Result<Checkpoint<C>, CheckpointError> {
        Self::read(&mut io::Cursor::new(bytes), None)
    }

    /// Decodes a payload alone, as a checkpoint's commit puts it together: what
    /// fuzzing needs to reach the decoder past the hashes.
    pub fn decode_payload(payload: &[u8]) -> Result<(), CheckpointError> {
        decode_payload::<C>(payload).map(drop)
    }
}

/// A payload's caller part, scene fingerprint and state, checked.
fn decode_payload<C: DeserializeOwned>(payload: &[u8]) -> Result<(C, u64, State), CheckpointError> {
    // The version is the first field: read alone, so that another version's
    // layout is named as such rather than failing to decode.
    let (crescendo, _) =
        postcard::take_from_bytes::<String>(payload).map_err(|e| CheckpointError::Undecodable(e.to_string()))?;
    if crescendo != VERSION {
        return Err(CheckpointError::Version(crescendo));
    }
    let file: File<C, State> =
        postcard::from_bytes(payload).map_err(|e| CheckpointError::Undecodable(e.to_string()))?;
    file.session.check().map_err(|e| CheckpointError::Undecodable(e.to_string()))?;
    Ok((file.caller, file.scene, file.session))
}

impl<C> Checkpoint<C> {
    /// The image size the session was made at.
    pub fn size(&self) -> (u32, u32) {
        self.state.window.size
    }

    /// The part of the frame the session renders.
    pub fn window(&self) -> Window {
        self.state.window
    }

    /// Sample points traced so far.
    pub fn points_traced(&self) -> usize {
        self.state.store.traced()
    }

    /// Steps finished so far.
    pub fn steps(&self) -> usize {
        self.state.steps
    }

    /// Whether a step was under way.
    pub fn in_step(&self) -> bool {
        self.state.ongoing.is_some()
    }

    /// Where it lies in its file: what the next checkpoint appended to that file needs.
    pub fn committed(&self) -> &Committed {
        &self.committed
    }

    /// What was passed over to reach it: the bytes after its commit (a write cut
    /// short, or later checkpoints that did not read back), and how many later
    /// checkpoints were damaged.
    pub fn passed_over(&self) -> (u64, usize) {
        (self.dropped, self.damaged)
    }

    /// The session again, tracing with `tracer`, whose scene must be the one
    /// the checkpoint was made from, for the window `asked` of the frame.
    pub fn into_session<'a>(self, tracer: Tracer<'a>, asked: Window) -> Result<(Session<'a>, C), CheckpointError> {
        if scene_fingerprint(tracer.scene) != self.scene {
            return Err(CheckpointError::Scene);
        }
        if self.window() != asked {
            return Err(CheckpointError::Size { saved: self.window(), asked });
        }
        let s = self.state;
        let prims = tracer.aggregate.prim_count() as u32;
        if s.cells.as_ref().is_some_and(|c| !c.prims_below(&s.store, prims)) {
            return Err(CheckpointError::Undecodable("a primitive the scene does not have".into()));
        }
        let mut session = Session::with_memory(tracer, SessionMemory::empty(s.window));
        session.put_state(s);
        Ok((session, self.caller))
    }
}

impl State {
    /// What the session's code relies on, checked before it runs on it: the
    /// checksum stops damage, this stops a file put together by hand from
    /// making it fail.
    fn check(&self) -> Result<(), &'static str> {
        let (width, height) = self.window.size;
        if width as u64 * height as u64 > crescendo_film::MAX_PIXELS {
            return Err("an image larger than any crescendo renders");
        }
        if Window::tile(self.window.frame, self.window.origin, self.window.size) != Some(self.window) {
            return Err("a window outside its frame");
        }
        let store = &self.store;
        let n = store.len();
        let fits = match (&store.layout, &self.cells) {
            (Layout::Pixels { width: w }, None) => *w == width && n == width as usize * height as usize,
            (Layout::Slots(slots), Some(c)) => {
                c.lattice.width() == width
                    && c.lattice.height() == height
                    && c.agrees(store)
                    && slots.count == slots.used.count()
            }
            _ => false,
        };
        if !fits {
            return Err("the points and their cells disagree");
        }
        if store.levels.len() != n * store.stride() && !(store.levels.is_empty() && store.computed == 0) {
            return Err("the level records do not fit the points");
        }
        if store.frontier.is_some_and(|f| f.done > n) {
            return Err("a frontier past the points");
        }
        let cells = self.cells.as_ref().map_or(0, |c| c.lattice.cell_count());
        if let Some(o) = &self.ongoing
            && !o.passes.agrees(cells)
        {
            return Err("a pass over cells that do not exist");
        }
        if !store.kept.spares_agree(self.params.reuse) {
            return Err("the kept rays' spare room does not add up");
        }
        Ok(())
    }
}

impl Session<'_> {
    /// Appends a checkpoint of the whole session, with the caller's part beside
    /// it, to `file`: after `last` (the checkpoint before it in that file), only
    /// what changed since; without, a new journal. `scene` is
    /// [`scene_fingerprint`] of the session's scene: a caller writing several
    /// checkpoints works it out once. The state is written straight from the
    /// session's arrays, with no copy of it in memory: the session must not
    /// change while it is written (a caller that goes on meanwhile writes from a
    /// snapshot of its process). On an error, `file` is cut back to what it held.
    pub fn append_checkpoint<C: Serialize, F: JournalFile>(
        &mut self,
        scene: u64,
        caller: &C,
        file: &mut F,
        last: Option<&Committed>,
    ) -> io::Result<Committed> {
        self.with_file(scene, caller, |payload| file::append(file, last, payload))
    }

    /// Runs `write` on the payload (the session's state with the caller's part),
    /// the state moved out of the session meanwhile and put back after.
    fn with_file<C: Serialize, R>(&mut self, scene: u64, caller: &C, write: impl FnOnce(&File<&C, &State>) -> R) -> R {
        let state = self.take_state();
        let result = write(&File { crescendo: VERSION.to_string(), scene, caller, session: &state });
        self.put_state(state);
        result
    }

    /// Moves the state out, leaving an empty store in its place until
    /// [`Session::put_state`] puts it back.
    fn take_state(&mut self) -> State {
        let empty = PointStore::new(Vec::new(), Layout::Pixels { width: self.width });
        State {
            window: self.window,
            params: self.params.clone(),
            store: std::mem::replace(&mut self.store, empty),
            cells: match std::mem::replace(&mut self.mode, Mode::Pixels) {
                Mode::Cells(c) => Some(c),
                Mode::Pixels => None,
            },
            planned_fine: self.planned_fine,
            candidate_eye_rays: self.candidate_eye_rays,
            ongoing: self.ongoing.take(),
            steps: self.steps,
        }
    }

    fn put_state(&mut self, s: State) {
        self.window = s.window;
        (self.width, self.height) = s.window.size;
        self.params = s.params;
        self.store = s.store;
        self.mode = s.cells.map_or(Mode::Pixels, Mode::Cells);
        self.planned_fine = s.planned_fine;
        self.candidate_eye_rays = s.candidate_eye_rays;
        self.ongoing = s.ongoing;
        self.steps = s.steps;
    }
}

/// A vector of plain values written as their bytes (little-endian, as on every
/// machine crescendo runs on): the big arrays of a session, at the speed of a
/// copy rather than value by value.
pub(crate) struct PodVec<T>(pub Vec<T>);

impl<T: Pod> Serialize for PodVec<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(bytemuck::cast_slice(&self.0))
    }
}

/// [`PodVec`] borrowed, to be written.
struct PodSlice<'a, T>(&'a [T]);

impl<T: Pod> Serialize for PodSlice<'_, T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(bytemuck::cast_slice(self.0))
    }
}

impl<'de, T: Pod> Deserialize<'de> for PodVec<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Bytes<T>(PhantomData<T>);
        impl<T: Pod> Visitor<'_> for Bytes<T> {
            type Value = PodVec<T>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "a whole number of {}-byte values", std::mem::size_of::<T>())
            }
            fn visit_bytes<E: de::Error>(self, bytes: &[u8]) -> Result<PodVec<T>, E> {
                if !bytes.len().is_multiple_of(std::mem::size_of::<T>()) {
                    return Err(E::invalid_length(bytes.len(), &self));
                }
                Ok(PodVec(bytemuck::pod_collect_to_vec(bytes)))
            }
        }
        d.deserialize_bytes(Bytes(PhantomData))
    }
}

/// `#[serde(with)]` for a `Vec` of plain values: [`PodVec`].
pub(crate) mod pod {
    use super::{PodSlice, PodVec};
    use bytemuck::Pod;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<T: Pod, S: Serializer>(v: &[T], s: S) -> Result<S::Ok, S::Error> {
        PodSlice(v).serialize(s)
    }

    pub fn deserialize<'de, T: Pod, D: Deserializer<'de>>(d: D) -> Result<Vec<T>, D::Error> {
        Ok(PodVec::deserialize(d)?.0)
    }
}

/// The candidates of the cells whose eye test failed: their ids, and each one's
/// primitives.
pub(crate) mod shared {
    use super::{PodSlice, PodVec};
    use crescendo_refine::CellId;
    use serde::de::Error;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    use std::collections::BTreeMap;
    use std::sync::Arc;

    type Lists = BTreeMap<CellId, Arc<[u32]>>;

    pub fn serialize<S: Serializer>(lists: &Lists, s: S) -> Result<S::Ok, S::Error> {
        let ids: Vec<CellId> = lists.keys().copied().collect();
        let table: Vec<PodSlice<u32>> = lists.values().map(|c| PodSlice(c)).collect();
        (PodSlice(&ids), table).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Lists, D::Error> {
        let (ids, table): (PodVec<CellId>, Vec<PodVec<u32>>) = Deserialize::deserialize(d)?;
        if ids.0.len() != table.len() || !ids.0.is_sorted_by(|a, b| a < b) {
            return Err(D::Error::custom("candidates that are not one list a cell"));
        }
        Ok(ids.0.into_iter().zip(table).map(|(id, c)| (id, c.0.into())).collect())
    }
}

/// What the secondary tests' pyramids held, by cell: each pyramid as two words,
/// a tag (0 not looked at, 1 nothing, 2 a primitive) and the primitive.
pub(crate) mod obstacles {
    use super::{PodSlice, PodVec};
    use crescendo_refine::{CellId, Held, Obstacles};
    use serde::de::Error;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    use std::collections::BTreeMap;
    use std::sync::Arc;

    type Map = BTreeMap<CellId, Arc<Obstacles>>;

    fn words(h: Held) -> [u32; 2] {
        match h {
            Held::Unknown => [0, 0],
            Held::Nothing => [1, 0],
            Held::Some(p) => [2, p],
        }
    }

    fn held<E: Error>([tag, prim]: [u32; 2]) -> Result<Held, E> {
        match tag {
            0 => Ok(Held::Unknown),
            1 => Ok(Held::Nothing),
            2 => Ok(Held::Some(prim)),
            _ => Err(E::custom("not what a pyramid holds")),
        }
    }

    pub fn serialize<S: Serializer>(map: &Map, s: S) -> Result<S::Ok, S::Error> {
        let cells: Vec<(CellId, Vec<[u32; 2]>)> = map
            .iter()
            .map(|(&id, o)| (id, std::iter::once(o.reflections).chain(o.shadows.iter().copied()).map(words).collect()))
            .collect();
        let cells: Vec<(CellId, PodSlice<[u32; 2]>)> = cells.iter().map(|(id, w)| (*id, PodSlice(w))).collect();
        cells.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Map, D::Error> {
        let cells: Vec<(CellId, PodVec<[u32; 2]>)> = Deserialize::deserialize(d)?;
        if !cells.is_sorted_by(|a, b| a.0 < b.0) {
            return Err(D::Error::custom("obstacles that are not one set a cell"));
        }
        cells
            .into_iter()
            .map(|(id, w)| {
                let mut held = w.0.into_iter().map(held::<D::Error>);
                let reflections = held.next().ok_or_else(|| D::Error::custom("no reflections"))??;
                Ok((id, Arc::new(Obstacles { shadows: held.collect::<Result<_, _>>()?, reflections })))
            })
            .collect()
    }
}

/// Kept rays with the room of their vectors: the budget counts a vector's
/// capacity, so a session restored holds the same bytes and keeps the same rays.
pub(crate) mod with_room {
    use super::{PodSlice, PodVec};
    use crescendo_tracer::PendingRay;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    type Chunks = Vec<Option<Vec<PendingRay>>>;

    pub fn serialize<S: Serializer>(chunks: &Chunks, s: S) -> Result<S::Ok, S::Error> {
        let saved: Vec<Option<(usize, PodSlice<PendingRay>)>> =
            chunks.iter().map(|c| c.as_ref().map(|r| (r.capacity(), PodSlice(r.as_slice())))).collect();
        saved.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Chunks, D::Error> {
        let saved: Vec<Option<(usize, PodVec<PendingRay>)>> = Deserialize::deserialize(d)?;
        Ok(saved
            .into_iter()
            .map(|c| {
                c.map(|(room, PodVec(rays))| {
                    // A kept vector's room is at most twice its rays ([`KeptRays::offer`]).
                    let mut v = Vec::with_capacity(room.clamp(rays.len(), 2 * rays.len()));
                    v.extend_from_slice(&rays);
                    v
                })
            })
            .collect())
    }
}

#[cfg(test)]
mod tests;
