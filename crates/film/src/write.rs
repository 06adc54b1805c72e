use crate::image::{Image, Rgb8Image};
use crescendo_scene::Encoding;
use image::ImageEncoder;
use image::codecs::png::{CompressionType, FilterType};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
/// How many bits an EXR keeps of each channel.
pub enum ExrPrecision {
    #[default]
    /// 16-bit half floats: half the file, enough to look at.
    Half,
    /// 32-bit floats: the render's values exactly.
    Float,
}

/// What to write, chosen from the output file's extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputFormat {
    /// An 8-bit PNG in this encoding.
    Png(Encoding),
    /// An OpenEXR file of linear values.
    Exr(ExrPrecision),
}

impl OutputFormat {
    /// `.png` or `.exr` (any case); `None` for anything else.
    pub fn from_path(path: &Path, encoding: Encoding, precision: ExrPrecision) -> Option<Self> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "png" => Some(OutputFormat::Png(encoding)),
            "exr" => Some(OutputFormat::Exr(precision)),
            _ => None,
        }
    }
}

/// Has `fill` write the file at a temporary path in `path`'s directory, then
/// renames it to `path` once it is complete and flushed, and flushes the
/// directory: after a crash the file is the old one or the new one, whole.
pub fn write_atomically(path: &Path, fill: impl FnOnce(&Path) -> io::Result<()>) -> io::Result<()> {
    replace(path, fill, true, std::process::id())
}

/// [`write_atomically`] by a helper process on behalf of process `owner`: the
/// temporary file is named for `owner`, so that [`remove_stale_temporaries`]
/// counts it stale once `owner` has gone, whether or not the helper is still
/// alive.
pub fn write_atomically_for(owner: u32, path: &Path, fill: impl FnOnce(&Path) -> io::Result<()>) -> io::Result<()> {
    replace(path, fill, true, owner)
}

/// [`write_atomically`] without the flush: the file appears whole or not at
/// all, but only a later [`std::fs::File::sync_all`] makes it survive a crash of
/// the system. Its writeback to disk is started at once, without waiting for it,
/// so that the later flush finds little left to write.
pub(crate) fn write_atomically_unflushed(path: &Path, fill: impl FnOnce(&Path) -> io::Result<()>) -> io::Result<()> {
    replace(path, fill, false, std::process::id())
}

/// Removes the temporary files that writes of `path` by processes no longer
/// running left beside it (a `kill -9` in the middle of a write); returns how
/// many. Those of running processes are theirs. Linux only: elsewhere none.
pub fn remove_stale_temporaries(path: &Path) -> usize {
    let (Some(dir), Some(name)) = (path.parent(), path.file_name()) else { return 0 };
    let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
    let prefix = format!(".{}.", name.to_string_lossy());
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    let proc = Path::new("/proc");
    if !proc.join("self").exists() {
        return 0;
    }
    let stale = |file: &str| {
        let pid = file.strip_prefix(&prefix)?.strip_suffix(".tmp")?;
        (pid.bytes().all(|b| b.is_ascii_digit()) && !proc.join(pid).exists()).then_some(())
    };
    entries
        .filter_map(Result::ok)
        .filter(|e| stale(&e.file_name().to_string_lossy()).is_some() && std::fs::remove_file(e.path()).is_ok())
        .count()
}

fn replace(path: &Path, fill: impl FnOnce(&Path) -> io::Result<()>, flush: bool, owner: u32) -> io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path.file_name().ok_or_else(|| io::Error::other("output path has no file name"))?;
    let tmp = dir.join(format!(".{}.{owner}.tmp", name.to_string_lossy()));
    let result = fill(&tmp)
        .and_then(|()| if flush { flush_to_disk(&tmp) } else { start_writeback(&tmp) })
        .and_then(|()| std::fs::rename(&tmp, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
        return result;
    }
    // The rename is durable once the directory is on disk too.
    if flush { sync_directory(&dir) } else { Ok(()) }
}

#[cfg(unix)]
fn sync_directory(dir: &Path) -> io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

#[cfg(not(unix))]
fn sync_directory(_: &Path) -> io::Result<()> {
    Ok(())
}

/// Waits until the file at `path` is on disk.
pub(crate) fn flush_to_disk(path: &Path) -> io::Result<()> {
    std::fs::File::open(path)?.sync_all()
}

