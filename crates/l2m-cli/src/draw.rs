//! Raster drawing of top-down maps for PNG output.

use glam::Vec2;
use l2m_core::GridSpec;
use l2m_core::classes::SEMANTIC_PALETTE;
use l2m_core::{Grid, Pose2};

/// An RGB canvas at `scale` pixels per map cell.
pub struct Canvas {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// RGB bytes.
    pub rgb: Vec<u8>,
    spec: GridSpec,
    scale: usize,
}

impl Canvas {
    /// A canvas showing a semantic grid with the display palette.
    pub fn semantic(spec: GridSpec, labels: &Grid<u8>, scale: usize) -> Self {
        let (width, height) = (labels.cols * scale, labels.rows * scale);
        let mut rgb = vec![0u8; width * height * 3];
        for r in 0..labels.rows {
            for c in 0..labels.cols {
                let col = SEMANTIC_PALETTE
                    .get(labels[(r, c)] as usize)
                    .copied()
                    .unwrap_or([255, 255, 255]);
                for dy in 0..scale {
                    for dx in 0..scale {
                        let i = ((r * scale + dy) * width + c * scale + dx) * 3;
                        rgb[i..i + 3].copy_from_slice(&col);
                    }
                }
            }
        }
        Self {
            width,
            height,
            rgb,
            spec,
            scale,
        }
    }

    fn to_px(&self, p: Vec2) -> (f32, f32) {
        let s = self.scale as f32 / self.spec.cell;
        ((p.x - self.spec.x_min) * s, (self.spec.y_max - p.y) * s)
    }

    fn put(&mut self, x: i64, y: i64, col: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = (y as usize * self.width + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&col);
        }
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
