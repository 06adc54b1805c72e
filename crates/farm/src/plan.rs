//! The tile plan: which frames, cut into which tiles; one task a frame's tile.
//! It lives in its folder as `plan.json`, and the tasks' files beside it in
//! `tiles/`.
use crate::error::{FarmError, PlanProblem};
use crate::tiling::Tile;
use crescendo_film::Window;
use crescendo_scene::Encoding;
use serde::{Deserialize, Serialize};
use std::io;
use std::path::{Path, PathBuf};

/// The plan's file in its folder.
pub const PLAN_FILE: &str = "plan.json";
/// The version of `plan.json`'s layout this crescendo reads and writes.
const FORMAT: u32 = 2;
/// More tasks than any farm runs for one plan; a plan file asking more is refused.
const MAX_TASKS: usize = 1 << 20;

/// A frame, or an animation's frames, cut into tiles (the same tiles for every frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// The layout's version.
    pub crescendo_plan: u32,
    /// Every frame's size, in pixels.
    pub frame: (u32, u32),
    /// Rectangles' origins are multiples of this many pixels, so that a
    /// session's root cells of this side or less line up with the whole frame's.
    pub align: u32,
    /// How the merged PNG encodes values (the scene's choice, or the planner's).
    pub encoding: Encoding,
    /// The frames, one per scene given (an animation's in order).
    pub frames: Vec<Frame>,
    /// Each frame's tiles, the same for every frame: all interleaved rows, or
    /// all rectangles.
    pub tiles: Vec<Tile>,
}

/// Read before the rest of a `plan.json`, so that another format is refused as
/// such rather than as a syntax error in what it holds.
#[derive(Deserialize)]
struct Version {
    crescendo_plan: u32,
}

/// One frame: the scene file it renders.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Relative to the plan's folder where it can be, so that the folder and the
    /// scenes may move together (a shared volume mounted elsewhere on the nodes).
    pub scene: PathBuf,
    /// Whether every surface is made two-sided (`--two-sided`).
    pub two_sided: bool,
    /// The scene as it was read when the plan was made, so a task notices a scene
    /// changed since.
    pub fingerprint: String,
}

/// One unit of work: a frame's tile.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Task {
    /// The task's number, as `--tile` gives it.
    pub index: usize,
    /// The frame it renders.
    pub frame: usize,
    /// Its tile among the frame's.
    pub tile: usize,
    /// The pixels of the frame it renders.
    pub area: Area,
}

/// The pixels of the frame a task renders, as the rows of its tile's image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Area {
    /// A rectangle of the frame.
    Window(Window),
    /// Whole rows of a `frame`: `first`, `first + every`, ...
    Rows {
        /// The frame's size.
        frame: (u32, u32),
        /// The first row.
        first: u32,
        /// The distance between rows.
        every: u32,
    },
}

impl Area {
    /// The tile image's size.
    pub fn size(&self) -> (u32, u32) {
        match *self {
            Area::Window(w) => w.size,
            Area::Rows { frame: (w, h), first, every } => (w, (h - first).div_ceil(every)),
        }
    }

    /// What its camera spans: the rectangle, or the whole frame for rows.
    pub fn window(&self) -> Window {
        match *self {
            Area::Window(w) => w,
            Area::Rows { frame, .. } => Window::whole(frame.0, frame.1),
        }
    }

    /// The tile image's row `i` as a row of [`Area::window`].
    pub fn row(&self, i: u32) -> u32 {
        match *self {
            Area::Window(_) => i,
            Area::Rows { first, every, .. } => first + i * every,
        }
    }

    /// The frame pixel where the tile image's row `i` starts.
    pub fn place(&self, i: u32) -> (u32, u32) {
        let w = self.window();
        (w.origin.0, w.origin.1 + self.row(i))
    }
}

impl std::fmt::Display for Area {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            Area::Window(w) => write!(f, "{w}"),
            Area::Rows { frame: (w, h), first, every } => {
                write!(f, "rows {first}, {first} + {every}, ... of {w}x{h}: {}", self.size().1)
            }
        }
    }
}

/// Where a task's files go in the plan's folder.
#[derive(Clone, Debug)]
pub struct TaskFiles {
    /// The tile's image after its latest step (a float EXR, see [`crate::write_tile`]).
    pub image: PathBuf,
    /// Its session's `stats.json`.
    pub stats: PathBuf,
    /// Its session's checkpoint.
    pub checkpoint: PathBuf,
}

