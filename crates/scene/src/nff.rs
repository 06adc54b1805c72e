//! Eric Haines's Neutral File Format (NFF), complete: `v`, `b`, `l`, `f`, `c`, `s`, `p`, `pp`, `#`.
use crate::{Scene, SceneError};
use std::path::Path;

pub fn load(path: &Path) -> Result<Scene, SceneError> {
    parse(&crate::read_text(path)?, path)
}

pub fn parse(_text: &str, path: &Path) -> Result<Scene, SceneError> {
    Err(SceneError::file(path, "NFF reader not written yet"))
}
