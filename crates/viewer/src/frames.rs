//! The latest frame the tabs are sent, and what changed in it frame by frame, in
//! blocks: a slice of `auto` splits cells all over the image, but most blocks
//! keep their pixels, so a tab is sent only the blocks whose pixels changed.
use crescendo_session::PixelRect;
use std::collections::VecDeque;

/// The side of a block, in pixels: small enough that a slice's scattered splits
/// send a fraction of the image, large enough that a frame is a few hundred tiles
/// at most.
pub const BLOCK: u32 = 16;
/// Frames whose changes are kept for tabs that fall behind; one further behind
/// gets the whole image.
const HISTORY: usize = 256;

/// What one frame changed.
#[derive(Clone, Debug, PartialEq)]
enum Change {
    /// A new image: a new session's first, or another overlay.
    Whole,
    /// The blocks (row-major indices) whose pixels differ from the frame before.
    Blocks(Vec<u32>),
}

/// The latest image, and what changed in it frame by frame.
pub(crate) struct Published {
    pub seq: u64,
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
    /// `(seq, change)` of recent frames that changed anything, oldest first.
    history: VecDeque<(u64, Change)>,
    /// The newest frame whose change is no longer in the history.
    forgotten: u64,
    /// The session's state as the page shows it (JSON).
    pub state: String,
    /// `stats.json` of the session's finished steps.
    pub stats: String,
}

impl Published {
    pub fn new(width: u32, height: u32) -> Published {
        Published {
            seq: 0,
            width,
            height,
            rgb: vec![0; width as usize * height as usize * 3],
            history: VecDeque::new(),
            forgotten: 0,
            state: "{}".into(),
            stats: "{}".into(),
        }
    }

    fn blocks_x(&self) -> u32 {
        self.width.div_ceil(BLOCK)
    }

    /// Frame `seq`: `rgb`, whose pixels outside `changed` are those of the frame
    /// before, or a new image when `fresh`.
    pub fn set(&mut self, seq: u64, rgb: &[u8], changed: PixelRect, fresh: bool) {
        let change = match fresh {
            true => Some(Change::Whole),
            false => {
                let blocks = self.changed_blocks(rgb, changed);
                (!blocks.is_empty()).then_some(Change::Blocks(blocks))
            }
        };
        self.rgb.copy_from_slice(rgb);
        self.seq = seq;
        if let Some(change) = change {
            self.history.push_back((seq, change));
            if self.history.len() > HISTORY {
                self.forgotten = self.history.pop_front().expect("a full history").0;
            }
        }
    }

    /// The blocks meeting `changed` whose pixels in `rgb` differ from the frame's.
    fn changed_blocks(&self, rgb: &[u8], changed: PixelRect) -> Vec<u32> {
        let (w, h) = (self.width, self.height);
        let (x1, y1) = (changed.x1.min(w), changed.y1.min(h));
        if changed.x0 >= x1 || changed.y0 >= y1 {
            return Vec::new();
        }
        let mut blocks = Vec::new();
        for by in changed.y0 / BLOCK..y1.div_ceil(BLOCK) {
            for bx in changed.x0 / BLOCK..x1.div_ceil(BLOCK) {
                let (x0, x1) = (bx * BLOCK, ((bx + 1) * BLOCK).min(w));
                let rows = by * BLOCK..((by + 1) * BLOCK).min(h);
                let differs = rows.into_iter().any(|y| {
                    let row = (y as usize * w as usize + x0 as usize) * 3..(y as usize * w as usize + x1 as usize) * 3;
                    self.rgb[row.clone()] != rgb[row]
                });
                if differs {
                    blocks.push(by * self.blocks_x() + bx);
                }
            }
        }
        blocks
    }

