//! Where the time of one hierarchical training step goes: a delegating
//! backend that accumulates wall time per op family.
//!
//! Run: `cargo bench -p l2m-nn --bench profile_ops -- [width] [--reps N]
//! [--batch N] [--segm-channels C]` (default width 1.0, batch 8, one
//! segmentation channel, 5 timed steps after one warm-up; the figures are
//! means per step; the small preset's members are `0.125 --batch 20
//! --segm-channels 27`). With `RAYON_NUM_THREADS=1` and `=2` the two runs show
//! which op families do not scale with the cores. `--gpu` profiles the
//! wgpu backend (device-resident) instead, waiting for the device after
//! every op so that each kernel's time is its own (that wait adds a little
//! to every op); it names the adapter.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

#[path = "common/args.rs"]
mod args;

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use l2m_nn::backend::*;
use l2m_nn::cpu::CpuBackend;
use l2m_nn::gpu_backend::GpuBackend;
use l2m_nn::model::{Architecture, Model, ModelConfig};
use l2m_nn::optim::{Adam, AdamConfig};
use l2m_nn::rng::SplitMix64;
use l2m_nn::{Labels, Result, Tensor};

#[derive(Debug)]
struct Timed {
    inner: Arc<dyn Backend>,
    /// The wgpu backend when profiling it: waited for after every op.
    gpu: Option<Arc<GpuBackend>>,
    times: Mutex<BTreeMap<&'static str, (f64, usize)>>,
    /// Convolution time by direction and geometry.
    convs: Mutex<BTreeMap<String, (f64, usize)>>,
}

impl Timed {
    fn new(gpu: Option<Arc<GpuBackend>>) -> Self {
        let inner: Arc<dyn Backend> = match &gpu {
            Some(g) => g.clone(),
            None => Arc::new(CpuBackend::new()),
        };
        Self {
            inner,
            gpu,
            times: Mutex::default(),
            convs: Mutex::default(),
        }
    }
    fn wait(&self) {
        if let Some(g) = &self.gpu {
            g.context().synchronize().unwrap();
        }
    }
    fn t<R>(&self, name: &'static str, f: impl FnOnce() -> R) -> R {
        let t0 = Instant::now();
        let r = f();
        self.wait();
        let mut m = self.times.lock().unwrap();
        let e = m.entry(name).or_default();
        e.0 += t0.elapsed().as_secs_f64();
        e.1 += 1;
        r
    }
    fn conv_t<R>(
        &self,
        dir: &str,
        x: &Tensor,
        w: &Tensor,
        p: ConvParams,
        f: impl FnOnce() -> R,
    ) -> R {
        let t0 = Instant::now();
        let r = f();
        self.wait();
        let dt = t0.elapsed().as_secs_f64();
        let (xs, ws) = (x.shape(), w.shape());
        let key = format!(
            "{dir} ci{} co{} {}x{} k{} s{}",
            ws[1], ws[0], xs[2], xs[3], ws[2], p.stride
        );
        let mut m = self.convs.lock().unwrap();
        let e = m.entry(key).or_default();
        e.0 += dt;
        e.1 += 1;
        r
    }
}

