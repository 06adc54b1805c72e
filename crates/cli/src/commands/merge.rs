//! `crescendo merge`: a farm's frame put together from the tiles that have landed,
//! once or (`--watch`) again each time a tile lands, until all are done.
use crate::args::{ExrArg, MergeArgs};
use crescendo_farm::{Plan, TileState, merge};
use crescendo_film::{ExrPrecision, OutputFormat, write_image};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

/// How long tile files must stay unchanged before a watching merge reads them.
const QUIET: Duration = Duration::from_millis(150);
/// A watching merge looks again this often even if no change was seen (a
/// shared file system may not report writes made on other machines).
const POLL: Duration = Duration::from_secs(5);

pub fn run(args: MergeArgs) -> Result<(), String> {
    let plan = Plan::read(&args.plan).map_err(|e| e.to_string())?;
    let frames: Vec<usize> = match args.frame {
        Some(f) if f < plan.frames.len() => vec![f],
        Some(f) => return Err(format!("--frame {f}: the plan has frames 0 to {}", plan.frames.len() - 1)),
        None => (0..plan.frames.len()).collect(),
    };
    if frames.len() > 1 && !args.output.to_string_lossy().contains('#') {
        return Err(format!(
            "{}: the plan has {} frames: name the output with a run of `#` for the frame number (frame-####.png), \
             or give --frame",
            args.output.display(),
            frames.len()
        ));
    }
    let precision = match args.exr {
        ExrArg::Half => ExrPrecision::Half,
        ExrArg::Float => ExrPrecision::Float,
    };
    let format = OutputFormat::from_path(&args.output, plan.encoding, precision)
        .ok_or_else(|| format!("{}: expected an output ending in .png or .exr", args.output.display()))?;

    let (events, changed) = mpsc::channel();
    let _watcher = match args.watch {
        true => Some(watch(&args.plan.join("tiles"), events)?),
        false => None,
    };
    let mut dirty: BTreeSet<usize> = frames.iter().copied().collect();
    let mut complete: BTreeSet<usize> = BTreeSet::new();
    loop {
        for &frame in &dirty {
            let merged = match merge(&args.plan, &plan, frame) {
                Ok(m) => m,
                // A watching merge waits for the task to write the tile again.
                Err(e) if args.watch => {
                    eprintln!("crescendo: warning: {e}");
                    continue;
                }
                Err(e) => return Err(e.to_string()),
            };
            let path = frame_path(&args.output, frame);
            write_image(&merged.image, &path, format).map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
            eprintln!("frame {frame}: {} -> {}", summary(&merged.states), path.display());
            if merged.complete() {
                complete.insert(frame);
            }
        }
        if !args.watch || frames.iter().all(|f| complete.contains(f)) {
            return Ok(());
        }
        // The frames whose tiles changed, once they have been quiet for a moment.
        dirty = match changed.recv_timeout(POLL) {
            Ok(task) => {
                let mut tasks = vec![task];
                while let Ok(t) = changed.recv_timeout(QUIET) {
                    tasks.push(t);
                }
                tasks.into_iter().flatten().map(|t| t / plan.tiles.len()).filter(|f| frames.contains(f)).collect()
            }
            Err(_) => frames.iter().copied().filter(|f| !complete.contains(f)).collect(),
        };
        dirty.retain(|f| !complete.contains(f));
    }
}

/// Watches the plan's `tiles/` folder and sends the task of each tile image
/// written (`None` when the name does not tell).
fn watch(tiles: &Path, events: mpsc::Sender<Option<usize>>) -> Result<notify::RecommendedWatcher, String> {
    use notify::Watcher;
    let mut watcher = notify::recommended_watcher(move |event: notify::Result<notify::Event>| {
        let Ok(event) = event else { return };
        if event.kind.is_access() {
            return;
        }
        for path in event.paths.iter().filter(|p| p.extension().is_some_and(|e| e == "exr")) {
            let task = path.file_stem().and_then(|s| s.to_str()).and_then(|s| s.parse().ok());
            let _ = events.send(task);
        }
    })
    .map_err(|e| format!("cannot watch {}: {e}", tiles.display()))?;
    watcher
        .watch(tiles, notify::RecursiveMode::NonRecursive)
        .map_err(|e| format!("cannot watch {}: {e}", tiles.display()))?;
    Ok(watcher)
}

/// `output` with its run of `#` replaced by the frame number, as wide as the run.
fn frame_path(output: &Path, frame: usize) -> PathBuf {
    let text = output.to_string_lossy();
    let Some(start) = text.find('#') else { return output.to_path_buf() };
    let width = text[start..].chars().take_while(|&c| c == '#').count();
    PathBuf::from(format!("{}{frame:0width$}{}", &text[..start], &text[start + width..]))
}

fn summary(states: &[TileState]) -> String {
    let count = |f: &dyn Fn(&TileState) -> bool| states.iter().filter(|s| f(s)).count();
    let done = count(&|s| *s == TileState::Done);
    let missing = count(&|s| *s == TileState::Missing);
    let refining = states.len() - done - missing;
    format!("{done} of {} tiles done, {refining} refining, {missing} missing", states.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_of_hashes_becomes_the_frame_number() {
        assert_eq!(frame_path(Path::new("out/f-####.png"), 7), Path::new("out/f-0007.png"));
        assert_eq!(frame_path(Path::new("f#.exr"), 12), Path::new("f12.exr"));
        assert_eq!(frame_path(Path::new("f.png"), 3), Path::new("f.png"));
    }
}
