//! The messages `map` reads, decoded from ROS 2 CDR (rosbag2) or from the
//! Foxglove protobuf schemas (our episode recordings, Foxglove's tools).

use std::borrow::Cow;

use foxglove::Decode;
use foxglove::messages::{CameraCalibration, FrameTransform, FrameTransforms, RawImage};
use l2m_core::Pinhole;
use l2m_core::image::{DepthImage, Image, RgbImage};

use super::cdr::{Cdr, CdrError};

/// What a channel carries, from its schema name and message encoding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// `sensor_msgs/msg/Image` (CDR) or `foxglove.RawImage` (protobuf).
    Image,
    /// `sensor_msgs/msg/CameraInfo` or `foxglove.CameraCalibration`.
    CameraInfo,
    /// `tf2_msgs/msg/TFMessage`, `foxglove.FrameTransforms` or
    /// `foxglove.FrameTransform`.
    Transforms,
    /// `nav_msgs/msg/Odometry`: the pose of `child_frame_id` in the
    /// header's frame, read as one more transform.
    Odometry,
}

impl Kind {
    /// Schema names this build reads, for error messages.
    pub const SUPPORTED: &str = "sensor_msgs/msg/Image, sensor_msgs/msg/CameraInfo, \
        tf2_msgs/msg/TFMessage, nav_msgs/msg/Odometry (ROS 2, CDR); foxglove.RawImage, \
        foxglove.CameraCalibration, foxglove.FrameTransforms, foxglove.FrameTransform (protobuf)";

    fn name(self) -> &'static str {
        match self {
            Self::Image => "image",
            Self::CameraInfo => "camera info",
            Self::Transforms => "transforms",
            Self::Odometry => "odometry",
        }
    }
}

/// The wire format of a channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Codec {
    /// ROS 2 messages in CDR.
    Ros2,
    /// Foxglove schemas in protobuf.
    Foxglove,
}

/// A channel's kind and codec, or why it cannot be read.
pub fn classify(schema: &str, message_encoding: &str) -> Result<(Kind, Codec), String> {
    let found = match (message_encoding, schema) {
        ("cdr", "sensor_msgs/msg/Image") => (Kind::Image, Codec::Ros2),
        ("cdr", "sensor_msgs/msg/CameraInfo") => (Kind::CameraInfo, Codec::Ros2),
        ("cdr", "tf2_msgs/msg/TFMessage") => (Kind::Transforms, Codec::Ros2),
        ("cdr", "nav_msgs/msg/Odometry") => (Kind::Odometry, Codec::Ros2),
        ("protobuf", "foxglove.RawImage") => (Kind::Image, Codec::Foxglove),
        ("protobuf", "foxglove.CameraCalibration") => (Kind::CameraInfo, Codec::Foxglove),
        ("protobuf", "foxglove.FrameTransforms" | "foxglove.FrameTransform") => {
            (Kind::Transforms, Codec::Foxglove)
        }
        _ => {
            return Err(format!(
                "schema `{schema}` in `{message_encoding}` is not one this build reads ({})",
                Kind::SUPPORTED
            ));
        }
    };
    Ok(found)
}

/// Checks that a channel holds `want`.
pub fn expect_kind(schema: &str, encoding: &str, want: Kind) -> Result<Codec, String> {
    let (kind, codec) = classify(schema, encoding)?;
    if kind != want {
        return Err(format!(
            "schema `{schema}` carries {}, not {}",
            kind.name(),
            want.name()
        ));
    }
    Ok(codec)
}

/// A message stamp, nanoseconds; `None` when the message says 0 (no stamp).
fn stamp_ns(sec: i64, nsec: u32) -> Result<Option<u64>, String> {
    if sec < 0 {
        return Err(format!("negative stamp {sec} s"));
    }
    let t = sec as u64 * 1_000_000_000 + u64::from(nsec);
    Ok((t != 0).then_some(t))
}

fn foxglove_stamp(t: Option<foxglove::messages::Timestamp>) -> Option<u64> {
    let t = t?;
    stamp_ns(i64::from(t.sec()), t.nsec()).ok().flatten()
}

fn header(c: &mut Cdr<'_>) -> Result<(Option<u64>, String), CdrError> {
    let sec = c.i32("header.stamp.sec")?;
    let nsec = c.u32("header.stamp.nanosec")?;
    let frame = c.string("header.frame_id")?;
    let t = stamp_ns(i64::from(sec), nsec).map_err(CdrError)?;
    Ok((t, frame))
}

