//! The `--steps` language: steps separated by `;`, `key=value` pairs within a
//! step (see the parent module), read into [`ParamChange`]s, and the errors that
//! say which step and key do not read, and why.
use super::{InclusionTest, Limit, ParamChange, Reconstruction, Region};
use crescendo_refine::CellSize;
use std::fmt;

/// Why a `--steps` text does not read, or does not fit the image it is for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StepsError {
    /// Step `step` (counted from 1) is empty.
    EmptyStep {
        /// The step's number, from 1.
        step: usize,
    },
    /// Step `step`, whose text is `text`, has a parameter that does not read.
    Step {
        /// The step's number, from 1.
        step: usize,
        /// The step as written.
        text: String,
        /// What is wrong with it.
        error: ParamError,
    },
    /// `cell` is larger than a `width x height` image needs: at most `most`.
    CellTooLarge {
        /// The cell side asked for, in pixels.
        cell: u32,
        /// The image's size.
        size: (u32, u32),
        /// The largest cell side the image needs.
        most: u32,
    },
    /// `region` reaches outside a `width x height` image.
    RegionOutside {
        /// The region asked for, `[x0, y0, x1, y1]`.
        region: [u32; 4],
        /// The image's size.
        size: (u32, u32),
    },
}

impl fmt::Display for StepsError {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self {
            StepsError::EmptyStep { step } => write!(f, "step {step}: expected key=value, found an empty step"),
            StepsError::Step { step, text, error } => write!(f, "step {step} (`{text}`): {error}"),
            StepsError::CellTooLarge { cell, size: (w, h), most } => {
                write!(f, "cell={cell}: larger than a {w}x{h} image needs (at most cell={most})")
            }
            StepsError::RegionOutside { region: [x0, y0, x1, y1], size: (w, h) } => {
                write!(f, "region={x0},{y0},{x1},{y1}: outside the {w}x{h} image")
            }
        }
    }
}

impl std::error::Error for StepsError {}

/// Why one parameter of a step does not read.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ParamError {
    /// A word that is neither `key=value` nor `auto`.
    NotKeyValue(String),
    /// A key that names no parameter.
    UnknownKey(String),
    /// A parameter whose value does not read.
    Value {
        /// The parameter.
        key: &'static str,
        /// What would read, in words.
        expected: String,
        /// The value as written.
        found: String,
    },
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self {
            ParamError::NotKeyValue(found) => write!(f, "expected key=value, found `{found}`"),
            ParamError::UnknownKey(found) => write!(
                f,
                "expected auto or one of depth, reuse, found `{found}` \
                 (or a width parameter: cell, min-cell, tolerance, inclusion, reconstruct, region, budget, time)"
            ),
            ParamError::Value { key, expected, found } => write!(f, "{key}: expected {expected}, found `{found}`"),
        }
    }
}

impl std::error::Error for ParamError {}

/// A size that does not read as bytes (`256MiB`): the text as given.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SizeError(pub String);

impl fmt::Display for SizeError {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "expected a size like 256MiB, found `{}`", self.0)
    }
}

impl std::error::Error for SizeError {}

/// [`ParamError::Value`] of `key`: `expected` would read, `found` does not.
fn bad(key: &'static str, expected: impl Into<String>, found: &str) -> ParamError {
    ParamError::Value { key, expected: expected.into(), found: found.to_string() }
}

/// Parses a `--steps` string; errors name the step and what was expected.
pub fn parse_steps(text: &str) -> Result<Vec<ParamChange>, StepsError> {
    let steps: Vec<&str> = text.split(';').map(str::trim).collect();
    let last = steps.len() - 1;
    let mut out = Vec::new();
    for (k, step) in steps.iter().enumerate() {
        if step.is_empty() {
            if k == last && k > 0 {
                continue; // a trailing `;`
            }
            return Err(StepsError::EmptyStep { step: k + 1 });
        }
        let error = |error| StepsError::Step { step: k + 1, text: step.to_string(), error };
        out.push(parse_step(step).map_err(error)?);
    }
    Ok(out)
}

/// The largest cell side accepted, in pixels (the largest image side).
const MAX_CELL_PIXELS: u32 = 65536;

