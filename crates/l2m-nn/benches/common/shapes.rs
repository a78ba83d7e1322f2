//! The convolution shapes of the map-predictor UNet (`resnet_unet_block`,
//! 64 x 64 input) that the GEMM benchmarks time, at a width factor.

/// One convolution at width factor `width` (hidden channel counts scaled,
/// the 3 RGB input channels not).
#[derive(Clone, Copy, Debug)]
pub struct Case {
    /// Layer name.
    pub name: &'static str,
    /// Input and output channels at width 1.
    pub channels: (usize, usize),
    /// Kernel side, stride, padding.
    pub kernel: (usize, usize, usize),
    /// Input height = width.
    pub hw: usize,
    /// Width factor.
    pub width: f64,
}

impl std::fmt::Display for Case {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "w{} {}", self.width, self.name)
    }
}

/// (name, c_in, c_out, k, stride, pad, input H = W) at width 1.
const SHAPES: [(&str, usize, usize, usize, usize, usize, usize); 11] = [
    ("conv_original_size0", 3, 64, 3, 1, 1, 64),
    ("conv_original_size1", 64, 64, 3, 1, 1, 64),
    ("layer0_7x7s2", 3, 64, 7, 2, 3, 64),
    ("layer1_block", 64, 64, 3, 1, 1, 16),
    ("layer2_block", 128, 128, 3, 1, 1, 8),
    ("layer3_block", 256, 256, 3, 1, 1, 4),
    ("conv_up2", 384, 256, 3, 1, 1, 8),
    ("conv_up1", 320, 256, 3, 1, 1, 16),
    ("conv_up0", 320, 128, 3, 1, 1, 32),
    ("conv_original_size2", 192, 64, 3, 1, 1, 64),
    ("layer3_1x1", 256, 256, 1, 1, 0, 4),
];

/// Every shape at each of `widths`.
pub fn cases(widths: &[f64]) -> Vec<Case> {
    widths
        .iter()
        .flat_map(|&width| {
            SHAPES.iter().map(move |&(name, ci, co, k, s, p, hw)| Case {
                name,
                channels: (ci, co),
                kernel: (k, s, p),
                hw,
                width,
            })
        })
        .collect()
}

impl Case {
    /// The scaled (input, output) channels.
    pub fn scaled(&self) -> (usize, usize) {
        let sc = |c: usize| {
            if c <= 4 {
                c
            } else {
                ((c as f64 * self.width).round() as usize).max(1)
            }
        };
        (sc(self.channels.0), sc(self.channels.1))
    }

    /// The GEMM of one sample: M = output channels, N = output pixels,
    /// K = input channels x k².
    pub fn gemm(&self) -> (usize, usize, usize) {
        let (ci, co) = self.scaled();
        let (k, s, p) = self.kernel;
        let ho = (self.hw + 2 * p - k) / s + 1;
        (co, ho * ho, ci * k * k)
    }
}
