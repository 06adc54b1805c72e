//! A plain render's checkpoint: an append-only journal of its finished rows.
//!
//! A plain render (`render -o` with `--checkpoint`) has no state beyond its
//! image: each row is final once traced. So instead of a session's snapshot (a
//! plain render in a session ran 1.25-1.5x the render without, 2026-12-23), it
//! renders as without a checkpoint, rows in parallel, each row kept apart as it
//! finishes, and a thread of its own appends the rows finished since its last
//! turn to the journal every `--checkpoint-every` seconds and flushes it: the
//! render never waits. A record is a row and its checksum; a kill mid-append
//! leaves a record cut short, and the reader takes the longest whole prefix,
//! which `--resume` keeps and appends to. The rows are independent and
//! deterministic: a resumed render traces the rows missing and writes the
//! uninterrupted render's bytes. Nothing is rewritten, so there is nothing to
//! compact: the journal ends at the image's size in floats.
//!
//! Layout (little-endian): `crescJRN`, the format (`u32`), the header's length
//! (`u64`) and XXH3-64 (`u64`), the header (postcard: crescendo's version, the
//! scene's fingerprint, the command line and its directory, the image's size),
//! then records: the row (`u32`), its XXH3-64 (`u64`), its pixels (`width` x 3
//! `f32`).
use crate::checkpoints::{INTERRUPTED, catch_interrupts};
use crescendo_farm::Area;
use crescendo_film::{Image, remove_stale_temporaries, write_atomically};
use crescendo_scene::Color;
pub use crescendo_session::journal::{Header, Journal, decode, is_journal, record};
use crescendo_tracer::{CameraRays, RayCounts, ShadowCache, Tracer};
use rayon::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::{Condvar, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// Reads a journal file (its whole prefix, records up to the first damaged).
pub fn open(path: &Path) -> Result<Journal, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    decode(&bytes).map_err(|e| format!("{}: {e}", path.display()))
}

/// A new journal at `path`, its header only, put in place atomically.
fn create(path: &Path, header: &Header) -> Result<(), String> {
    let bytes = crescendo_session::journal::head(header);
    write_atomically(path, |tmp| std::fs::write(tmp, &bytes)).map_err(|e| cannot_write(path, e))
}

fn cannot_write(path: &Path, e: std::io::Error) -> String {
    format!("{}: cannot write the checkpoint: {e} (the rows already in it are kept)", path.display())
}

/// What a journaled render is told: where, how often, and what it resumes.
pub struct Plain<'a> {
    pub path: PathBuf,
    pub every: Duration,
    pub keep: bool,
    pub header: Header,
    /// The rows a journal already holds (resuming), and its whole prefix's length.
    pub resumed: Option<Journal>,
    pub tracer: &'a Tracer<'a>,
    /// The part of the frame rendered (a farm's tile), `header.size` its image's
    /// size; the journal's rows are the image's.
    pub area: Area,
    pub progress: &'a (dyn Fn(u64) + Sync),
}

