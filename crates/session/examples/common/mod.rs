//! What the session's examples read from their environment alike.

/// The image size: `SIZE` (`WxH`) if set, else `scene`'s own.
pub fn image_size(scene: (u32, u32)) -> Result<(u32, u32), String> {
    match std::env::var("SIZE") {
        Ok(size) => size
            .split_once('x')
            .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
            .filter(|&(w, h)| w > 0 && h > 0)
            .ok_or(format!("SIZE: expected WxH, found {size:?}")),
        Err(_) => Ok(scene),
    }
}
