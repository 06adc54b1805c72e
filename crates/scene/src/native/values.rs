//! Single values with their constraints. Each converts from a plainer type with
//! `try_from`; its error message becomes the toml error, which toml locates at the
//! value.
use super::MAX_AREA_SAMPLES;
use glam::{Quat, Vec3};
use serde::Deserialize;

/// A number that is finite as an `f32` (TOML has `nan` and `inf`, and `1e300` would
/// become infinite).
#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "f64")]
pub(super) struct Finite(pub(super) f32);

impl TryFrom<f64> for Finite {
    type Error = String;
    fn try_from(x: f64) -> Result<Self, String> {
        let y = x as f32;
        if y.is_finite() {
            return Ok(Finite(y));
        }
        // A finite `x` here is beyond `f32`: scientific notation keeps it short.
        let found = if x.is_finite() { format!("{x:e}") } else { x.to_string() };
        Err(format!("expected a finite number (within ±3.4e38), found {found}"))
    }
}

#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "Finite")]
pub(super) struct Positive(pub(super) f32);

impl TryFrom<Finite> for Positive {
    type Error = String;
    fn try_from(Finite(x): Finite) -> Result<Self, String> {
        if x > 0.0 { Ok(Positive(x)) } else { Err(format!("expected a positive number, found {x}")) }
    }
}

#[derive(Clone, Copy, Default, Deserialize)]
#[serde(try_from = "Finite")]
pub(super) struct NonNegative(pub(super) f32);

impl TryFrom<Finite> for NonNegative {
    type Error = String;
    fn try_from(Finite(x): Finite) -> Result<Self, String> {
        if x >= 0.0 { Ok(NonNegative(x)) } else { Err(format!("expected a non-negative number, found {x}")) }
    }
}

/// Vertical field of view in degrees: a pinhole sees less than half the world.
#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "Finite")]
pub(super) struct Fov(pub(super) f32);

impl TryFrom<Finite> for Fov {
    type Error = String;
    fn try_from(Finite(x): Finite) -> Result<Self, String> {
        if x > 0.0 && x < 180.0 {
            Ok(Fov(x))
        } else {
            Err(format!("expected a field of view between 0 and 180 degrees, found {x}"))
        }
    }
}

/// A point or direction. serde's own `[f32; 3]` ignores extra elements, so this
/// counts them.
#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "Vec<Finite>")]
pub(super) struct V3(pub(super) Vec3);

impl TryFrom<Vec<Finite>> for V3 {
    type Error = String;
    fn try_from(v: Vec<Finite>) -> Result<Self, String> {
        match v[..] {
            [x, y, z] => Ok(V3(Vec3::new(x.0, y.0, z.0))),
            _ => Err(format!("expected 3 numbers [x, y, z], found {}", count(v.len(), "number", "numbers"))),
        }
    }
}

/// A colour: three non-negative numbers (above 1 is allowed, for bright lights).
#[derive(Clone, Copy, Default, Deserialize)]
#[serde(try_from = "Vec<NonNegative>")]
pub(super) struct Rgb(pub(super) Vec3);

impl TryFrom<Vec<NonNegative>> for Rgb {
    type Error = String;
    fn try_from(v: Vec<NonNegative>) -> Result<Self, String> {
        match v[..] {
            [r, g, b] => Ok(Rgb(Vec3::new(r.0, g.0, b.0))),
            _ => Err(format!("expected 3 numbers [r, g, b], found {}", count(v.len(), "number", "numbers"))),
        }
    }
}

/// Image size in pixels, `[width, height]`.
#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "Vec<i64>")]
pub(super) struct Size(pub(super) [u32; 2]);

impl TryFrom<Vec<i64>> for Size {
    type Error = String;
    fn try_from(v: Vec<i64>) -> Result<Self, String> {
        positive_pair(&v, "[width, height] in pixels").map(Size)
    }
}

/// An area light's grid, `[n, m]` points along `edge_u` and `edge_v`.
#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "Vec<i64>")]
pub(super) struct Samples(pub(super) [u32; 2]);

impl TryFrom<Vec<i64>> for Samples {
    type Error = String;
    fn try_from(v: Vec<i64>) -> Result<Self, String> {
        let [n, m] = positive_pair(&v, "[n, m] samples")?;
        if u64::from(n) * u64::from(m) > MAX_AREA_SAMPLES {
            return Err(format!("expected at most {MAX_AREA_SAMPLES} samples in all, found {n} x {m}"));
        }
        Ok(Samples([n, m]))
    }
}

pub(super) fn positive_pair(v: &[i64], what: &str) -> Result<[u32; 2], String> {
    let positive = |x: i64| u32::try_from(x).ok().filter(|&x| x > 0);
    match *v {
        [a, b] => match (positive(a), positive(b)) {
            (Some(a), Some(b)) => Ok([a, b]),
            _ => Err(format!("expected two positive whole numbers {what}, found [{a}, {b}]")),
        },
        _ => Err(format!("expected two whole numbers {what}, found {}", count(v.len(), "number", "numbers"))),
    }
}

/// A scale: one factor for all axes or one per axis; none may be zero (that would
/// flatten the mesh and leave its normals undefined).
#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "toml::Value")]
pub(super) struct Scale(pub(super) Vec3);

impl TryFrom<toml::Value> for Scale {
    type Error = String;
    fn try_from(value: toml::Value) -> Result<Self, String> {
        const EXPECTED: &str = "a non-zero number or 3 non-zero numbers [x, y, z]";
        let number = |v: &toml::Value| match *v {
            toml::Value::Integer(i) => Some(i as f32),
            toml::Value::Float(f) => Some(f as f32),
            _ => None,
        };
        let factors = match &value {
            toml::Value::Array(a) => match a.iter().map(number).collect::<Option<Vec<f32>>>() {
                Some(f) if f.len() == 3 => Vec3::from_slice(&f),
                _ => return Err(format!("expected {EXPECTED}, found {value}")),
            },
            v => Vec3::splat(number(v).ok_or_else(|| format!("expected {EXPECTED}, found {v}"))?),
        };
        if factors.is_finite() && factors.cmpne(Vec3::ZERO).all() {
            Ok(Scale(factors))
        } else {
            Err(format!("expected {EXPECTED}, found {value}"))
        }
    }
}

/// A rotation `[axis_x, axis_y, axis_z, degrees]`, counter-clockwise about the axis
/// as seen looking back along it (the right-hand rule).
#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "Vec<Finite>")]
pub(super) struct Rotation(pub(super) Quat);

impl TryFrom<Vec<Finite>> for Rotation {
    type Error = String;
    fn try_from(v: Vec<Finite>) -> Result<Self, String> {
        const EXPECTED: &str = "[axis_x, axis_y, axis_z, degrees] with a non-zero axis";
        match v[..] {
            [x, y, z, degrees] => match Vec3::new(x.0, y.0, z.0).try_normalize() {
                Some(axis) => Ok(Rotation(Quat::from_axis_angle(axis, degrees.0.to_radians()))),
                None => Err(format!("expected {EXPECTED}, found the axis [{}, {}, {}]", x.0, y.0, z.0)),
            },
            _ => Err(format!("expected {EXPECTED}, found {}", count(v.len(), "number", "numbers"))),
        }
    }
}

pub(super) fn count(n: usize, one: &str, many: &str) -> String {
    if n == 1 { format!("1 {one}") } else { format!("{n} {many}") }
}