fn parse_step(step: &str) -> Result<ParamChange, ParamError> {
    let mut change = ParamChange::default();
    let mut tokens = step.split([',', ' ', '\t']).filter(|p| !p.is_empty());
    while let Some(pair) = tokens.next() {
        if pair == "auto" {
            change.auto = true;
            continue;
        }
        let (key, value) = pair.split_once('=').ok_or_else(|| ParamError::NotKeyValue(pair.to_string()))?;
        let value = value.trim();
        match key.trim() {
            "depth" => {
                let d = value
                    .parse::<u32>()
                    .ok()
                    .filter(|d| (1..=crate::MAX_DEPTH).contains(d))
                    .ok_or_else(|| bad("depth", format!("a number from 1 to {}", crate::MAX_DEPTH), value))?;
                change.depth = Some(d);
            }
            "reuse" => change.reuse = Some(parse_bytes(value).map_err(|_| bad("reuse", "a size like 256MiB", value))?),
            "cell" => {
                let c = parse_cell_size(value)
                    .filter(|c| c.lattice() >= CellSize::PIXEL.lattice())
                    .ok_or_else(|| bad("cell", "a power of two of pixels like 16", value))?;
                change.cell = Some(c);
            }
            "min-cell" => {
                let c = parse_cell_size(value)
                    .ok_or_else(|| bad("min-cell", "a power of two of pixels, or 1/2, 1/4, 1/8", value))?;
                change.min_cell = Some(c);
            }
            "tolerance" => {
                let t = value
                    .parse::<f32>()
                    .ok()
                    .filter(|t| t.is_finite() && *t >= 0.0)
                    .ok_or_else(|| bad("tolerance", "a number >= 0", value))?;
                change.tolerance = Some(t);
            }
            "inclusion" => {
                change.inclusion = Some(match value {
                    "all" | "on" => InclusionTest::All,
                    "eye" => InclusionTest::Eye,
                    "off" => InclusionTest::Off,
                    _ => return Err(bad("inclusion", "all, eye or off", value)),
                });
            }
            "reconstruct" => {
                change.reconstruct = Some(match value {
                    "edges" => Reconstruction::Edges,
                    "bilinear" => Reconstruction::Bilinear,
                    _ => return Err(bad("reconstruct", "edges or bilinear", value)),
                });
            }
            "region" => change.region = Some(parse_region(value, &mut tokens)?),
            "budget" => {
                let b = parse_limit(value, parse_count)
                    .ok_or_else(|| bad("budget", "a number of rays like 200000 or 200k, or none", value))?;
                change.budget = Some(b);
            }
            "time" => {
                let t = parse_limit(value, |v| v.strip_suffix("ms").unwrap_or(v).parse().ok())
                    .ok_or_else(|| bad("time", "milliseconds like 50, or none", value))?;
                change.time = Some(t);
            }
            other => return Err(ParamError::UnknownKey(other.to_string())),
        }
    }
    Ok(change)
}

/// Refuses parameters that mean nothing on a `width x height` image: a `cell`
/// larger than the image's larger side rounded up to a power of two (a root
/// cell that large covers the image and more, and its memory grows with its
/// square: `cell=65536` on 64 x 64 took 1 GB), and a `region` that reaches
/// outside the image. The error names the parameter and the image's size.
pub fn check_for_image(change: &ParamChange, (width, height): (u32, u32)) -> Result<(), StepsError> {
    let most = width.max(height).max(1).next_power_of_two();
    if let Some(cell) = change.cell
        && cell.lattice() > most.saturating_mul(CellSize::PIXEL.lattice())
    {
        let cell = cell.lattice() / CellSize::PIXEL.lattice();
        return Err(StepsError::CellTooLarge { cell, size: (width, height), most });
    }
    if let Some(Region::Rect { x0, y0, x1, y1 }) = change.region
        && (x1 > width || y1 > height)
    {
        return Err(StepsError::RegionOutside { region: [x0, y0, x1, y1], size: (width, height) });
    }
    Ok(())
}

/// `none`, or a positive number read by `parse`.
fn parse_limit(value: &str, parse: impl Fn(&str) -> Option<u64>) -> Option<Limit> {
    if value == "none" {
        return Some(Limit::Lifted);
    }
    parse(value).filter(|&n| n > 0).map(Limit::At)
}

