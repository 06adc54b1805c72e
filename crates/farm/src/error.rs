//! What can be wrong with a farm's files: its plan, and its tiles.
use std::fmt;
use std::io;
use std::path::PathBuf;

/// Why a plan or a tile could not be used.
#[derive(Debug)]
pub enum FarmError {
    /// A file could not be read.
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        error: io::Error,
    },
    /// A `plan.json` that is not the JSON of a plan.
    Syntax {
        /// The file.
        path: PathBuf,
        /// Where the JSON goes wrong, from 1.
        line: usize,
        /// The column there, from 1.
        column: usize,
        /// What the JSON reader says.
        error: String,
    },
    /// A plan that does not hold together.
    Plan {
        /// The file it was read from, if any.
        path: Option<PathBuf>,
        /// What is wrong.
        problem: PlanProblem,
    },
    /// A tile file that is not its task's tile, whole: rendering the task again replaces it.
    Tile {
        /// The file.
        path: PathBuf,
        /// The task whose tile it should be.
        task: usize,
        /// What is wrong.
        problem: TileProblem,
    },
    /// A frame the plan does not have.
    NoFrame {
        /// The frame asked for.
        frame: usize,
    },
}

/// What is wrong with a plan.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PlanProblem {
    /// Written in another format than the one this crescendo reads.
    Format {
        /// The plan's format.
        found: u32,
        /// The format read.
        reads: u32,
    },
    /// No frame, no tile, or more tasks than a plan may have (the most).
    Tasks(usize),
    /// An align that is not a power of two.
    Align(u32),
    /// A frame of this size is larger than any crescendo renders.
    TooLarge((u32, u32)),
    /// A tile outside the frame, or not at a multiple of the align.
    TileOutside {
        /// The tile's number.
        tile: usize,
        /// Its size.
        size: (u32, u32),
        /// Its origin.
        origin: (u32, u32),
        /// The frame's size.
        frame: (u32, u32),
        /// The align.
        align: u32,
    },
    /// Tiles that do not cover the frame (of this size) exactly once.
    Cover((u32, u32)),
}

/// What is wrong with a tile file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TileProblem {
    /// It does not read as a tagged EXR: the reader's words.
    Unreadable(String),
    /// Made for another plan (its id, if it names one) than this one.
    OtherPlan {
        /// The plan it names.
        found: Option<String>,
        /// This plan's id.
        plan: String,
    },
    /// Made for another task than `expected` (the one it names, if any).
    OtherTask {
        /// The task it names.
        found: Option<String>,
        /// The task it should be.
        expected: usize,
    },
    /// Not the size of the tile's image.
    Size {
        /// Its size.
        found: (u32, u32),
        /// The tile image's.
        expected: (u32, u32),
    },
    /// Its pixels do not match their checksum.
    Damaged,
    /// Its steps tag does not read as DONE/STEPS.
    Steps {
        /// The tag's name.
        tag: &'static str,
        /// What it holds, if it is there.
        found: Option<String>,
    },
}

impl fmt::Display for FarmError {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self {
            FarmError::Read { path, error } => write!(f, "{}: cannot read: {error}", path.display()),
            FarmError::Syntax { path, line, column, error } => write!(f, "{}:{line}:{column}: {error}", path.display()),
            FarmError::Plan { path: Some(path), problem } => write!(f, "{}: {problem}", path.display()),
            FarmError::Plan { path: None, problem } => write!(f, "{problem}"),
            FarmError::Tile { path, task, problem } => {
                write!(f, "{}: {problem}: render task {task} again to replace it", path.display())
            }
            FarmError::NoFrame { frame } => write!(f, "no frame {frame} in the plan"),
        }
    }
}

impl std::error::Error for FarmError {}

impl fmt::Display for PlanProblem {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self {
            PlanProblem::Format { found, reads } => {
                write!(f, "plan format {found}, but this crescendo reads format {reads}")
            }
            PlanProblem::Tasks(most) => write!(f, "expected 1 to {most} tasks: at least one frame and one tile"),
            PlanProblem::Align(align) => write!(f, "expected an align that is a power of two, found {align}"),
            PlanProblem::TooLarge((w, h)) => write!(f, "a {w}x{h} frame is larger than any crescendo renders"),
            PlanProblem::TileOutside { tile, size: (tw, th), origin, frame: (w, h), align } => write!(
                f,
                "tile {tile} ({tw}x{th} at {origin:?}) is not inside the {w}x{h} frame at a multiple of {align}"
            ),
            PlanProblem::Cover((w, h)) => write!(f, "the tiles do not cover the {w}x{h} frame exactly once"),
        }
    }
}

impl fmt::Display for TileProblem {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let or_none = |s: &Option<String>| s.clone().unwrap_or_else(|| "none".into());
        match self {
            TileProblem::Unreadable(e) => write!(f, "not a whole tile ({e})"),
            TileProblem::OtherPlan { found, plan } => {
                write!(f, "made for plan {}, not this plan ({plan})", or_none(found))
            }
            TileProblem::OtherTask { found, expected } => {
                write!(f, "made for task {}, not task {expected}", or_none(found))
            }
            TileProblem::Size { found: (w, h), expected: (ew, eh) } => write!(f, "{w}x{h}, not the tile's {ew}x{eh}"),
            TileProblem::Damaged => write!(f, "damaged: its pixels do not match their checksum"),
            TileProblem::Steps { tag, found } => write!(f, "expected `{tag}` to read DONE/STEPS, found {found:?}"),
        }
    }
}