impl Plan {
    /// A plan of `frames` of size `frame`, cut into `tiles` (as
    /// [`crate::interleave`] or [`crate::balance`] cut it); refused unless they
    /// cover the frame once.
    pub fn new(
        frame: (u32, u32),
        align: u32,
        encoding: Encoding,
        frames: Vec<Frame>,
        tiles: Vec<Tile>,
    ) -> Result<Plan, FarmError> {
        let plan = Plan { crescendo_plan: FORMAT, frame, align, encoding, frames, tiles };
        plan.check().map_err(|problem| FarmError::Plan { path: None, problem })?;
        Ok(plan)
    }

    /// The plan's identity: a checksum of what it says, which every tile file
    /// carries, so that a tile of an earlier plan in the same folder is not
    /// taken for one of this.
    pub fn id(&self) -> String {
        let text = serde_json::to_vec(self).expect("a plan serialises");
        format!("{:016x}", xxhash_rust::xxh3::xxh3_64(&text))
    }

    /// Tasks in the plan: a frame's tiles times its frames.
    pub fn tasks(&self) -> usize {
        self.frames.len() * self.tiles.len()
    }

    /// Task `index`: frame `index / tiles`, tile `index % tiles`.
    pub fn task(&self, index: usize) -> Option<Task> {
        (index < self.tasks()).then(|| {
            let (frame, tile) = (index / self.tiles.len(), index % self.tiles.len());
            let area = match self.tiles[tile] {
                Tile::Rows { first, every, .. } => Area::Rows { frame: self.frame, first, every },
                Tile::Rect { origin, size, .. } => {
                    Area::Window(Window::tile(self.frame, origin, size).expect("checked when read"))
                }
            };
            Task { index, frame, tile, area }
        })
    }

    /// Frame `frame`'s scene file, as a path to open from here.
    pub fn scene_path(&self, dir: &Path, frame: usize) -> PathBuf {
        dir.join(&self.frames[frame].scene)
    }

    /// Whether frame `frame`'s scene lies inside the plan's folder (a relative
    /// path that never climbs above it): errors about a scene elsewhere quote
    /// nothing of it, since whoever wrote the plan chose what it reaches.
    pub fn scene_inside(&self, frame: usize) -> bool {
        let mut depth = 0i32;
        for part in Path::new(&self.frames[frame].scene).components() {
            match part {
                std::path::Component::Normal(_) => depth += 1,
                std::path::Component::CurDir => {}
                std::path::Component::ParentDir => depth -= 1,
                _ => return false,
            }
            if depth < 0 {
                return false;
            }
        }
        true
    }

    /// Writes `plan.json` into `dir` atomically, making `dir` and `dir/tiles`.
    pub fn write(&self, dir: &Path) -> io::Result<()> {
        std::fs::create_dir_all(dir.join("tiles"))?;
        let text = serde_json::to_string_pretty(self).expect("a plan serialises") + "\n";
        crescendo_film::write_atomically(&dir.join(PLAN_FILE), |tmp| std::fs::write(tmp, &text))
    }

    /// Reads and checks `dir/plan.json`.
    pub fn read(dir: &Path) -> Result<Plan, FarmError> {
        let path = dir.join(PLAN_FILE);
        let text = std::fs::read_to_string(&path).map_err(|error| FarmError::Read { path: path.clone(), error })?;
        Plan::parse(&text, &path)
    }

