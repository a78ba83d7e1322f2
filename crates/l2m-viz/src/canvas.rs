//! The one raster canvas of l2m's PNG output: an RGB pixel buffer with
//! points, rectangles, discs, lines, pasted tiles and 8 x 8 text, and the
//! PNG writer every image goes through (atomically). The episode strips,
//! the result charts and the command-line renders draw on it.

use std::path::Path;

use crate::error::{Result, VizError};

/// An RGB image, row-major, 3 bytes per pixel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pixels {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// RGB bytes.
    pub rgb: Vec<u8>,
}

impl Pixels {
    /// A `width` x `height` image filled with `fill`.
    pub fn new(width: usize, height: usize, fill: [u8; 3]) -> Self {
        Self {
            width,
            height,
            rgb: fill.repeat(width * height),
        }
    }

    /// Sets one pixel; points outside the image are ignored.
    pub fn put(&mut self, x: i64, y: i64, col: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = (y as usize * self.width + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&col);
        }
    }

    /// Fills the pixels `x0..x1`, `y0..y1` (clipped to the image).
    pub fn rect(&mut self, x0: usize, y0: usize, x1: usize, y1: usize, col: [u8; 3]) {
        for y in y0..y1.min(self.height) {
            for x in x0..x1.min(self.width) {
                self.put(x as i64, y as i64, col);
            }
        }
    }

    /// A filled disc of radius `r` pixels centred at `(cx, cy)`.
    pub fn disc(&mut self, cx: f32, cy: f32, r: f32, col: [u8; 3]) {
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                if ((dx * dx + dy * dy) as f32) <= r * r {
                    self.put(cx as i64 + dx, cy as i64 + dy, col);
                }
            }
        }
    }

    /// A line from `a` to `b` (pixels), one pixel wide, or made of discs of
    /// radius `thick` when given.
    pub fn line(&mut self, a: [f32; 2], b: [f32; 2], col: [u8; 3], thick: Option<f32>) {
        let n = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil() as usize).max(1);
        for k in 0..=n {
            let t = k as f32 / n as f32;
            let (x, y) = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
            match thick {
                Some(r) => self.disc(x, y, r, col),
                None => self.put(x as i64, y as i64, col),
            }
        }
    }

    /// Pastes `tile` with its top-left corner at `(x0, y0)` (clipped).
    pub fn paste(&mut self, x0: usize, y0: usize, tile: &Pixels) {
        for y in 0..tile.height {
            for x in 0..tile.width {
                let i = (y * tile.width + x) * 3;
                self.put(
                    (x0 + x) as i64,
                    (y0 + y) as i64,
                    [tile.rgb[i], tile.rgb[i + 1], tile.rgb[i + 2]],
                );
            }
        }
    }

    /// ASCII text in `font8x8`'s 8 x 8 glyphs, top-left corner at `(x, y)`.
    pub fn text(&mut self, x: usize, y: usize, s: &str, col: [u8; 3]) {
        for (i, ch) in s.chars().enumerate() {
            let glyph = font8x8::legacy::BASIC_LEGACY[(ch as usize).min(127)];
            for (dy, row) in glyph.iter().enumerate() {
                for dx in 0..8 {
                    if row & (1 << dx) != 0 {
                        self.put((x + i * 8 + dx) as i64, (y + dy) as i64, col);
                    }
                }
            }
        }
    }

    /// Writes the image as an 8-bit RGB PNG, atomically.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        write_png(
            path,
            (self.width, self.height),
            png::ColorType::Rgb,
            png::BitDepth::Eight,
            &self.rgb,
        )
    }
}

/// Pixel width of `s` drawn by [`Pixels::text`].
pub fn text_width(s: &str) -> usize {
    s.chars().count() * 8
}

/// Encodes `data` (`width x height` pixels of `colour` at `depth`, rows
/// top to bottom, 16-bit samples big-endian) as a PNG and writes it to
/// `path` atomically.
pub fn write_png(
    path: &Path,
    (width, height): (usize, usize),
    colour: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<()> {
    let err = |detail: String| VizError::Png {
        path: path.to_path_buf(),
        detail,
    };
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, width as u32, height as u32);
        enc.set_color(colour);
        enc.set_depth(depth);
        let mut w = enc.write_header().map_err(|e| err(e.to_string()))?;
        w.write_image_data(data).map_err(|e| err(e.to_string()))?;
        w.finish().map_err(|e| err(e.to_string()))?;
    }
    l2m_core::fsio::write_atomic(path, &bytes).map_err(|e| err(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drawing_clips_and_writes_a_readable_png() {
        let mut p = Pixels::new(10, 6, [1, 2, 3]);
        p.rect(8, 4, 20, 20, [9, 9, 9]);
        p.disc(0.0, 0.0, 1.0, [200, 0, 0]);
        p.line([0.0, 5.0], [9.0, 5.0], [0, 200, 0], None);
        p.put(-1, 3, [7, 7, 7]);
        assert_eq!(&p.rgb[0..3], &[200, 0, 0]);
        assert_eq!(&p.rgb[(5 * 10 + 9) * 3..][..3], &[0, 200, 0]);
        assert_eq!(&p.rgb[(4 * 10 + 9) * 3..][..3], &[9, 9, 9]);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.png");
        p.write_png(&path).unwrap();
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (10, 6));
        assert_eq!(&buf[..info.buffer_size()], &p.rgb[..]);
    }
}
