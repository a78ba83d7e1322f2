//! The L2M networks built from named layers: CBR ("convrelu"), torchvision's
//! BasicBlock, the ResNet18 encoder, the ResNet-UNet (image segmenter, with
//! layer4) and its map-predictor variant that stops at layer3, and the
//! two-stage hierarchical map predictor. Parameter names are PyTorch's
//! state-dict keys (see `datasets/fixtures/README.md` §5).

use crate::autograd::{Graph, Var};
use crate::backend::{ConvParams, PoolParams};
use crate::error::{NnError, Result};
use crate::params::{ParamKind, ParamStore};
use crate::rng::SplitMix64;
use crate::tensor::Tensor;

/// BatchNorm ε.
pub const BN_EPS: f32 = 1e-5;
/// BatchNorm running-statistics momentum.
pub const BN_MOMENTUM: f32 = 0.1;

/// `prefix.name`, or `name` when the prefix is empty.
pub fn join(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_string()
    } else {
        format!("{prefix}.{name}")
    }
}

/// Scaled channel count: max(1, round(c·w)).
pub fn scaled(c: usize, width: f64) -> usize {
    ((c as f64 * width).round() as usize).max(1)
}

/// The four resolved hidden widths of a ResNet18-based UNet.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Widths {
    /// ch(64).
    pub c64: usize,
    /// ch(128).
    pub c128: usize,
    /// ch(256).
    pub c256: usize,
    /// ch(512).
    pub c512: usize,
}

impl Widths {
    /// Widths for width factor `w` (`w = 1` is the published network).
    pub fn new(w: f64) -> Self {
        Self {
            c64: scaled(64, w),
            c128: scaled(128, w),
            c256: scaled(256, w),
            c512: scaled(512, w),
        }
    }
}

/// One forward pass: the tape, the parameters, and the mode. In train mode
/// batch norms use batch statistics and update the running statistics in
/// `params`; in eval mode they use the running statistics.
pub struct Forward<'a> {
    /// The tape.
    pub graph: &'a mut Graph,
    /// Parameters and buffers (running statistics are updated in train mode).
    pub params: &'a mut ParamStore,
    /// Train (`true`) or eval mode.
    pub train: bool,
}

impl Forward<'_> {
    fn p(&mut self, name: &str) -> Result<Var> {
        let t = self.params.get(name)?;
        Ok(self.graph.param(name, t))
    }
    /// Conv2d with weight `prefix.weight` (and `prefix.bias`).
    pub fn conv(
        &mut self,
        prefix: &str,
        x: Var,
        stride: usize,
        padding: usize,
        bias: bool,
    ) -> Result<Var> {
        let w = self.p(&join(prefix, "weight"))?;
        let b = if bias {
            Some(self.p(&join(prefix, "bias"))?)
        } else {
            None
        };
        self.graph.conv2d(x, w, b, ConvParams { stride, padding })
    }
    /// BatchNorm2d with `prefix.{weight,bias,running_mean,running_var}`.
    pub fn bn(&mut self, prefix: &str, x: Var) -> Result<Var> {
        self.bn_act(prefix, x, false)
    }
    /// [`Forward::bn`] followed by a ReLU, as one op.
    pub fn bn_relu(&mut self, prefix: &str, x: Var) -> Result<Var> {
        self.bn_act(prefix, x, true)
    }
    fn bn_act(&mut self, prefix: &str, x: Var, relu: bool) -> Result<Var> {
        let g = self.p(&join(prefix, "weight"))?;
        let b = self.p(&join(prefix, "bias"))?;
        let (mk, vk) = (join(prefix, "running_mean"), join(prefix, "running_var"));
        if self.train {
            let (y, st) = if relu {
                self.graph.batch_norm_relu_train(x, g, b, BN_EPS)?
            } else {
                self.graph.batch_norm_train(x, g, b, BN_EPS)?
            };
            if st.count < 2 {
                return Err(NnError::Invalid(format!(
                    "batch norm `{prefix}` in train mode needs more than 1 value per channel, got {}",
                    st.count
                )));
            }
            let unbias = st.count as f64 / (st.count - 1) as f64;
            let be = self.graph.backend().clone();
            be.bn_running_update(self.params.get_mut(&mk)?, &st.mean, BN_MOMENTUM, None)?;
            be.bn_running_update(
                self.params.get_mut(&vk)?,
                &st.var,
                BN_MOMENTUM,
                Some(unbias),
            )?;
            Ok(y)
        } else {
            let (rm, rv) = (self.params.get(&mk)?.clone(), self.params.get(&vk)?.clone());
            if relu {
                self.graph.batch_norm_relu_eval(x, g, b, &rm, &rv, BN_EPS)
            } else {
                self.graph.batch_norm_eval(x, g, b, &rm, &rv, BN_EPS)
            }
        }
    }
}

