//! PNG output for the CLI: RGB, 16-bit depth in millimetres, colourised labels.

use std::path::Path;

use anyhow::Result;
use l2m_core::classes::SEMANTIC_PALETTE;
use l2m_core::image::{DepthImage, LabelImage, RgbImage};

/// Writes an 8-bit RGB PNG atomically (temporary name, then rename).
pub fn write_rgb(path: &Path, width: usize, height: usize, rgb: &[u8]) -> Result<()> {
    write_png(
        path,
        width,
        height,
        png::ColorType::Rgb,
        png::BitDepth::Eight,
        rgb,
    )
}

/// Writes an observation's RGB image.
pub fn write_rgb_image(path: &Path, img: &RgbImage) -> Result<()> {
    anyhow::ensure!(
        img.channels == 3,
        "{}: expected 3 channels, got {}",
        path.display(),
        img.channels
    );
    write_rgb(path, img.width, img.height, &img.data)
}

/// Writes depth (metres) as a 16-bit grey PNG in millimetres (0 = no return).
pub fn write_depth_mm(path: &Path, depth: &DepthImage) -> Result<()> {
    let mut bytes = Vec::with_capacity(depth.data.len() * 2);
    for &d in &depth.data {
        let mm = if d.is_finite() && d > 0.0 {
            (d * 1000.0).round().min(65535.0) as u16
        } else {
            0
        };
        bytes.extend_from_slice(&mm.to_be_bytes());
    }
    write_png(
        path,
        depth.width,
        depth.height,
        png::ColorType::Grayscale,
        png::BitDepth::Sixteen,
        &bytes,
    )
}

/// Colourises class indices with the display palette.
pub fn colourise(labels: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(labels.len() * 3);
    for &l in labels {
        out.extend_from_slice(SEMANTIC_PALETTE.get(l as usize).unwrap_or(&[255, 255, 255]));
    }
    out
}

/// Writes a label image colourised with the semantic palette.
pub fn write_labels(path: &Path, labels: &LabelImage) -> Result<()> {
    write_rgb(path, labels.width, labels.height, &colourise(&labels.data))
}

fn write_png(
    path: &Path,
    width: usize,
    height: usize,
    colour: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<()> {
    Ok(l2m_viz::canvas::write_png(
        path,
        (width, height),
        colour,
        depth,
        data,
    )?)
}