    /// What changed after frame `since`, as rectangles to send: one per run of
    /// changed blocks along a row of blocks, or the whole image when `since` is
    /// older than the history or a newer frame is a new image; none when nothing
    /// changed.
    pub fn changed_since(&self, since: u64) -> Vec<PixelRect> {
        let whole = vec![PixelRect::whole(self.width, self.height)];
        if self.seq == 0 || since >= self.seq {
            return Vec::new();
        }
        if since == 0 || since < self.forgotten {
            return whole;
        }
        let (blocks_x, blocks_y) = (self.blocks_x(), self.height.div_ceil(BLOCK));
        let mut dirty = vec![false; blocks_x as usize * blocks_y as usize];
        for (_, change) in self.history.iter().filter(|(s, _)| *s > since) {
            match change {
                Change::Whole => return whole,
                Change::Blocks(blocks) => blocks.iter().for_each(|&b| dirty[b as usize] = true),
            }
        }
        let mut rects = Vec::new();
        for (by, row) in dirty.chunks(blocks_x as usize).enumerate() {
            let by = by as u32;
            let mut bx = 0;
            while bx < blocks_x {
                if !row[bx as usize] {
                    bx += 1;
                    continue;
                }
                let start = bx;
                while bx < blocks_x && row[bx as usize] {
                    bx += 1;
                }
                rects.push(PixelRect {
                    x0: start * BLOCK,
                    y0: by * BLOCK,
                    x1: (bx * BLOCK).min(self.width),
                    y1: ((by + 1) * BLOCK).min(self.height),
                });
            }
        }
        rects
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(x0: u32, y0: u32, x1: u32, y1: u32) -> PixelRect {
        PixelRect { x0, y0, x1, y1 }
    }

    /// A 40 x 20 image (3 x 2 blocks, the last column and row cut short).
    fn frame(painted: &[(u32, u32)]) -> Vec<u8> {
        let mut rgb = vec![0u8; 40 * 20 * 3];
        for &(x, y) in painted {
            rgb[(y as usize * 40 + x as usize) * 3] = 255;
        }
        rgb
    }

    #[test]
    fn a_tab_gets_the_blocks_that_changed_since_its_last_frame() {
        let mut p = Published::new(40, 20);
        assert!(p.changed_since(0).is_empty(), "nothing to send before the first frame");
        p.set(1, &frame(&[]), rect(0, 0, 40, 20), true);
        assert_eq!(p.changed_since(0), vec![rect(0, 0, 40, 20)], "a new tab gets the whole image");
        // Frame 2 changes a pixel in block (0, 0) and one in block (2, 1); its
        // rectangle says more may have changed, but only those blocks did.
        p.set(2, &frame(&[(3, 3), (39, 19)]), rect(0, 0, 40, 20), false);
        assert_eq!(p.changed_since(1), vec![rect(0, 0, 16, 16), rect(32, 16, 40, 20)]);
        // Frame 3 changes block (1, 0); a pixel outside its rectangle is not looked at.
        p.set(3, &frame(&[(3, 3), (39, 19), (20, 5)]), rect(16, 0, 32, 16), false);
        assert_eq!(p.changed_since(2), vec![rect(16, 0, 32, 16)]);
        assert_eq!(
            p.changed_since(1),
            vec![rect(0, 0, 32, 16), rect(32, 16, 40, 20)],
            "missed frames merge, runs join"
        );
        assert!(p.changed_since(3).is_empty());
        // A frame that changes nothing is not a change.
        p.set(4, &frame(&[(3, 3), (39, 19), (20, 5)]), rect(0, 0, 40, 20), false);
        assert!(p.changed_since(3).is_empty());
        p.set(5, &frame(&[]), rect(0, 0, 1, 1), true);
        assert_eq!(p.changed_since(4), vec![rect(0, 0, 40, 20)], "a new image is sent whole");
    }

    #[test]
    fn a_tab_older_than_the_history_gets_the_whole_image() {
        let mut p = Published::new(40, 20);
        p.set(1, &frame(&[]), rect(0, 0, 40, 20), true);
        for seq in 2..HISTORY as u64 + 3 {
            p.set(seq, &frame(&[(seq as u32 % 40, 0)]), rect(0, 0, 40, 20), false);
        }
        assert!(!p.changed_since(p.seq - 1).is_empty());
        // Frames 1 and 2 fell out of the history: a tab that has not seen frame 2
        // gets everything, one that has gets the blocks of the top row.
        assert_eq!(p.changed_since(1), vec![rect(0, 0, 40, 20)]);
        assert_eq!(p.changed_since(2), vec![rect(0, 0, 40, 16)]);
    }
}