/// PyTorch's default conv init: weight and bias U(±1/√fan_in).
pub(crate) fn init_conv(
    store: &mut ParamStore,
    prefix: &str,
    co: usize,
    ci: usize,
    k: usize,
    bias: bool,
    rng: &mut SplitMix64,
) {
    let fan_in = (ci * k * k) as f64;
    let bound = 1.0 / fan_in.sqrt();
    let w: Vec<f32> = (0..co * ci * k * k)
        .map(|_| rng.uniform_range(-bound, bound) as f32)
        .collect();
    store.insert(
        join(prefix, "weight"),
        Tensor::new(&[co, ci, k, k], w).expect("len"),
        ParamKind::Trainable,
    );
    if bias {
        let b: Vec<f32> = (0..co)
            .map(|_| rng.uniform_range(-bound, bound) as f32)
            .collect();
        store.insert(
            join(prefix, "bias"),
            Tensor::new(&[co], b).expect("len"),
            ParamKind::Trainable,
        );
    }
}

/// PyTorch's default BN init: γ = 1, β = 0, running mean 0, running var 1.
pub(crate) fn init_bn(store: &mut ParamStore, prefix: &str, c: usize) {
    store.insert(
        join(prefix, "weight"),
        Tensor::full(&[c], 1.0),
        ParamKind::Trainable,
    );
    store.insert(
        join(prefix, "bias"),
        Tensor::zeros(&[c]),
        ParamKind::Trainable,
    );
    store.insert(
        join(prefix, "running_mean"),
        Tensor::zeros(&[c]),
        ParamKind::Buffer,
    );
    store.insert(
        join(prefix, "running_var"),
        Tensor::full(&[c], 1.0),
        ParamKind::Buffer,
    );
}

/// CBR(i, o, k, p): Conv2d (with bias) → BatchNorm2d → ReLU; keys `.0.*`, `.1.*`.
#[derive(Clone, Debug)]
pub struct Cbr {
    /// Key prefix.
    pub prefix: String,
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Kernel size.
    pub k: usize,
    /// Padding.
    pub pad: usize,
}

impl Cbr {
    /// A CBR under `prefix`.
    pub fn new(prefix: &str, cin: usize, cout: usize, k: usize, pad: usize) -> Self {
        Self {
            prefix: prefix.into(),
            cin,
            cout,
            k,
            pad,
        }
    }
    /// Adds its parameters to `store`.
    pub fn init(&self, store: &mut ParamStore, rng: &mut SplitMix64) {
        init_conv(
            store,
            &join(&self.prefix, "0"),
            self.cout,
            self.cin,
            self.k,
            true,
            rng,
        );
        init_bn(store, &join(&self.prefix, "1"), self.cout);
    }
    /// Forward.
    pub fn forward(&self, f: &mut Forward<'_>, x: Var) -> Result<Var> {
        let y = f.conv(&join(&self.prefix, "0"), x, 1, self.pad, true)?;
        f.bn_relu(&join(&self.prefix, "1"), y)
    }
}

/// torchvision BasicBlock(i, o, stride) with an optional 1×1 downsample.
#[derive(Clone, Debug)]
pub struct BasicBlock {
    /// Key prefix.
    pub prefix: String,
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Stride of conv1 and of the downsample.
    pub stride: usize,
}

impl BasicBlock {
    /// A block under `prefix`.
    pub fn new(prefix: &str, cin: usize, cout: usize, stride: usize) -> Self {
        Self {
            prefix: prefix.into(),
            cin,
            cout,
            stride,
        }
    }
    /// Whether it has a downsample branch (stride ≠ 1 or i ≠ o).
    pub fn has_downsample(&self) -> bool {
        self.stride != 1 || self.cin != self.cout
    }
    /// Adds its parameters to `store`.
    pub fn init(&self, store: &mut ParamStore, rng: &mut SplitMix64) {
        let p = &self.prefix;
        init_conv(store, &join(p, "conv1"), self.cout, self.cin, 3, false, rng);
        init_bn(store, &join(p, "bn1"), self.cout);
        init_conv(
            store,
            &join(p, "conv2"),
            self.cout,
            self.cout,
            3,
            false,
            rng,
        );
        init_bn(store, &join(p, "bn2"), self.cout);
        if self.has_downsample() {
            init_conv(
                store,
                &join(p, "downsample.0"),
                self.cout,
                self.cin,
                1,
                false,
                rng,
            );
            init_bn(store, &join(p, "downsample.1"), self.cout);
        }
    }
    /// Forward.
    pub fn forward(&self, f: &mut Forward<'_>, x: Var) -> Result<Var> {
        let p = &self.prefix;
        let o = f.conv(&join(p, "conv1"), x, self.stride, 1, false)?;
        let o = f.bn_relu(&join(p, "bn1"), o)?;
        let o = f.conv(&join(p, "conv2"), o, 1, 1, false)?;
        let o = f.bn(&join(p, "bn2"), o)?;
        let id = if self.has_downsample() {
            let d = f.conv(&join(p, "downsample.0"), x, self.stride, 0, false)?;
            f.bn(&join(p, "downsample.1"), d)?
        } else {
            x
        };
        f.graph.add_relu(o, id)
    }
}

