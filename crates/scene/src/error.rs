use std::fmt;
use std::path::PathBuf;

/// Where in a file something went wrong; lines and columns count from 1.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Location {
    pub path: PathBuf,
    pub line: usize,
    pub column: usize,
}

/// A scene that could not be read: printed as `path:line:col: message`,
/// the form editors and terminals turn into a link.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SceneError {
    /// `None` when the problem is the file as a whole (it cannot be opened).
    pub location: Option<Location>,
    pub message: String,
}

impl SceneError {
    pub fn at(path: impl Into<PathBuf>, line: usize, column: usize, message: impl Into<String>) -> Self {
        SceneError { location: Some(Location { path: path.into(), line, column }), message: message.into() }
    }

    /// An error about a whole file, e.g. one that cannot be read.
    pub fn file(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        let path = path.into();
        SceneError { message: format!("{}: {}", path.display(), message.into()), location: None }
    }
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.location {
            Some(l) => write!(f, "{}:{}:{}: {}", l.path.display(), l.line, l.column, self.message),
            None => f.write_str(&self.message),
        }
    }
}

impl std::error::Error for SceneError {}

/// Text quoted as the "found" part of an error, cut to its first `limit` characters
/// (with `…`), so that long garbage (a binary file) stays readable.
pub(crate) fn shorten(text: &str, limit: usize) -> String {
    match text.char_indices().nth(limit) {
        Some((cut, _)) => format!("{}…", &text[..cut]),
        None => text.to_owned(),
    }
}
