//! A session saved to a checkpoint at any stop and taken up again from it goes on
//! as if it had never stopped: the same images, the same rays, no point traced twice.
//! (A unit test: its batches and groups are small enough for small images to stop often.)
use crate::{
    Checkpoint, CheckpointError, Committed, Flow, JournalFile, Session, StepReport, parse_steps, scene_fingerprint,
};
use crescendo_accel::Aggregate;
use crescendo_film::Image;
use crescendo_film::Window;
use crescendo_scene::Scene;
use crescendo_testkit::{Rng, scene};
use crescendo_tracer::{RayCounts, TraceOptions, Tracer};
use serde::Serialize;
use std::io::Cursor;

/// A new checkpoint journal of `session` alone, in memory.
fn saved<C: Serialize>(session: &mut Session, scene: u64, caller: &C) -> Vec<u8> {
    let mut file = Cursor::new(Vec::new());
    session.append_checkpoint(scene, caller, &mut file, None).unwrap();
    file.into_inner()
}

/// What a run made: each step's image and report.
struct Run {
    images: Vec<Image>,
    reports: Vec<StepReport>,
    /// Times the session was saved and taken up again.
    resumed: usize,
}

/// Runs `steps`, and after each batch numbered in `stops` (counting over the
/// whole run) appends a checkpoint of the session to one journal, drops the
/// session, and takes it up again from the journal. Every step is begun and then
/// run batch by batch, as a caller that may stop does.
fn run(scene: &Scene, size: (u32, u32), steps: &str, stops: &[usize]) -> Run {
    let aggregate = Aggregate::build(scene);
    let tracer = || Tracer::new(scene, &aggregate, TraceOptions::default());
    let fingerprint = scene_fingerprint(scene);
    let changes = parse_steps(steps).unwrap();
    let mut session = Session::new(tracer(), size.0, size.1);
    session.plan(&changes);
    let (mut images, mut reports) = (Vec::new(), Vec::new());
    let (mut batch, mut resumed) = (0, 0);
    let (mut journal, mut last) = (Cursor::new(Vec::new()), None);
    for (k, change) in changes.iter().enumerate() {
        session.begin(change);
        let report = loop {
            let mut stop = |_: &_| {
                batch += 1;
                if stops.contains(&batch) { Flow::Stop } else { Flow::Continue }
            };
            if let Some(report) = session.run(&mut stop) {
                break report;
            }
            session.append_checkpoint(fingerprint, &(k as u32), &mut journal, last.as_ref()).unwrap();
            drop(session);
            let checkpoint = Checkpoint::<u32>::read(&mut journal, None).unwrap();
            assert_eq!(checkpoint.passed_over(), (0, 0));
            last = Some(checkpoint.committed().clone());
            let (restored, caller) = checkpoint.into_session(tracer(), Window::whole(size.0, size.1)).unwrap();
            assert_eq!(caller, k as u32);
            session = restored;
            resumed += 1;
            assert!(session.in_step(), "a step stopped part-way is under way once restored");
        };
        images.push(session.image());
        reports.push(report);
    }
    Run { images, reports, resumed }
}

/// Stops at `n` batches drawn at random among the first `most`.
fn stops(seed: u64, n: usize, most: usize) -> Vec<usize> {
    let mut rng = Rng::new(seed);
    (0..n).map(|_| 1 + rng.below(most)).collect()
}

fn assert_same(whole: &Run, stopped: &Run, what: &str) {
    assert!(stopped.resumed > 0, "{what}: never stopped");
    assert_eq!(whole.reports.len(), stopped.reports.len());
    for (k, (a, b)) in whole.reports.iter().zip(&stopped.reports).enumerate() {
        assert!(whole.images[k] == stopped.images[k], "{what}: step {} image differs", k + 1);
        assert_eq!(a.rays, b.rays, "{what}: step {} rays differ", k + 1);
        assert_eq!(a.points_traced, b.points_traced, "{what}: step {}", k + 1);
        assert_eq!(
            (a.cells, a.refinement.cells_split, a.refinement.inclusion_tests),
            (b.cells, b.refinement.cells_split, b.refinement.inclusion_tests)
        );
        assert_eq!(a.auto, b.auto, "{what}: step {}", k + 1);
    }
}

fn total(run: &Run) -> RayCounts {
    run.reports.iter().fold(RayCounts::default(), |mut t, r| {
        t += r.rays;
        t
    })
}

