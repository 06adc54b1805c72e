//! Where in the text an error is, and errors in the words every scene error has.
use crate::SceneError;
use std::ops::Range;
use std::path::Path;

/// The text being read and its name, to turn byte spans into `path:line:col`.
#[derive(Clone, Copy)]
pub(super) struct Source<'a> {
    pub(super) text: &'a str,
    pub(super) path: &'a Path,
}

impl Source<'_> {
    pub(super) fn at(&self, span: Range<usize>, message: impl Into<String>) -> SceneError {
        let (line, column) = line_column(self.text, span.start);
        SceneError::at(self.path, line, column, message)
    }

    pub(super) fn toml_error(&self, e: &toml::de::Error) -> SceneError {
        self.at(e.span().unwrap_or(0..0), expected_found(e.message()))
    }
}

/// 1-based line and column (in characters, as the NFF reader counts) of a byte offset.
pub(super) fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    (before.matches('\n').count() + 1, before[line_start..].chars().count() + 1)
}

/// Rewords serde's and toml's messages into the `expected …, found …` form that every
/// scene error has ("invalid type: integer `3`, expected a string" becomes "expected
/// a string, found integer `3`"). Messages of our own types already have it.
pub(super) fn expected_found(message: &str) -> String {
    let message = message.trim();
    if message.starts_with("expected ") {
        return message.to_owned();
    }
    if let Some(key) = message.strip_prefix("missing field ") {
        return format!("expected key {key} in this table, found none");
    }
    if message == "duplicate key" {
        return "expected each key once, found it again".to_owned();
    }
    let Some((found, expected)) = message.split_once(", expected ") else {
        return format!("expected valid TOML, found {message}");
    };
    let found = ["invalid type: ", "invalid value: ", "unknown variant "]
        .iter()
        .find_map(|prefix| found.strip_prefix(prefix))
        .map(str::to_owned)
        .or_else(|| found.strip_prefix("unknown field ").map(|key| format!("unknown key {key}")))
        .or_else(|| found.strip_prefix("invalid length ").map(|n| format!("{n} elements")))
        .unwrap_or_else(|| found.to_owned());
    format!("expected {}, found {}", plain_type(expected), plain_type(&found))
}

/// serde's names for types, in TOML's words.
pub(super) fn plain_type(what: &str) -> &str {
    match what {
        "a sequence" | "sequence" => "an array",
        "a map" | "map" => "a table",
        "i64" | "u32" | "usize" => "a whole number",
        "f64" | "f32" => "a number",
        _ if what.starts_with("struct ") => "a table",
        _ => what,
    }
}
