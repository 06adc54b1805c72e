//! A session's parameters, and the `--steps` language that changes them.
//!
//! Steps are separated by `;`; within a step, `key=value` pairs are separated
//! by `,` or spaces, and parameters a step does not name carry over:
//! `depth=1; depth=3, reuse=0; depth=5`.
//!
//! # Depth and width
//!
//! [`DepthParams`] are the depth direction's (the paper's section 2): `depth` and `reuse`.
//! [`WidthParams`] are the width direction's (section 3): `cell`, `min-cell`,
//! `tolerance`, `inclusion`, `reconstruct`, `region`. A session is in *pixel mode*, one sample at
//! every pixel centre, until a step names a width parameter; from that step on it is
//! in *cell mode* for good, the parameters it does not name taking their defaults
//! ([`WidthParams::default`]). So a `--steps` sequence that never names one keeps the
//! meaning it had before width refinement existed, and its `stats.json` params too.
//!
//! `region=x0,y0,x1,y1` is the one value with commas: `region=` takes the next four
//! numbers, wherever the separators fall (`region=10,20,200,220, depth=3` and
//! `region=10 20 200 220` both work).
use crescendo_refine::CellSize;
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;

mod steps;

pub use steps::{ParamError, SizeError, StepsError, check_for_image, parse_bytes, parse_steps};

/// Every depth parameter in force. Serialised flat into `stats.json`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DepthParams {
    /// Deepest shading-tree level shown; the eye ray is level 1.
    pub depth: u32,
    /// Bytes that may be held between steps to resume the tree where it
    /// stopped instead of re-tracing ancestors; 0 is the paper's method.
    pub reuse: u64,
}

impl Default for DepthParams {
    fn default() -> Self {
        DepthParams { depth: 5, reuse: 256 << 20 }
    }
}

/// The width parameters in force in cell mode. Serialised flat into `stats.json`
/// beside [`DepthParams`]: `cell` and `min_cell` in pixels (`0.5` for `1/2`), `tolerance`,
/// `inclusion` (`"off"`, `"eye"` or `"all"`), `reconstruct` (`"bilinear"` or `"edges"`)
/// and `region` (`"all"` or `[x0, y0, x1, y1]`). Those forms are for people: a
/// format that is not human-readable (a checkpoint's postcard) gets the values as
/// they are (sizes in lattice units, the `f32` tolerance, the region's variant).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WidthParams {
    /// Side of the root cells, a power of two of pixels. Changing it restarts the
    /// cells (and their points) from scratch.
    #[serde(serialize_with = "in_pixels", deserialize_with = "from_pixels")]
    pub cell: CellSize,
    /// Cells are not split below this side (a power of two of pixels, down to 1/8);
    /// at or above `cell`, nothing is refined.
    #[serde(serialize_with = "in_pixels", deserialize_with = "from_pixels")]
    pub min_cell: CellSize,
    /// The homogeneity test's tolerance ([`crescendo_refine::within_tolerance`]): a
    /// cell is homogeneous when its boundary's measure is strictly below it, so 0
    /// splits every cell down to `min_cell`.
    #[serde(serialize_with = "shortest", deserialize_with = "from_shortest")]
    pub tolerance: f32,
    /// Which object-inclusion tests cells judged homogeneous are also given.
    pub inclusion: InclusionTest,
    /// How pixels are drawn from the corners of their cell.
    pub reconstruct: Reconstruction,
    /// Where cells are refined; elsewhere they stay as they are.
    #[serde(serialize_with = "region_json", deserialize_with = "region_from_json")]
    pub region: Region,
    /// `auto` steps: the most rays one step may cast (`None`: no limit).
    pub budget: Option<u64>,
    /// `auto` steps: the most milliseconds one step may take (`None`: no limit).
    #[serde(rename = "time_ms")]
    pub time: Option<u64>,
}

/// Which object-inclusion tests a cell judged homogeneous is given, before it is
/// kept unsplit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InclusionTest {
    /// None: the homogeneity test alone decides.
    Off,
    /// The paper's: may an object lie in the pyramid of the eye rays?
    Eye,
    /// The paper's, then for a cell one object covers, may one lie in the rays its
    /// surface sends on: shadow rays, and reflected ones at depths that trace them
    /// ([`crescendo_refine::secondary`]).
    All,
}