/// Runs `steps` whole, then stopped at `n` random batches among the first `most`
/// for three seeds, each time saved and taken up again: all the same. Returns
/// the whole run.
fn resumes_as_never_stopped(s: &Scene, size: (u32, u32), steps: &str, n: usize, most: usize) -> Run {
    let whole = run(s, size, steps, &[]);
    for seed in 1..4 {
        let stopped = run(s, size, steps, &stops(seed, n, most));
        assert_same(&whole, &stopped, &format!("seed {seed}"));
    }
    whole
}

#[test]
fn depth_steps_resumed_from_any_batch_end_as_if_never_stopped() {
    let steps = "depth=1; depth=3 reuse=64KiB; depth=2; depth=5";
    let whole = resumes_as_never_stopped(&scene("spd/gears.nff.gz"), (96, 72), steps, 4, 12);
    // Kept rays travel with the checkpoint: resuming re-traces nothing more.
    assert!(total(&whole).retraced > 0);
}

#[test]
fn cell_steps_resumed_part_way_through_a_pass_end_as_if_never_stopped() {
    let steps = "cell=16 tolerance=0.02 depth=2; min-cell=1/2 depth=4; inclusion=off tolerance=0.005";
    resumes_as_never_stopped(&scene("spd/mount.nff.gz"), (96, 64), steps, 5, 40);
}

#[test]
fn auto_steps_resumed_with_their_queue_end_as_if_never_stopped() {
    let steps = "cell=16 min-cell=16 depth=1; auto,budget=20k min-cell=1 depth=4; auto,budget=40k; auto";
    let whole = resumes_as_never_stopped(&scene("spd/gears.nff.gz"), (80, 60), steps, 5, 60);
    assert!(whole.reports.iter().filter_map(|r| r.auto).any(|a| a.batches > 1));
}

#[test]
fn a_checkpoint_cut_short_changed_or_of_another_scene_is_refused() {
    let s = scene("spd/gears.nff.gz");
    let aggregate = Aggregate::build(&s);
    let mut session = Session::new(Tracer::new(&s, &aggregate, TraceOptions::default()), 32, 24);
    session.step(&parse_steps("cell=8 depth=2").unwrap()[0]);
    let bytes = saved(&mut session, scene_fingerprint(&s), &());
    let read = |b: &[u8]| Checkpoint::<()>::decode(b).map(|c| c.passed_over());
    assert_eq!(read(&bytes), Ok((0, 0)));
    assert_eq!(read(b"PNG not a checkpoint at all, of some length"), Err(CheckpointError::NotACheckpoint));
    // A write cut short anywhere: no checkpoint in it whole.
    for cut in [12, 40, bytes.len() / 2, bytes.len() - 1] {
        assert_eq!(read(&bytes[..cut]), Err(CheckpointError::Unfinished), "cut at {cut}");
    }
    assert!(read(&bytes[..bytes.len() - 10]).unwrap_err().to_string().starts_with("truncated: "));
    // Bytes after the last commit are passed over, said as such.
    assert_eq!(read(&[&bytes[..], b"more"].concat()), Ok((4, 0)));
    let mut rng = Rng::new(7);
    for _ in 0..50 {
        let mut changed = bytes.clone();
        let k = 12 + rng.below(bytes.len() - 12);
        changed[k] ^= 1 << rng.below(8);
        let e = read(&changed).unwrap_err();
        assert!(matches!(e, CheckpointError::Corrupted | CheckpointError::Unfinished), "byte {k} changed: {e}");
    }
    // A byte of the state changed: its chunk does not match its hash.
    let mut changed = bytes.clone();
    changed[12 + 28 + 3] ^= 1;
    assert_eq!(read(&changed), Err(CheckpointError::Corrupted));
    let mut format = bytes.clone();
    format[8] = 8;
    assert_eq!(read(&format), Err(CheckpointError::Format(8)));
    let payload = Checkpoint::<()>::decode(&bytes).unwrap().committed().payload;
    let most = Checkpoint::<()>::read(&mut Cursor::new(&bytes), Some(payload - 1)).err();
    assert_eq!(most, Some(CheckpointError::TooLarge { promised: payload, most: payload - 1 }));
    let other = scene("spd/mount.nff.gz");
    let other_aggregate = Aggregate::build(&other);
    let checkpoint = Checkpoint::<()>::decode(&bytes).unwrap();
    let refused =
        checkpoint.into_session(Tracer::new(&other, &other_aggregate, TraceOptions::default()), Window::whole(32, 24));
    assert_eq!(refused.err(), Some(CheckpointError::Scene));
    let checkpoint = Checkpoint::<()>::decode(&bytes).unwrap();
    let refused = checkpoint.into_session(Tracer::new(&s, &aggregate, TraceOptions::default()), Window::whole(64, 48));
    let (saved, asked) = (Window::whole(32, 24), Window::whole(64, 48));
    assert_eq!(refused.err(), Some(CheckpointError::Size { saved, asked }));
    // The same size, but a tile of a larger frame: another window, refused.
    let checkpoint = Checkpoint::<()>::decode(&bytes).unwrap();
    let tile = Window::tile((64, 48), (32, 24), (32, 24)).unwrap();
    let refused = checkpoint.into_session(Tracer::new(&s, &aggregate, TraceOptions::default()), tile);
    assert_eq!(refused.err().unwrap().to_string(), "made at 32x24, not 32x24 at (32, 24) of 64x48");
}

