//! Ground projection of per-pixel semantics (reference section 3.7): hard
//! labels into the reference histogram, and soft class probabilities into a
//! per-cell mean.

use l2m_core::image::{DepthImage, LabelImage};
use l2m_core::{CameraIntrinsics, EgoGrid};

use crate::crop::EgoCrop;
use crate::depth::{COUNT_EPS, ProjectionParams, check_depth, filtered_points};
use crate::error::ProjectionError;
use crate::resize::resize_nearest;

/// A borrowed `classes x height x width` image of per-pixel class
/// probabilities, channel-major: the value of class `k` at pixel `(u, v)` is
/// `data[(k * height + v) * width + u]` (a PyTorch `C x H x W` softmax).
#[derive(Clone, Copy, Debug)]
pub struct ClassProbabilities<'a> {
    /// Number of classes `C`.
    pub classes: usize,
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// `C * H * W` values.
    pub data: &'a [f32],
}

impl ClassProbabilities<'_> {
    fn validate(&self) -> Result<(), ProjectionError> {
        let expected = self.classes * self.width * self.height;
        if self.data.len() != expected || self.classes == 0 {
            return Err(ProjectionError::ProbabilityShape {
                len: self.data.len(),
                classes: self.classes,
                width: self.width,
                height: self.height,
                expected,
            });
        }
        if self.width == 0 || self.height == 0 {
            return Err(ProjectionError::EmptyImage {
                what: "class-probability",
                width: self.width,
                height: self.height,
            });
        }
        let plane = self.width * self.height;
        if let Some(i) = self.data.iter().position(|x| !x.is_finite()) {
            let p = i % plane;
            return Err(ProjectionError::NonFiniteProbability {
                class: i / plane,
                u: p % self.width,
                v: p / self.width,
                value: self.data[i],
            });
        }
        Ok(())
    }
}

/// The egocentric cell of every filtered depth point, with depth brought to
/// `width x height` (the semantic image's size) by nearest neighbour when
/// the sizes differ. Returns `(pixel index v * width + u, row, col)`.
fn pixel_cells(
    depth: &DepthImage,
    camera: &CameraIntrinsics,
    params: &ProjectionParams,
    grid: &EgoGrid,
    width: usize,
    height: usize,
) -> Result<Vec<(usize, usize, usize)>, ProjectionError> {
    check_depth(depth, camera)?;
    let (depth, cam) = if depth.width == width && depth.height == height {
        (std::borrow::Cow::Borrowed(depth), *camera)
    } else {
        (
            std::borrow::Cow::Owned(resize_nearest(depth, width, height)),
            camera.with_size(width, height),
        )
    };
    let pts = filtered_points(&depth, &cam, params)?;
    Ok(pts
        .iter()
        .filter_map(|p| {
            params
                .cell(grid, p.point)
                .map(|(r, c)| (p.v * width + p.u, r, c))
        })
        .collect())
}

/// The reference semantic histogram of one frame (section 3.7) from hard
/// per-pixel labels (class indices below `classes`, normally 27).
///
/// `depth` is planar depth in metres for `camera`; when the label image has
/// another size (the reference segments at 128 x 128 with 256 x 256 depth),
/// depth is resized to the label size by nearest neighbour
/// ([`crate::resize_nearest`]) and unprojected with the same field of view
/// at that size. Points pass the same filters as for occupancy. In a cell
/// hit by `n` points of which `n_c` have class `c`, channel `c` is
/// `(n_c + 1e-5) / n` for every class, so a cell sums to
/// `1 + classes * 1e-5 / n`: the reference does not renormalise and neither
/// do we (quirk Q12). Cells without points are `1 / classes` everywhere.
pub fn semantic_histogram(
    labels: &LabelImage,
    depth: &DepthImage,
    camera: &CameraIntrinsics,
    params: &ProjectionParams,
    grid: &EgoGrid,
    classes: usize,
) -> Result<EgoCrop, ProjectionError> {
    if labels.channels != 1 {
        return Err(ProjectionError::LabelChannels {
            channels: labels.channels,
        });
    }
    if labels.width == 0 || labels.height == 0 {
        return Err(ProjectionError::EmptyImage {
            what: "label",
            width: labels.width,
            height: labels.height,
        });
    }
    if let Some(i) = labels.data.iter().position(|&l| l as usize >= classes) {
        return Err(ProjectionError::LabelOutOfRange {
            u: i % labels.width,
            v: i / labels.width,
            label: labels.data[i] as u32,
            classes,
        });
    }
    let cells = pixel_cells(depth, camera, params, grid, labels.width, labels.height)?;
    let g = grid.size;
    let plane = g * g;
    let mut counts = vec![0u32; classes * plane];
    let mut totals = vec![0u32; plane];
    for &(pix, r, c) in &cells {
        let i = r * g + c;
        counts[labels.data[pix] as usize * plane + i] += 1;
        totals[i] += 1;
    }
    let mut crop = EgoCrop::filled(classes, g, 1.0 / classes as f32);
    for i in 0..plane {
        let n = totals[i];
        if n == 0 {
            continue;
        }
        for k in 0..classes {
            crop.data[k * plane + i] = (counts[k * plane + i] as f32 + COUNT_EPS) / n as f32;
        }
    }
    Ok(crop)
}

/// Ground projection of soft per-pixel class probabilities: each cell gets
/// the mean of the probability vectors of the filtered points that land in
/// it (a distribution if the inputs are); cells without points are
/// `1 / classes` everywhere. Depth handling and filters as in
/// [`semantic_histogram`].
pub fn semantic_probabilities(
    probs: ClassProbabilities<'_>,
    depth: &DepthImage,
    camera: &CameraIntrinsics,
    params: &ProjectionParams,
    grid: &EgoGrid,
) -> Result<EgoCrop, ProjectionError> {
    probs.validate()?;
    let cells = pixel_cells(depth, camera, params, grid, probs.width, probs.height)?;
    let classes = probs.classes;
    let g = grid.size;
    let plane = g * g;
    let pix_plane = probs.width * probs.height;
    let mut sums = vec![0f64; classes * plane];
    let mut totals = vec![0u32; plane];
    for &(pix, r, c) in &cells {
        let i = r * g + c;
        totals[i] += 1;
        for k in 0..classes {
            sums[k * plane + i] += probs.data[k * pix_plane + pix] as f64;
        }
    }
    let mut crop = EgoCrop::filled(classes, g, 1.0 / classes as f32);
    for i in 0..plane {
        let n = totals[i];
        if n == 0 {
            continue;
        }
        for k in 0..classes {
            crop.data[k * plane + i] = (sums[k * plane + i] / n as f64) as f32;
        }
    }
    Ok(crop)
}