/// Asks the system to start writing the file at `path` to disk, and returns
/// without waiting (Linux's `sync_file_range`; elsewhere nothing), so that the
/// flush at the end of a progressive render finds little left to write. Only a
/// hint: where the file system refuses it,
/// the later flush does all the writing, as it would have anyway.
fn start_writeback(path: &Path) -> io::Result<()> {
    #[cfg(target_os = "linux")]
    {
        use std::os::fd::AsRawFd;
        let file = std::fs::File::open(path)?;
        // SAFETY: a plain system call on a descriptor `file` owns; it reads no memory.
        unsafe { libc::sync_file_range(file.as_raw_fd(), 0, 0, libc::SYNC_FILE_RANGE_WRITE) };
    }
    #[cfg(not(target_os = "linux"))]
    let _ = path;
    Ok(())
}

/// A file written through a large buffer: encoders write in pieces of a few
/// kilobytes, and where a system call costs tens of microseconds (virtual
/// machines) an 8 KiB buffer made writing a 47 MB tile take 0.2 s, a 4 MiB one
/// a few hundredths.
pub(crate) fn buffered(file: std::fs::File) -> io::BufWriter<std::fs::File> {
    io::BufWriter::with_capacity(4 << 20, file)
}

/// Encodes `image` as `format` and writes it atomically to `path`.
pub fn write_image(image: &Image, path: &Path, format: OutputFormat) -> io::Result<()> {
    match format {
        OutputFormat::Png(encoding) => {
            let mut rgb = Vec::new();
            image.to_rgb8_into(encoding, &mut rgb);
            write_atomically(path, |tmp| encode_png(&rgb, image.width, image.height, tmp))
        }
        OutputFormat::Exr(precision) => write_atomically(path, |tmp| write_exr(image, tmp, precision)),
    }
}

/// Writes an image already in 8 bits as a PNG, atomically to `path` but not
/// flushed ([`write_atomically_unflushed`]).
pub(crate) fn write_png_unflushed(image: &Rgb8Image, path: &Path) -> io::Result<()> {
    write_atomically_unflushed(path, |tmp| encode_png(&image.bytes, image.width, image.height, tmp))
}

fn encode_png(rgb: &[u8], width: u32, height: u32, path: &Path) -> io::Result<()> {
    let mut file = buffered(std::fs::File::create(path)?);
    png_into(rgb, width, height, &mut file)?;
    file.flush()
}

/// An 8-bit image as the bytes of a PNG file, for sending rather than writing.
pub fn png_bytes(image: &Rgb8Image) -> io::Result<Vec<u8>> {
    let mut out = Vec::new();
    png_into(&image.bytes, image.width, image.height, &mut out)?;
    Ok(out)
}

fn png_into(rgb: &[u8], width: u32, height: u32, out: impl io::Write) -> io::Result<()> {
    image::codecs::png::PngEncoder::new_with_quality(out, CompressionType::Fast, FilterType::Sub)
        .write_image(rgb, width, height, image::ExtendedColorType::Rgb8)
        .map_err(io::Error::other)
}

fn write_exr(image: &Image, path: &Path, precision: ExrPrecision) -> io::Result<()> {
    exr_into(image, precision, buffered(std::fs::File::create(path)?))
}

/// The image as a float EXR file's bytes (what the viewer hands a browser to save).
pub fn exr_bytes(image: &Image) -> io::Result<Vec<u8>> {
    let mut bytes = io::Cursor::new(Vec::new());
    exr_into(image, ExrPrecision::Float, &mut bytes)?;
    Ok(bytes.into_inner())
}

fn exr_into(image: &Image, precision: ExrPrecision, out: impl io::Write + io::Seek) -> io::Result<()> {
    let (w, h) = (image.width as usize, image.height as usize);
    let px = |x: usize, y: usize| image.pixels[y * w + x];
    let result = match precision {
        ExrPrecision::Float => rgb_into(out, w, h, exr::prelude::Encoding::FAST_LOSSLESS, None, |x, y| {
            let c = px(x, y);
            (c.x, c.y, c.z)
        }),
        ExrPrecision::Half => rgb_into(out, w, h, exr::prelude::Encoding::FAST_LOSSLESS, None, |x, y| {
            let c = px(x, y);
            (exr::prelude::f16::from_f32(c.x), exr::prelude::f16::from_f32(c.y), exr::prelude::f16::from_f32(c.z))
        }),
    };
    result.map_err(io::Error::other)
}

