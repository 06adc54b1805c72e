//! The thread that owns the session: it takes the page's messages between batches,
//! runs the step in force for a slice of a frame at a time, and publishes the image
//! and what changed for the connections to send.
use crate::frames::Published;
use crate::overlay::{self, Overlay};
use crate::protocol::{ClientMessage, View};
use crate::quality::{Final, FinalRender, Quality, Sample};
use crescendo_accel::Aggregate;
use crescendo_film::{Encoding, Rgb8Image};
use crescendo_scene::{Camera, Scene};
use crescendo_session::{
    Flow, ParamChange, ParamsInForce, PixelRect, Session, SessionStats, StepReport, StepStats, parse_steps,
};
use crescendo_tev::DisplayServer;
use crescendo_tracer::{RayCounts, TraceOptions, Tracer};
use serde_json::json;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, Sender, TryRecvError};
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// How long the session runs between two looks at the page's messages and two
/// published images: 25 images a second, a control acting within two frames, and
/// the tracer, not the publishing, taking most of the time.
const SLICE: Duration = Duration::from_millis(40);
/// The first slice after a change or a new connection: its image comes sooner.
const FIRST_SLICE: Duration = Duration::from_millis(8);

pub(crate) enum Command {
    Message(ClientMessage),
    /// A connection opened: go on with the work, if any.
    Wake,
    /// The scene file changed: the scene read again, or why it could not be.
    Scene(Result<Scene, String>),
    /// The image as it stands, as a float EXR file's bytes, for the page to save.
    Exr(std::sync::mpsc::Sender<Result<Vec<u8>, String>>),
    /// A farm's tile files changed (`view --farm`).
    Tiles,
    /// The server stopped: end the thread.
    Quit,
}

/// What the render thread and the connections share.
pub(crate) struct Shared {
    pub published: Mutex<Published>,
    /// The latest frame's number, for connections to wait on.
    pub frames: watch::Sender<u64>,
    pub clients: AtomicUsize,
    pub commands: Mutex<Sender<Command>>,
}

impl Shared {
    pub fn new(width: u32, height: u32, commands: Sender<Command>) -> Shared {
        Shared {
            published: Mutex::new(Published::new(width, height)),
            frames: watch::channel(0).0,
            clients: AtomicUsize::new(0),
            commands: Mutex::new(commands),
        }
    }

    pub fn send(&self, command: Command) {
        // The render thread outlives the server; a send fails only as the process ends.
        let _ = self.commands.lock().expect("no sender panicked").send(command);
    }

    /// Publishes frame `seq`: its image (a new one when `fresh`; else the last's
    /// outside `changed`), the state, and `stats.json` when a step finished.
    pub fn publish(&self, seq: u64, rgb: &[u8], changed: PixelRect, fresh: bool, state: String, stats: Option<String>) {
        {
            let mut p = self.published.lock().expect("no connection panicked");
            if let Some(stats) = stats {
                p.stats = stats;
            }
            p.set(seq, rgb, changed, fresh);
            p.state = state;
        }
        self.frames.send_replace(seq);
    }
}

/// Why a session ends.
enum End {
    Quit,
    /// A new camera: the session starts again from it, with the parameters in force.
    Camera(View, ParamChange),
    /// A new scene: a new BVH and session, with the parameters in force.
    Scene(Box<Scene>, ParamChange),
}

/// What the sessions make: the image's size and encoding, and the memory a
/// session may hold.
pub(crate) struct Picture {
    pub size: (u32, u32),
    pub encoding: Encoding,
    pub memory_limit: Option<u64>,
    /// How long the scene took to read, for `stats.json`.
    pub parse_ms: f64,
}

/// What the render thread keeps from one session to the next.
struct Loop<'s> {
    name: &'s str,
    size: (u32, u32),
    encoding: Encoding,
    memory_limit: Option<u64>,
    shared: &'s Shared,
    commands: Receiver<Command>,
    auto: bool,
    /// Rays of the sessions before this one.
    earlier: RayCounts,
    seq: u64,
    /// Why the scene file could not be read again, until it can.
    scene_error: Option<String>,
    overlay: Overlay,
    /// tev, sent the float image's changed rectangles as well.
    display: Option<DisplayServer>,
    parse_ms: f64,
    /// How long the BVH in use took to build, for `stats.json`.
    build_ms: f64,
}

