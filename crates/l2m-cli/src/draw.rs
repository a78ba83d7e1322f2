//! Raster drawing for PNG output: an RGB pixel buffer with rectangles and
//! 8 x 8 text ([`Pixels`], used by the result charts), and top-down maps on
//! it in world coordinates ([`Canvas`]).

use glam::Vec2;
use l2m_core::GridSpec;
use l2m_core::classes::SEMANTIC_PALETTE;
use l2m_core::{Grid, Pose2};

/// An RGB image, row-major, 3 bytes per pixel.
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

    /// Fills the pixels x0..x1, y0..y1 (clipped to the image).
    pub fn rect(&mut self, x0: usize, y0: usize, x1: usize, y1: usize, col: [u8; 3]) {
        for y in y0..y1.min(self.height) {
            for x in x0..x1.min(self.width) {
                self.put(x as i64, y as i64, col);
            }
        }
    }

    /// ASCII text in `font8x8`'s 8 x 8 glyphs, top-left corner at (x, y).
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
}

/// Pixel width of `s` drawn by [`Pixels::text`].
pub fn text_width(s: &str) -> usize {
    s.chars().count() * 8
}

/// A top-down map at `scale` pixels per map cell.
pub struct Canvas {
    /// The image.
    pub px: Pixels,
    spec: GridSpec,
    scale: usize,
}

impl Canvas {
    /// A canvas showing a semantic grid with the display palette.
    pub fn semantic(spec: GridSpec, labels: &Grid<u8>, scale: usize) -> Self {
        let mut px = Pixels::new(labels.cols * scale, labels.rows * scale, [0, 0, 0]);
        for r in 0..labels.rows {
            for c in 0..labels.cols {
                let col = SEMANTIC_PALETTE
                    .get(labels[(r, c)] as usize)
                    .copied()
                    .unwrap_or([255, 255, 255]);
                px.rect(c * scale, r * scale, (c + 1) * scale, (r + 1) * scale, col);
            }
        }
        Self { px, spec, scale }
    }

    fn to_px(&self, p: Vec2) -> (f32, f32) {
        let s = self.scale as f32 / self.spec.cell;
        ((p.x - self.spec.x_min) * s, (self.spec.y_max - p.y) * s)
    }

    fn put(&mut self, x: i64, y: i64, col: [u8; 3]) {
        self.px.put(x, y, col);
    }

    /// A filled disc of `radius` metres at world point `p`.
    pub fn disc(&mut self, p: Vec2, radius: f32, col: [u8; 3]) {
        let (cx, cy) = self.to_px(p);
        let r = (radius * self.scale as f32 / self.spec.cell).max(1.0);
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                if ((dx * dx + dy * dy) as f32) <= r * r {
                    self.put(cx as i64 + dx, cy as i64 + dy, col);
                }
            }
        }
    }

    /// A line between two world points.
    pub fn line(&mut self, a: Vec2, b: Vec2, col: [u8; 3]) {
        let (ax, ay) = self.to_px(a);
        let (bx, by) = self.to_px(b);
        let n = ((bx - ax).abs().max((by - ay).abs()).ceil() as usize).max(1);
        for i in 0..=n {
            let t = i as f32 / n as f32;
            self.put(
                (ax + t * (bx - ax)) as i64,
                (ay + t * (by - ay)) as i64,
                col,
            );
        }
    }

    /// The agent: a disc with a heading line.
    pub fn agent(&mut self, pose: &Pose2, radius: f32) {
        self.disc(pose.position(), radius, [255, 255, 255]);
        self.disc(pose.position(), radius * 0.6, [220, 30, 30]);
        self.line(
            pose.position(),
            pose.position() + pose.forward() * radius * 3.0,
            [220, 30, 30],
        );
    }
}