impl Backend for Timed {
    fn device(&self) -> Device {
        self.inner.device()
    }
    fn adopt(&self, t: Tensor) -> Tensor {
        self.inner.adopt(t)
    }
    fn conv2d(&self, x: &Tensor, w: &Tensor, b: Option<&Tensor>, p: ConvParams) -> Result<Tensor> {
        self.t("conv2d", || {
            self.conv_t("fwd", x, w, p, || self.inner.conv2d(x, w, b, p))
        })
    }
    fn conv2d_backward(
        &self,
        x: &Tensor,
        w: &Tensor,
        dy: &Tensor,
        p: ConvParams,
        hb: bool,
        nd: bool,
    ) -> Result<ConvGrads> {
        self.t("conv2d_backward", || {
            self.conv_t("bwd", x, w, p, || {
                self.inner.conv2d_backward(x, w, dy, p, hb, nd)
            })
        })
    }
    fn batch_norm_train(
        &self,
        x: &Tensor,
        g: &Tensor,
        b: &Tensor,
        eps: f32,
    ) -> Result<(Tensor, BnBatchStats)> {
        self.t("bn_train", || self.inner.batch_norm_train(x, g, b, eps))
    }
    fn batch_norm_train_backward(
        &self,
        x: &Tensor,
        g: &Tensor,
        s: &BnBatchStats,
        dy: &Tensor,
    ) -> Result<(Tensor, Tensor, Tensor)> {
        self.t("bn_train_backward", || {
            self.inner.batch_norm_train_backward(x, g, s, dy)
        })
    }
    fn batch_norm_eval(
        &self,
        x: &Tensor,
        g: &Tensor,
        b: &Tensor,
        m: &Tensor,
        v: &Tensor,
        eps: f32,
    ) -> Result<Tensor> {
        self.t("bn_eval", || self.inner.batch_norm_eval(x, g, b, m, v, eps))
    }
    fn batch_norm_eval_backward(
        &self,
        x: &Tensor,
        g: &Tensor,
        m: &Tensor,
        v: &Tensor,
        eps: f32,
        dy: &Tensor,
    ) -> Result<(Tensor, Tensor, Tensor)> {
        self.t("bn_eval_backward", || {
            self.inner.batch_norm_eval_backward(x, g, m, v, eps, dy)
        })
    }
    fn relu(&self, x: &Tensor) -> Tensor {
        self.t("relu", || self.inner.relu(x))
    }
    fn relu_backward(&self, x: &Tensor, dy: &Tensor) -> Result<Tensor> {
        self.t("relu_backward", || self.inner.relu_backward(x, dy))
    }
    fn max_pool2d(&self, x: &Tensor, p: PoolParams) -> Result<(Tensor, PoolIndices)> {
        self.t("max_pool", || self.inner.max_pool2d(x, p))
    }
    fn max_pool2d_backward(
        &self,
        s: &[usize],
        a: &PoolIndices,
        dy: &Tensor,
        p: PoolParams,
    ) -> Result<Tensor> {
        self.t("max_pool_backward", || {
            self.inner.max_pool2d_backward(s, a, dy, p)
        })
    }
    fn upsample_bilinear2x(&self, x: &Tensor) -> Result<Tensor> {
        self.t("upsample", || self.inner.upsample_bilinear2x(x))
    }
    fn upsample_bilinear2x_backward(&self, s: &[usize], dy: &Tensor) -> Result<Tensor> {
        self.t("upsample_backward", || {
            self.inner.upsample_bilinear2x_backward(s, dy)
        })
    }
    fn add(&self, a: &Tensor, b: &Tensor) -> Result<Tensor> {
        self.t("add", || self.inner.add(a, b))
    }
    fn batch_norm_relu_train(
        &self,
        x: &Tensor,
        g: &Tensor,
        b: &Tensor,
        eps: f32,
    ) -> Result<(Tensor, BnBatchStats)> {
        self.t("bn_relu_train", || {
            self.inner.batch_norm_relu_train(x, g, b, eps)
        })
    }
    fn add_relu(&self, a: &Tensor, b: &Tensor) -> Result<Tensor> {
        self.t("add_relu", || self.inner.add_relu(a, b))
    }
    fn adam_update_all(&self, items: Vec<AdamItem<'_>>, h: AdamStep) -> Result<()> {
        self.t("adam_all", || self.inner.adam_update_all(items, h))
    }
    fn accumulate(&self, a: &mut Tensor, g: &Tensor) -> Result<()> {
        self.t("accumulate", || self.inner.accumulate(a, g))
    }
    fn scale(&self, x: &Tensor, s: f32) -> Result<Tensor> {
        self.t("scale", || self.inner.scale(x, s))
    }
    fn bn_running_update(&self, r: &mut Tensor, b: &Tensor, m: f32, u: Option<f64>) -> Result<()> {
        self.t("bn_running", || self.inner.bn_running_update(r, b, m, u))
    }
    fn concat_channels(&self, a: &Tensor, b: &Tensor) -> Result<Tensor> {
        self.t("concat", || self.inner.concat_channels(a, b))
    }
    fn split_channels(&self, x: &Tensor, ca: usize) -> Result<(Tensor, Tensor)> {
        self.t("split", || self.inner.split_channels(x, ca))
    }
    fn cross_entropy(&self, z: &Tensor, t: &Labels, o: &CeOptions) -> Result<(Tensor, Tensor)> {
        self.t("cross_entropy", || self.inner.cross_entropy(z, t, o))
    }
    fn adam_update(
        &self,
        p: &mut Tensor,
        g: &Tensor,
        m: &mut Tensor,
        v: &mut Tensor,
        h: AdamStep,
    ) -> Result<()> {
        self.t("adam", || self.inner.adam_update(p, g, m, v, h))
    }
}