#[test]
fn each_checkpoint_appends_what_changed_and_the_journal_reads_back_as_the_last() {
    let s = scene("spd/gears.nff.gz");
    let aggregate = Aggregate::build(&s);
    let tracer = || Tracer::new(&s, &aggregate, TraceOptions::default());
    let mut session = Session::new(tracer(), 160, 120);
    let fingerprint = scene_fingerprint(&s);
    let mut journal = Cursor::new(Vec::new());
    let append = |session: &mut Session, journal: &mut Cursor<Vec<u8>>, last: Option<&Committed>| {
        session.append_checkpoint(fingerprint, &(), journal, last).unwrap()
    };
    session.step(&parse_steps("cell=8 depth=2").unwrap()[0]);
    let first = append(&mut session, &mut journal, None);
    assert_eq!(first.written, journal.get_ref().len() as u64);
    assert!(first.payload > 200_000, "large enough for several chunks: {}", first.payload);
    // Nothing changed: only a commit is written, naming the chunks already there
    // (28 bytes each), less than 1% of the state.
    let again = append(&mut session, &mut journal, Some(&first));
    assert!(again.written < first.payload / 100, "{}", again.written);
    // A deeper level changes the colours, not where the points are.
    session.step(&parse_steps("depth=3").unwrap()[0]);
    let deeper = append(&mut session, &mut journal, Some(&again));
    assert!(deeper.written < deeper.payload, "{} of {}", deeper.written, deeper.payload);
    let restored = |bytes: &[u8]| {
        let checkpoint = Checkpoint::<()>::decode(bytes).unwrap();
        let (mut session, ()) = checkpoint.into_session(tracer(), Window::whole(160, 120)).unwrap();
        saved(&mut session, fingerprint, &())
    };
    assert!(restored(journal.get_ref()) == saved(&mut session, fingerprint, &()));
    // Cut inside the last commit: the one before is taken up.
    let cut = &journal.get_ref()[..journal.get_ref().len() - 5];
    let checkpoint = Checkpoint::<()>::decode(cut).unwrap();
    let c = checkpoint.committed();
    assert_eq!((c.at, c.end, c.payload, c.written), (again.at, again.end, again.payload, 0));
    assert_eq!(checkpoint.passed_over(), (deeper.written - 5, 0));
    // A chunk only the last commit names, damaged: the one before is taken up.
    let mut damaged = journal.get_ref().clone();
    damaged[again.end as usize + 28 + 1] ^= 4;
    let checkpoint = Checkpoint::<()>::decode(&damaged).unwrap();
    assert_eq!((checkpoint.committed().at, checkpoint.passed_over().1), (again.at, 1));

    // An error of the file is the error returned; the file is cut back to what
    // it held, and the session is whole after it.
    struct Full(Cursor<Vec<u8>>, usize);
    impl std::io::Write for Full {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            if self.0.get_ref().len() + b.len() > self.1 {
                return Err(std::io::Error::new(std::io::ErrorKind::StorageFull, "no space left"));
            }
            self.0.write(b)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    impl std::io::Read for Full {
        fn read(&mut self, b: &mut [u8]) -> std::io::Result<usize> {
            self.0.read(b)
        }
    }
    impl std::io::Seek for Full {
        fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
            self.0.seek(to)
        }
    }
    impl JournalFile for Full {
        fn sync(&mut self) -> std::io::Result<()> {
            Ok(())
        }
        fn cut(&mut self, length: u64) -> std::io::Result<()> {
            self.0.cut(length)
        }
    }
    session.step(&parse_steps("depth=5").unwrap()[0]);
    let before = saved(&mut session, fingerprint, &());
    let held = journal.get_ref().clone();
    let mut full = Full(journal, held.len() + 1000);
    let error = session.append_checkpoint(fingerprint, &(), &mut full, Some(&deeper)).unwrap_err();
    assert_eq!(error.kind(), std::io::ErrorKind::StorageFull);
    assert!(full.0.get_ref() == &held);
    assert!(saved(&mut session, fingerprint, &()) == before);
}

