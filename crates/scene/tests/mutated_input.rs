//! Bad input never panics: every scene the repository ships (NFF, native TOML, OBJ),
//! damaged at random in many ways, is either read or refused with an error that
//! names the file; a panic fails the test with the seed and the damage that caused it.
use crescendo_scene::obj::MeshOptions;
use crescendo_scene::{SceneError, native, nff, obj, read_text};
use crescendo_testkit::Rng;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

/// Damaged copies of each file.
const MUTANTS: usize = 300;
/// Files are cut to this many bytes first (at a line end), so the large SPD
/// databases cost what a small one does: the parsers meet every kind of line early.
const WINDOW: usize = 24 * 1024;

/// Tokens that parsers must refuse or take in their stride.
const TOKENS: [&str; 16] =
    ["-", "1e40", "-1e40", "nan", "inf", "99999999999999999999", "0", "-0", "\n", " ", "[", "]", "=", "\"", "#", "1/0"];

/// One random damage to `text`, and what it was.
fn mutate(text: &str, rng: &mut Rng) -> (String, String) {
    let mut bytes = text.as_bytes().to_vec();
    let at = rng.below(bytes.len() + 1);
    let what = match rng.below(6) {
        0 => {
            let token = TOKENS[rng.below(TOKENS.len())];
            bytes.splice(at..at, token.bytes());
            format!("inserted {token:?} at byte {at}")
        }
        1 => {
            let end = (at + 1 + rng.below(40)).min(bytes.len());
            bytes.drain(at.min(end)..end);
            format!("deleted bytes {at}..{end}")
        }
        2 => {
            let token = TOKENS[rng.below(TOKENS.len())];
            let end = (at + 1).min(bytes.len());
            bytes.splice(at.min(end)..end, token.bytes());
            format!("replaced byte {at} with {token:?}")
        }
        3 => {
            bytes.truncate(at);
            format!("cut at byte {at}")
        }
        4 => {
            // A number made huge or negative where a count or size may stand.
            let digits: Vec<usize> = (0..bytes.len()).filter(|&k| bytes[k].is_ascii_digit()).collect();
            if digits.is_empty() {
                return (text.to_string(), "nothing".into());
            }
            let k = digits[rng.below(digits.len())];
            let token = ["4294967296", "-7", "1000000000", "18446744073709551616"][rng.below(4)];
            bytes.splice(k..k + 1, token.bytes());
            format!("digit at byte {k} became {token}")
        }
        _ => {
            let lines: Vec<&str> = text.lines().collect();
            let k = rng.below(lines.len());
            let mut out = lines.clone();
            out.insert(k, lines.get(k).copied().unwrap_or(""));
            out.remove(rng.below(out.len()));
            return (out.join("\n"), format!("line {} doubled, one line dropped", k + 1));
        }
    };
    (String::from_utf8_lossy(&bytes).into_owned(), what)
}

/// The shipped files of `scenes/` whose names end in one of `suffixes`.
fn corpus(suffixes: &[&str]) -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes");
    let mut found = Vec::new();
    let mut dirs = vec![root];
    while let Some(dir) = dirs.pop() {
        for entry in std::fs::read_dir(&dir).unwrap().map(Result::unwrap) {
            let path = entry.path();
            if path.is_dir() {
                dirs.push(path);
            } else if suffixes.iter().any(|s| path.to_string_lossy().ends_with(s)) {
                found.push(path);
            }
        }
    }
    found.sort();
    found
}

/// The first `WINDOW` bytes of the file, cut at a line end.
fn window(path: &Path) -> String {
    let text = read_text(path).unwrap_or_else(|e| panic!("{e}"));
    if text.len() <= WINDOW {
        return text;
    }
    let cut = text[..WINDOW].rfind('\n').unwrap_or(0);
    text[..cut].to_string()
}

/// Reads `MUTANTS` damaged copies of every file with `read`: each must come back as
/// a scene or as an error naming the file.
fn survive(suffixes: &[&str], read: impl Fn(&str, &Path) -> Result<(), SceneError>) {
    let files = corpus(suffixes);
    assert!(!files.is_empty(), "no {suffixes:?} files under scenes/");
    let mut refused = 0;
    for (f, path) in files.iter().enumerate() {
        let text = window(path);
        for k in 0..MUTANTS {
            let seed = (f * MUTANTS + k) as u64;
            let (damaged, what) = mutate(&text, &mut Rng::new(seed));
            match catch_unwind(AssertUnwindSafe(|| read(&damaged, path))) {
                Ok(Ok(())) => {}
                Ok(Err(e)) => {
                    refused += 1;
                    let message = e.to_string();
                    assert!(
                        message.contains(&*path.to_string_lossy()) && !message.trim().is_empty(),
                        "{}, seed {seed} ({what}): the error does not name the file: {message}",
                        path.display()
                    );
                }
                Err(_) => panic!("{}, seed {seed} ({what}): the reader panicked", path.display()),
            }
        }
    }
    assert!(refused > 0, "no damaged copy of {suffixes:?} was refused: the damage does nothing");
}

#[test]
fn damaged_nff_files_are_read_or_refused() {
    survive(&[".nff", ".nff.gz"], |text, path| nff::parse(text, path).map(drop));
}

#[test]
fn damaged_native_files_are_read_or_refused() {
    survive(&[".toml"], |text, path| native::parse(text, path).map(drop));
}

#[test]
fn damaged_obj_files_are_read_or_refused() {
    survive(&[".obj", ".obj.gz"], |text, path| obj::parse(text, path, &MeshOptions::default()).map(drop));
}