/// An image message (any encoding), its pixels borrowed where possible.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageMsg<'a> {
    /// Header stamp, ns (`None` if zero).
    pub stamp: Option<u64>,
    /// The camera's optical frame.
    pub frame_id: String,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `rgb8`, `bgr8`, `16UC1`, `32FC1`, ...
    pub encoding: String,
    /// Multi-byte pixels are big-endian.
    pub big_endian: bool,
    /// Bytes per row.
    pub step: u32,
    /// The pixels.
    pub data: Cow<'a, [u8]>,
}

/// Decodes an image message.
pub fn image(codec: Codec, data: &[u8]) -> Result<ImageMsg<'_>, String> {
    match codec {
        Codec::Ros2 => {
            let mut c = Cdr::new(data).map_err(|e| e.0)?;
            let mut f = || -> Result<ImageMsg<'_>, CdrError> {
                let (stamp, frame_id) = header(&mut c)?;
                let height = c.u32("height")?;
                let width = c.u32("width")?;
                let encoding = c.string("encoding")?;
                let big_endian = c.u8("is_bigendian")? != 0;
                let step = c.u32("step")?;
                let data = c.bytes("data")?;
                Ok(ImageMsg {
                    stamp,
                    frame_id,
                    width,
                    height,
                    encoding,
                    big_endian,
                    step,
                    data: Cow::Borrowed(data),
                })
            };
            f().map_err(|e| format!("sensor_msgs/msg/Image: {e}"))
        }
        Codec::Foxglove => {
            let m = RawImage::decode(data).map_err(|e| format!("foxglove.RawImage: {e}"))?;
            Ok(ImageMsg {
                stamp: foxglove_stamp(m.timestamp),
                frame_id: m.frame_id,
                width: m.width,
                height: m.height,
                encoding: m.encoding,
                big_endian: false,
                step: m.step,
                data: Cow::Owned(m.data.to_vec()),
            })
        }
    }
}

/// The message definition of `sensor_msgs/msg/Image` with its
/// dependencies, as rosbag2 stores it in a `ros2msg` schema.
pub const IMAGE_MSGDEF: &str = "\
std_msgs/Header header
uint32 height
uint32 width
string encoding
uint8 is_bigendian
uint32 step
uint8[] data
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
";

/// A `sensor_msgs/msg/Image` in little-endian CDR.
pub fn encode_image(
    stamp: u64,
    frame_id: &str,
    (width, height): (u32, u32),
    encoding: &str,
    step: u32,
    data: &[u8],
) -> Vec<u8> {
    let mut c = super::cdr::CdrWriter::new();
    c.i32((stamp / 1_000_000_000) as i32)
        .u32((stamp % 1_000_000_000) as u32)
        .string(frame_id)
        .u32(height)
        .u32(width)
        .string(encoding)
        .u8(0)
        .u32(step)
        .bytes(data);
    c.0
}

/// The colour encodings [`ImageMsg::to_rgb`] reads.
pub const RGB_ENCODINGS: &str = "rgb8, bgr8, rgba8, bgra8";
/// The depth encodings [`ImageMsg::to_depth`] reads.
pub const DEPTH_ENCODINGS: &str = "16UC1 or mono16 (millimetres), 32FC1 (metres)";