fn main() {
    // As in `train_step`: before rayon's pool starts.
    l2m_nn::cpu::alloc::retain_freed_memory();
    let args: Vec<String> = std::env::args().skip(1).collect();
    // `--batch N` (default 8) and `--segm-channels C` (default 1, the
    // published code; the small preset uses 27).
    let flag = |name: &str, default: usize| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .map_or(default, |v| {
                v.parse().expect("--batch and --segm-channels take a count")
            })
    };
    let rest: Vec<String> = args
        .iter()
        .enumerate()
        .filter(|&(i, _)| {
            let named = |j: usize| matches!(args[j].as_str(), "--batch" | "--segm-channels");
            !named(i) && (i == 0 || !named(i - 1)) && args[i] != "--gpu"
        })
        .map(|(_, a)| a.clone())
        .collect();
    let (reps, widths) = args::reps_and_numbers(&rest, 5);
    let w = widths.first().copied().unwrap_or(1.0);
    let (b, s) = (flag("--batch", 8), 64);
    let segm_channels = flag("--segm-channels", 1);
    let mut rng = SplitMix64::new(3);
    let occ = Tensor::new(
        &[b, 3, s, s],
        (0..b * 3 * s * s).map(|_| rng.uniform() as f32).collect(),
    )
    .unwrap();
    let segm = Tensor::new(
        &[b, 27, s, s],
        (0..b * 27 * s * s).map(|_| rng.uniform() as f32).collect(),
    )
    .unwrap();
    let y_occ = Labels::new(
        &[b, s, s],
        (0..b * s * s).map(|_| rng.below(3) as i64).collect(),
    )
    .unwrap();
    let y_sem = Labels::new(
        &[b, s, s],
        (0..b * s * s).map(|_| rng.below(27) as i64).collect(),
    )
    .unwrap();
    let gpu = if args.iter().any(|a| a == "--gpu") {
        let g = GpuBackend::new().expect("--gpu: no wgpu adapter");
        let info = g.context().adapter_info();
        println!(
            "wgpu adapter: {} ({:?}, {:?}, driver {} {})",
            info.name, info.device_type, info.backend, info.driver, info.driver_info
        );
        Some(Arc::new(g))
    } else {
        None
    };
    let timed = Arc::new(Timed::new(gpu));
    let be: Arc<dyn Backend> = timed.clone();
    let cfg = ModelConfig {
        arch: Architecture::Hierarchical {
            n_occ: 3,
            n_sem: 27,
            segm_channels,
        },
        width: w,
    };
    let mut model = Model::new(cfg, 1, be).unwrap();
    let mut opt = Adam::new(AdamConfig::default());
    let inputs = [occ, segm];
    let targets = [y_occ, y_sem];
    model
        .train_step(&inputs, &targets, &CeOptions::default(), &mut opt)
        .unwrap();
    timed.times.lock().unwrap().clear();
    timed.convs.lock().unwrap().clear();
    let t0 = Instant::now();
    for _ in 0..reps {
        model
            .train_step(&inputs, &targets, &CeOptions::default(), &mut opt)
            .unwrap();
    }
    let r = reps as f64;
    let total = t0.elapsed().as_secs_f64() / r;
    let m = timed.times.lock().unwrap();
    let ops: f64 = m.values().map(|v| v.0).sum::<f64>() / r;
    println!(
        "hierarchical w={w}, segm_channels {segm_channels}, batch {b}, {s}x{s}, {} threads, mean of {reps} steps: \
         step {:.1} ms, in backend ops {:.1} ms",
        rayon::current_num_threads(),
        total * 1e3,
        ops * 1e3
    );
    let mut v: Vec<_> = m.iter().collect();
    v.sort_by(|a, b| b.1.0.total_cmp(&a.1.0));
    for (k, (t, n)) in v {
        println!("  {k:<20} {:>9.1} ms  {:>4} calls", t * 1e3 / r, n / reps);
    }
    println!("convolutions by geometry (both stages):");
    let c = timed.convs.lock().unwrap();
    let mut v: Vec<_> = c.iter().collect();
    v.sort_by(|a, b| b.1.0.total_cmp(&a.1.0));
    for (k, (t, n)) in v {
        println!("  {k:<32} {:>9.1} ms  {:>4} calls", t * 1e3 / r, n / reps);
    }
}
