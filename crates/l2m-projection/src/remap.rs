//! Images of any pinhole camera resampled to the camera l2m's models were
//! trained with: a robot's 640 x 480 image at 69 degrees becomes the
//! 256 x 256, 90-degree view the segmenter and the projection expect.
//!
//! Both cameras sit at the same optical centre with the same orientation,
//! so each model pixel's ray is followed into the source image and the
//! nearest source pixel is taken (nearest, so that depth is never blended
//! across an edge and an identical camera is the identity, bit for bit).
//! Planar depth is the same in both cameras (same optical axis), so depth
//! values are copied unchanged. Model pixels outside the source image get
//! no return (depth 0) and black RGB.

use l2m_core::image::{DepthImage, Image, RgbImage};
use l2m_core::{CameraIntrinsics, Pinhole};

use crate::error::ProjectionError;

/// Marks a model pixel that no source pixel sees.
const OUTSIDE: u32 = u32::MAX;

/// A precomputed resampling from one source camera to a model camera.
#[derive(Clone, Debug, PartialEq)]
pub struct PinholeRemap {
    source: Pinhole,
    target: CameraIntrinsics,
    /// Per model pixel (row-major), the source pixel index or [`OUTSIDE`].
    index: Vec<u32>,
    covered: usize,
    identity: bool,
}

impl PinholeRemap {
    /// The resampling from `source` images to `target`'s.
    pub fn new(source: &Pinhole, target: &CameraIntrinsics) -> Result<Self, ProjectionError> {
        source
            .validate()
            .map_err(|detail| ProjectionError::Camera {
                what: "source pinhole",
                detail,
            })?;
        if target.width == 0 || target.height == 0 {
            return Err(ProjectionError::EmptyImage {
                what: "model camera",
                width: target.width,
                height: target.height,
            });
        }
        if u32::try_from(source.width.saturating_mul(source.height)).is_err() {
            return Err(ProjectionError::Camera {
                what: "source pinhole",
                detail: format!("{}x{} pixels is too large", source.width, source.height),
            });
        }
        let rays = target.ray_table();
        let mut index = Vec::with_capacity(target.width * target.height);
        let mut covered = 0;
        for &ry in &rays.y {
            for &rx in &rays.x {
                // l2m's ray (X right, Y up, Z = -1) in the optical frame
                // (x right, y down, z = 1).
                let u = source.fx * f64::from(rx) + source.cx;
                let v = source.fy * f64::from(-ry) + source.cy;
                let (ui, vi) = (u.round(), v.round());
                let inside =
                    ui >= 0.0 && vi >= 0.0 && ui < source.width as f64 && vi < source.height as f64;
                if inside {
                    covered += 1;
                    index.push(vi as u32 * source.width as u32 + ui as u32);
                } else {
                    index.push(OUTSIDE);
                }
            }
        }
        let identity = source.width == target.width
            && source.height == target.height
            && index.iter().enumerate().all(|(i, &j)| j as usize == i);
        Ok(Self {
            source: *source,
            target: *target,
            index,
            covered,
            identity,
        })
    }

    /// The source camera.
    pub fn source(&self) -> &Pinhole {
        &self.source
    }

    /// The model camera.
    pub fn target(&self) -> &CameraIntrinsics {
        &self.target
    }

    /// True if the model camera is the source camera (pixels are copied).
    pub fn is_identity(&self) -> bool {
        self.identity
    }

    /// The fraction of model pixels that some source pixel sees.
    pub fn coverage(&self) -> f64 {
        self.covered as f64 / self.index.len() as f64
    }

    fn apply<T: Copy + Default>(
        &self,
        img: &Image<T>,
        what: &'static str,
    ) -> Result<Image<T>, ProjectionError> {
        let s = &self.source;
        let c = img.channels;
        if img.width != s.width
            || img.height != s.height
            || img.data.len() != s.width * s.height * c
        {
            return Err(ProjectionError::Camera {
                what,
                detail: format!(
                    "the image is {}x{} with {} values, but its camera is {}x{}",
                    img.width,
                    img.height,
                    img.data.len(),
                    s.width,
                    s.height
                ),
            });
        }
        if self.identity {
            return Ok(img.clone());
        }
        let (w, h) = (self.target.width, self.target.height);
        let mut out = Image::new(w, h, c, T::default());
        for (dst, &j) in out.data.chunks_exact_mut(c).zip(&self.index) {
            if j != OUTSIDE {
                let j = j as usize * c;
                dst.copy_from_slice(&img.data[j..j + c]);
            }
        }
        Ok(out)
    }

    /// The RGB image as the model camera sees it (black outside the source).
    pub fn rgb(&self, img: &RgbImage) -> Result<RgbImage, ProjectionError> {
        self.apply(img, "rgb image")
    }

    /// The planar depth (metres) as the model camera sees it (0, no
    /// return, outside the source).
    pub fn depth(&self, img: &DepthImage) -> Result<DepthImage, ProjectionError> {
        self.apply(img, "depth image")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(w: usize, h: usize) -> DepthImage {
        let mut d = Image::new(w, h, 1, 0.0f32);
        for (i, x) in d.data.iter_mut().enumerate() {
            *x = i as f32;
        }
        d
    }

    #[test]
    fn the_model_camera_remaps_onto_itself_bit_for_bit() {
        for cam in [
            CameraIntrinsics::default(),
            CameraIntrinsics::default().with_size(40, 30),
        ] {
            let r = PinholeRemap::new(&Pinhole::of(&cam), &cam).unwrap();
            assert!(r.is_identity());
            assert_eq!(r.coverage(), 1.0);
            let d = ramp(cam.width, cam.height);
            assert_eq!(r.depth(&d).unwrap(), d);
        }
    }

    #[test]
    fn a_narrower_camera_leaves_the_border_empty_and_keeps_the_centre_ray() {
        let target = CameraIntrinsics::default().with_size(65, 65);
        // 640 x 480 at about 69 degrees (a common RGB-D camera).
        let src = Pinhole {
            width: 640,
            height: 480,
            fx: 460.0,
            fy: 460.0,
            cx: 319.5,
            cy: 239.5,
        };
        let r = PinholeRemap::new(&src, &target).unwrap();
        assert!(!r.is_identity());
        assert!(r.coverage() > 0.3 && r.coverage() < 0.8, "{}", r.coverage());
        let mut d = Image::new(640, 480, 1, 2.0f32);
        // The source pixel on the optical axis.
        d.data[240 * 640 + 320] = 7.0;
        let out = r.depth(&d).unwrap();
        assert_eq!(
            out.data[32 * 65 + 32],
            7.0,
            "the centre pixel follows the axis"
        );
        assert_eq!(out.data[0], 0.0, "the corner is outside the source view");
        assert_eq!(out.data[32 * 65 + 20], 2.0);
        // Another size is a named error.
        let err = r.depth(&Image::new(320, 240, 1, 0.0)).unwrap_err();
        assert!(err.to_string().contains("320x240"), "{err}");
    }

    #[test]
    fn bad_cameras_are_refused() {
        let cam = CameraIntrinsics::default();
        let mut p = Pinhole::of(&cam);
        p.fx = -1.0;
        assert!(PinholeRemap::new(&p, &cam).is_err());
        let p = Pinhole::of(&cam);
        assert!(PinholeRemap::new(&p, &cam.with_size(0, 3)).is_err());
    }
}