    /// Reads and checks the text of a `plan.json`; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Plan, FarmError> {
        if let Ok(Version { crescendo_plan: found }) = serde_json::from_str(text)
            && found != FORMAT
        {
            let problem = PlanProblem::Format { found, reads: FORMAT };
            return Err(FarmError::Plan { path: Some(path.to_path_buf()), problem });
        }
        let plan: Plan = serde_json::from_str(text).map_err(|e| FarmError::Syntax {
            path: path.to_path_buf(),
            line: e.line(),
            column: e.column(),
            error: e.to_string(),
        })?;
        plan.check().map_err(|problem| FarmError::Plan { path: Some(path.to_path_buf()), problem })?;
        Ok(plan)
    }

    /// What the tasks rely on: tiles that cover the frame once, aligned.
    fn check(&self) -> Result<(), PlanProblem> {
        if self.crescendo_plan != FORMAT {
            return Err(PlanProblem::Format { found: self.crescendo_plan, reads: FORMAT });
        }
        if self.frames.is_empty() || self.tiles.is_empty() || self.tasks() > MAX_TASKS {
            return Err(PlanProblem::Tasks(MAX_TASKS));
        }
        if !self.align.is_power_of_two() {
            return Err(PlanProblem::Align(self.align));
        }
        let (w, h) = self.frame;
        if w as u64 * h as u64 > crescendo_film::MAX_PIXELS {
            return Err(PlanProblem::TooLarge((w, h)));
        }
        // A rectangle: its tile's number, origin and size.
        type Placed = (usize, (u32, u32), (u32, u32));
        let rects: Vec<Placed> = (self.tiles.iter().enumerate())
            .filter_map(|(k, t)| match *t {
                Tile::Rect { origin, size, .. } => Some((k, origin, size)),
                Tile::Rows { .. } => None,
            })
            .collect();
        if rects.is_empty() {
            // Rows: tile k takes every n-th row from row k, n the tile count.
            let n = self.tiles.len();
            let interleaved = |(k, t): (usize, &Tile)| matches!(*t, Tile::Rows { first, every, .. } if first as usize == k && every as usize == n);
            if n > h as usize || !self.tiles.iter().enumerate().all(interleaved) {
                return Err(PlanProblem::Cover((w, h)));
            }
            return Ok(());
        }
        if rects.len() != self.tiles.len() {
            return Err(PlanProblem::Cover((w, h)));
        }
        let mut area = 0u64;
        for &(k, origin, size) in &rects {
            let inside = Window::tile(self.frame, origin, size).is_some();
            if !inside || origin.0 % self.align != 0 || origin.1 % self.align != 0 {
                let (frame, align) = (self.frame, self.align);
                return Err(PlanProblem::TileOutside { tile: k, size, origin, frame, align });
            }
            area += size.0 as u64 * size.1 as u64;
        }
        // Tiles inside the frame whose areas add up to it cover it once if none overlap.
        let overlap = |(_, ao, az): &Placed, (_, bo, bz): &Placed| {
            let apart = |o1: u32, s1: u32, o2: u32, s2: u32| o1 + s1 <= o2 || o2 + s2 <= o1;
            !(apart(ao.0, az.0, bo.0, bz.0) || apart(ao.1, az.1, bo.1, bz.1))
        };
        let overlapping =
            rects.len() <= 4096 && rects.iter().enumerate().any(|(i, a)| rects[i + 1..].iter().any(|b| overlap(a, b)));
        if area != w as u64 * h as u64 || overlapping {
            return Err(PlanProblem::Cover((w, h)));
        }
        Ok(())
    }

    /// Where task `index` keeps its files.
    pub fn files(dir: &Path, index: usize) -> TaskFiles {
        let base = dir.join("tiles").join(format!("{index:04}"));
        TaskFiles {
            image: base.with_extension("exr"),
            stats: base.with_extension("json"),
            checkpoint: base.with_extension("ckpt"),
        }
    }
}