impl InclusionTest {
    /// The value as `inclusion=` takes it and `stats.json` writes it.
    pub fn name(self) -> &'static str {
        match self {
            InclusionTest::Off => "off",
            InclusionTest::Eye => "eye",
            InclusionTest::All => "all",
        }
    }
}

/// How the image is drawn from the sample points.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Reconstruction {
    /// The paper's: each pixel the bilinear interpolation of its cell's corners.
    Bilinear,
    /// Bilinear within each surface the corners met, an edge where they disagree
    /// placed by the pixels' own eye hits ([`crescendo_refine::edges`]).
    Edges,
}

impl Reconstruction {
    /// The value as `reconstruct=` takes it and `stats.json` writes it.
    pub fn name(self) -> &'static str {
        match self {
            Reconstruction::Bilinear => "bilinear",
            Reconstruction::Edges => "edges",
        }
    }
}

/// The default tolerance. The measure sums, over R, G and B, the squared contrast
/// `((max - min) / (max + min))^2`; 0.01 accepts a boundary whose channels vary by
/// up to about 6% (e.g. 0.50 to 0.56 in one channel, or 3.3% in all three).
pub const DEFAULT_TOLERANCE: f32 = 0.01;

impl Default for WidthParams {
    /// `cell=16, min-cell=1, tolerance=0.01, inclusion=all, reconstruct=edges, region=all`,
    /// no budget, no time limit.
    fn default() -> Self {
        WidthParams {
            cell: CellSize::pixels(16).expect("a power of two"),
            min_cell: CellSize::PIXEL,
            tolerance: DEFAULT_TOLERANCE,
            inclusion: InclusionTest::All,
            reconstruct: Reconstruction::Edges,
            region: Region::All,
            budget: None,
            time: None,
        }
    }
}

impl WidthParams {
    /// Sets the width parameters `change` names; the others stay as they are.
    pub fn apply(&mut self, change: &ParamChange) {
        if let Some(c) = change.cell {
            self.cell = c;
        }
        if let Some(m) = change.min_cell {
            self.min_cell = m;
        }
        if let Some(t) = change.tolerance {
            self.tolerance = t;
        }
        if let Some(i) = change.inclusion {
            self.inclusion = i;
        }
        if let Some(r) = change.reconstruct {
            self.reconstruct = r;
        }
        if let Some(r) = change.region {
            self.region = r;
        }
        if let Some(b) = change.budget {
            self.budget = b.in_force();
        }
        if let Some(t) = change.time {
            self.time = t.in_force();
        }
    }
}

impl fmt::Display for WidthParams {
    /// In the `--steps` language:
    /// `cell=16 min-cell=1/2 tolerance=0.01 inclusion=all reconstruct=edges region=all`.
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(
            f,
            "cell={} min-cell={} tolerance={} inclusion={} reconstruct={} region={}",
            self.cell,
            self.min_cell,
            self.tolerance,
            self.inclusion.name(),
            self.reconstruct.name(),
            self.region
        )?;
        if let Some(b) = self.budget {
            write!(f, " budget={b}")?;
        }
        if let Some(t) = self.time {
            write!(f, " time={t}")?;
        }
        Ok(())
    }
}

/// An `f32` as the `f64` of its shortest decimal form, so that `0.05` reaches
/// `stats.json` as `0.05` whichever way it is serialised (through
/// `serde_json::Value` an `f32` would widen to `0.05000000074505806`).
fn shortest<S: Serializer>(v: &f32, s: S) -> Result<S::Ok, S::Error> {
    match s.is_human_readable() {
        true => s.serialize_f64(v.to_string().parse().unwrap_or(*v as f64)),
        false => s.serialize_f32(*v),
    }
}

/// [`shortest`]'s number read back: the nearest `f32`.
fn from_shortest<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    match d.is_human_readable() {
        true => f64::deserialize(d).map(|v| v as f32),
        false => f32::deserialize(d),
    }
}

