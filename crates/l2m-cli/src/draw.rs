//! Top-down maps in world coordinates ([`Canvas`]) on `l2m-viz`'s pixel
//! canvas ([`Pixels`], which the result charts draw on too).

use glam::Vec2;
use l2m_core::GridSpec;
use l2m_core::classes::SEMANTIC_PALETTE;
use l2m_core::{Grid, Pose2};
pub use l2m_viz::canvas::{Pixels, text_width};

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

    /// A filled disc of `radius` metres at world point `p`.
    pub fn disc(&mut self, p: Vec2, radius: f32, col: [u8; 3]) {
        let (cx, cy) = self.to_px(p);
        let r = (radius * self.scale as f32 / self.spec.cell).max(1.0);
        self.px.disc(cx, cy, r, col);
    }

    /// A line between two world points.
    pub fn line(&mut self, a: Vec2, b: Vec2, col: [u8; 3]) {
        let (ax, ay) = self.to_px(a);
        let (bx, by) = self.to_px(b);
        self.px.line([ax, ay], [bx, by], col, None);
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