/// The ResNet-UNet of L2M: `with_layer4 = true` is the image segmenter
/// (`resnet_unet`), `false` the map-predictor block (`resnet_unet_block`).
#[derive(Clone, Debug)]
pub struct ResNetUnet {
    /// Key prefix (`unet1`, `unet2` inside the hierarchical model).
    pub prefix: String,
    /// Input channels (not scaled).
    pub n_in: usize,
    /// Output classes (not scaled).
    pub n_out: usize,
    /// Resolved hidden widths.
    pub c: Widths,
    /// Whether the encoder goes down to layer4 (H/32).
    pub with_layer4: bool,
    cbrs: Vec<Cbr>,
    blocks: Vec<Vec<BasicBlock>>,
}

impl ResNetUnet {
    /// Builds the layer list.
    pub fn new(prefix: &str, n_in: usize, n_out: usize, c: Widths, with_layer4: bool) -> Self {
        let k = |n: &str| join(prefix, n);
        let mut cbrs = vec![
            Cbr::new(&k("conv_original_size0"), n_in, c.c64, 3, 1),
            Cbr::new(&k("conv_original_size1"), c.c64, c.c64, 3, 1),
            Cbr::new(&k("layer0_1x1"), c.c64, c.c64, 1, 0),
            Cbr::new(&k("layer1_1x1"), c.c64, c.c64, 1, 0),
            Cbr::new(&k("layer2_1x1"), c.c128, c.c128, 1, 0),
            Cbr::new(&k("layer3_1x1"), c.c256, c.c256, 1, 0),
        ];
        let up2_in = if with_layer4 {
            c.c512 + c.c128
        } else {
            c.c256 + c.c128
        };
        cbrs.extend([
            Cbr::new(&k("conv_up2"), up2_in, c.c256, 3, 1),
            Cbr::new(&k("conv_up1"), c.c256 + c.c64, c.c256, 3, 1),
            Cbr::new(&k("conv_up0"), c.c256 + c.c64, c.c128, 3, 1),
            Cbr::new(&k("conv_original_size2"), c.c128 + c.c64, c.c64, 3, 1),
        ]);
        if with_layer4 {
            cbrs.push(Cbr::new(&k("layer4_1x1"), c.c512, c.c512, 1, 0));
            cbrs.push(Cbr::new(&k("conv_up3"), c.c512 + c.c256, c.c512, 3, 1));
        }
        let mut blocks = vec![
            vec![
                BasicBlock::new(&k("layer1.1.0"), c.c64, c.c64, 1),
                BasicBlock::new(&k("layer1.1.1"), c.c64, c.c64, 1),
            ],
            vec![
                BasicBlock::new(&k("layer2.0"), c.c64, c.c128, 2),
                BasicBlock::new(&k("layer2.1"), c.c128, c.c128, 1),
            ],
            vec![
                BasicBlock::new(&k("layer3.0"), c.c128, c.c256, 2),
                BasicBlock::new(&k("layer3.1"), c.c256, c.c256, 1),
            ],
        ];
        if with_layer4 {
            blocks.push(vec![
                BasicBlock::new(&k("layer4.0"), c.c256, c.c512, 2),
                BasicBlock::new(&k("layer4.1"), c.c512, c.c512, 1),
            ]);
        }
        Self {
            prefix: prefix.into(),
            n_in,
            n_out,
            c,
            with_layer4,
            cbrs,
            blocks,
        }
    }
    fn cbr(&self, name: &str) -> &Cbr {
        let full = join(&self.prefix, name);
        self.cbrs
            .iter()
            .find(|c| c.prefix == full)
            .expect("CBR built in new()")
    }
    /// Adds its parameters to `store`.
    pub fn init(&self, store: &mut ParamStore, rng: &mut SplitMix64) {
        let k = |n: &str| join(&self.prefix, n);
        init_conv(store, &k("layer0.0"), self.c.c64, self.n_in, 7, false, rng);
        init_bn(store, &k("layer0.1"), self.c.c64);
        for stage in &self.blocks {
            for b in stage {
                b.init(store, rng);
            }
        }
        for c in &self.cbrs {
            c.init(store, rng);
        }
        init_conv(store, &k("conv_last"), self.n_out, self.c.c64, 1, true, rng);
    }
    /// Forward: logits [B, n_out, H, W].
    pub fn forward(&self, f: &mut Forward<'_>, x: Var) -> Result<Var> {
        let k = |n: &str| join(&self.prefix, n);
        let [_, c, h, w] = f.graph.value(x).dims4("ResNetUnet input")?;
        let div = if self.with_layer4 { 32 } else { 16 };
        if c != self.n_in || h % div != 0 || w % div != 0 || h == 0 || w == 0 {
            return Err(NnError::Invalid(format!(
                "{}: input {:?} needs {} channels and H, W divisible by {div}",
                if self.prefix.is_empty() {
                    "ResNetUnet"
                } else {
                    &self.prefix
                },
                f.graph.value(x).shape(),
                self.n_in
            )));
        }
        let s = self.cbr("conv_original_size0").forward(f, x)?;
        let s = self.cbr("conv_original_size1").forward(f, s)?;
        // Encoder.
        let l0 = f.conv(&k("layer0.0"), x, 2, 3, false)?;
        let l0 = f.bn_relu(&k("layer0.1"), l0)?;
        let mut t = f.graph.max_pool2d(
            l0,
            PoolParams {
                kernel: 3,
                stride: 2,
                padding: 1,
            },
        )?;
        let mut ls = vec![l0];
        for stage in &self.blocks {
            for b in stage {
                t = b.forward(f, t)?;
            }
            ls.push(t);
        }
        // Decoder.
        let mut d = if self.with_layer4 {
            let a = self.cbr("layer4_1x1").forward(f, ls[4])?;
            let a = f.graph.upsample2x(a)?;
            let b = self.cbr("layer3_1x1").forward(f, ls[3])?;
            let cat = f.graph.concat(a, b)?;
            let u = self.cbr("conv_up3").forward(f, cat)?;
            f.graph.upsample2x(u)?
        } else {
            let a = self.cbr("layer3_1x1").forward(f, ls[3])?;
            f.graph.upsample2x(a)?
        };
        for (skip, lvl, up) in [
            ("layer2_1x1", 2, "conv_up2"),
            ("layer1_1x1", 1, "conv_up1"),
            ("layer0_1x1", 0, "conv_up0"),
        ] {
            let sk = self.cbr(skip).forward(f, ls[lvl])?;
            let cat = f.graph.concat(d, sk)?;
            let u = self.cbr(up).forward(f, cat)?;
            d = f.graph.upsample2x(u)?;
        }
        let cat = f.graph.concat(d, s)?;
        let y = self.cbr("conv_original_size2").forward(f, cat)?;
        f.conv(&k("conv_last"), y, 1, 0, true)
    }
}