/// A cell side in pixels (`0.5` for `1/2`) for people, in lattice units otherwise.
fn in_pixels<S: Serializer>(size: &CellSize, s: S) -> Result<S::Ok, S::Error> {
    match s.is_human_readable() {
        true => s.serialize_f32(size.in_pixels()),
        false => size.serialize(s),
    }
}

/// [`in_pixels`]'s number read back, refused unless it is a cell side.
fn from_pixels<'de, D: Deserializer<'de>>(d: D) -> Result<CellSize, D::Error> {
    if !d.is_human_readable() {
        return CellSize::deserialize(d);
    }
    let pixels = f64::deserialize(d)?;
    let units = pixels * f64::from(CellSize::PIXEL.lattice());
    let whole = units.fract() == 0.0 && (1.0..=f64::from(u32::MAX)).contains(&units);
    whole
        .then(|| CellSize::from_lattice(units as u32))
        .flatten()
        .ok_or_else(|| D::Error::custom(format!("expected a power of two of pixels down to 1/8, found {pixels}")))
}

/// Where width refinement works: the whole image, or a rectangle of pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Region {
    /// The whole image.
    All,
    /// Pixels `x0..x1` by `y0..y1` (ends excluded): the film rectangle from
    /// `(x0, y0)` to `(x1, y1)`. Cells overlapping it are refined.
    Rect {
        /// The first column.
        x0: u32,
        /// The first row.
        y0: u32,
        /// The column past the last.
        x1: u32,
        /// The row past the last.
        y1: u32,
    },
}

impl Region {
    /// The film rectangle `(x0, y0, x1, y1)` of the region within a `width x height`
    /// image (empty when the region lies outside it).
    pub fn film_rect(&self, width: u32, height: u32) -> [f32; 4] {
        let (w, h) = (width as f32, height as f32);
        match *self {
            Region::All => [0.0, 0.0, w, h],
            Region::Rect { x0, y0, x1, y1 } => {
                [(x0 as f32).min(w), (y0 as f32).min(h), (x1 as f32).min(w), (y1 as f32).min(h)]
            }
        }
    }
}

impl fmt::Display for Region {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self {
            Region::All => write!(f, "all"),
            Region::Rect { x0, y0, x1, y1 } => write!(f, "{x0},{y0},{x1},{y1}"),
        }
    }
}

/// `stats.json`'s form of a region: `"all"` or `[x0, y0, x1, y1]`; the variant
/// itself where the format is not human-readable.
fn region_json<S: Serializer>(region: &Region, s: S) -> Result<S::Ok, S::Error> {
    match *region {
        _ if !s.is_human_readable() => region.serialize(s),
        Region::All => s.serialize_str("all"),
        Region::Rect { x0, y0, x1, y1 } => [x0, y0, x1, y1].serialize(s),
    }
}

/// [`region_json`]'s form read back.
fn region_from_json<'de, D: Deserializer<'de>>(d: D) -> Result<Region, D::Error> {
    if !d.is_human_readable() {
        return Region::deserialize(d);
    }
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Json {
        Name(String),
        Rect([u32; 4]),
    }
    match Json::deserialize(d)? {
        Json::Name(name) if name == "all" => Ok(Region::All),
        Json::Name(name) => Err(D::Error::custom(format!("expected \"all\" or [x0, y0, x1, y1], found \"{name}\""))),
        Json::Rect([x0, y0, x1, y1]) => Ok(Region::Rect { x0, y0, x1, y1 }),
    }
}

/// What a step sets a limit of `auto` steps (`budget`, `time`) to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Limit {
    /// `none`: no limit.
    Lifted,
    /// At most this many (rays, milliseconds).
    At(u64),
}

impl Limit {
    /// The limit in force: `None` for none.
    pub fn in_force(self) -> Option<u64> {
        match self {
            Limit::Lifted => None,
            Limit::At(n) => Some(n),
        }
    }
}

impl From<Option<u64>> for Limit {
    fn from(limit: Option<u64>) -> Limit {
        limit.map_or(Limit::Lifted, Limit::At)
    }
}

