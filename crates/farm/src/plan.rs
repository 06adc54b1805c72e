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
const FORMAT: u32 = 1;
/// More tasks than any farm runs for one plan; a plan file asking more is refused.
const MAX_TASKS: usize = 1 << 20;

/// A frame, or an animation's frames, cut into tiles (the same tiles for every frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// The layout's version.
    pub crescendo_plan: u32,
    /// Every frame's size, in pixels.
    pub frame: (u32, u32),
    /// Tile origins are multiples of this many pixels, so that a session's root
    /// cells of this side or less line up with the whole frame's.
    pub align: u32,
    /// How the merged PNG encodes values (the scene's choice, or the planner's).
    pub encoding: Encoding,
    /// The frames, one per scene given (an animation's in order).
    pub frames: Vec<Frame>,
    /// Each frame's tiles, the same for every frame.
    pub tiles: Vec<Tile>,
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
    pub window: Window,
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
    /// A plan of `frames` of size `frame`, cut into `tiles` (as [`crate::balance`]
    /// cuts it); refused unless they cover the frame once.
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
            let t = &self.tiles[tile];
            let window = Window::tile(self.frame, t.origin, t.size).expect("checked when read");
            Task { index, frame, tile, window }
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
        let mut area = 0u64;
        for (k, t) in self.tiles.iter().enumerate() {
            let inside = Window::tile(self.frame, t.origin, t.size).is_some();
            if !inside || t.origin.0 % self.align != 0 || t.origin.1 % self.align != 0 {
                let (size, origin, frame, align) = (t.size, t.origin, self.frame, self.align);
                return Err(PlanProblem::TileOutside { tile: k, size, origin, frame, align });
            }
            area += t.size.0 as u64 * t.size.1 as u64;
        }
        // Tiles inside the frame whose areas add up to it cover it once if none overlap.
        let overlap = |a: &Tile, b: &Tile| {
            let apart = |o1: u32, s1: u32, o2: u32, s2: u32| o1 + s1 <= o2 || o2 + s2 <= o1;
            !(apart(a.origin.0, a.size.0, b.origin.0, b.size.0) || apart(a.origin.1, a.size.1, b.origin.1, b.size.1))
        };
        let overlapping = self.tiles.len() <= 4096
            && self.tiles.iter().enumerate().any(|(i, a)| self.tiles[i + 1..].iter().any(|b| overlap(a, b)));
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

    fn plan() -> Plan {
        let map = crate::CostMap { block: 16, columns: 4, rows: 2, costs: vec![1; 8] };
        let frames = vec![Frame { scene: "a.nff".into(), two_sided: false, fingerprint: "0".into() }];
        let tiles = crate::balance(&map, (64, 20), 3).unwrap();
        Plan::new((64, 20), 16, Encoding::Linear, frames, tiles).unwrap()
    }

    #[test]
    fn a_plan_reads_back_as_written_with_the_same_id() {
        let dir = tempfile::tempdir().unwrap();
        let p = plan();
        p.write(dir.path()).unwrap();
        let back = Plan::read(dir.path()).unwrap();
        assert_eq!(back, p);
        assert_eq!(back.id(), p.id());
        assert!(dir.path().join("tiles").is_dir());
    }

    #[test]
    fn a_plan_whose_tiles_do_not_cover_the_frame_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut p = plan();
        p.tiles[1].origin = p.tiles[0].origin;
        p.write(dir.path()).unwrap();
        let e = Plan::read(dir.path()).unwrap_err().to_string();
        assert!(e.contains("plan.json") && e.contains("exactly once"), "{e}");
        let mut p = plan();
        p.tiles[0].origin.0 += 1;
        p.write(dir.path()).unwrap();
        assert!(Plan::read(dir.path()).unwrap_err().to_string().contains("multiple of 16"));
        std::fs::write(dir.path().join(PLAN_FILE), "{\n  \"crescendo_plan\": 1,\n  \"frame\": 3\n}").unwrap();
        let e = Plan::read(dir.path()).unwrap_err().to_string();
        assert!(e.contains("plan.json:3:"), "{e}");
    }

    #[test]
    fn tasks_run_over_frames_then_tiles() {
        let mut p = plan();
        p.frames.push(p.frames[0].clone());
        assert_eq!(p.tasks(), 6);
        let t = p.task(4).unwrap();
        assert_eq!((t.frame, t.tile), (1, 1));
        assert_eq!(t.window.origin, p.tiles[1].origin);
        assert!(p.task(6).is_none());
    }

    #[test]
    fn paths_are_made_relative_where_they_can_be() {
        assert_eq!(relative_to(Path::new("/a/b/s.nff"), Path::new("/a/c/plan")), Path::new("../../b/s.nff"));
        assert_eq!(relative_to(Path::new("/a/plan/s.nff"), Path::new("/a/plan")), Path::new("s.nff"));
        assert_eq!(relative_to(Path::new("s.nff"), Path::new("/a")), Path::new("s.nff"));
        assert_eq!(relative_to(Path::new("/a/s.nff"), Path::new("/b/plan")), Path::new("/a/s.nff"));
    }
}
