//! Putting a frame together from whatever tiles exist.
use crate::error::FarmError;
use crate::plan::Plan;
use crate::tile::{TileImage, read_tile};
use crescendo_film::Image;
use crescendo_scene::Color;
use rayon::prelude::*;
use std::path::Path;

/// How far a tile of the merged frame had got.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TileState {
    /// No tile file yet: the frame shows a checkerboard there.
    Missing,
    /// After `done` of `steps` steps.
    Refining {
        /// Steps the tile file has done.
        done: usize,
        /// Steps its task runs.
        steps: usize,
    },
    /// Every step done: the tile is final.
    Done,
}

/// A frame put together, and the state of each of its tiles.
pub struct Merged {
    /// The frame, each tile's latest image in place (a checkerboard where none landed).
    pub image: Image,
    /// Per tile of the frame, in plan order, how far it had got.
    pub states: Vec<TileState>,
}

impl Merged {
    /// Whether every tile is there and finished.
    pub fn complete(&self) -> bool {
        self.states.iter().all(|s| *s == TileState::Done)
    }
}

/// The side of the squares missing tiles show.
const CHECKER: u32 = 16;
const CHECKER_DARK: f32 = 0.08;
const CHECKER_LIGHT: f32 = 0.16;

/// Frame `frame` of the plan in `dir`, from the tiles there: each tile's latest
/// step, a checkerboard where a tile has not landed yet. A tile file that is
/// not this plan's tile, whole, is an error that names it.
pub fn merge(dir: &Path, plan: &Plan, frame: usize) -> Result<Merged, FarmError> {
    let id = plan.id();
    let (w, h) = plan.frame;
    let mut image = Image::new(w, h);
    let mut states = Vec::with_capacity(plan.tiles.len());
    let tasks = (0..plan.tiles.len())
        .map(|tile| plan.task(frame * plan.tiles.len() + tile).ok_or(FarmError::NoFrame { frame }))
        .collect::<Result<Vec<_>, _>>()?;
    // Read a few at a time, in parallel (decoding is most of a merge), and
    // placed as they come: never more tiles in memory than threads.
    for chunk in tasks.chunks(rayon::current_num_threads().max(1)) {
        let reads: Vec<_> =
            chunk.par_iter().map(|task| read_tile(&id, task, &Plan::files(dir, task.index).image)).collect();
        for (task, read) in chunk.iter().zip(reads) {
            let read = read?;
            states.push(match &read {
                None => TileState::Missing,
                Some(t) if t.done() => TileState::Done,
                Some(t) => TileState::Refining { done: t.steps_done, steps: t.steps },
            });
            let (tw, th) = task.area.size();
            for y in 0..th {
                let (x0, fy) = task.area.place(y);
                let row = &mut image.pixels[(fy * w + x0) as usize..][..tw as usize];
                match &read {
                    Some(TileImage { image: t, .. }) => {
                        row.copy_from_slice(&t.pixels[(y * tw) as usize..][..tw as usize])
                    }
                    None => row.iter_mut().enumerate().for_each(|(x, p)| {
                        let light = ((x0 + x as u32) / CHECKER + fy / CHECKER) % 2 == 1;
                        *p = Color::splat(if light { CHECKER_LIGHT } else { CHECKER_DARK });
                    }),
                }
            }
        }
    }
    Ok(Merged { image, states })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::Frame;
    use crate::tile::write_tile;
    use crate::tiling::Tile;
    use crescendo_scene::Encoding;

    #[test]
    fn tiles_land_in_their_place_and_missing_ones_show_a_checkerboard() {
        let dir = tempfile::tempdir().unwrap();
        let tiles = vec![
            Tile::Rect { origin: (0, 0), size: (16, 8), cost: 1 },
            Tile::Rect { origin: (16, 0), size: (16, 8), cost: 1 },
            Tile::Rect { origin: (0, 8), size: (32, 8), cost: 1 },
        ];
        let frames = vec![Frame { scene: "s.nff".into(), two_sided: false, fingerprint: "0".into() }];
        let plan = Plan { crescendo_plan: 2, frame: (32, 16), align: 8, encoding: Encoding::Linear, frames, tiles };
        plan.write(dir.path()).unwrap();
        let id = plan.id();
        let paint = |task: usize, v: f32, steps_done: usize| {
            let t = plan.task(task).unwrap();
            let mut image = Image::new(t.area.size().0, t.area.size().1);
            image.pixels.iter_mut().for_each(|p| *p = Color::splat(v));
            write_tile(
                &id,
                &t,
                &TileImage { image, steps_done, steps: 2, command: String::new() },
                &Plan::files(dir.path(), task).image,
            )
            .unwrap();
        };
        paint(0, 0.5, 2);
        paint(1, 0.75, 1);
        let m = merge(dir.path(), &plan, 0).unwrap();
        assert_eq!(m.states, [TileState::Done, TileState::Refining { done: 1, steps: 2 }, TileState::Missing]);
        assert!(!m.complete());
        assert_eq!(m.image.get(15, 7), Color::splat(0.5));
        assert_eq!(m.image.get(16, 0), Color::splat(0.75));
        assert_eq!(m.image.get(0, 8), Color::splat(CHECKER_DARK));
        assert_eq!(m.image.get(16, 8), Color::splat(CHECKER_LIGHT));
        paint(1, 0.75, 2);
        paint(2, 1.0, 2);
        assert!(merge(dir.path(), &plan, 0).unwrap().complete());
    }
}
