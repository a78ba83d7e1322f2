//! The pinhole camera model of the reference (section 3.1).

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Camera intrinsics and mounting height.
///
/// Pixel `(u, v)` (column, row; row 0 at the top) has normalised coordinates
/// `xn = -1 + 2u/(W-1)` and `yn = 1 - 2v/(H-1)` (both grids include their end
/// points, quirk Q13). With `tx = tan(hfov/2)` and `ty = tx * H / W`, a pixel
/// with planar depth `d` is the camera-frame point
/// `(xn * tx * d, yn * ty * d, -d)`: `X` right, `Y` up, the camera looks
/// along `-Z`. For square images `ty = tx`, exactly the reference.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraIntrinsics {
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// Horizontal field of view, radians.
    pub hfov: f32,
    /// Camera height above the floor, metres.
    pub camera_height: f32,
    /// Range of the depth sensor, metres: returns beyond it read 0 ("no
    /// return"), like pixels that hit nothing.
    pub max_depth: f32,
}

impl Default for CameraIntrinsics {
    /// The reference sensor: 256 x 256, 90 degrees, 1.25 m, 0-10 m.
    fn default() -> Self {
        Self {
            width: 256,
            height: 256,
            hfov: std::f32::consts::FRAC_PI_2,
            camera_height: 1.25,
            max_depth: 10.0,
        }
    }
}

/// The per-column and per-row ray components of a camera
/// ([`CameraIntrinsics::ray_table`]).
#[derive(Clone, Debug, PartialEq)]
pub struct RayTable {
    /// `X` of the ray through each pixel column (`Z = -1`).
    pub x: Vec<f32>,
    /// `Y` of the ray through each pixel row (`Z = -1`).
    pub y: Vec<f32>,
}

impl RayTable {
    /// The camera-frame point of pixel `(u, v)` at planar depth `d`
    /// ([`CameraIntrinsics::unproject`]).
    #[inline]
    pub fn unproject(&self, u: usize, v: usize, d: f32) -> Vec3 {
        Vec3::new(self.x[u], self.y[v], -1.0) * d
    }
}

impl CameraIntrinsics {
    /// Same camera at another resolution.
    pub fn with_size(self, width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            ..self
        }
    }

    /// `tan(hfov / 2)`.
    pub fn tan_x(&self) -> f32 {
        (0.5 * self.hfov).tan()
    }

    /// `tan(vfov / 2) = tan(hfov / 2) * H / W`.
    pub fn tan_y(&self) -> f32 {
        self.tan_x() * self.height as f32 / self.width as f32
    }

    /// Normalised coordinates `(xn, yn)` of pixel column `u`, row `v`.
    pub fn normalised(&self, u: f32, v: f32) -> (f32, f32) {
        let xn = if self.width > 1 {
            -1.0 + 2.0 * u / (self.width - 1) as f32
        } else {
            0.0
        };
        let yn = if self.height > 1 {
            1.0 - 2.0 * v / (self.height - 1) as f32
        } else {
            0.0
        };
        (xn, yn)
    }

    /// Camera-frame direction through pixel `(u, v)` with `Z = -1`, so that
    /// `direction * d` is the point at planar depth `d`.
    pub fn ray(&self, u: f32, v: f32) -> Vec3 {
        let (xn, yn) = self.normalised(u, v);
        Vec3::new(xn * self.tan_x(), yn * self.tan_y(), -1.0)
    }

    /// Back-projects pixel `(u, v)` at planar depth `d` to the camera frame.
    pub fn unproject(&self, u: f32, v: f32, d: f32) -> Vec3 {
        self.ray(u, v) * d
    }

    /// The rays of every pixel column and row, computed once: the ray of
    /// pixel `(u, v)` is `(x[u], y[v], -1)`, equal to [`Self::ray`] bit for
    /// bit, so `Vec3::new(x[u], y[v], -1.0) * d` is [`Self::unproject`]
    /// without its two tangents per pixel.
    pub fn ray_table(&self) -> RayTable {
        let (tx, ty) = (self.tan_x(), self.tan_y());
        RayTable {
            x: (0..self.width)
                .map(|u| self.normalised(u as f32, 0.0).0 * tx)
                .collect(),
            y: (0..self.height)
                .map(|v| self.normalised(0.0, v as f32).1 * ty)
                .collect(),
        }
    }

    /// Projects a camera-frame point to continuous pixel coordinates
    /// `(u, v)`, or `None` if it is behind the camera.
    pub fn project(&self, p: Vec3) -> Option<(f32, f32)> {
        if p.z >= 0.0 {
            return None;
        }
        let d = -p.z;
        let xn = p.x / (d * self.tan_x());
        let yn = p.y / (d * self.tan_y());
        let u = (xn + 1.0) * 0.5 * (self.width.max(2) - 1) as f32;
        let v = (1.0 - yn) * 0.5 * (self.height.max(2) - 1) as f32;
        Some((u, v))
    }

    /// Focal lengths and principal point `(fx, fy, cx, cy)` in pixels of the
    /// equivalent standard pinhole (`u = fx * X / -Z + cx`,
    /// `v = -fy * Y / -Z + cy`), for viewers that want a matrix.
    pub fn pinhole(&self) -> (f32, f32, f32, f32) {
        let w1 = (self.width.max(2) - 1) as f32;
        let h1 = (self.height.max(2) - 1) as f32;
        (
            0.5 * w1 / self.tan_x(),
            0.5 * h1 / self.tan_y(),
            0.5 * w1,
            0.5 * h1,
        )
    }
}

