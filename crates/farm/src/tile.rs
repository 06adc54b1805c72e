//! Tile files: a task's image after its latest step, a float EXR that says
//! which plan, task and step it belongs to, and a checksum of its pixels.
use crate::error::{FarmError, TileProblem};
use crate::plan::{Area, Task};
use crescendo_film::{Image, read_tagged_exr, write_tagged_exr};
use std::io;
use std::path::Path;

const PLAN: &str = "crescendo.plan";
const TASK: &str = "crescendo.task";
const WINDOW: &str = "crescendo.window";
const STEPS: &str = "crescendo.steps";
const PIXELS: &str = "crescendo.pixels";
const COMMAND: &str = "crescendo.command";

/// A tile's image after `steps_done` of its session's `steps` steps.
#[derive(Clone, Debug, PartialEq)]
pub struct TileImage {
    /// The tile's pixels, linear.
    pub image: Image,
    /// Steps done when it was written.
    pub steps_done: usize,
    /// Steps its session runs.
    pub steps: usize,
    /// A fingerprint of the command line that rendered it: a task run again with
    /// the same one finds its tile finished and has nothing to do.
    pub command: String,
}

impl TileImage {
    /// Whether the task's session has finished.
    pub fn done(&self) -> bool {
        self.steps_done >= self.steps
    }
}

fn checksum(image: &Image) -> String {
    format!("{:016x}", xxhash_rust::xxh3::xxh3_64(bytemuck::cast_slice(&image.pixels)))
}

fn window_text(task: &Task) -> String {
    match task.area {
        Area::Window(w) => format!("{} {} {} {}", w.origin.0, w.origin.1, w.size.0, w.size.1),
        Area::Rows { first, every, .. } => format!("rows {first} {every}"),
    }
}

/// Writes task `task`'s tile of the plan `plan_id` to `path`, atomically: a
/// reader finds the previous tile or this one, whole.
pub fn write_tile(plan_id: &str, task: &Task, tile: &TileImage, path: &Path) -> io::Result<()> {
    let tags = [
        (PLAN, plan_id.to_string()),
        (TASK, task.index.to_string()),
        (WINDOW, window_text(task)),
        (STEPS, format!("{}/{}", tile.steps_done, tile.steps)),
        (PIXELS, checksum(&tile.image)),
        (COMMAND, tile.command.clone()),
    ];
    write_tagged_exr(&tile.image, &tags, path)
}

/// Reads task `task`'s tile of the plan `plan_id` from `path`: `None` if there
/// is none yet; an error naming the file when it is not that tile, whole.
pub fn read_tile(plan_id: &str, task: &Task, path: &Path) -> Result<Option<TileImage>, FarmError> {
    let fail = |problem| Err(FarmError::Tile { path: path.to_path_buf(), task: task.index, problem });
    let (image, tags) = match read_tagged_exr(path) {
        Ok(read) => read,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return fail(TileProblem::Unreadable(e.to_string())),
    };
    let tag = |name: &str| tags.iter().find(|(k, _)| k == name).map(|(_, v)| v.as_str());
    let owned = |name: &str| tag(name).map(str::to_string);
    if tag(PLAN) != Some(plan_id) {
        return fail(TileProblem::OtherPlan { found: owned(PLAN), plan: plan_id.to_string() });
    }
    if tag(TASK) != Some(&task.index.to_string()) || tag(WINDOW) != Some(&window_text(task)) {
        return fail(TileProblem::OtherTask { found: owned(TASK), expected: task.index });
    }
    if (image.width, image.height) != task.area.size() {
        return fail(TileProblem::Size { found: (image.width, image.height), expected: task.area.size() });
    }
    if tag(PIXELS) != Some(&checksum(&image)) {
        return fail(TileProblem::Damaged);
    }
    let steps = tag(STEPS).and_then(|s| s.split_once('/')).and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)));
    let Some((steps_done, steps)) = steps else {
        return fail(TileProblem::Steps { tag: STEPS, found: owned(STEPS) });
    };
    let command = tag(COMMAND).unwrap_or_default().to_string();
    Ok(Some(TileImage { image, steps_done, steps, command }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crescendo_film::Window;
    use crescendo_scene::Color;

    fn task(index: usize) -> Task {
        Task { index, frame: 0, tile: index, area: Area::Window(Window::tile((64, 32), (32, 0), (32, 32)).unwrap()) }
    }

    fn tile() -> TileImage {
        let mut image = Image::new(32, 32);
        image.pixels.iter_mut().enumerate().for_each(|(k, p)| *p = Color::splat(k as f32 / 1024.0));
        TileImage { image, steps_done: 2, steps: 3, command: "c0ffee".into() }
    }

    #[test]
    fn a_tile_reads_back_and_a_missing_one_is_none() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("0001.exr");
        assert_eq!(read_tile("p", &task(1), &path).unwrap(), None);
        write_tile("p", &task(1), &tile(), &path).unwrap();
        let back = read_tile("p", &task(1), &path).unwrap().unwrap();
        assert_eq!(back, tile());
        assert!(!back.done());
    }

    #[test]
    fn another_plans_or_tasks_or_a_damaged_tile_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("0001.exr");
        write_tile("p", &task(1), &tile(), &path).unwrap();
        let e = read_tile("q", &task(1), &path).unwrap_err().to_string();
        assert!(e.contains("0001.exr") && e.contains("plan p, not this plan (q)") && e.contains("task 1 again"), "{e}");
        assert!(read_tile("p", &task(2), &path).unwrap_err().to_string().contains("made for task 1, not task 2"));
        // A pixel changed where the EXR's own structure cannot tell.
        let mut damaged = tile();
        damaged.image.pixels[5].x += 1.0;
        let mut tags = vec![];
        for (k, v) in [
            (PLAN, "p".to_string()),
            (TASK, "1".into()),
            (WINDOW, window_text(&task(1))),
            (STEPS, "2/3".into()),
            (PIXELS, checksum(&tile().image)),
            (COMMAND, "c0ffee".into()),
        ] {
            tags.push((k, v));
        }
        write_tagged_exr(&damaged.image, &tags, &path).unwrap();
        assert!(read_tile("p", &task(1), &path).unwrap_err().to_string().contains("damaged"));
        std::fs::write(&path, b"v 1 2 3").unwrap();
        assert!(read_tile("p", &task(1), &path).unwrap_err().to_string().contains("not a whole tile"));
    }
}
