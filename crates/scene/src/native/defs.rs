//! The file as serde sees it: a `*Def` struct per table of the format, denying
//! unknown keys, so that a typo is an error rather than an ignored setting.
use super::values::{Fov, NonNegative, Positive, Rgb, Rotation, Samples, Scale, Size, V3};
use glam::{Affine3A, Quat, Vec3};
use serde::Deserialize;
use std::collections::BTreeMap;
use toml::Spanned;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SceneFile {
    // Optional here so that its absence gets an error of our wording.
    pub(super) camera: Option<Spanned<CameraDef>>,
    #[serde(default)]
    pub(super) image: ImageDef,
    #[serde(default)]
    pub(super) materials: BTreeMap<String, MaterialDef>,
    #[serde(default)]
    pub(super) lights: Vec<Spanned<LightDef>>,
    #[serde(default)]
    pub(super) spheres: Vec<Spanned<SphereDef>>,
    #[serde(default)]
    pub(super) cylinders: Vec<Spanned<CylinderDef>>,
    #[serde(default)]
    pub(super) cones: Vec<Spanned<ConeDef>>,
    #[serde(default)]
    pub(super) polygons: Vec<Spanned<PolygonDef>>,
    #[serde(default)]
    pub(super) meshes: Vec<MeshDef>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CameraDef {
    pub(super) from: V3,
    pub(super) at: Spanned<V3>,
    pub(super) up: Option<Spanned<V3>>,
    pub(super) fov: Fov,
    pub(super) size: Size,
    #[serde(default)]
    pub(super) hither: NonNegative,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct ImageDef {
    #[serde(default)]
    pub(super) background: Rgb,
    #[serde(default)]
    pub(super) ambient: Rgb,
    #[serde(default)]
    pub(super) encoding: EncodingDef,
}

/// sRGB by default: native scenes are made for today's displays (NFF's default is
/// linear, as SPD's reference images are).
#[derive(Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub(super) enum EncodingDef {
    #[default]
    Srgb,
    Linear,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct MaterialDef {
    pub(super) color: Option<Rgb>,
    pub(super) kd: Option<NonNegative>,
    pub(super) ks: Option<NonNegative>,
    pub(super) shine: Option<NonNegative>,
    pub(super) transmittance: Option<NonNegative>,
    pub(super) ior: Option<Positive>,
    pub(super) two_sided: Option<bool>,
}

/// A point light (`position`) or an area light (`corner`, `edge_u`, `edge_v`,
/// `samples`); which one is decided after reading, so that mixing the two is an error
/// of our wording instead of serde's "did not match any variant".
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct LightDef {
    pub(super) position: Option<V3>,
    pub(super) corner: Option<V3>,
    pub(super) edge_u: Option<V3>,
    pub(super) edge_v: Option<V3>,
    pub(super) samples: Option<Samples>,
    pub(super) color: Option<Rgb>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SphereDef {
    pub(super) center: V3,
    pub(super) radius: Positive,
    pub(super) material: Option<Spanned<String>>,
    #[serde(default)]
    pub(super) inside: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CylinderDef {
    pub(super) base: V3,
    pub(super) apex: Spanned<V3>,
    pub(super) radius: Positive,
    pub(super) material: Option<Spanned<String>>,
    #[serde(default)]
    pub(super) inside: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ConeDef {
    pub(super) base: V3,
    pub(super) base_radius: NonNegative,
    pub(super) apex: Spanned<V3>,
    pub(super) apex_radius: NonNegative,
    pub(super) material: Option<Spanned<String>>,
    #[serde(default)]
    pub(super) inside: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct PolygonDef {
    pub(super) vertices: Spanned<Vec<V3>>,
    pub(super) material: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct MeshDef {
    pub(super) file: Spanned<String>,
    pub(super) material: Option<Spanned<String>>,
    /// Scene materials by `usemtl` name.
    #[serde(default)]
    pub(super) materials: BTreeMap<String, Spanned<String>>,
    #[serde(default)]
    pub(super) transform: TransformDef,
    #[serde(default = "yes")]
    pub(super) smooth: bool,
    #[serde(default)]
    pub(super) two_sided: bool,
}

pub(super) fn yes() -> bool {
    true
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct TransformDef {
    pub(super) translate: Option<V3>,
    pub(super) scale: Option<Scale>,
    pub(super) rotate: Option<Rotation>,
}

impl TransformDef {
    /// Scale first, then rotate, then translate: the usual order, in which `translate`
    /// is where the mesh's origin ends up.
    pub(super) fn affine(&self) -> Affine3A {
        Affine3A::from_scale_rotation_translation(
            self.scale.map_or(Vec3::ONE, |s| s.0),
            self.rotate.map_or(Quat::IDENTITY, |r| r.0),
            self.translate.map_or(Vec3::ZERO, |t| t.0),
        )
    }
}
