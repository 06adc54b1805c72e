//! crescendo's native scene format: TOML, described in `docs/scene-format.md`.
use crate::{Scene, SceneError};
use std::path::Path;

pub fn load(path: &Path) -> Result<Scene, SceneError> {
    parse(&crate::read_text(path)?, path)
}

/// `path` names the file in errors and is the base for relative mesh paths.
pub fn parse(_text: &str, path: &Path) -> Result<Scene, SceneError> {
    Err(SceneError::file(path, "native reader not written yet"))
}
