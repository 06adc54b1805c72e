//! `stats.json`: what each step of a session did, in the form other tools read.
//! The schema is a promise (`docs/stats-json.md`): keys may be added, none
//! renamed or removed.
use crate::cells::AutoReport;
use crate::params::ParamsInForce;
use crate::session::StepReport;
use crescendo_film::compare::Comparison;
use crescendo_tracer::RayCounts;
use serde::Serialize;

/// The whole file.
#[derive(Clone, Debug, Serialize)]
pub struct SessionStats {
    /// The scene's path as given.
    pub scene: String,
    pub width: u32,
    pub height: u32,
    pub parse_ms: f64,
    pub build_ms: f64,
    pub steps: Vec<StepStats>,
}

/// Which kind of step ran.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum StepMode {
    /// One sample point per pixel centre: depth refinement only.
    Pixel,
    /// Image cells, refined by the fixed tests.
    Cell,
    /// Image cells and depth, refined by priority.
    Auto,
}

/// One step's record.
#[derive(Clone, Debug, Serialize)]
pub struct StepStats {
    pub index: usize,
    /// Every parameter in force, flat.
    pub params: ParamsInForce,
    pub mode: StepMode,
    pub elapsed_ms: f64,
    /// The time to write the step's image; `null` until it is written.
    pub write_ms: Option<f64>,
    pub points_traced: u64,
    pub points_fraction: f64,
    /// Rays by kind: `eye` (with `eye_hit` and `probes` among them), `reflected`,
    /// `transmitted`, `shadow`, `retraced`.
    pub rays: RayCounts,
    pub overhead_relative: f64,
    pub finished_skipped: u64,
    pub cells: u64,
    pub cells_split: u64,
    pub inclusion_splits: u64,
    pub secondary_splits: u64,
    pub inclusion_tests: u64,
    pub candidate_eye_rays: u64,
    /// Pixels whose eye ray was followed to its first hit only, to place edges
    /// (`reconstruct=edges`): `rays.probes`, among `rays.eye`.
    pub edge_probes: u64,
    /// Cells were left unsplit at the session's memory limit.
    pub memory_limited: bool,
    pub reuse_held_bytes: u64,
    pub session_bytes_per_point: usize,
    /// The step image's file name.
    pub image: String,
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
            cells_split: report.cells_split,
            inclusion_splits: report.inclusion_splits,
            secondary_splits: report.secondary_splits,
            inclusion_tests: report.inclusion_tests,
            candidate_eye_rays: report.candidate_eye_rays,
            edge_probes: report.edge_probes,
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

    /// Every key `docs/stats-json.md` promises, with the values of a real step.
    #[test]
    fn a_step_record_has_the_documented_keys() {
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
        let report = session.step(&parse_steps("depth=2").unwrap()[0]);
        let equal = Comparison { rmse: 0.0, psnr: f64::INFINITY, flip: 0.0 };
        let record = StepStats::new(&report, "step-01.png", session.bytes_per_point(), Some(equal));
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
}