/// What one step changes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParamChange {
    /// `depth=N`: [`DepthParams::depth`].
    pub depth: Option<u32>,
    /// `reuse=SIZE`: [`DepthParams::reuse`], in bytes.
    pub reuse: Option<u64>,
    /// `cell=S`: [`WidthParams::cell`].
    pub cell: Option<CellSize>,
    /// `min-cell=S`: [`WidthParams::min_cell`].
    pub min_cell: Option<CellSize>,
    /// `tolerance=T`: [`WidthParams::tolerance`].
    pub tolerance: Option<f32>,
    /// `inclusion=off|eye|all`: [`WidthParams::inclusion`].
    pub inclusion: Option<InclusionTest>,
    /// `reconstruct=bilinear|edges`: [`WidthParams::reconstruct`].
    pub reconstruct: Option<Reconstruction>,
    /// `region=all|X0,Y0,X1,Y1`: [`WidthParams::region`].
    pub region: Option<Region>,
    /// `budget=N|none`.
    pub budget: Option<Limit>,
    /// `time=MS|none`.
    pub time: Option<Limit>,
    /// `auto`: this step refines by priority ([`crate::Session::step`]); not carried over.
    pub auto: bool,
}

impl ParamChange {
    /// Whether the step names a width parameter: from it on, the session is in cell mode.
    pub fn names_width(&self) -> bool {
        self.cell.is_some()
            || self.min_cell.is_some()
            || self.tolerance.is_some()
            || self.inclusion.is_some()
            || self.reconstruct.is_some()
            || self.region.is_some()
            || self.budget.is_some()
            || self.time.is_some()
            || self.auto
    }
}

impl DepthParams {
    /// Sets the depth parameters `change` names; the others stay as they are.
    pub fn apply(&mut self, change: &ParamChange) {
        if let Some(d) = change.depth {
            self.depth = d;
        }
        if let Some(r) = change.reuse {
            self.reuse = r;
        }
    }
}

/// Every parameter in force after a step, serialised flat: the depth parameters,
/// then, in cell mode only, the width parameters (what `stats.json` writes as a
/// step's `params`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamsInForce {
    /// The depth parameters, always in force.
    #[serde(flatten)]
    pub depth: DepthParams,
    /// The width parameters: `None` in pixel mode, before any step named one.
    #[serde(flatten)]
    pub width: Option<WidthParams>,
}

impl ParamsInForce {
    /// The parameters in force after each of `changes`, from the defaults: what a
    /// session will report, known before it runs.
    pub fn sequence(changes: &[ParamChange]) -> Vec<ParamsInForce> {
        let mut now = ParamsInForce { depth: DepthParams::default(), width: None };
        changes
            .iter()
            .map(|c| {
                now.apply(c);
                now.clone()
            })
            .collect()
    }

    /// The parameters in force after `change`: the ones it names set, cell mode
    /// entered (from the default width parameters) if it names a width parameter.
    pub fn apply(&mut self, change: &ParamChange) {
        self.depth.apply(change);
        if change.names_width() {
            self.width.get_or_insert_with(WidthParams::default).apply(change);
        }
    }
}

impl fmt::Display for ParamsInForce {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "depth={} reuse={}", self.depth.depth, Bytes(self.depth.reuse))?;
        if let Some(w) = &self.width {
            write!(f, " {w}")?;
        }
        Ok(())
    }
}

/// A size as `reuse=` takes it: in the largest binary unit that holds it whole
/// (`256MiB`, `100KiB`, `1000`), so that it reads back as the same number.
struct Bytes(u64);

impl fmt::Display for Bytes {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let n = self.0;
        match [(30, "GiB"), (20, "MiB"), (10, "KiB")]
            .into_iter()
            .find(|&(shift, _)| n > 0 && n.is_multiple_of(1 << shift))
        {
            Some((shift, unit)) => write!(f, "{}{unit}", n >> shift),
            None => write!(f, "{n}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_shown_as_they_are_written() {
        for (n, shown) in [(256 << 20, "256MiB"), (100 << 10, "100KiB"), (3 << 30, "3GiB"), (1000, "1000"), (0, "0")] {
            assert_eq!(Bytes(n).to_string(), shown);
            assert_eq!(parse_bytes(shown), Ok(n));
        }
    }
}