#[test]
fn a_journal_in_blocks_ends_each_checkpoint_at_a_block_and_is_appended_to_after_reading() {
    // Memory that takes writes as a file past the cache does: whole 4 KiB blocks.
    struct Blocks(Cursor<Vec<u8>>);
    impl std::io::Write for Blocks {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            assert!(self.0.position().is_multiple_of(4096) && b.len().is_multiple_of(4096), "a write off the blocks");
            self.0.write(b)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    impl std::io::Seek for Blocks {
        fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
            self.0.seek(to)
        }
    }
    impl JournalFile for Blocks {
        fn sync(&mut self) -> std::io::Result<()> {
            Ok(())
        }
        fn cut(&mut self, length: u64) -> std::io::Result<()> {
            self.0.cut(length)
        }
        fn block(&self) -> usize {
            4096
        }
    }
    let s = scene("spd/gears.nff.gz");
    let aggregate = Aggregate::build(&s);
    let tracer = || Tracer::new(&s, &aggregate, TraceOptions::default());
    let mut session = Session::new(tracer(), 80, 60);
    let fingerprint = scene_fingerprint(&s);
    let mut journal = Blocks(Cursor::new(Vec::new()));
    session.step(&parse_steps("cell=8 depth=2").unwrap()[0]);
    let first = session.append_checkpoint(fingerprint, &(), &mut journal, None).unwrap();
    assert!(first.end.is_multiple_of(4096) && first.end == journal.0.get_ref().len() as u64);
    // Read back, the checkpoint ends past its pad: the next is appended there.
    let read = Checkpoint::<()>::decode(journal.0.get_ref()).unwrap();
    assert_eq!((read.committed().end, read.passed_over()), (first.end, (0, 0)));
    let (mut session, ()) = read.into_session(tracer(), Window::whole(80, 60)).unwrap();
    let last = Checkpoint::<()>::decode(journal.0.get_ref()).unwrap().committed().clone();
    let again = session.append_checkpoint(fingerprint, &(), &mut journal, Some(&last)).unwrap();
    assert!(again.written < first.written, "{} of {}", again.written, first.written);
    assert!(Checkpoint::<()>::decode(journal.0.get_ref()).unwrap().committed().at == again.at);
}

/// Steps of every kind a session takes, for the property below to draw from.
const STEP_KINDS: [&str; 9] = [
    "depth=1",
    "depth=4",
    "reuse=0 depth=3",
    "reuse=16KiB depth=5",
    "cell=16 tolerance=0.05 depth=2",
    "cell=8 min-cell=1/2 depth=3",
    "region=8,8,40,30 tolerance=0.01",
    "auto,budget=5k",
    "auto,budget=30k depth=5",
];

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 24, ..Default::default() })]

    #[test]
    fn resuming_at_random_batches_of_random_steps_equals_not_stopping(
        steps in proptest::collection::vec(proptest::sample::select(&STEP_KINDS[..]), 1..5),
        stops in proptest::collection::vec(1usize..60, 1..4),
    ) {
        static SCENE: std::sync::OnceLock<Scene> = std::sync::OnceLock::new();
        let s = SCENE.get_or_init(|| scene("spd/mount.nff.gz"));
        let steps = steps.join("; ");
        let whole = run(s, (64, 48), &steps, &[]);
        let stopped = run(s, (64, 48), &steps, &stops);
        if stopped.resumed > 0 {
            assert_same(&whole, &stopped, &steps);
        }
    }
}