/// Runs sessions until the command channel closes: one, a new one each time the
/// camera moves (the BVH is kept), and a new BVH when the scene file changes.
pub(crate) fn render_loop(
    mut scene: Scene,
    name: &str,
    picture: Picture,
    display: Option<DisplayServer>,
    shared: &Shared,
    commands: Receiver<Command>,
) {
    let Picture { size, encoding, memory_limit, parse_ms } = picture;
    let mut state = Loop {
        name,
        size,
        encoding,
        memory_limit,
        shared,
        commands,
        auto: true,
        earlier: RayCounts::default(),
        seq: 0,
        scene_error: None,
        overlay: Overlay::Image,
        display,
        parse_ms,
        build_ms: 0.0,
    };
    let mut start = parse_steps("auto").expect("a valid step").remove(0);
    loop {
        let built = Instant::now();
        let aggregate = Aggregate::build(&scene);
        state.build_ms = built.elapsed().as_secs_f64() * 1e3;
        loop {
            let end = {
                let mut session =
                    Session::new(Tracer::new(&scene, &aggregate, TraceOptions::default()), size.0, size.1);
                session.set_memory_limit(state.memory_limit);
                session.begin(&ParamChange { auto: state.auto, ..start.clone() });
                state.drive(&mut session, &scene, &aggregate)
            };
            match end {
                End::Quit => return,
                End::Camera(camera, params) => {
                    scene.camera = Camera {
                        from: camera.from.into(),
                        at: camera.at.into(),
                        up: camera.up.into(),
                        fov_deg: camera.fov,
                        ..scene.camera.clone()
                    };
                    start = params;
                }
                End::Scene(new, params) => {
                    scene = *new;
                    start = params;
                    break;
                }
            }
        }
    }
}

/// What one session has made besides its image: the final image and its render,
/// the quality chart, the finished steps' records, and how long it has refined.
struct Made<'s> {
    final_render: Option<FinalRender<'s>>,
    final_image: Option<Final>,
    quality: Quality,
    steps: Vec<StepStats>,
    /// Time spent in the session's slices: the chart's clock.
    refined: Duration,
    /// Whether the last frame finished a step or the final image.
    landmark: bool,
    /// Whether the next frame is a new image, sent whole: the session's first, or
    /// another overlay.
    fresh: bool,
    /// The session's image as the page shows it, without overlays.
    image: Rgb8Image,
    /// What the page is sent: `image`, or an overlay of it.
    shown: Rgb8Image,
}

/// The final image, if it is at `depth`.
fn final_at(known: &Option<Final>, depth: u32) -> Option<&Final> {
    known.as_ref().filter(|f| f.depth == depth)
}

