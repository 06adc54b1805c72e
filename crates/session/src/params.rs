//! A session's parameters, and the `--steps` language that changes them.
//!
//! Steps are separated by `;`; within a step, `key=value` pairs are separated
//! by `,` or spaces, and parameters a step does not name carry over:
//! `depth=1; depth=3, reuse=0; depth=5`.
use serde::Serialize;

/// Every parameter in force. Serialised flat into `stats.json`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Params {
    /// Deepest shading-tree level shown; the eye ray is level 1.
    pub depth: u32,
    /// Bytes that may be held between steps to resume the tree where it
    /// stopped instead of re-tracing ancestors; 0 is the paper's method.
    pub reuse: u64,
}

impl Default for Params {
    fn default() -> Self {
        Params { depth: 5, reuse: 256 << 20 }
    }
}

/// What one step changes.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ParamChange {
    pub depth: Option<u32>,
    pub reuse: Option<u64>,
}

impl Params {
    pub fn apply(&mut self, change: &ParamChange) {
        if let Some(d) = change.depth {
            self.depth = d;
        }
        if let Some(r) = change.reuse {
            self.reuse = r;
        }
    }
}

/// Parses a `--steps` string; errors name the step and what was expected.
pub fn parse_steps(text: &str) -> Result<Vec<ParamChange>, String> {
    let steps: Vec<&str> = text.split(';').map(str::trim).collect();
    let last = steps.len() - 1;
    let mut out = Vec::new();
    for (k, step) in steps.iter().enumerate() {
        if step.is_empty() {
            if k == last && k > 0 {
                continue; // a trailing `;`
            }
            return Err(format!("step {}: expected key=value, found an empty step", k + 1));
        }
        out.push(parse_step(step).map_err(|e| format!("step {} (`{step}`): {e}", k + 1))?);
    }
    Ok(out)
}

fn parse_step(step: &str) -> Result<ParamChange, String> {
    let mut change = ParamChange::default();
    for pair in step.split([',', ' ', '\t']).filter(|p| !p.is_empty()) {
        let (key, value) = pair.split_once('=').ok_or_else(|| format!("expected key=value, found `{pair}`"))?;
        match key.trim() {
            "depth" => {
                let d = value
                    .trim()
                    .parse::<u32>()
                    .ok()
                    .filter(|d| (1..=crate::MAX_DEPTH).contains(d))
                    .ok_or_else(|| format!("expected a depth from 1 to {}, found `{value}`", crate::MAX_DEPTH))?;
                change.depth = Some(d);
            }
            "reuse" => change.reuse = Some(parse_bytes(value)?),
            other => return Err(format!("expected one of depth, reuse, found `{other}`")),
        }
    }
    Ok(change)
}

/// `0`, `4096`, `64KiB`, `256MiB`, `1GiB` (also `KB`/`MB`/`GB` as powers of 1000).
pub fn parse_bytes(text: &str) -> Result<u64, String> {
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
        _ => return Err(format!("expected a size like 256MiB, found `{text}`")),
    };
    digits
        .parse::<u64>()
        .ok()
        .and_then(|n| n.checked_mul(scale))
        .ok_or_else(|| format!("expected a size like 256MiB, found `{text}`"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_change_only_what_they_name() {
        let steps = parse_steps("depth=1; depth=3, reuse=0;depth=5 reuse=1MiB;").unwrap();
        assert_eq!(steps.len(), 3);
        let mut p = Params::default();
        let seen: Vec<Params> = steps
            .iter()
            .map(|c| {
                p.apply(c);
                p.clone()
            })
            .collect();
        assert_eq!(seen[0], Params { depth: 1, reuse: 256 << 20 });
        assert_eq!(seen[1], Params { depth: 3, reuse: 0 });
        assert_eq!(seen[2], Params { depth: 5, reuse: 1 << 20 });
    }

    #[test]
    fn bad_steps_say_which_and_why() {
        assert!(parse_steps("depth=1; depth=0").unwrap_err().starts_with("step 2 (`depth=0`): expected a depth"));
        assert!(parse_steps("depth=1;; depth=2").unwrap_err().contains("empty step"));
        assert!(parse_steps("deep=2").unwrap_err().contains("expected one of depth, reuse, found `deep`"));
        assert!(parse_steps("depth").unwrap_err().contains("expected key=value"));
        assert!(parse_steps("reuse=12XB").unwrap_err().contains("expected a size"));
    }

    #[test]
    fn byte_sizes() {
        assert_eq!(parse_bytes("0"), Ok(0));
        assert_eq!(parse_bytes("256MiB"), Ok(256 << 20));
        assert_eq!(parse_bytes("3KB"), Ok(3000));
        assert!(parse_bytes("99999999999999GiB").is_err());
    }
}