/// `200000`, `200k`, `2M` (powers of 1000).
fn parse_count(value: &str) -> Option<u64> {
    let (digits, scale) = match value.as_bytes().last()? {
        b'k' | b'K' => (&value[..value.len() - 1], 1_000),
        b'M' => (&value[..value.len() - 1], 1_000_000),
        _ => (value, 1),
    };
    digits.parse::<u64>().ok()?.checked_mul(scale)
}

/// A cell side no larger than [`MAX_CELL_PIXELS`].
fn parse_cell_size(value: &str) -> Option<CellSize> {
    value.parse::<CellSize>().ok().filter(|c| c.lattice() <= MAX_CELL_PIXELS * CellSize::PIXEL.lattice())
}

/// `all`, or four numbers: the first in `first`, the other three the next tokens.
fn parse_region<'t>(first: &str, rest: &mut impl Iterator<Item = &'t str>) -> Result<Region, ParamError> {
    if first == "all" {
        return Ok(Region::All);
    }
    let bad = |found: &str| bad("region", "all or x0,y0,x1,y1 in pixels with x0 < x1, y0 < y1", found);
    let mut v = [0u32; 4];
    let mut seen = first.to_string();
    for (k, slot) in v.iter_mut().enumerate() {
        let token = if k == 0 {
            first
        } else {
            let t = rest.next().ok_or_else(|| bad(&seen))?;
            seen = format!("{seen},{t}");
            t
        };
        *slot = token.trim().parse::<u32>().map_err(|_| bad(&seen))?;
    }
    let [x0, y0, x1, y1] = v;
    if x0 >= x1 || y0 >= y1 {
        return Err(bad(&seen));
    }
    Ok(Region::Rect { x0, y0, x1, y1 })
}