/// Renders the image, journaling its rows; on SIGINT or SIGTERM appends the
/// rows finished, says how to go on and exits with [`INTERRUPTED`].
pub fn render(plain: Plain) -> Result<(Image, RayCounts), String> {
    let Plain { path, every, keep, header, resumed, tracer, area, progress } = plain;
    let (width, height) = header.size;
    remove_stale_temporaries(&path);
    let rows: Vec<OnceLock<Vec<Color>>> = (0..height).map(|_| OnceLock::new()).collect();
    // Rows already on disk (resuming) are not written again.
    let mut written = vec![false; height as usize];
    let valid = match resumed {
        Some(journal) => {
            for (y, row) in journal.rows.into_iter().enumerate() {
                if let Some(row) = row {
                    written[y] = true;
                    let _ = rows[y].set(row);
                }
            }
            Some(journal.valid)
        }
        None => {
            create(&path, &header)?;
            None
        }
    };
    let mut file = std::fs::OpenOptions::new().write(true).open(&path).map_err(|e| cannot_write(&path, e))?;
    if let Some(valid) = valid {
        // A record cut short by a kill goes; the new ones follow the whole prefix.
        file.set_len(valid).map_err(|e| cannot_write(&path, e))?;
    }
    use std::io::Seek;
    file.seek(std::io::SeekFrom::End(0)).map_err(|e| cannot_write(&path, e))?;
    // Caught before it is said: a Ctrl-C right after the line is handled.
    let interrupted = catch_interrupts("saving the rows finished")?;
    eprintln!("checkpoints: every {}s, on Ctrl-C -> {}", every.as_secs_f64(), path.display());

    let camera = CameraRays::window(&tracer.scene.camera, &area.window());
    // Set when the rows are done (or stopped): the writer's last turn.
    let finished = (Mutex::new(false), Condvar::new());
    let mut wrote = Ok(0u64);
    let counts = std::thread::scope(|scope| {
        let writer = scope.spawn(|| {
            let (lock, wake) = &finished;
            let mut appended = 0u64;
            loop {
                let deadline = Instant::now() + every;
                let mut done = lock.lock().expect("no writer panics holding it");
                while !*done && Instant::now() < deadline {
                    done = wake.wait_timeout(done, deadline - Instant::now()).expect("no panic").0;
                }
                let last = *done;
                drop(done);
                // The last turn appends only for an interruption or a kept journal.
                if !last || interrupted.load(Ordering::SeqCst) || keep {
                    let start = Instant::now();
                    let mut bytes = Vec::new();
                    let mut n = 0;
                    for (y, row) in rows.iter().enumerate() {
                        if let (false, Some(row)) = (written[y], row.get()) {
                            bytes.extend(record(y as u32, row));
                            written[y] = true;
                            n += 1;
                        }
                    }
                    if n > 0 {
                        file.write_all(&bytes).and_then(|()| file.sync_data()).map_err(|e| cannot_write(&path, e))?;
                        appended += bytes.len() as u64;
                        let done = written.iter().filter(|&&w| w).count();
                        eprintln!(
                            "checkpoint: {n} rows appended ({done} of {height}), {:.1} MB, written in {:.0} ms -> {}",
                            bytes.len() as f64 / 1e6,
                            start.elapsed().as_secs_f64() * 1e3,
                            path.display()
                        );
                    }
                }
                if last {
                    return Ok::<u64, String>(appended);
                }
            }
        });
        let counts: RayCounts = (0..height)
            .into_par_iter()
            .filter(|&y| rows[y as usize].get().is_none())
            .map(|y| {
                let mut counts = RayCounts::default();
                if interrupted.load(Ordering::SeqCst) {
                    return counts;
                }
                let line = area.row(y) as f32 + 0.5;
                let eyes: Vec<_> = (0..width).map(|x| camera.ray(x as f32 + 0.5, line)).collect();
                let mut row = vec![Color::ZERO; eyes.len()];
                tracer.trace_eyes(&eyes, &mut row, &mut counts, &mut ShadowCache::default());
                let _ = rows[y as usize].set(row);
                progress(1);
                counts
            })
            .reduce(RayCounts::default, |mut a, b| {
                a += b;
                a
            });
        *finished.0.lock().expect("no panic") = true;
        finished.1.notify_all();
        wrote = writer.join().unwrap_or_else(|_| Err("the checkpoint writer failed".into()));
        counts
    });
    wrote?;
    if interrupted.load(Ordering::SeqCst) {
        eprintln!("crescendo: interrupted; resume with: crescendo render --resume {}", path.display());
        std::process::exit(INTERRUPTED);
    }
    let mut image = Image::new(width, height);
    for (y, row) in rows.into_iter().enumerate() {
        let row = row.into_inner().expect("every row traced");
        image.pixels[y * width as usize..(y + 1) * width as usize].copy_from_slice(&row);
    }
    Ok((image, counts))
}

/// A completed render's journal: kept (`--keep-checkpoint`, whole by now), or removed.
pub fn finish(path: &Path, keep: bool) {
    if keep {
        return;
    }
    match std::fs::remove_file(path) {
        Ok(()) => eprintln!("checkpoint: render complete, removed {}", path.display()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => eprintln!("crescendo: warning: {}: cannot remove: {e}", path.display()),
    }
}