impl ImageMsg<'_> {
    /// Checks that `step` and the data hold `width x height` pixels of
    /// `bytes` bytes; returns the row stride.
    fn rows(&self, bytes: usize) -> Result<usize, String> {
        let (w, h) = (self.width as usize, self.height as usize);
        if w == 0 || h == 0 {
            return Err(format!("the image is {w}x{h}"));
        }
        let row = w * bytes;
        let step = self.step as usize;
        if step < row {
            return Err(format!(
                "mismatched sizes: step {step} bytes is less than width {w} x {bytes} bytes \
                 ({})",
                self.encoding
            ));
        }
        let need = step * (h - 1) + row;
        if self.data.len() < need {
            return Err(format!(
                "mismatched sizes: {} bytes of data for a {w}x{h} {} image with step {step} \
                 (needs {need})",
                self.data.len(),
                self.encoding
            ));
        }
        Ok(step)
    }

    /// Checks the encoding (depth or colour) and the sizes without
    /// converting anything.
    pub fn check(&self, depth: bool) -> Result<(), String> {
        let bytes = if depth {
            depth_layout(&self.encoding)?.1
        } else {
            colour_layout(&self.encoding)?.1
        };
        self.rows(bytes).map(|_| ())
    }

    /// The colour image, or why not.
    pub fn to_rgb(&self) -> Result<RgbImage, String> {
        let (order, bytes) = colour_layout(&self.encoding)?;
        let step = self.rows(bytes)?;
        let (w, h) = (self.width as usize, self.height as usize);
        let mut img = Image::new(w, h, 3, 0u8);
        for (v, out) in img.data.chunks_exact_mut(w * 3).enumerate() {
            let row = &self.data[v * step..v * step + w * bytes];
            for (o, px) in out.chunks_exact_mut(3).zip(row.chunks_exact(bytes)) {
                o[0] = px[order[0]];
                o[1] = px[order[1]];
                o[2] = px[order[2]];
            }
        }
        Ok(img)
    }

    /// The planar depth in metres, 0 where there is no return (0, NaN,
    /// infinite or negative readings), or why not.
    pub fn to_depth(&self) -> Result<DepthImage, String> {
        let (millimetres, bytes) = depth_layout(&self.encoding)?;
        let step = self.rows(bytes)?;
        let (w, h) = (self.width as usize, self.height as usize);
        let mut img = Image::new(w, h, 1, 0.0f32);
        let be = self.big_endian;
        for (v, out) in img.data.chunks_exact_mut(w).enumerate() {
            let row = &self.data[v * step..v * step + w * bytes];
            if millimetres {
                for (o, px) in out.iter_mut().zip(row.chunks_exact(2)) {
                    let b = [px[0], px[1]];
                    let mm = if be {
                        u16::from_be_bytes(b)
                    } else {
                        u16::from_le_bytes(b)
                    };
                    *o = f32::from(mm) / 1000.0;
                }
            } else {
                for (o, px) in out.iter_mut().zip(row.chunks_exact(4)) {
                    let b = [px[0], px[1], px[2], px[3]];
                    let m = if be {
                        f32::from_be_bytes(b)
                    } else {
                        f32::from_le_bytes(b)
                    };
                    *o = if m.is_finite() && m > 0.0 { m } else { 0.0 };
                }
            }
        }
        Ok(img)
    }
}

/// The channel order (into RGB) and bytes per pixel of a colour encoding.
fn colour_layout(encoding: &str) -> Result<([usize; 3], usize), String> {
    match encoding {
        "rgb8" => Ok(([0, 1, 2], 3)),
        "bgr8" => Ok(([2, 1, 0], 3)),
        "rgba8" => Ok(([0, 1, 2], 4)),
        "bgra8" => Ok(([2, 1, 0], 4)),
        e => Err(format!(
            "unknown colour encoding `{e}` (this build reads {RGB_ENCODINGS})"
        )),
    }
}

/// Whether a depth encoding is in millimetres, and its bytes per pixel.
fn depth_layout(encoding: &str) -> Result<(bool, usize), String> {
    match encoding {
        "16UC1" | "mono16" => Ok((true, 2)),
        "32FC1" => Ok((false, 4)),
        e => Err(format!(
            "unknown depth encoding `{e}` (this build reads {DEPTH_ENCODINGS})"
        )),
    }
}

/// A camera calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraInfoMsg {
    /// Header stamp, ns.
    pub stamp: Option<u64>,
    /// The camera's optical frame.
    pub frame_id: String,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `plumb_bob`, `rational_polynomial`, ... (empty if none).
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// The 3 x 3 intrinsic matrix, row-major.
    pub k: [f64; 9],
}

impl CameraInfoMsg {
    /// The pinhole of `K`, or why not.
    pub fn pinhole(&self) -> Result<Pinhole, String> {
        let k = &self.k;
        let p = Pinhole {
            width: self.width as usize,
            height: self.height as usize,
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
        };
        if k.iter().all(|&x| x == 0.0) {
            return Err("K is all zeros (an uncalibrated camera)".into());
        }
        if k[1] != 0.0 {
            return Err(format!("K has skew {} (not supported)", k[1]));
        }
        p.validate().map_err(|e| format!("K: {e}"))?;
        Ok(p)
    }

    /// True if any distortion coefficient is non-zero (l2m treats the
    /// image as rectified).
    pub fn is_distorted(&self) -> bool {
        self.d.iter().any(|&x| x != 0.0)
    }
}