/// A standard (OpenCV / ROS `sensor_msgs/CameraInfo`) pinhole camera:
/// pixel `(u, v)` sees the optical-frame direction
/// `((u - cx) / fx, (v - cy) / fy, 1)` (x right, y down, z forward), pixel
/// centres at integer coordinates. A robot's camera comes as one; l2m's
/// models see [`CameraIntrinsics`], whose [`CameraIntrinsics::pinhole`] is
/// this model too.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pinhole {
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// Horizontal focal length, pixels.
    pub fx: f64,
    /// Vertical focal length, pixels.
    pub fy: f64,
    /// Principal point, column.
    pub cx: f64,
    /// Principal point, row.
    pub cy: f64,
}

impl Pinhole {
    /// The pinhole of an l2m camera ([`CameraIntrinsics::pinhole`]).
    pub fn of(camera: &CameraIntrinsics) -> Self {
        let (fx, fy, cx, cy) = camera.pinhole();
        Self {
            width: camera.width,
            height: camera.height,
            fx: f64::from(fx),
            fy: f64::from(fy),
            cx: f64::from(cx),
            cy: f64::from(cy),
        }
    }

    /// Checks that the image is non-empty and the focal lengths and
    /// principal point are finite, with positive focal lengths.
    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 {
            return Err(format!("the image is {}x{}", self.width, self.height));
        }
        for (name, v) in [
            ("fx", self.fx),
            ("fy", self.fy),
            ("cx", self.cx),
            ("cy", self.cy),
        ] {
            if !v.is_finite() {
                return Err(format!("{name} is {v}"));
            }
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(format!(
                "the focal lengths must be positive (fx {}, fy {})",
                self.fx, self.fy
            ));
        }
        Ok(())
    }

    /// Horizontal field of view between the outer pixel centres, radians.
    pub fn hfov(&self) -> f64 {
        let w1 = (self.width.max(2) - 1) as f64;
        (self.cx / self.fx).atan() + ((w1 - self.cx) / self.fx).atan()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pinhole_of_a_camera_sees_its_rays() {
        let c = CameraIntrinsics::default().with_size(40, 30);
        let p = Pinhole::of(&c);
        p.validate().unwrap();
        assert!((p.hfov() - f64::from(c.hfov)).abs() < 1e-5);
        for (u, v) in [(0usize, 0usize), (39, 29), (7, 21)] {
            let r = c.ray(u as f32, v as f32);
            // l2m: X right, Y up, looking along -Z; optical: y down, z forward.
            let (x, y) = (f64::from(r.x), f64::from(-r.y));
            assert!((p.fx * x + p.cx - u as f64).abs() < 1e-3, "u {u}");
            assert!((p.fy * y + p.cy - v as f64).abs() < 1e-3, "v {v}");
        }
        assert!(Pinhole { fx: 0.0, ..p }.validate().is_err());
        assert!(Pinhole { width: 0, ..p }.validate().is_err());
        assert!(Pinhole { cy: f64::NAN, ..p }.validate().is_err());
    }

    #[test]
    fn the_ray_table_unprojects_as_the_camera_does() {
        for c in [
            CameraIntrinsics::default(),
            CameraIntrinsics::default().with_size(33, 17),
            CameraIntrinsics::default().with_size(1, 1),
        ] {
            let t = c.ray_table();
            for v in 0..c.height {
                for u in 0..c.width {
                    let d = 0.37 + (u * 7 + v * 3) as f32 * 0.011;
                    let (a, b) = (t.unproject(u, v, d), c.unproject(u as f32, v as f32, d));
                    assert_eq!(
                        a.to_array().map(f32::to_bits),
                        b.to_array().map(f32::to_bits)
                    );
                }
            }
        }
    }

    #[test]
    fn reference_corners_and_centre() {
        let c = CameraIntrinsics::default();
        assert!((c.tan_x() - 1.0).abs() < 1e-6);
        assert_eq!(c.normalised(0.0, 0.0), (-1.0, 1.0));
        assert_eq!(c.normalised(255.0, 255.0), (1.0, -1.0));
        let p = c.unproject(255.0, 0.0, 2.0);
        assert!((p - Vec3::new(2.0, 2.0, -2.0)).length() < 1e-5);
    }

    #[test]
    fn project_inverts_unproject() {
        let c = CameraIntrinsics::default().with_size(128, 96);
        for &(u, v, d) in &[
            (0.0f32, 0.0f32, 1.0f32),
            (64.5, 20.0, 3.0),
            (127.0, 95.0, 0.7),
        ] {
            let p = c.unproject(u, v, d);
            let (pu, pv) = c.project(p).unwrap();
            assert!((pu - u).abs() < 1e-3 && (pv - v).abs() < 1e-3);
        }
        assert!(c.project(Vec3::new(0.0, 0.0, 1.0)).is_none());
    }
}