impl Loop<'_> {
    /// Runs one session: its steps in slices, the page's messages between them.
    fn drive<'s>(&mut self, session: &mut Session, scene: &'s Scene, aggregate: &'s Aggregate) -> End {
        let (width, height) = self.size;
        let mut totals = self.earlier;
        let mut step_rays = RayCounts::default();
        let mut last: Option<StepReport> = None;
        let mut made = Made {
            final_render: None,
            final_image: None,
            quality: Quality::new(),
            steps: Vec::new(),
            refined: Duration::ZERO,
            landmark: false,
            fresh: true,
            image: Rgb8Image::default(),
            shown: Rgb8Image::default(),
        };
        // A new session's first frame is the whole image, and comes soon.
        let mut changed = PixelRect::whole(width, height);
        let mut waiting_for_first = true;
        loop {
            // The viewer's very first frame is made before anyone connects, so that a
            // page opening gets it at once.
            let watched = self.shared.clients.load(Ordering::Acquire) > 0 || self.seq == 0;
            let busy = session.in_step() || made.final_render.is_some();
            let working = busy && watched;
            let first = if working {
                match self.commands.try_recv() {
                    Ok(c) => Some(c),
                    Err(TryRecvError::Empty) => None,
                    Err(TryRecvError::Disconnected) => return End::Quit,
                }
            } else {
                match self.commands.recv() {
                    Ok(c) => Some(c),
                    Err(_) => return End::Quit,
                }
            };
            // Every message waiting is applied before the next batch.
            let waiting: Vec<Command> =
                first.into_iter().chain(std::iter::from_fn(|| self.commands.try_recv().ok())).collect();
            waiting_for_first |= !waiting.is_empty();
            for command in waiting {
                let change = match command {
                    Command::Wake | Command::Tiles | Command::Message(ClientMessage::Shown) => continue,
                    Command::Quit => return End::Quit,
                    Command::Exr(reply) => {
                        let _ = reply.send(crescendo_film::exr_bytes(&session.image()).map_err(|e| e.to_string()));
                        continue;
                    }
                    Command::Message(ClientMessage::Set(change)) => change,
                    Command::Message(ClientMessage::Auto(on)) => {
                        self.auto = on;
                        ParamChange::default()
                    }
                    Command::Message(ClientMessage::Overlay(overlay)) => {
                        self.overlay = overlay;
                        made.fresh = true;
                        continue;
                    }
                    Command::Message(ClientMessage::Final) => {
                        let depth = session.params().depth;
                        let known = made.final_image.as_ref().map(|f| f.depth);
                        let started = made.final_render.as_ref().map(FinalRender::depth);
                        if known != Some(depth) && started != Some(depth) {
                            made.final_render = Some(FinalRender::start(scene, aggregate, depth, self.size));
                        }
                        continue;
                    }
                    Command::Message(ClientMessage::Camera(view)) => {
                        totals += step_rays;
                        self.earlier = totals;
                        return End::Camera(view, params_in_force(session));
                    }
                    Command::Scene(Ok(scene)) => {
                        totals += step_rays;
                        self.earlier = totals;
                        self.scene_error = None;
                        // Unwatched, the next session publishes only once a tab
                        // watches: the state says now that the error is gone.
                        if !watched {
                            self.publish(session, &mut made, PixelRect::EMPTY, totals, last.as_ref());
                        }
                        return End::Scene(Box::new(scene), params_in_force(session));
                    }
                    Command::Scene(Err(e)) => {
                        // The last good image stays; the page shows why.
                        self.scene_error = Some(e);
                        self.publish(session, &mut made, PixelRect::EMPTY, totals, last.as_ref());
                        continue;
                    }
                };
                totals += step_rays;
                step_rays = RayCounts::default();
                changed = changed.union(session.begin(&ParamChange { auto: self.auto, ..change }));
            }
            if !watched {
                // No one watches: the frame is published, the work waits for a tab.
                self.publish(
                    session,
                    &mut made,
                    std::mem::replace(&mut changed, PixelRect::EMPTY),
                    totals,
                    last.as_ref(),
                );
                continue;
            }
            let slice = if waiting_for_first { FIRST_SLICE } else { SLICE };
            if session.in_step() {
                let started = Instant::now();
                // The final image, when asked for, has a third of the slice.
                let deadline = started + if made.final_render.is_some() { slice * 2 / 3 } else { slice };
                waiting_for_first = false;
                let finished = session.run(&mut |p| {
                    changed = changed.union(p.changed);
                    step_rays = p.rays;
                    if Instant::now() < deadline { Flow::Continue } else { Flow::Stop }
                });
                match finished {
                    Some(report) => {
                        totals += report.rays;
                        step_rays = RayCounts::default();
                        made.landmark = true;
                        last = Some(report);
                    }
                    // The frame shows a step part-way: its edges placed first.
                    None => changed = changed.union(session.place_edges()),
                }
                made.refined += started.elapsed();
            }
            if let Some(render) = made.final_render.as_mut() {
                let budget = if session.in_step() { slice / 3 } else { slice };
                if let Some(done) = render.advance(budget, self.encoding) {
                    made.final_render = None;
                    made.final_image = Some(done);
                    made.landmark = true;
                    if self.overlay == Overlay::Difference {
                        changed = PixelRect::whole(width, height);
                    }
                }
            }
            let mut rays = totals;
            rays += step_rays;
            self.publish(session, &mut made, std::mem::replace(&mut changed, PixelRect::EMPTY), rays, last.as_ref());
        }
    }

    fn publish(
        &mut self,
        session: &mut Session,
        made: &mut Made,
        changed: PixelRect,
        rays: RayCounts,
        last: Option<&StepReport>,
    ) {
        session.rgb8_into(self.encoding, &mut made.image);
        let depth = session.params().depth;
        let sample = Sample {
            t_ms: made.refined.as_secs_f64() * 1e3,
            rays: rays.total(),
            points: session.positions().len() as f64 / (session.width() as f64 * session.height() as f64).max(1.0),
            estimate: session.estimated_error(),
            psnr: None,
            flip: None,
        };
        let size = (session.width(), session.height());
        let landmark = std::mem::take(&mut made.landmark);
        let compared =
            made.quality.sample(sample, &made.image.bytes, final_at(&made.final_image, depth), size, landmark);
        // A step that just finished gets its record, with the sample's comparison
        // (a landmark's sample always has one when the final image is known).
        if let Some(report) = last.filter(|_| landmark && session.steps_done() > made.steps.len()) {
            made.steps.push(StepStats::new(report, "", session.bytes_per_point(), compared));
        }
        let final_image = final_at(&made.final_image, depth);
        overlay::draw(session, self.overlay, self.encoding, &made.image, final_image, &mut made.shown);
        if let Some(tev) = self.display.as_mut().filter(|_| !changed.is_empty())
            && let Err(e) = tev.update(&session.image(), changed.x0..changed.x1, changed.y0..changed.y1)
        {
            eprintln!("crescendo: warning: the tev display server: {e}; no longer sending to it");
            self.display = None;
        }
        // Points, cells and differences change beyond the pixels a batch reports.
        let changed = match self.overlay {
            Overlay::Image => changed,
            _ if changed.is_empty() => changed,
            _ => PixelRect::whole(session.width(), session.height()),
        };
        self.seq += 1;
        let camera = session.camera().clone();
        let final_state = match (&made.final_render, &made.final_image) {
            (Some(r), _) => json!({ "depth": r.depth(), "done": r.done() }),
            (None, Some(f)) => json!({
                "depth": f.depth,
                "done": 1.0,
                "elapsed_ms": f.elapsed.as_secs_f64() * 1e3,
                "rays": f.rays,
            }),
            (None, None) => serde_json::Value::Null,
        };
        let state = json!({
            "type": "state",
            "scene": self.name,
            "width": session.width(),
            "height": session.height(),
            "params": ParamsInForce { depth: session.params().clone(), width: session.width_params().cloned() }.to_string(),
            "depth": depth,
            "auto": self.auto,
            "overlay": self.overlay,
            "refining": session.in_step(),
            "scene_error": self.scene_error,
            "rays": rays,
            "cells": session.lattice().map_or(0, |l| l.leaf_count()),
            "points": session.positions().len(),
            "elapsed_ms": made.refined.as_secs_f64() * 1e3,
            "final": final_state,
            "quality": made.quality.samples(),
            "camera": {
                "from": camera.from.to_array(),
                "at": camera.at.to_array(),
                "up": camera.up.to_array(),
                "fov": camera.fov_deg,
            },
            "last_step": last.map(|r| json!({
                "index": r.index,
                "params": r.params_in_force().to_string(),
                "rays": r.rays,
                "elapsed_ms": r.elapsed.as_secs_f64() * 1e3,
                "stopped": r.auto.map(|a| a.stopped.as_str()),
            })),
        })
        .to_string();
        let stats = (landmark || made.steps.is_empty()).then(|| {
            let stats = SessionStats {
                scene: self.name.to_string(),
                width: session.width(),
                height: session.height(),
                parse_ms: self.parse_ms,
                build_ms: self.build_ms,
                steps: made.steps.clone(),
            };
            serde_json::to_string_pretty(&stats).expect("stats serialise")
        });
        let fresh = std::mem::take(&mut made.fresh);
        self.shared.publish(self.seq, &made.shown.bytes, changed, fresh, state, stats);
    }
}

/// Every parameter in force, as a change that sets them all on a new session.
fn params_in_force(session: &Session) -> ParamChange {
    let p = session.params();
    let mut change = ParamChange { depth: Some(p.depth), reuse: Some(p.reuse), ..ParamChange::default() };
    if let Some(w) = session.width_params() {
        change.cell = Some(w.cell);
        change.min_cell = Some(w.min_cell);
        change.tolerance = Some(w.tolerance);
        change.inclusion = Some(w.inclusion);
        change.reconstruct = Some(w.reconstruct);
        change.region = Some(w.region);
        change.budget = Some(w.budget.into());
        change.time = Some(w.time.into());
    }
    change
}