/// `0`, `4096`, `64KiB`, `256MiB`, `1GiB` (also `KB`/`MB`/`GB` as powers of 1000).
pub fn parse_bytes(text: &str) -> Result<u64, SizeError> {
    let t = text.trim();
    let split = t.find(|c: char| !c.is_ascii_digit()).unwrap_or(t.len());
    let (digits, unit) = t.split_at(split);
    let scale: u64 = match unit.trim() {
        "" | "B" => 1,
        "KiB" => 1 << 10,
        "MiB" => 1 << 20,
        "GiB" => 1 << 30,
        "KB" | "kB" => 1_000,
        "MB" => 1_000_000,
        "GB" => 1_000_000_000,
        _ => return Err(SizeError(text.to_string())),
    };
    digits.parse::<u64>().ok().and_then(|n| n.checked_mul(scale)).ok_or_else(|| SizeError(text.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::DepthParams;

    #[test]
    fn steps_change_only_what_they_name() {
        let steps = parse_steps("depth=1; depth=3, reuse=0;depth=5 reuse=1MiB;").unwrap();
        assert_eq!(steps.len(), 3);
        let mut p = DepthParams::default();
        let seen: Vec<DepthParams> = steps
            .iter()
            .map(|c| {
                p.apply(c);
                p.clone()
            })
            .collect();
        assert_eq!(seen[0], DepthParams { depth: 1, reuse: 256 << 20 });
        assert_eq!(seen[1], DepthParams { depth: 3, reuse: 0 });
        assert_eq!(seen[2], DepthParams { depth: 5, reuse: 1 << 20 });
    }

    #[test]
    fn bad_steps_say_which_and_why() {
        assert!(
            parse_steps("depth=1; depth=0")
                .unwrap_err()
                .to_string()
                .starts_with("step 2 (`depth=0`): depth: expected a number")
        );
        assert!(parse_steps("depth=1;; depth=2").unwrap_err().to_string().contains("empty step"));
        assert!(
            parse_steps("deep=2")
                .unwrap_err()
                .to_string()
                .contains("expected auto or one of depth, reuse, found `deep`")
        );
        assert!(parse_steps("depth").unwrap_err().to_string().contains("expected key=value"));
        assert!(parse_steps("reuse=12XB").unwrap_err().to_string().contains("expected a size"));
    }

    #[test]
    fn byte_sizes() {
        assert_eq!(parse_bytes("0"), Ok(0));
        assert_eq!(parse_bytes("256MiB"), Ok(256 << 20));
        assert_eq!(parse_bytes("3KB"), Ok(3000));
        assert!(parse_bytes("99999999999999GiB").is_err());
    }
}

#[cfg(test)]
mod width_tests {
    use super::*;
    use crate::params::{DepthParams, ParamsInForce, WidthParams};

    fn size(s: &str) -> CellSize {
        s.parse().unwrap()
    }

    #[test]
    fn width_parameters_parse_and_switch_to_cell_mode() {
        let steps = parse_steps(
            "depth=1; cell=8 tolerance=0.05; min-cell=1/2, inclusion=off; region=10,20,200,220, depth=3; region=all",
        )
        .unwrap();
        assert!(!steps[0].names_width());
        assert!(steps[1..].iter().all(ParamChange::names_width));
        assert_eq!(steps[3].region, Some(Region::Rect { x0: 10, y0: 20, x1: 200, y1: 220 }));
        assert_eq!(steps[3].depth, Some(3), "the pair after the region's four numbers");
        let seen = ParamsInForce::sequence(&steps);
        assert_eq!(seen[0].width, None, "pixel mode until a width parameter is named");
        let w = |k: usize| seen[k].width.clone().unwrap();
        assert_eq!(w(1), WidthParams { cell: size("8"), tolerance: 0.05, ..WidthParams::default() });
        assert_eq!((w(2).min_cell, w(2).inclusion, w(2).tolerance), (size("1/2"), InclusionTest::Off, 0.05));
        assert_eq!(w(4).region, Region::All);
        assert_eq!(seen[4].depth.depth, 3);
        assert_eq!(
            seen[2].to_string(),
            "depth=1 reuse=256MiB cell=8 min-cell=1/2 tolerance=0.05 inclusion=off reconstruct=edges region=all"
        );
        let r = parse_steps("reconstruct=bilinear; cell=8; reconstruct=edges").unwrap();
        let r = ParamsInForce::sequence(&r);
        let rule = |k: usize| r[k].width.as_ref().unwrap().reconstruct;
        assert_eq!(
            [rule(0), rule(1), rule(2)],
            [Reconstruction::Bilinear, Reconstruction::Bilinear, Reconstruction::Edges]
        );
        // Spaces between the region's numbers work too.
        assert_eq!(parse_steps("region=1 2 3 4").unwrap()[0].region, Some(Region::Rect { x0: 1, y0: 2, x1: 3, y1: 4 }));
    }

    #[test]
    fn width_parameters_serialise_flat_and_only_in_cell_mode() {
        let pixel = ParamsInForce { depth: DepthParams { depth: 2, reuse: 0 }, width: None };
        let json = |p: &ParamsInForce| serde_json::to_string(p).unwrap();
        assert_eq!(json(&pixel), r#"{"depth":2,"reuse":0}"#);
        let cell = ParamsInForce {
            width: Some(WidthParams {
                min_cell: size("1/2"),
                region: Region::Rect { x0: 1, y0: 2, x1: 3, y1: 4 },
                ..WidthParams::default()
            }),
            ..pixel
        };
        assert_eq!(
            json(&cell),
            r#"{"depth":2,"reuse":0,"cell":16.0,"min_cell":0.5,"tolerance":0.01,"inclusion":"all","reconstruct":"edges","region":[1,2,3,4],"budget":null,"time_ms":null}"#
        );
    }

    #[test]
    fn bad_width_parameters_say_why() {
        let err = |s: &str| parse_steps(s).unwrap_err().to_string();
        assert!(
            err("cell=12").contains("cell: expected a power of two of pixels like 16, found `12`"),
            "{}",
            err("cell=12")
        );
        assert!(err("cell=1/2").contains("cell: expected a power of two"));
        assert!(err("min-cell=1/16").contains("min-cell: expected a power of two of pixels, or 1/2"));
        assert!(err("min-cell=3").contains("min-cell"));
        assert!(err("tolerance=-1").contains("tolerance: expected a number >= 0, found `-1`"));
        assert!(err("tolerance=nan").contains("tolerance"));
        assert!(err("inclusion=yes").contains("inclusion: expected all, eye or off, found `yes`"));
        assert!(err("reconstruct=nearest").contains("reconstruct: expected edges or bilinear, found `nearest`"));
        assert!(err("region=1,2,3").contains("region: expected all or x0,y0,x1,y1"), "{}", err("region=1,2,3"));
        assert!(err("region=5,2,3,4").contains("found `5,2,3,4`"), "{}", err("region=5,2,3,4"));
        assert!(err("region=1,2,x,4").contains("found `1,2,x`"), "{}", err("region=1,2,x,4"));
        assert!(err("depth=2; cellsize=4").starts_with("step 2 (`cellsize=4`): expected auto or one of depth, reuse"));
        assert!(err("cellsize=4").contains("min-cell, tolerance, inclusion, reconstruct, region, budget, time"));
        assert!(err("auto,budget=lots").contains("budget: expected a number of rays like 200000 or 200k, or none"));
        assert!(err("auto,budget=0").contains("budget: expected"), "a budget of nothing is a mistake");
        assert!(err("auto,time=-5").contains("time: expected milliseconds like 50, or none, found `-5`"));
    }

    #[test]
    fn auto_steps_parse_and_carry_their_limits_over() {
        let steps = parse_steps("auto,budget=200k; auto time=50ms; depth=3; auto, budget=none, time=none").unwrap();
        assert_eq!(steps.iter().map(|c| c.auto).collect::<Vec<_>>(), [true, true, false, true]);
        assert_eq!(steps.iter().map(ParamChange::names_width).collect::<Vec<_>>(), [true, true, false, true]);
        let seen = ParamsInForce::sequence(&steps);
        let limits = |k: usize| {
            let w = seen[k].width.clone().unwrap();
            (w.budget, w.time)
        };
        assert_eq!(limits(0), (Some(200_000), None));
        assert_eq!(limits(1), (Some(200_000), Some(50)));
        assert_eq!(limits(2), (Some(200_000), Some(50)), "a fixed step keeps them for the next auto step");
        assert_eq!(limits(3), (None, None));
        assert!(seen[1].to_string().ends_with("region=all budget=200000 time=50"), "{}", seen[1]);
        assert_eq!(parse_steps("auto,budget=2M").unwrap()[0].budget, Some(Limit::At(2_000_000)));
    }
}

#[cfg(test)]
mod damaged_steps {
    use super::*;
    use crescendo_testkit::Rng;

    /// Random damage to valid step strings: each is parsed or refused with a message,
    /// never a panic, and what parses is within the documented ranges.
    #[test]
    fn damaged_step_strings_are_parsed_or_refused() {
        const VALID: [&str; 4] = [
            "depth=1; depth=3, reuse=0; depth=5 reuse=1MiB",
            "cell=16 tolerance=0.05 depth=1; min-cell=1/2 depth=5; region=10,20,200,220",
            "auto,budget=100k; auto,budget=2M, time=50; auto",
            "cell=8 inclusion=off; region=all; depth=32",
        ];
        const PIECES: [&str; 14] =
            ["=", ";", ",", " ", "-1", "1e99", "nan", "0", "99999999999999999999", "1/0", "k", "MiB", "x", "/"];
        let mut rng = Rng::new(3);
        let mut refused = 0;
        for k in 0..4000 {
            let mut text = VALID[k % VALID.len()].to_string();
            for _ in 0..1 + rng.below(3) {
                let at = rng.below(text.len() + 1);
                let at = (0..=at).rev().find(|&a| text.is_char_boundary(a)).unwrap_or(0);
                match rng.below(3) {
                    0 => text.insert_str(at, PIECES[rng.below(PIECES.len())]),
                    1 => text.truncate(at),
                    _ => {
                        let end = (at + 1 + rng.below(6)).min(text.len());
                        let end = (end..=text.len()).find(|&e| text.is_char_boundary(e)).unwrap_or(text.len());
                        text.replace_range(at..end, PIECES[rng.below(PIECES.len())]);
                    }
                }
            }
            match std::panic::catch_unwind(|| parse_steps(&text)) {
                Ok(Ok(steps)) => {
                    for s in &steps {
                        assert!(s.depth.is_none_or(|d| (1..=32).contains(&d)), "{text:?}: depth {:?}", s.depth);
                        assert!(s.tolerance.is_none_or(|t| t.is_finite() && t >= 0.0), "{text:?}: {:?}", s.tolerance);
                    }
                }
                Ok(Err(message)) => {
                    refused += 1;
                    assert!(!message.to_string().is_empty(), "{text:?}: an empty message");
                }
                Err(_) => panic!("{text:?}: the parser panicked"),
            }
        }
        assert!(refused > 1000, "the damage does nothing ({refused} refused)");
    }
}
