//! What each step of a session did: the report a step returns, and its record in
//! `stats.json`, in the form other tools read.
//! The schema is a promise (`docs/stats-json.md`): keys may be added, none
//! renamed or removed.
use crate::cells::{AutoReport, RefinementCounts};
use crate::params::{DepthParams, ParamsInForce, WidthParams};
use crescendo_film::compare::Comparison;
use crescendo_tracer::RayCounts;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// What one step did. Serialisable as it is, for a caller's checkpoint (the
/// `stats.json` record made from it is [`StepStats`]).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StepReport {
    /// The step's number in the session, from 1.
    pub index: usize,
    /// The depth parameters in force for it.
    pub params: DepthParams,
    /// The width parameters in force: `None` in pixel mode.
    pub width: Option<WidthParams>,
    /// The time the session spent on it, summed over its runs (a resumed step
    /// counts from its checkpoint's time).
    pub elapsed: Duration,
    /// Sample points whose eye ray has been traced, so far.
    pub points_traced: u64,
    /// Points over pixels: 1 in pixel mode, above 1 with cells below a pixel.
    pub points_fraction: f64,
    /// Rays cast by this step.
    pub rays: RayCounts,
    /// Points skipped because their tree had already ended.
    pub finished_skipped: u64,
    /// Bytes of pending rays held after the step.
    pub reuse_held: u64,
    /// Cell mode: the leaf cells now (0 in pixel mode).
    pub cells: u64,
    /// What this step's width refinement did.
    pub refinement: RefinementCounts,
    /// What an `auto` step did; `None` for the other steps.
    pub auto: Option<AutoReport>,
    /// Whether the step left cells unsplit because more would pass the session's
    /// memory limit ([`crate::Session::set_memory_limit`]).
    pub memory_limited: bool,
}

impl StepReport {
    /// The paper's Table 2 overhead: re-traced rays over all the other rays of the step.
    pub fn overhead_relative(&self) -> f64 {
        let r = &self.rays;
        let new = r.eye + r.reflected + r.transmitted + r.shadow;
        if new == 0 { 0.0 } else { r.retraced as f64 / new as f64 }
    }

    /// Every parameter in force, depth and width, as `stats.json` writes them.
    pub fn params_in_force(&self) -> ParamsInForce {
        ParamsInForce { depth: self.params.clone(), width: self.width.clone() }
    }
}

/// The whole file.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SessionStats {
    /// The scene's path as given.
    pub scene: String,
    /// The image's width in pixels.
    pub width: u32,
    /// The image's height in pixels.
    pub height: u32,
    /// Milliseconds to read the scene.
    pub parse_ms: f64,
    /// Milliseconds to build its BVH.
    pub build_ms: f64,
    /// One record a step, in order.
    pub steps: Vec<StepStats>,
}

/// Which kind of step ran.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StepMode {
    /// One sample point per pixel centre: depth refinement only.
    Pixel,
    /// Image cells, refined by the fixed tests.
    Cell,
    /// Image cells and depth, refined by priority.
    Auto,
}

/// One step's record in `stats.json`, made from its [`StepReport`]; it reads back as written.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StepStats {
    /// [`StepReport::index`].
    pub index: usize,
    /// Every parameter in force, flat.
    pub params: ParamsInForce,
    /// Which kind of step ran.
    pub mode: StepMode,
    /// [`StepReport::elapsed`], in milliseconds.
    pub elapsed_ms: f64,
    /// The milliseconds to write the step's image; `null` until it is written.
    pub write_ms: Option<f64>,
    /// [`StepReport::points_traced`].
    pub points_traced: u64,
    /// [`StepReport::points_fraction`].
    pub points_fraction: f64,
    /// Rays by kind: `eye` (with `eye_hit` and `probes` among them), `reflected`,
    /// `transmitted`, `shadow`, `retraced`.
    pub rays: RayCounts,
    /// [`StepReport::overhead_relative`].
    pub overhead_relative: f64,
    /// [`StepReport::finished_skipped`].
    pub finished_skipped: u64,
    /// [`StepReport::cells`].
    pub cells: u64,
    /// [`StepReport::refinement`], its counts as keys of this record.
    #[serde(flatten)]
    pub refinement: RefinementCounts,
    /// Cells were left unsplit at the session's memory limit.
    pub memory_limited: bool,
    /// [`StepReport::reuse_held`], in bytes.
    pub reuse_held_bytes: u64,
    /// [`crate::Session::bytes_per_point`] after the step.
    pub session_bytes_per_point: usize,
    /// The step image's file name.
    pub image: String,
    /// What an `auto` step did; absent for the other steps.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub auto: Option<AutoReport>,
    /// Against the reference image, when there is one.
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub quality: Option<Comparison>,
}

