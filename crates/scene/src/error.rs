use std::fmt;
use std::path::PathBuf;

/// Where in a file something went wrong; lines and columns count from 1.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Location {
    /// The file.
    pub path: PathBuf,
    /// The line, from 1.
    pub line: usize,
    /// The column, from 1.
    pub column: usize,
}

/// A scene that could not be read: printed as `path:line:col: message`,
/// the form editors and terminals turn into a link.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SceneError {
    /// `None` when the problem is the file as a whole (it cannot be opened).
    pub location: Option<Location>,
    /// What is wrong, in words.
    pub message: String,
}

impl SceneError {
    /// An error at `line`:`column` of `path`.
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

/// Characters of a file quoted as the "found" part of an error: enough to
/// recognise a mistyped token, too few to reveal the first line of a file that a
/// path should not have reached (a key, a password hash).
pub(crate) const QUOTE_LIMIT: usize = 16;

/// Text quoted as the "found" part of an error: its first [`QUOTE_LIMIT`]
/// characters (with `…` after a cut), with control and invisible characters (a
/// byte-order mark, a zero-width space, a terminal's escape) written as
/// `\u{…}`, so that the quote shows what is there and cannot act on the terminal.
pub(crate) fn shorten(text: &str) -> String {
    let mut out = String::new();
    for (k, c) in text.chars().enumerate() {
        if k == QUOTE_LIMIT {
            out.push('…');
            break;
        }
        if invisible(c) {
            out.extend(c.escape_unicode());
        } else {
            out.push(c);
        }
    }
    out
}

/// Control characters, and the format characters that print as nothing.
fn invisible(c: char) -> bool {
    c.is_control()
        || matches!(c, '\u{ad}' | '\u{200b}'..='\u{200f}' | '\u{202a}'..='\u{202e}' | '\u{2060}'..='\u{2069}' | '\u{feff}')
}

/// Cuts the quoted excerpt out of an error's message (`found `…`` becomes
/// `found something else`): for errors about a file a path reached that it
/// should not show (a plan's scene outside the plan's folder).
pub fn without_excerpt(mut error: SceneError) -> SceneError {
    if let Some(at) = error.message.find(", found `") {
        error.message.truncate(at);
        error.message.push_str(", found something else (not quoted: the file is outside the plan's folder)");
    }
    error
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quotes_are_short_and_show_what_does_not_print() {
        assert_eq!(shorten("sphere"), "sphere");
        assert_eq!(shorten("root:$6$SECRETSALT$SECRETHASH"), "root:$6$SECRETSA…");
        assert_eq!(shorten("\u{feff}v"), "\\u{feff}v");
        assert_eq!(shorten("\u{1b}[2J"), "\\u{1b}[2J");
        let e = SceneError::at("x.nff", 1, 1, "expected one of v, b, found `root:$6$`");
        assert_eq!(
            without_excerpt(e).message,
            "expected one of v, b, found something else (not quoted: the file is outside the plan's folder)"
        );
    }
}