/// Decodes a camera calibration.
pub fn camera_info(codec: Codec, data: &[u8]) -> Result<CameraInfoMsg, String> {
    match codec {
        Codec::Ros2 => {
            let mut c = Cdr::new(data).map_err(|e| e.0)?;
            let mut f = || -> Result<CameraInfoMsg, CdrError> {
                let (stamp, frame_id) = header(&mut c)?;
                let height = c.u32("height")?;
                let width = c.u32("width")?;
                let distortion_model = c.string("distortion_model")?;
                let d = c.f64_seq("d")?;
                let k = c.f64s::<9>("k")?;
                Ok(CameraInfoMsg {
                    stamp,
                    frame_id,
                    width,
                    height,
                    distortion_model,
                    d,
                    k,
                })
            };
            f().map_err(|e| format!("sensor_msgs/msg/CameraInfo: {e}"))
        }
        Codec::Foxglove => {
            let m = CameraCalibration::decode(data)
                .map_err(|e| format!("foxglove.CameraCalibration: {e}"))?;
            let k: [f64; 9] = m.k.as_slice().try_into().map_err(|_| {
                format!(
                    "foxglove.CameraCalibration: K has {} values, expected 9",
                    m.k.len()
                )
            })?;
            Ok(CameraInfoMsg {
                stamp: foxglove_stamp(m.timestamp),
                frame_id: m.frame_id,
                width: m.width,
                height: m.height,
                distortion_model: m.distortion_model,
                d: m.d,
                k,
            })
        }
    }
}

/// One timestamped transform: the pose of `child` in `parent`.
#[derive(Clone, Debug, PartialEq)]
pub struct TransformMsg {
    /// Stamp, ns (`None` if zero).
    pub stamp: Option<u64>,
    /// Parent frame.
    pub parent: String,
    /// Child frame.
    pub child: String,
    /// Translation, metres.
    pub translation: [f64; 3],
    /// Rotation quaternion `[x, y, z, w]`.
    pub rotation: [f64; 4],
}

fn pose(c: &mut Cdr<'_>) -> Result<([f64; 3], [f64; 4]), CdrError> {
    let t = c.f64s::<3>("translation")?;
    let q = c.f64s::<4>("rotation")?;
    Ok((t, q))
}

fn fox_transform(m: FrameTransform) -> TransformMsg {
    let t = m.translation.unwrap_or_default();
    let q = m.rotation.unwrap_or_default();
    TransformMsg {
        stamp: foxglove_stamp(m.timestamp),
        parent: m.parent_frame_id,
        child: m.child_frame_id,
        translation: [t.x, t.y, t.z],
        rotation: [q.x, q.y, q.z, q.w],
    }
}

/// Decodes transforms (`TFMessage`, `FrameTransforms`, `FrameTransform`)
/// or an odometry message (its pose as the transform `header.frame_id` →
/// `child_frame_id`).
pub fn transforms(
    kind: Kind,
    codec: Codec,
    schema: &str,
    data: &[u8],
) -> Result<Vec<TransformMsg>, String> {
    match (kind, codec) {
        (Kind::Transforms, Codec::Ros2) => {
            let mut c = Cdr::new(data).map_err(|e| e.0)?;
            let mut f = || -> Result<Vec<TransformMsg>, CdrError> {
                let n = c.u32("transforms")?;
                let mut out = Vec::new();
                for _ in 0..n {
                    let (stamp, parent) = header(&mut c)?;
                    let child = c.string("child_frame_id")?;
                    let (translation, rotation) = pose(&mut c)?;
                    out.push(TransformMsg {
                        stamp,
                        parent,
                        child,
                        translation,
                        rotation,
                    });
                }
                Ok(out)
            };
            f().map_err(|e| format!("tf2_msgs/msg/TFMessage: {e}"))
        }
        (Kind::Odometry, Codec::Ros2) => {
            let mut c = Cdr::new(data).map_err(|e| e.0)?;
            let mut f = || -> Result<Vec<TransformMsg>, CdrError> {
                let (stamp, parent) = header(&mut c)?;
                let child = c.string("child_frame_id")?;
                let (translation, rotation) = pose(&mut c)?;
                Ok(vec![TransformMsg {
                    stamp,
                    parent,
                    child,
                    translation,
                    rotation,
                }])
            };
            f().map_err(|e| format!("nav_msgs/msg/Odometry: {e}"))
        }
        (Kind::Transforms, Codec::Foxglove) if schema == "foxglove.FrameTransform" => {
            let m = FrameTransform::decode(data)
                .map_err(|e| format!("foxglove.FrameTransform: {e}"))?;
            Ok(vec![fox_transform(m)])
        }
        (Kind::Transforms, Codec::Foxglove) => {
            let m = FrameTransforms::decode(data)
                .map_err(|e| format!("foxglove.FrameTransforms: {e}"))?;
            Ok(m.transforms.into_iter().map(fox_transform).collect())
        }
        _ => Err(format!("schema `{schema}` carries no transforms")),
    }
}

