//! Image resizing shared by data collection and the agent, so that a
//! learned model sees at test time exactly the images it was trained on.

use l2m_core::image::{Image, RgbImage};

/// Resizes an image by nearest neighbour with PyTorch's `nearest` rule,
/// keeping its channels: output pixel `(u, v)` takes input pixel
/// `(floor(u * W_in / W_out), floor(v * H_in / H_out))`. For 256 to 128 that
/// is every second pixel starting at 0. Depth, labels and RGB all use it. An
/// empty input gives an image of `T::default()`.
pub fn resize_nearest<T: Copy + Default>(img: &Image<T>, width: usize, height: usize) -> Image<T> {
    let c = img.channels;
    let mut out = Image::new(width, height, c, T::default());
    if img.width == 0 || img.height == 0 {
        return out;
    }
    for v in 0..height {
        let sv = (v * img.height / height.max(1)).min(img.height - 1);
        for u in 0..width {
            let su = (u * img.width / width.max(1)).min(img.width - 1);
            let src = (sv * img.width + su) * c;
            let dst = (v * width + u) * c;
            out.data[dst..dst + c].copy_from_slice(&img.data[src..src + c]);
        }
    }
    out
}

/// Box-filter downsampling of an RGB image by an integer factor (rounded
/// to the nearest integer).
pub fn downsample_area(img: &RgbImage, width: usize, height: usize) -> RgbImage {
    let (fx, fy) = (img.width / width.max(1), img.height / height.max(1));
    assert!(
        fx * width == img.width && fy * height == img.height && fx > 0 && fy > 0,
        "{}x{} is not an integer multiple of {width}x{height}",
        img.width,
        img.height
    );
    let c = img.channels;
    let n = (fx * fy) as u32;
    let mut out = Image::new(width, height, c, 0u8);
    for v in 0..height {
        for u in 0..width {
            for k in 0..c {
                let mut sum = 0u32;
                for dy in 0..fy {
                    let row = (v * fy + dy) * img.width;
                    for dx in 0..fx {
                        sum += u32::from(img.data[(row + u * fx + dx) * c + k]);
                    }
                }
                out.data[(v * width + u) * c + k] = ((sum + n / 2) / n) as u8;
            }
        }
    }
    out
}
