//! Writing images on a thread of their own, so that encoding and syncing one
//! overlaps what the caller does next (a progressive render's next step).
use crate::image::Image;
use crate::write::{OutputFormat, write_image_with};
use std::io;
use std::path::PathBuf;
use std::sync::mpsc::{Receiver, SyncSender, channel, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A write the thread has done.
pub struct Written {
    pub path: PathBuf,
    /// The image, handed back so that its buffer can be filled again.
    pub image: Image,
    /// How long encoding and writing took, or why the write failed.
    pub result: io::Result<Duration>,
}

struct Job {
    image: Image,
    path: PathBuf,
    format: OutputFormat,
}

/// Writes the images queued to it, in order and each atomically ([`crate::write_image`]).
/// Dropping it waits for the writes already queued.
pub struct BackgroundWriter {
    jobs: Option<SyncSender<Job>>,
    done: Receiver<Written>,
    thread: Option<JoinHandle<()>>,
    /// Queued and not yet handed back.
    outstanding: usize,
}

impl BackgroundWriter {
    pub fn new() -> io::Result<Self> {
        // One image waits while one is written: a caller faster than the disk is
        // held back instead of piling images up in memory.
        let (jobs, inbox) = sync_channel::<Job>(1);
        let (outbox, done) = channel();
        let thread = std::thread::Builder::new().name("image writer".into()).spawn(move || {
            let mut rgb = Vec::new();
            for Job { image, path, format } in inbox {
                let start = Instant::now();
                let result = write_image_with(&image, &path, format, &mut rgb).map(|()| start.elapsed());
                if outbox.send(Written { path, image, result }).is_err() {
                    break;
                }
            }
        })?;
        Ok(BackgroundWriter { jobs: Some(jobs), done, thread: Some(thread), outstanding: 0 })
    }

    /// Queues `image` to be written to `path`; waits only while another image is
    /// already waiting its turn.
    pub fn write(&mut self, image: Image, path: PathBuf, format: OutputFormat) -> io::Result<()> {
        let jobs = self.jobs.as_ref().expect("jobs close only when the writer finishes");
        jobs.send(Job { image, path, format }).map_err(|_| io::Error::other("the image writer thread stopped"))?;
        self.outstanding += 1;
        Ok(())
    }

    /// The writes done so far, in the order they were queued, without waiting.
    pub fn done(&mut self) -> Vec<Written> {
        let written: Vec<Written> = self.done.try_iter().collect();
        self.outstanding -= written.len();
        written
    }

    /// Waits for every queued write; returns those not yet handed back by
    /// [`BackgroundWriter::done`], in order.
    pub fn finish(mut self) -> io::Result<Vec<Written>> {
        self.jobs = None;
        let written: Vec<Written> = self.done.iter().take(self.outstanding).collect();
        if written.len() < self.outstanding {
            return Err(io::Error::other("the image writer thread stopped"));
        }
        self.outstanding = 0;
        Ok(written)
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
    use crescendo_scene::{Color, Encoding};

    fn image(value: f32) -> Image {
        let mut img = Image::new(3, 2);
        img.pixels.fill(Color::splat(value));
        img
    }

    #[test]
    fn writes_in_order_and_hands_the_images_back() {
        let dir = tempfile::tempdir().unwrap();
        let mut writer = BackgroundWriter::new().unwrap();
        let format = OutputFormat::Png(Encoding::Linear);
        for k in 0..4 {
            writer.write(image(k as f32 / 4.0), dir.path().join(format!("{k}.png")), format).unwrap();
        }
        let mut written = writer.done();
        written.extend(writer.finish().unwrap());
        let names: Vec<_> = written.iter().map(|w| w.path.file_name().unwrap().to_owned()).collect();
        assert_eq!(names, ["0.png", "1.png", "2.png", "3.png"]);
        for (k, w) in written.iter().enumerate() {
            assert!(w.result.is_ok());
            assert_eq!(w.image, image(k as f32 / 4.0));
            let back = ::image::open(&w.path).unwrap().to_rgb8();
            assert_eq!(back.get_pixel(2, 1).0, [(k as f32 / 4.0 * 255.0 + 0.5) as u8; 3]);
        }
    }

    #[test]
    fn a_failed_write_is_reported_and_the_next_still_happens() {
        let dir = tempfile::tempdir().unwrap();
        let mut writer = BackgroundWriter::new().unwrap();
        let format = OutputFormat::Png(Encoding::Linear);
        writer.write(image(0.5), dir.path().join("missing/a.png"), format).unwrap();
        writer.write(image(0.5), dir.path().join("b.png"), format).unwrap();
        let written = writer.finish().unwrap();
        assert!(written[0].result.is_err());
        assert!(written[1].result.is_ok());
        assert!(dir.path().join("b.png").exists());
    }
}