#[cfg(test)]
mod tests {
    use super::super::cdr::CdrWriter;
    use super::*;

    fn ros_image(enc: &str, w: u32, h: u32, step: u32, data: &[u8], be: bool) -> Vec<u8> {
        let mut c = CdrWriter::new();
        c.i32(12).u32(5).string("cam");
        c.u32(h)
            .u32(w)
            .string(enc)
            .u8(be as u8)
            .u32(step)
            .bytes(data);
        c.0
    }

    #[test]
    fn ros_images_decode_in_every_encoding() {
        let rgb = ros_image("bgr8", 2, 1, 8, &[1, 2, 3, 4, 5, 6, 9, 9], false);
        let m = image(Codec::Ros2, &rgb).unwrap();
        assert_eq!(m.stamp, Some(12_000_000_005));
        assert_eq!(m.frame_id, "cam");
        assert_eq!(m.to_rgb().unwrap().data, vec![3, 2, 1, 6, 5, 4]);
        assert!(
            m.to_depth()
                .unwrap_err()
                .contains("unknown depth encoding `bgr8`")
        );

        let mm = [1500u16.to_le_bytes(), 0u16.to_le_bytes()].concat();
        let buf = ros_image("16UC1", 2, 1, 4, &mm, false);
        let m = image(Codec::Ros2, &buf).unwrap();
        assert_eq!(m.to_depth().unwrap().data, vec![1.5, 0.0]);
        let mm = [1500u16.to_be_bytes(), 7u16.to_be_bytes()].concat();
        let buf = ros_image("16UC1", 2, 1, 4, &mm, true);
        let m = image(Codec::Ros2, &buf).unwrap();
        assert_eq!(m.to_depth().unwrap().data, vec![1.5, 0.007]);

        let f: Vec<u8> = [2.25f32, f32::NAN, -1.0, f32::INFINITY]
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        let buf = ros_image("32FC1", 2, 2, 8, &f, false);
        let m = image(Codec::Ros2, &buf).unwrap();
        assert_eq!(m.to_depth().unwrap().data, vec![2.25, 0.0, 0.0, 0.0]);

        let buf = ros_image("32FC1", 2, 2, 8, &f[..12], false);
        let short = image(Codec::Ros2, &buf).unwrap();
        assert!(short.to_depth().unwrap_err().contains("mismatched sizes"));
        let buf = ros_image("yuv422", 2, 1, 4, &[0; 4], false);
        let yuv = image(Codec::Ros2, &buf).unwrap();
        assert!(
            yuv.to_rgb()
                .unwrap_err()
                .contains("unknown colour encoding `yuv422`")
        );
        // A payload cut inside the pixels.
        let cut = ros_image("rgb8", 2, 1, 6, &[0; 6], false);
        assert!(image(Codec::Ros2, &cut[..cut.len() - 2]).is_err());
    }

    #[test]
    fn schemas_are_classified_or_refused_by_name() {
        assert_eq!(
            classify("sensor_msgs/msg/Image", "cdr").unwrap(),
            (Kind::Image, Codec::Ros2)
        );
        assert_eq!(
            classify("foxglove.FrameTransforms", "protobuf").unwrap(),
            (Kind::Transforms, Codec::Foxglove)
        );
        let e = classify("sensor_msgs/msg/CompressedImage", "cdr").unwrap_err();
        assert!(
            e.contains("CompressedImage") && e.contains("sensor_msgs/msg/Image"),
            "{e}"
        );
        let e = expect_kind("sensor_msgs/msg/CameraInfo", "cdr", Kind::Image).unwrap_err();
        assert!(e.contains("camera info, not image"), "{e}");
    }
}
