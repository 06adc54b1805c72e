//! Float EXR files that carry `name=value` tags beside their pixels: what a tile
//! of a frame rendered apart says about itself (which plan, which step). The
//! tags are lines of one text attribute, `crescendo`: an EXR header keeps its
//! attributes in a hash map, and one attribute keeps the file's bytes the same
//! from run to run.
use crate::image::Image;
use crate::write::{NOTE, buffered, rgb_into, write_atomically};
use crescendo_scene::Color;
use std::io;
use std::path::Path;

/// Writes `image` as a 32-bit float EXR with `tags` (names without `=` or line
/// breaks, values without line breaks), atomically (and flushed) to `path`.
pub fn write_tagged_exr(image: &Image, tags: &[(&str, String)], path: &Path) -> io::Result<()> {
    let (w, h) = (image.width as usize, image.height as usize);
    let note: String = tags.iter().map(|(k, v)| format!("{k}={v}\n")).collect();
    write_atomically(path, |tmp| {
        let out = buffered(std::fs::File::create(tmp)?);
        rgb_into(out, w, h, exr::prelude::Encoding::UNCOMPRESSED, Some(&note), |x, y| {
            let c = image.pixels[y * w + x];
            (c.x, c.y, c.z)
        })
        .map_err(io::Error::other)
    })
}

/// Reads an EXR's RGB channels as 32-bit floats, with its tags (none if it has
/// no `crescendo` attribute). A file that is not a whole EXR is an error.
pub fn read_tagged_exr(path: &Path) -> io::Result<(Image, Vec<(String, String)>)> {
    use exr::prelude::{AttributeValue, ReadChannels, ReadLayers, read};
    let file = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgb_channels(
            |size, _| Pixels { width: size.width(), pixels: vec![Color::ZERO; size.area()] },
            |image: &mut Pixels, pos, (r, g, b): (f32, f32, f32)| {
                image.pixels[pos.y() * image.width + pos.x()] = Color::new(r, g, b)
            },
        )
        .first_valid_layer()
        .all_attributes()
        .non_parallel()
        .from_file(path)
        .map_err(|e| match e {
            exr::error::Error::Io(e) => e,
            other => io::Error::new(io::ErrorKind::InvalidData, other.to_string()),
        })?;
    let layer = file.layer_data;
    let size = layer.size;
    let tags = match layer.attributes.other.get(&exr::prelude::Text::from(NOTE)) {
        Some(AttributeValue::Text(note)) => note
            .to_string()
            .lines()
            .filter_map(|line| line.split_once('='))
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect(),
        _ => Vec::new(),
    };
    let pixels = layer.channel_data.pixels.pixels;
    Ok((Image { width: size.width() as u32, height: size.height() as u32, pixels }, tags))
}

/// The pixels as they are read, before they become an [`Image`].
struct Pixels {
    width: usize,
    pixels: Vec<Color>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixels_and_tags_come_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.exr");
        let mut image = Image::new(5, 3);
        for (k, p) in image.pixels.iter_mut().enumerate() {
            *p = Color::new(k as f32 * 0.1, 1.0 / (k as f32 + 1.0), 7.5);
        }
        let tags = [("crescendo.step", "2".to_string()), ("crescendo.plan", "ab12".to_string())];
        write_tagged_exr(&image, &tags, &path).unwrap();
        let first = std::fs::read(&path).unwrap();
        write_tagged_exr(&image, &tags, &path).unwrap();
        assert!(std::fs::read(&path).unwrap() == first, "the same bytes each time");
        let (back, read) = read_tagged_exr(&path).unwrap();
        assert_eq!((back.width, back.height), (5, 3));
        assert_eq!(back.pixels, image.pixels);
        let find = |n: &str| read.iter().find(|(k, _)| k == n).map(|(_, v)| v.as_str());
        assert_eq!(find("crescendo.step"), Some("2"));
        assert_eq!(find("crescendo.plan"), Some("ab12"));
    }

    #[test]
    fn a_cut_file_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.exr");
        write_tagged_exr(&Image::new(64, 64), &[], &path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        assert!(read_tagged_exr(&path).is_err());
    }
}
