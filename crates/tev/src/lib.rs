//! Streaming the image to the tev viewer over its TCP protocol (what pbrt-v4's
//! `--display-server` does), through the `tev_client` crate: one image created
//! with R, G, B channels, then updates of the rectangles that change, in linear
//! floats. Any render may send to it (`--display-server`), so it has a crate of
//! its own, apart from the web viewer's.
#![warn(missing_docs)]
use crescendo_film::Image;
use std::fmt;
use std::net::TcpStream;
use std::ops::Range;
use tev_client::{PacketCreateImage, PacketUpdateImage, TevClient};

const CHANNELS: [&str; 3] = ["R", "G", "B"];

/// tev could not be reached at an address, or refused the image.
#[derive(Debug)]
pub struct ConnectError {
    /// The address, as given.
    pub address: String,
    /// What went wrong.
    pub error: std::io::Error,
}

impl fmt::Display for ConnectError {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{}: cannot connect: {}", self.address, self.error)
    }
}

impl std::error::Error for ConnectError {}

/// A connection to a running tev.
pub struct DisplayServer {
    client: TevClient,
    name: String,
    width: u32,
    height: u32,
}

impl DisplayServer {
    /// Connects to tev at `address` (`host:port`; tev listens on 127.0.0.1:14158 by
    /// default) and creates an image called `name`.
    pub fn connect(address: &str, name: &str, width: u32, height: u32) -> Result<DisplayServer, ConnectError> {
        let failed = |error| ConnectError { address: address.to_string(), error };
        let mut client = TevClient::wrap(TcpStream::connect(address).map_err(failed)?);
        // tev takes '\0' as the end of a name.
        let name = name.replace('\0', "");
        client
            .send(PacketCreateImage { image_name: &name, grab_focus: true, width, height, channel_names: &CHANNELS })
            .map_err(failed)?;
        Ok(DisplayServer { client, name, width, height })
    }

    /// Sends the pixels of `image` in columns `xs` of rows `ys` (clipped to the
    /// image; nothing when empty).
    pub fn update(&mut self, image: &Image, xs: Range<u32>, ys: Range<u32>) -> std::io::Result<()> {
        let (x1, y1) = (xs.end.min(self.width).min(image.width), ys.end.min(self.height).min(image.height));
        let (x0, y0) = (xs.start.min(x1), ys.start.min(y1));
        if x0 == x1 || y0 == y1 {
            return Ok(());
        }
        let mut data = Vec::with_capacity(((x1 - x0) * (y1 - y0) * 3) as usize);
        for y in y0..y1 {
            let row = (y * image.width) as usize;
            for c in &image.pixels[row + x0 as usize..row + x1 as usize] {
                data.extend_from_slice(&[c.x, c.y, c.z]);
            }
        }
        self.client.send(PacketUpdateImage {
            image_name: &self.name,
            grab_focus: false,
            channel_names: &CHANNELS,
            channel_offsets: &[0, 1, 2],
            channel_strides: &[3, 3, 3],
            x: x0,
            y: y0,
            width: x1 - x0,
            height: y1 - y0,
            data: &data,
        })
    }

    /// Sends the whole image.
    pub fn show(&mut self, image: &Image) -> std::io::Result<()> {
        self.update(image, 0..image.width, 0..image.height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crescendo_scene::Color;
    use std::io::Read;
    use std::net::TcpListener;

    /// Reads tev's packets: a little-endian `u32` length (itself included), a type
    /// byte, the payload.
    fn packets(bytes: &[u8]) -> Vec<(u8, &[u8])> {
        let mut out = Vec::new();
        let mut at = 0;
        while at + 5 <= bytes.len() {
            let len = u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
            out.push((bytes[at + 4], &bytes[at + 5..at + len]));
            at += len;
        }
        assert_eq!(at, bytes.len(), "whole packets");
        out
    }

    #[test]
    fn tev_gets_an_image_then_the_changed_rectangle_in_floats() {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let address = listener.local_addr().unwrap().to_string();
        let reader = std::thread::spawn(move || {
            let mut bytes = Vec::new();
            listener.accept().unwrap().0.read_to_end(&mut bytes).unwrap();
            bytes
        });
        let pixels = (0..12).map(|i| Color::new(i as f32, 0.5, -1.0)).collect();
        let image = Image { width: 4, height: 3, pixels };
        {
            let mut tev = DisplayServer::connect(&address, "scene.nff", 4, 3).unwrap();
            tev.update(&image, 1..3, 1..9).unwrap();
            tev.update(&image, 0..0, 0..0).unwrap();
        }
        let bytes = reader.join().unwrap();
        let p = packets(&bytes);
        assert_eq!(p.iter().map(|(t, _)| *t).collect::<Vec<_>>(), vec![4, 6], "create, then one update");
        // Create: grab focus, the name, width, height, three channels R, G, B.
        let create = p[0].1;
        assert_eq!(&create[..11], b"\x01scene.nff\0");
        let words: Vec<u32> = create[11..23].chunks(4).map(|w| u32::from_le_bytes(w.try_into().unwrap())).collect();
        assert_eq!(words, vec![4, 3, 3]);
        assert_eq!(&create[23..], b"R\0G\0B\0");
        // Update: the rectangle clipped to the image (x 1..3, y 1..3), its floats last.
        let update = p[1].1;
        let floats: Vec<f32> = update[update.len() - 2 * 2 * 3 * 4..]
            .chunks(4)
            .map(|w| f32::from_le_bytes(w.try_into().unwrap()))
            .collect();
        let expected: Vec<f32> = [5, 6, 9, 10].iter().flat_map(|&i| [i as f32, 0.5, -1.0]).collect();
        assert_eq!(floats, expected);
    }
}