impl StepStats {
    /// The record of `report`, whose image is the file `image`; `write_ms` is
    /// left for the writer to fill in.
    pub fn new(report: &StepReport, image: &str, bytes_per_point: usize, quality: Option<Comparison>) -> StepStats {
        let mode = match (&report.auto, &report.width) {
            (Some(_), _) => StepMode::Auto,
            (None, Some(_)) => StepMode::Cell,
            (None, None) => StepMode::Pixel,
        };
        StepStats {
            index: report.index,
            params: report.params_in_force(),
            mode,
            elapsed_ms: report.elapsed.as_secs_f64() * 1e3,
            write_ms: None,
            points_traced: report.points_traced,
            points_fraction: report.points_fraction,
            rays: report.rays,
            overhead_relative: report.overhead_relative(),
            finished_skipped: report.finished_skipped,
            cells: report.cells,
            refinement: report.refinement,
            memory_limited: report.memory_limited,
            reuse_held_bytes: report.reuse_held,
            session_bytes_per_point: bytes_per_point,
            image: image.to_string(),
            auto: report.auto,
            quality,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Session, parse_steps};
    use crescendo_accel::Aggregate;
    use crescendo_scene::{Material, Object, PointLight, Scene, Shape};
    use crescendo_tracer::{TraceOptions, Tracer};
    use glam::Vec3;

    /// A pixel step, a cell step with every width parameter away from its default,
    /// an `auto` step.
    const THREE_STEPS: &str = "depth=2; cell=4 min-cell=1/2 tolerance=0.05 region=2,2,12,12; auto,budget=5k";

    /// Each report of `steps` in a session of one lit sphere on 16 x 16 pixels, with
    /// the session's bytes per point after it.
    fn reports(steps: &str) -> Vec<(StepReport, usize)> {
        let scene = Scene {
            lights: vec![PointLight { position: Vec3::new(0.0, 5.0, 5.0), color: Vec3::ONE }],
            materials: vec![Material::default()],
            objects: vec![Object {
                shape: Shape::Sphere { center: Vec3::ZERO, radius: 1.0, inside: false },
                material: 0,
            }],
            ..Scene::default()
        };
        let aggregate = Aggregate::build(&scene);
        let mut session = Session::new(Tracer::new(&scene, &aggregate, TraceOptions::default()), 16, 16);
        let steps = parse_steps(steps).unwrap();
        steps.iter().map(|step| (session.step(step), session.bytes_per_point())).collect()
    }

    /// Every key `docs/stats-json.md` promises, with the values of a real step.
    #[test]
    fn a_step_record_has_the_documented_keys() {
        let (report, bytes_per_point) = &reports("depth=2")[0];
        let equal = Comparison { rmse: 0.0, psnr: f64::INFINITY, flip: 0.0 };
        let record = StepStats::new(report, "step-01.png", *bytes_per_point, Some(equal));
        let v = serde_json::to_value(&record).unwrap();
        let keys = [
            "index",
            "params",
            "mode",
            "elapsed_ms",
            "write_ms",
            "points_traced",
            "points_fraction",
            "rays",
            "overhead_relative",
            "finished_skipped",
            "cells",
            "cells_split",
            "inclusion_splits",
            "secondary_splits",
            "inclusion_tests",
            "candidate_eye_rays",
            "edge_probes",
            "memory_limited",
            "reuse_held_bytes",
            "session_bytes_per_point",
            "image",
            "psnr",
            "flip",
            "rmse",
        ];
        let object = v.as_object().unwrap();
        for key in keys {
            assert!(object.contains_key(key), "no {key} in {v}");
        }
        assert_eq!(object.len(), keys.len(), "undocumented keys in {v}");
        assert_eq!(v["mode"], "pixel");
        assert_eq!(v["params"]["depth"], 2);
        assert_eq!(v["psnr"], "inf");
        assert!(v["write_ms"].is_null());
        assert_eq!(v["rays"]["eye"], 256);
        let rays = v["rays"].as_object().unwrap();
        assert_eq!(rays.len(), 7, "{v}");
        assert_eq!(v["rays"]["probes"], 0);
    }

    /// A record read back is the record written: `stats.json` is read as it was written.
    #[test]
    fn a_step_record_reads_back_as_written() {
        let qualities = [None, Some(Comparison { rmse: 0.0, psnr: f64::INFINITY, flip: 0.0 }), None];
        for ((report, bytes_per_point), quality) in reports(THREE_STEPS).into_iter().zip(qualities) {
            let mut record = StepStats::new(&report, "step.png", bytes_per_point, quality);
            record.write_ms = Some(1.5);
            let written = serde_json::to_value(&record).unwrap();
            let read: StepStats = serde_json::from_value(written.clone()).unwrap();
            assert_eq!(serde_json::to_value(&read).unwrap(), written);
        }
    }

    /// A caller's checkpoint keeps the reports in postcard, which is not
    /// human-readable: the width parameters and an infinite PSNR go as they are, and
    /// the record made from a report read back is the record made before.
    #[test]
    fn a_report_read_back_from_postcard_makes_the_same_record() {
        let reports = reports(THREE_STEPS);
        assert!(reports.iter().any(|(r, _)| r.width.as_ref().is_some_and(|w| w.region != crate::Region::All)));
        let equal = Comparison { rmse: 0.0, psnr: f64::INFINITY, flip: 0.0 };
        let quality: Comparison = postcard::from_bytes(&postcard::to_allocvec(&equal).unwrap()).unwrap();
        assert_eq!(quality, equal);
        for (report, bytes_per_point) in &reports {
            let back: StepReport = postcard::from_bytes(&postcard::to_allocvec(report).unwrap()).unwrap();
            let record = |r: &StepReport| serde_json::to_value(StepStats::new(r, "step.png", *bytes_per_point, None));
            assert_eq!(record(&back).unwrap(), record(report).unwrap());
        }
    }

    #[test]
    fn a_record_with_a_cell_side_not_a_power_of_two_is_refused() {
        let params = r#"{"depth": 2, "reuse": 0, "cell": 3, "min_cell": 1, "tolerance": 0.01,
            "inclusion": "all", "reconstruct": "bilinear", "region": "all", "budget": null, "time_ms": null}"#;
        let width: Result<WidthParams, _> = serde_json::from_str(params);
        assert!(width.unwrap_err().to_string().contains("power of two"));
    }
}