/// `path` relative to the folder `base`, when both are absolute and share more
/// than the root; otherwise `path` as it is.
pub fn relative_to(path: &Path, base: &Path) -> PathBuf {
    use std::path::Component;
    if !path.is_absolute() || !base.is_absolute() {
        return path.to_path_buf();
    }
    let (p, b): (Vec<Component>, Vec<Component>) = (path.components().collect(), base.components().collect());
    let common = p.iter().zip(&b).take_while(|(x, y)| x == y).count();
    if common <= 1 {
        return path.to_path_buf();
    }
    let mut out: PathBuf = b[common..].iter().map(|_| Component::ParentDir).collect();
    out.extend(&p[common..]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan_of(tiles: impl Fn(&crate::CostMap) -> Vec<Tile>) -> Plan {
        let map = crate::CostMap { block: 16, columns: 4, rows: 2, costs: vec![1; 8] };
        let frames = vec![Frame { scene: "a.nff".into(), two_sided: false, fingerprint: "0".into() }];
        Plan::new((64, 20), 16, Encoding::Linear, frames, tiles(&map)).unwrap()
    }

    fn plan() -> Plan {
        plan_of(|map| crate::interleave(map, (64, 20), 3).unwrap())
    }

    fn rects() -> Plan {
        plan_of(|map| crate::balance(map, (64, 20), 3).unwrap())
    }

    #[test]
    fn a_plan_reads_back_as_written_with_the_same_id() {
        let dir = tempfile::tempdir().unwrap();
        for p in [plan(), rects()] {
            p.write(dir.path()).unwrap();
            let back = Plan::read(dir.path()).unwrap();
            assert_eq!(back, p);
            assert_eq!(back.id(), p.id());
            assert!(dir.path().join("tiles").is_dir());
        }
    }

    #[test]
    fn a_plan_whose_tiles_do_not_cover_the_frame_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let refused = |p: &Plan| {
            p.write(dir.path()).unwrap();
            Plan::read(dir.path()).unwrap_err().to_string()
        };
        let mut p = rects();
        let Tile::Rect { origin, .. } = p.tiles[0] else { panic!() };
        if let Tile::Rect { origin: o, .. } = &mut p.tiles[1] {
            *o = origin;
        }
        let e = refused(&p);
        assert!(e.contains("plan.json") && e.contains("exactly once"), "{e}");
        let mut p = rects();
        if let Tile::Rect { origin, .. } = &mut p.tiles[0] {
            origin.0 += 1;
        }
        assert!(refused(&p).contains("multiple of 16"));
        // Rows that repeat one, or skip one, or rows beside rectangles.
        let mut p = plan();
        p.tiles[2] = p.tiles[1];
        assert!(refused(&p).contains("exactly once"));
        let mut p = plan();
        p.tiles.pop();
        assert!(refused(&p).contains("exactly once"));
        let mut p = plan();
        p.tiles[0] = rects().tiles[0];
        assert!(refused(&p).contains("exactly once"));
        std::fs::write(dir.path().join(PLAN_FILE), "{\n  \"crescendo_plan\": 2,\n  \"frame\": 3\n}").unwrap();
        let e = Plan::read(dir.path()).unwrap_err().to_string();
        assert!(e.contains("plan.json:3:"), "{e}");
    }

    #[test]
    fn a_plan_of_another_format_is_refused_as_such() {
        let dir = tempfile::tempdir().unwrap();
        // The rectangles of format 1, which this format's tiles do not read as.
        let old = r#"{"crescendo_plan": 1, "frame": [64, 20], "align": 16, "encoding": "Linear", "frames": [],
            "tiles": [{"origin": [0, 0], "size": [64, 20], "cost": 1}]}"#;
        std::fs::write(dir.path().join(PLAN_FILE), old).unwrap();
        let e = Plan::read(dir.path()).unwrap_err().to_string();
        assert!(e.contains("plan.json: plan format 1, but this crescendo reads format 2"), "{e}");
    }

    #[test]
    fn tasks_run_over_frames_then_tiles() {
        let mut p = plan();
        p.frames.push(p.frames[0].clone());
        assert_eq!(p.tasks(), 6);
        let t = p.task(4).unwrap();
        assert_eq!((t.frame, t.tile), (1, 1));
        // Rows 1, 4, ..., 19 of 20.
        assert_eq!(t.area.size(), (64, 7));
        assert_eq!((t.area.place(0), t.area.place(6)), ((0, 1), (0, 19)));
        assert!(p.task(6).is_none());
        let r = rects();
        let Tile::Rect { origin, size, .. } = r.tiles[1] else { panic!() };
        let t = r.task(1).unwrap();
        assert_eq!((t.area.size(), t.area.place(1)), (size, (origin.0, origin.1 + 1)));
    }

    #[test]
    fn paths_are_made_relative_where_they_can_be() {
        assert_eq!(relative_to(Path::new("/a/b/s.nff"), Path::new("/a/c/plan")), Path::new("../../b/s.nff"));
        assert_eq!(relative_to(Path::new("/a/plan/s.nff"), Path::new("/a/plan")), Path::new("s.nff"));
        assert_eq!(relative_to(Path::new("s.nff"), Path::new("/a")), Path::new("s.nff"));
        assert_eq!(relative_to(Path::new("/a/s.nff"), Path::new("/b/plan")), Path::new("/a/s.nff"));
    }
}