/// The two-stage hierarchical map predictor: occupancy UNet, 27→k squeeze of
/// the segmentation (k = 1 in the published code), semantic UNet on
/// cat[occupancy logits, squeeze].
#[derive(Clone, Debug)]
pub struct Hierarchical {
    /// Occupancy classes (3).
    pub n_occ: usize,
    /// Semantic classes (27).
    pub n_sem: usize,
    /// `unet1`: resnet_unet_block(n_occ, n_occ).
    pub unet1: ResNetUnet,
    /// `layer_imgSegm_in`: CBR(n_sem, segm_channels, 1, 0).
    pub squeeze: Cbr,
    /// `unet2`: resnet_unet_block(n_occ + segm_channels, n_sem).
    pub unet2: ResNetUnet,
}

impl Hierarchical {
    /// Builds the model for widths `c`; the segmentation is squeezed to
    /// `segm_channels` channels (1: the published code, §4.4 ⚠D3).
    pub fn new(n_occ: usize, n_sem: usize, segm_channels: usize, c: Widths) -> Self {
        Self {
            n_occ,
            n_sem,
            unet1: ResNetUnet::new("unet1", n_occ, n_occ, c, false),
            squeeze: Cbr::new("layer_imgSegm_in", n_sem, segm_channels, 1, 0),
            unet2: ResNetUnet::new("unet2", n_occ + segm_channels, n_sem, c, false),
        }
    }
    /// Adds its parameters to `store`.
    pub fn init(&self, store: &mut ParamStore, rng: &mut SplitMix64) {
        self.unet1.init(store, rng);
        self.squeeze.init(store, rng);
        self.unet2.init(store, rng);
    }
    /// Forward: (out1 occupancy logits, out2 semantic logits).
    pub fn forward(&self, f: &mut Forward<'_>, occ: Var, segm: Var) -> Result<(Var, Var)> {
        let o1 = self.unet1.forward(f, occ)?;
        let s = self.squeeze.forward(f, segm)?;
        let cat = f.graph.concat(o1, s)?;
        let o2 = self.unet2.forward(f, cat)?;
        Ok((o1, o2))
    }
}
