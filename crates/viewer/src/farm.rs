//! `crescendo view --farm`: a farm's frame on the page, merged again each time
//! a tile lands; the page's controls steer nothing here (the tasks do the work).
use crate::render_loop::{Command, Shared};
use crescendo_farm::{Plan, TileState, merge};
use crescendo_film::Image;
use crescendo_scene::Camera;
use crescendo_session::PixelRect;
use crescendo_tracer::RayCounts;
use serde_json::json;
use std::path::Path;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::Duration;

/// How long tile files must stay unchanged before they are merged.
const QUIET: Duration = Duration::from_millis(100);
/// A look at the tiles this often even without a change seen (a shared file
/// system may not report writes made on other machines).
const POLL: Duration = Duration::from_secs(2);

/// What the farm loop shows: which plan and frame, under what name.
pub(crate) struct FarmFrame<'a> {
    pub dir: &'a Path,
    pub plan: &'a Plan,
    pub frame: usize,
    pub name: &'a str,
    pub camera: Camera,
}

/// Merges the frame and publishes it, then again whenever the tiles change,
/// until the server quits.
pub(crate) fn farm_loop(farm: FarmFrame, shared: &Shared, commands: Receiver<Command>) {
    let (w, h) = farm.plan.frame;
    let mut seq = 0;
    let mut image = Image::new(w, h);
    let mut rgb = Vec::new();
    let mut due = true;
    loop {
        if due {
            let (state, error) = match merge(farm.dir, farm.plan, farm.frame) {
                Ok(merged) => {
                    image = merged.image;
                    (merged.states, None)
                }
                // The last good image stays; the page shows why this one is not.
                Err(e) => (Vec::new(), Some(e.to_string())),
            };
            image.to_rgb8_into(farm.plan.encoding, &mut rgb);
            seq += 1;
            let whole = PixelRect::whole(w, h);
            shared.publish(seq, &rgb, whole, false, farm.state(&state, error), None);
            due = false;
        }
        match commands.recv_timeout(POLL) {
            Ok(Command::Quit) | Err(RecvTimeoutError::Disconnected) => return,
            Ok(Command::Exr(reply)) => {
                let _ = reply.send(crescendo_film::exr_bytes(&image).map_err(|e| e.to_string()));
            }
            Ok(Command::Tiles) => {
                while let Ok(Command::Tiles) = commands.recv_timeout(QUIET) {}
                due = true;
            }
            Ok(_) => {}
            Err(RecvTimeoutError::Timeout) => due = true,
        }
    }
}

impl FarmFrame<'_> {
    /// The page's state: the frame's tiles in the place of a session's parameters,
    /// the rays of the tasks that have finished (each writes its `stats.json` at its end).
    fn state(&self, tiles: &[TileState], error: Option<String>) -> String {
        let count = |f: &dyn Fn(&TileState) -> bool| tiles.iter().filter(|s| f(s)).count();
        let done = count(&|s| *s == TileState::Done);
        let missing = count(&|s| *s == TileState::Missing);
        let refining = tiles.len() - done - missing;
        let (w, h) = self.plan.frame;
        let c = &self.camera;
        json!({
            "type": "state",
            "scene": self.name,
            "width": w,
            "height": h,
            "params": format!("farm: {done} of {} tiles done, {refining} refining, {missing} missing", tiles.len()),
            "depth": 0,
            "auto": false,
            "overlay": "image",
            "refining": done < tiles.len(),
            "scene_error": error,
            "rays": self.rays(),
            "cells": 0,
            "points": w as u64 * h as u64,
            "camera": { "from": c.from.to_array(), "at": c.at.to_array(), "up": c.up.to_array(), "fov": c.fov_deg },
            "last_step": null,
            "farm": { "tiles": tiles.len(), "done": done, "refining": refining, "missing": missing },
        })
        .to_string()
    }

    /// The rays of the frame's tasks so far, from the `stats.json` beside each tile.
    fn rays(&self) -> RayCounts {
        let mut total = RayCounts::default();
        for tile in 0..self.plan.tiles.len() {
            let path = Plan::files(self.dir, self.frame * self.plan.tiles.len() + tile).stats;
            let Ok(text) = std::fs::read_to_string(path) else { continue };
            let Ok(stats) = serde_json::from_str::<serde_json::Value>(&text) else { continue };
            for step in stats["steps"].as_array().into_iter().flatten() {
                if let Ok(rays) = serde_json::from_value::<RayCounts>(step["rays"].clone()) {
                    total += rays;
                }
            }
        }
        total
    }
}