/// An RGB EXR, its blocks compressed on one thread: in parallel they land in the
/// file in the order they finish, and the same image would not give the same bytes.
/// `note`, if any, is the header's text attribute `crescendo`.
pub(crate) fn rgb_into<T: exr::prelude::IntoSample>(
    out: impl io::Write + io::Seek,
    w: usize,
    h: usize,
    encoding: exr::prelude::Encoding,
    note: Option<&str>,
    colors: impl Sync + Fn(usize, usize) -> (T, T, T),
) -> exr::error::UnitResult {
    use exr::prelude::*;
    let channels = SpecificChannels::rgb(|Vec2(x, y)| colors(x, y));
    let mut image = Image::from_encoded_channels((w, h), encoding, channels);
    if let Some(note) = note {
        let text = Text::new_or_none(note)
            .ok_or_else(|| exr::error::Error::Invalid("an attribute that is not plain text".into()))?;
        image.layer_data.attributes.other.insert(Text::from(NOTE), AttributeValue::Text(text));
    }
    image.write().non_parallel().to_buffered(out)
}

/// The name of the one attribute crescendo adds to an EXR header.
pub(crate) const NOTE: &str = "crescendo";

#[cfg(test)]
mod tests {
    use super::*;
    use crescendo_scene::Color;

    fn gradient() -> Image {
        let mut img = Image::new(4, 3);
        for (k, p) in img.pixels.iter_mut().enumerate() {
            *p = Color::new(k as f32 / 12.0, 0.25, 1.5);
        }
        img
    }

    #[test]
    fn temporaries_of_processes_gone_are_removed_and_those_of_running_ones_kept() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.ckpt");
        let name = |pid: &str| dir.path().join(format!(".c.ckpt.{pid}.tmp"));
        // No process has an id this large (Linux's pid_max is at most 2^22).
        for file in [name("999999999"), name(&std::process::id().to_string()), name("x1"), dir.path().join("c.ckpt")] {
            std::fs::write(file, b"").unwrap();
        }
        let removed = remove_stale_temporaries(&path);
        let mut left: Vec<String> =
            std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into()).collect();
        left.sort();
        if Path::new("/proc/self").exists() {
            assert_eq!(removed, 1);
            let mut kept =
                [".c.ckpt.x1.tmp".to_string(), format!(".c.ckpt.{}.tmp", std::process::id()), "c.ckpt".into()];
            kept.sort();
            assert_eq!(left, kept);
        } else {
            assert_eq!(removed, 0);
        }
    }

    #[test]
    fn the_same_image_gives_the_same_exr_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let mut img = Image::new(64, 512);
        for (k, p) in img.pixels.iter_mut().enumerate() {
            *p = Color::new((k % 97) as f32 / 7.0, (k % 13) as f32, 0.5);
        }
        let bytes = |name: &str, precision| {
            let path = dir.path().join(name);
            write_image(&img, &path, OutputFormat::Exr(precision)).unwrap();
            std::fs::read(path).unwrap()
        };
        for precision in [ExrPrecision::Float, ExrPrecision::Half] {
            let first = bytes("a.exr", precision);
            assert!((0..4).all(|_| bytes("b.exr", precision) == first), "{precision:?}");
        }
    }

    #[test]
    fn png_round_trips_and_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.png");
        write_image(&gradient(), &path, OutputFormat::Png(Encoding::Linear)).unwrap();
        let back = image::open(&path).unwrap().to_rgb8();
        assert_eq!((back.width(), back.height()), (4, 3));
        assert_eq!(back.get_pixel(3, 2).0, [234, 64, 255]);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn exr_keeps_values_above_one() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.exr");
        write_image(&gradient(), &path, OutputFormat::Exr(ExrPrecision::Float)).unwrap();
        let img = exr::prelude::read_first_rgba_layer_from_file(
            &path,
            |res, _| vec![[0f32; 3]; res.width() * res.height()],
            |buf, pos, (r, g, b, _a): (f32, f32, f32, f32)| buf[pos.y() * 4 + pos.x()] = [r, g, b],
        )
        .unwrap();
        assert_eq!(img.layer_data.channel_data.pixels[11], [11.0 / 12.0, 0.25, 1.5]);
    }

    #[test]
    fn failed_write_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.png");
        let err = write_atomically(&path, |tmp| {
            std::fs::write(tmp, b"partial")?;
            Err(io::Error::other("disk full"))
        });
        assert!(err.is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
