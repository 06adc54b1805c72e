//! A session saved to a checkpoint at any stop and taken up again from it goes on
//! as if it had never stopped: the same images, the same rays, no point traced twice.
//! (A unit test: its batches and groups are small enough for small images to stop often.)
use crate::{Checkpoint, CheckpointError, Flow, Session, StepReport, parse_steps, scene_fingerprint};
use crescendo_accel::Aggregate;
use crescendo_film::Image;
use crescendo_film::Window;
use crescendo_scene::Scene;
use crescendo_testkit::{Rng, scene};
use crescendo_tracer::{RayCounts, TraceOptions, Tracer};

/// What a run made: each step's image and report.
struct Run {
    images: Vec<Image>,
    reports: Vec<StepReport>,
    /// Times the session was saved and taken up again.
    resumed: usize,
}

/// Runs `steps`, and after each batch numbered in `stops` (counting over the
/// whole run) saves the session, drops it, and takes it up again from the bytes.
/// Every step is begun and then run batch by batch, as a caller that may stop does.
fn run(scene: &Scene, size: (u32, u32), steps: &str, stops: &[usize]) -> Run {
    let aggregate = Aggregate::build(scene);
    let tracer = || Tracer::new(scene, &aggregate, TraceOptions::default());
    let fingerprint = scene_fingerprint(scene);
    let changes = parse_steps(steps).unwrap();
    let mut session = Session::new(tracer(), size.0, size.1);
    session.plan(&changes);
    let (mut images, mut reports) = (Vec::new(), Vec::new());
    let (mut batch, mut resumed) = (0, 0);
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
            let bytes = session.checkpoint(fingerprint, &(k as u32));
            drop(session);
            let checkpoint = Checkpoint::<u32>::decode(&bytes).unwrap();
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
    let bytes = session.checkpoint(scene_fingerprint(&s), &());
    let read = |b: &[u8]| Checkpoint::<()>::decode(b).map(|_| ());
    assert_eq!(read(&bytes), Ok(()));
    assert_eq!(read(b"PNG not a checkpoint at all, of some length"), Err(CheckpointError::NotACheckpoint));
    assert!(matches!(read(&bytes[..bytes.len() - 1]), Err(CheckpointError::Truncated { .. })));
    let expected = bytes.len() as u64 - 28;
    let appended = [&bytes[..], b"more"].concat();
    assert_eq!(read(&appended), Err(CheckpointError::Trailing { expected, extra: 4 }));
    assert!(read(&appended).unwrap_err().to_string().starts_with("4 bytes more than the"));
    let mut rng = Rng::new(7);
    for _ in 0..50 {
        let mut changed = bytes.clone();
        let k = 28 + rng.below(bytes.len() - 28);
        changed[k] ^= 1 << rng.below(8);
        assert_eq!(read(&changed), Err(CheckpointError::Corrupted), "byte {k} changed");
    }
    let mut format = bytes.clone();
    format[8] = 9;
    assert_eq!(read(&format), Err(CheckpointError::Format(9)));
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
fn a_checkpoint_written_straight_to_a_file_has_the_bytes_of_one_in_memory() {
    let s = scene("spd/gears.nff.gz");
    let aggregate = Aggregate::build(&s);
    let mut session = Session::new(Tracer::new(&s, &aggregate, TraceOptions::default()), 40, 30);
    let fingerprint = scene_fingerprint(&s);
    for step in ["cell=8 depth=2", "auto,budget=2k depth=4"] {
        session.step(&parse_steps(step).unwrap()[0]);
        let bytes = session.checkpoint(fingerprint, &step);
        // Written after some bytes already in the file, as a header is placed at
        // the stream's position, not at its start.
        let mut file = std::io::Cursor::new(b"before".to_vec());
        file.set_position(6);
        session.write_checkpoint(fingerprint, &step, &mut file).unwrap();
        assert_eq!(&file.get_ref()[6..], &bytes[..], "{step}");
        assert_eq!(file.position() as usize, 6 + bytes.len());
    }
    // An error of the file is the error returned, and the session is whole after it.
    struct Full(usize);
    impl std::io::Write for Full {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            if self.0 + b.len() > 1000 {
                return Err(std::io::Error::new(std::io::ErrorKind::StorageFull, "no space left"));
            }
            self.0 += b.len();
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    impl std::io::Seek for Full {
        fn seek(&mut self, _: std::io::SeekFrom) -> std::io::Result<u64> {
            Ok(self.0 as u64)
        }
    }
    let before = session.checkpoint(fingerprint, &());
    let error = session.write_checkpoint(fingerprint, &(), &mut Full(0)).unwrap_err();
    assert_eq!(error.kind(), std::io::ErrorKind::StorageFull);
    assert_eq!(session.checkpoint(fingerprint, &()), before);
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
