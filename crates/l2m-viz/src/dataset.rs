//! Logging a collected dataset (`l2m.dataset` MCAP, written by `l2m collect`
//! and `l2m collect-active`) into a rerun recording: per sequence, under
//! `sequence/<id>/`, on the `step` timeline, the RGB (with the pinhole, so
//! the depth is back-projected), the depth, the ground-truth labels, the
//! accumulated occupancy input, and the ground-truth occupancy and semantic
//! crops.

use std::path::Path;

use l2m_core::CameraIntrinsics;
use l2m_record::{Array, DatasetReader};
use re_sdk_types::archetypes::{
    DepthImage, Image, Pinhole, SegmentationImage, Transform3D, ViewCoordinates,
};
use re_sdk_types::components::ImageFormat;
use re_sdk_types::datatypes::ChannelDatatype;

use crate::error::Result;
use crate::recorder::live::occupancy_context;
use crate::recorder::{Recorder, STEP_TIMELINE, labels_of};

fn seg(labels: Vec<u8>, w: usize, h: usize) -> SegmentationImage {
    SegmentationImage::new(
        labels,
        ImageFormat::segmentation([w as u32, h as u32], ChannelDatatype::U8),
    )
}

fn u8_plane(a: &Array<u8>) -> (Vec<u8>, usize, usize) {
    let s = a.shape();
    let (h, w) = (s[s.len() - 2], s[s.len() - 1]);
    (a.data()[..h * w].to_vec(), w, h)
}

/// Logs every sequence of the dataset at `path`; `camera` gives the
/// pinhole (its size is scaled to the stored images). Returns the number of
/// frames logged. Does nothing when `rec` is disabled.
pub fn log_dataset(path: &Path, rec: &Recorder, camera: &CameraIntrinsics) -> Result<u64> {
    let Some(stream) = rec.stream() else {
        return Ok(0);
    };
    let err = |e: re_sdk::RecordingStreamError| crate::VizError::Sink {
        target: path.display().to_string(),
        source: e,
    };
    let mut reader = DatasetReader::open(path)?;
    let mut frames = 0u64;
    for seq in reader.sequences()? {
        let seq = seq?;
        let Some(first) = seq.first() else { continue };
        let prefix = format!("sequence/{}", first.sequence_id);
        let p = |rel: &str| format!("{prefix}/{rel}");
        let (w, h) = (first.rgb.width, first.rgb.height);
        let cam = camera.with_size(w, h);
        let (fx, fy, cx, cy) = cam.pinhole();
        stream
            .log_static(prefix.clone(), &ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(err)?;
        stream
            .log_static(
                p("camera"),
                &Pinhole::new([[fx, 0.0, 0.0], [0.0, fy, 0.0], [cx, cy, 1.0]])
                    .with_resolution([w as f32, h as f32]),
            )
            .map_err(err)?;
        for e in ["ego/occupancy_input", "ego/gt_occupancy"] {
            stream.log_static(p(e), &occupancy_context()).map_err(err)?;
        }
        for f in &seq {
            stream.set_time_sequence(STEP_TIMELINE, i64::from(f.step));
            let (sy, cyaw) = f.pose.yaw.sin_cos();
            stream
                .log(
                    p("camera"),
                    &Transform3D::from_translation_mat3x3(
                        [f.pose.x, f.pose.y, cam.camera_height],
                        [[sy, -cyaw, 0.0], [0.0, 0.0, -1.0], [cyaw, sy, 0.0]],
                    ),
                )
                .map_err(err)?;
            stream
                .log(
                    p("camera/rgb"),
                    &Image::from_rgb24(f.rgb.data.clone(), [w as u32, h as u32]),
                )
                .map_err(err)?;
            let mut bytes = Vec::with_capacity(f.depth.data.len() * 4);
            for d in &f.depth.data {
                bytes.extend_from_slice(&d.to_le_bytes());
            }
            stream
                .log(
                    p("camera/depth"),
                    &DepthImage::from_data_type_and_bytes(
                        bytes,
                        [f.depth.width as u32, f.depth.height as u32],
                        ChannelDatatype::F32,
                    )
                    .with_meter(1.0),
                )
                .map_err(err)?;
            stream
                .log(
                    p("camera/labels"),
                    &seg(f.labels.data.clone(), f.labels.width, f.labels.height),
                )
                .map_err(err)?;
            let (occ, ow, oh) = labels_of(&f.occ_accum)?;
            stream
                .log(p("ego/occupancy_input"), &seg(occ, ow, oh))
                .map_err(err)?;
            let (g, gw, gh) = u8_plane(&f.gt_occ);
            stream
                .log(p("ego/gt_occupancy"), &seg(g, gw, gh))
                .map_err(err)?;
            let (g, gw, gh) = u8_plane(&f.gt_sem);
            stream
                .log(p("ego/gt_semantic"), &seg(g, gw, gh))
                .map_err(err)?;
            frames += 1;
        }
    }
    Ok(frames)
}
