//! crescendo's native scene format: TOML, described in `docs/scene-format.md`.
//!
//! The file is deserialized by serde into `*Def` structs (`defs`), which mirror the
//! format table for table and deny unknown keys, so a typo is an error rather than a
//! silently ignored setting. Constraints on single values (finite, positive, three
//! numbers) live in small wrapper types, so that toml reports them at the value itself;
//! constraints that involve several values (a material name that must be defined, a
//! polygon that must have an area) are checked afterwards, using the spans that
//! `toml::Spanned` keeps. Either way the error reads `path:line:col: expected …, found …`.
//!
//! The other parts: `values`, the wrapper types; `source`, where in the text an
//! error is; `builder`, the checks across values, which make the [`Scene`].

mod builder;
mod defs;
mod source;
mod values;

use crate::{Scene, SceneError};
use builder::Builder;
use defs::SceneFile;
use source::Source;
use std::path::Path;

/// Reads a native (TOML) scene file.
pub fn load(path: &Path) -> Result<Scene, SceneError> {
    parse(&crate::read_text(path)?, path)
}

/// `path` names the file in errors and is the base for relative mesh paths.
pub fn parse(text: &str, path: &Path) -> Result<Scene, SceneError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let source = Source { text, path };
    let file: SceneFile = toml::from_str(text).map_err(|e| source.toml_error(&e))?;
    Builder::new(source).build(file)
}

/// An area light may expand into at most this many point lights: each costs a shadow
/// ray per shading point, and the reader should not be made to allocate without bound.
const MAX_AREA_SAMPLES: u64 = 4096;

/// The material a shape without a `material` key gets, when the file defines it.
const DEFAULT_MATERIAL: &str = "default";
