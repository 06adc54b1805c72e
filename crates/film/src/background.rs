//! Writing images on a thread of their own, so that encoding one overlaps what
//! the caller does next (a progressive render's next step).
use crate::image::Rgb8Image;
use crate::write::{flush_to_disk, write_png_unflushed};
use std::io;
use std::path::PathBuf;
use std::sync::mpsc::{Receiver, SyncSender, channel, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A write the thread has done.
pub struct Written {
    /// Where the image went.
    pub path: PathBuf,
    /// The image, handed back so that its buffer can be filled again.
    pub image: Rgb8Image,
    /// How long encoding and writing took, or why the write failed.
    pub result: io::Result<Duration>,
}

struct Job {
    image: Rgb8Image,
    path: PathBuf,
}

/// Writes the PNGs queued to it, in order and each atomically (a temporary file
/// renamed once complete, as [`crate::write_atomically`] does): a file appears
/// whole or not at all as soon as it is written. They are flushed to disk all
/// together by [`BackgroundWriter::finish`], not one by one: a flush stalls the
/// caller's threads too, and one `fsync` a step costs a progressive render's
/// tracing more than encoding its images does.
/// Dropping it waits for the writes already queued, and flushes nothing.
pub struct BackgroundWriter {
    jobs: Option<SyncSender<Job>>,
    done: Receiver<Written>,
    thread: Option<JoinHandle<()>>,
    /// Queued and not yet handed back.
    outstanding: usize,
    /// Files written and handed back, to flush at the end.
    unflushed: Vec<PathBuf>,
}

impl BackgroundWriter {
    /// Starts the writer's thread.
    pub fn new() -> io::Result<Self> {
        // One image waits while one is written: a caller faster than the disk is
        // held back instead of piling images up in memory.
        let (jobs, inbox) = sync_channel::<Job>(1);
        let (outbox, done) = channel();
        let thread = std::thread::Builder::new().name("image writer".into()).spawn(move || {
            for Job { image, path } in inbox {
                let start = Instant::now();
                let result = write_png_unflushed(&image, &path).map(|()| start.elapsed());
                if outbox.send(Written { path, image, result }).is_err() {
                    break;
                }
            }
        })?;
        Ok(BackgroundWriter { jobs: Some(jobs), done, thread: Some(thread), outstanding: 0, unflushed: Vec::new() })
    }

    /// Queues `image` to be written to `path`; waits only while another image is
    /// already waiting its turn.
    pub fn write(&mut self, image: Rgb8Image, path: PathBuf) -> io::Result<()> {
        let jobs = self.jobs.as_ref().expect("jobs close only when the writer finishes");
        jobs.send(Job { image, path }).map_err(|_| io::Error::other("the image writer thread stopped"))?;
        self.outstanding += 1;
        Ok(())
    }

    /// The writes done so far, in the order they were queued, without waiting.
    pub fn done(&mut self) -> Vec<Written> {
        let written: Vec<Written> = self.done.try_iter().collect();
        self.hand_back(&written);
        written
    }

    /// Waits for every queued write and flushes every file written to disk;
    /// returns the writes not yet handed back by [`BackgroundWriter::done`], in order.
    pub fn finish(mut self) -> io::Result<Vec<Written>> {
        self.sync()
    }

    /// [`BackgroundWriter::finish`], keeping the writer for more: after it, every
    /// image queued so far is on disk.
    pub fn sync(&mut self) -> io::Result<Vec<Written>> {
        let written: Vec<Written> = self.done.iter().take(self.outstanding).collect();
        if written.len() < self.outstanding {
            return Err(io::Error::other("the image writer thread stopped"));
        }
        self.hand_back(&written);
        for path in std::mem::take(&mut self.unflushed) {
            flush_to_disk(&path)
                .map_err(|e| io::Error::new(e.kind(), format!("{}: cannot flush: {e}", path.display())))?;
        }
        Ok(written)
    }

    fn hand_back(&mut self, written: &[Written]) {
        self.outstanding -= written.len();
        self.unflushed.extend(written.iter().filter(|w| w.result.is_ok()).map(|w| w.path.clone()));
    }
}

impl Drop for BackgroundWriter {
    fn drop(&mut self) {
        // Closing the queue ends the thread once it has written what it holds.
        self.jobs = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(value: u8) -> Rgb8Image {
        Rgb8Image { width: 3, height: 2, bytes: vec![value; 18] }
    }

    #[test]
    fn writes_in_order_and_hands_the_images_back() {
        let dir = tempfile::tempdir().unwrap();
        let mut writer = BackgroundWriter::new().unwrap();
        for k in 0..4 {
            writer.write(image(60 * k), dir.path().join(format!("{k}.png"))).unwrap();
        }
        let mut written = writer.done();
        written.extend(writer.finish().unwrap());
        let names: Vec<_> = written.iter().map(|w| w.path.file_name().unwrap().to_owned()).collect();
        assert_eq!(names, ["0.png", "1.png", "2.png", "3.png"]);
        for (k, w) in written.iter().enumerate() {
            assert!(w.result.is_ok());
            assert_eq!(w.image, image(60 * k as u8));
            let back = ::image::open(&w.path).unwrap().to_rgb8();
            assert_eq!(back.get_pixel(2, 1).0, [60 * k as u8; 3]);
        }
    }

    #[test]
    fn a_failed_write_is_reported_and_the_next_still_happens() {
        let dir = tempfile::tempdir().unwrap();
        let mut writer = BackgroundWriter::new().unwrap();
        writer.write(image(128), dir.path().join("missing/a.png")).unwrap();
        writer.write(image(128), dir.path().join("b.png")).unwrap();
        let written = writer.finish().unwrap();
        assert!(written[0].result.is_err());
        assert!(written[1].result.is_ok());
        assert!(dir.path().join("b.png").exists());
    }
}
