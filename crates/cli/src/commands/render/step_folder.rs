//! `render --steps`: a progressive session's output folder, a PNG a step (and
//! with `--points`, one of the sample points) and `stats.json`.
use super::session::{Sink, Step, Summary, close_as_asked, write_json};
use crate::args::RenderArgs;
use crate::checkpoints::{Checkpoints, Row};
use crescendo_film::compare::compare_rgb8;
use crescendo_film::{BackgroundWriter, Encoding, Rgb8Image, Written};
use crescendo_session::Session;
use crescendo_tev::DisplayServer;
use std::collections::VecDeque;
use std::path::PathBuf;

/// The step folder, `--out-dir`.
pub struct StepFolder<'a> {
    args: &'a RenderArgs,
    encoding: Encoding,
    display: Option<DisplayServer>,
    /// Each step's images are written while the next step traces.
    writer: BackgroundWriter,
    writes: Writes,
}

impl<'a> StepFolder<'a> {
    pub fn new(args: &'a RenderArgs, encoding: Encoding, display: Option<DisplayServer>) -> Result<Self, String> {
        let writer = BackgroundWriter::new().map_err(|e| format!("cannot start the image writer: {e}"))?;
        Ok(StepFolder { args, encoding, display, writer, writes: Writes::default() })
    }
}

impl Sink for StepFolder<'_> {
    fn start(&mut self) -> Result<(), String> {
        let dir = &self.args.out_dir;
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: cannot create: {e}", dir.display()))
    }

    fn step(&mut self, step: Step) -> Result<(), String> {
        let Step { session, report, reference, table, rows, .. } = step;
        let args = self.args;
        // The last step's image is most likely written by now: fill it again.
        self.writes.record(self.writer.done(), rows)?;
        let mut rgb = self.writes.spare.pop().unwrap_or_default();
        session.rgb8_into(self.encoding, &mut rgb);
        // The float image only when something reads it.
        let image = (args.points || self.display.is_some()).then(|| session.image());
        if let (Some(tev), Some(image)) = (self.display.as_mut(), &image) {
            tev.show(image).map_err(|e| format!("--display-server: {e}"))?;
        }
        let quality = reference.map(|r| compare_rgb8(r, &rgb.bytes, rgb.width, rgb.height));
        println!("{}", table.row(report, quality));
        let name = format!("step-{:02}.png", report.index);
        rows.push(Row::new(report, name.clone(), session, quality));
        if let Some(image) = image.filter(|_| args.points) {
            let points = session.points_image(&image);
            let rgb = Rgb8Image { width: points.width, height: points.height, bytes: points.to_rgb8(self.encoding) };
            let path = args.out_dir.join(format!("step-{:02}-points.png", report.index));
            self.writes.queue(&mut self.writer, rgb, path, None)?;
        }
        self.writes.queue(&mut self.writer, rgb, args.out_dir.join(&name), Some(rows.len() - 1))
    }

    fn sync(&mut self, rows: &mut [Row]) -> Result<(), String> {
        let written = self.writer.sync().map_err(|e| format!("{}: {e}", self.args.out_dir.display()))?;
        self.writes.record(written, rows)
    }

    fn finish(&mut self, end: Summary) -> Result<(), String> {
        // Every image on disk before the stats that name them.
        self.sync(end.rows)?;
        write_json(&self.args.out_dir.join("stats.json"), &end.stats())?;
        eprintln!("{}: {} steps -> {}", end.loaded.name, end.steps, self.args.out_dir.display());
        Ok(())
    }

    fn close(&mut self, checkpoints: Checkpoints, session: &mut Session, rows: &[Row]) -> Result<(), String> {
        close_as_asked(self.args, checkpoints, session, rows)
    }
}

/// What went to the background writer: which stats row each write's time
/// belongs to, and the images it handed back, to be filled again.
#[derive(Default)]
struct Writes {
    /// Per queued write, oldest first: the row of a step's image, `None` for a points image.
    rows: VecDeque<Option<usize>>,
    spare: Vec<Rgb8Image>,
}

impl Writes {
    fn queue(
        &mut self,
        writer: &mut BackgroundWriter,
        image: Rgb8Image,
        path: PathBuf,
        row: Option<usize>,
    ) -> Result<(), String> {
        let shown = path.display().to_string();
        writer.write(image, path).map_err(|e| format!("{shown}: cannot write: {e}"))?;
        self.rows.push_back(row);
        Ok(())
    }

    /// Puts the time of each finished write in its row; the first failed write is the error.
    fn record(&mut self, written: Vec<Written>, rows: &mut [Row]) -> Result<(), String> {
        for w in written {
            let row = self.rows.pop_front().expect("the writer hands back only what was queued");
            let time = w.result.map_err(|e| format!("{}: cannot write: {e}", w.path.display()))?;
            if let Some(row) = row {
                rows[row].write_ms = Some(time.as_secs_f64() * 1e3);
            }
            self.spare.push(w.image);
        }
        Ok(())
    }
}
