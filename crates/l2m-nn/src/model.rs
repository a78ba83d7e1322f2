//! Whole models built from a [`ModelConfig`]: forward (train/eval), loss,
//! backward, optimiser step, checkpoints. This is the API the training and
//! ensemble code uses.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use crate::autograd::{Graph, Var};
use crate::backend::{Backend, CeOptions};
use crate::error::{NnError, Result};
use crate::modules::{Forward, Hierarchical, ResNetUnet, Widths};
use crate::optim::Adam;
use crate::params::ParamStore;
use crate::rng::SplitMix64;
use crate::tensor::{Labels, Tensor};

/// Which network.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Architecture {
    /// The image segmenter (`resnet_unet`, encoder to layer4); input H, W divisible by 32.
    ResnetUnet {
        /// Input channels.
        n_in: usize,
        /// Output classes.
        n_out: usize,
    },
    /// A map-predictor stage (`resnet_unet_block`, encoder to layer3); H, W divisible by 16.
    ResnetUnetBlock {
        /// Input channels.
        n_in: usize,
        /// Output classes.
        n_out: usize,
    },
    /// The two-stage map predictor (`hierarchical`): inputs occ and segm.
    Hierarchical {
        /// Occupancy classes (3).
        n_occ: usize,
        /// Semantic classes (27).
        n_sem: usize,
        /// Channels the 1 × 1 squeeze of the projected segmentation gives
        /// the semantic stage: 1 in the published code (⚠D3; the paper
        /// feeds all 27), more widens that bottleneck.
        segm_channels: usize,
    },
}

/// A network and its width factor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelConfig {
    /// The network.
    pub arch: Architecture,
    /// Width factor w: hidden channel counts c become max(1, round(c·w)).
    pub width: f64,
}

#[derive(Clone, Debug)]
enum Net {
    Unet(ResNetUnet),
    Hier(Hierarchical),
}

/// A model: its layers, its parameters and the backend it runs on.
#[derive(Debug)]
pub struct Model {
    config: ModelConfig,
    net: Net,
    params: ParamStore,
    backend: Arc<dyn Backend>,
}

impl Model {
    /// Builds the model with PyTorch's default initialisation drawn from `seed`
    /// (conv weights and biases U(±1/√fan_in); BN γ = 1, β = 0, statistics 0 / 1).
    pub fn new(config: ModelConfig, seed: u64, backend: Arc<dyn Backend>) -> Result<Self> {
        if !(config.width.is_finite() && config.width > 0.0) {
            return Err(NnError::Invalid(format!(
                "model width {} must be positive",
                config.width
            )));
        }
        let c = Widths::new(config.width);
        let net = match config.arch {
            Architecture::ResnetUnet { n_in, n_out } => {
                Net::Unet(ResNetUnet::new("", n_in, n_out, c, true))
            }
            Architecture::ResnetUnetBlock { n_in, n_out } => {
                Net::Unet(ResNetUnet::new("", n_in, n_out, c, false))
            }
            Architecture::Hierarchical {
                n_occ,
                n_sem,
                segm_channels,
            } => {
                if segm_channels == 0 {
                    return Err(NnError::Invalid(
                        "hierarchical model: segm_channels must be at least 1".into(),
                    ));
                }
                Net::Hier(Hierarchical::new(n_occ, n_sem, segm_channels, c))
            }
        };
        let mut params = ParamStore::new();
        let mut rng = SplitMix64::new(seed);
        match &net {
            Net::Unet(u) => u.init(&mut params, &mut rng),
            Net::Hier(h) => h.init(&mut params, &mut rng),
        }
        Ok(Self {
            config,
            net,
            params,
            backend,
        })
    }
    /// Builds the model for `config` and loads its parameters from a
    /// checkpoint (every name and shape checked; unknown extra tensors are an error).
    pub fn from_checkpoint(
        config: ModelConfig,
        path: &Path,
        backend: Arc<dyn Backend>,
    ) -> Result<Self> {
        let mut m = Self::new(config, 0, backend)?;
        m.load(path, true)?;
        Ok(m)
    }
    /// The configuration.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }
    /// The backend.
    pub fn backend(&self) -> &Arc<dyn Backend> {
        &self.backend
    }
    /// Parameters and buffers by state-dict name.
    pub fn params(&self) -> &ParamStore {
        &self.params
    }
    /// Mutable parameters and buffers.
    pub fn params_mut(&mut self) -> &mut ParamStore {
        &mut self.params
    }
    /// Number of inputs `forward` takes (1, or 2 for the hierarchical model: occ, segm).
    pub fn n_inputs(&self) -> usize {
        match self.net {
            Net::Unet(_) => 1,
            Net::Hier(_) => 2,
        }
    }
    /// Output names in the fixtures' vocabulary (`logits`, or `out1`, `out2`).
    pub fn output_names(&self) -> &'static [&'static str] {
        match self.net {
            Net::Unet(_) => &["logits"],
            Net::Hier(_) => &["out1", "out2"],
        }
    }
    /// Input names in the fixtures' vocabulary (`x`, or `occ`, `segm`).
    pub fn input_names(&self) -> &'static [&'static str] {
        match self.net {
            Net::Unet(_) => &["x"],
            Net::Hier(_) => &["occ", "segm"],
        }
    }
    /// Records the forward pass on `graph`. In train mode BN uses batch
    /// statistics and updates the running statistics of this model.
    pub fn forward(&mut self, graph: &mut Graph, inputs: &[Var], train: bool) -> Result<Vec<Var>> {
        if inputs.len() != self.n_inputs() {
            return Err(NnError::Invalid(format!(
                "model takes {} inputs, got {}",
                self.n_inputs(),
                inputs.len()
            )));
        }
        // Parameters live in the backend's store (a no-op once they do, as
        // after the first step on a device, or always on the CPU).
        for (_, t, _) in self.params.iter_mut() {
            let v = std::mem::replace(t, Tensor::zeros(&[0]));
            *t = self.backend.adopt(v);
        }
        let mut f = Forward {
            graph,
            params: &mut self.params,
            train,
        };
        match &self.net {
            Net::Unet(u) => Ok(vec![u.forward(&mut f, inputs[0])?]),
            Net::Hier(h) => {
                let (a, b) = h.forward(&mut f, inputs[0], inputs[1])?;
                Ok(vec![a, b])
            }
        }
    }
    /// The training loss: the sum over outputs of the mean cross-entropy
    /// against the matching target (class weights / ignore index in `opts`,
    /// the same for every output).
    pub fn loss(
        &self,
        graph: &mut Graph,
        outputs: &[Var],
        targets: &[Labels],
        opts: &CeOptions,
    ) -> Result<Var> {
        self.loss_per_output(graph, outputs, targets, std::slice::from_ref(opts))
    }
    /// [`Model::loss`] with options per output: `opts` holds one entry for
    /// every output (e.g. 3-class weights for the occupancy head and 27-class
    /// weights for the semantic head), or a single entry used for all.
    pub fn loss_per_output(
        &self,
        graph: &mut Graph,
        outputs: &[Var],
        targets: &[Labels],
        opts: &[CeOptions],
    ) -> Result<Var> {
        if outputs.len() != targets.len() || outputs.is_empty() {
            return Err(NnError::Invalid(format!(
                "loss: {} outputs but {} targets",
                outputs.len(),
                targets.len()
            )));
        }
        if opts.len() != 1 && opts.len() != outputs.len() {
            return Err(NnError::Invalid(format!(
                "loss: {} loss options for {} outputs; expected 1 or {}",
                opts.len(),
                outputs.len(),
                outputs.len()
            )));
        }
        let opt = |i: usize| &opts[i.min(opts.len() - 1)];
        let mut total = graph.cross_entropy(outputs[0], &targets[0], opt(0))?;
        for (i, (o, t)) in outputs.iter().zip(targets).enumerate().skip(1) {
            let l = graph.cross_entropy(*o, t, opt(i))?;
            total = graph.add(total, l)?;
        }
        Ok(total)
    }
    /// Forward, loss, backward: returns the loss, the outputs and the
    /// gradient of every trainable parameter by name.
    pub fn forward_backward(
        &mut self,
        inputs: &[Tensor],
        targets: &[Labels],
        opts: &CeOptions,
    ) -> Result<(f64, Vec<Tensor>, BTreeMap<String, Tensor>)> {
        self.forward_backward_per_output(inputs, targets, std::slice::from_ref(opts))
    }
    /// [`Model::forward_backward`] with loss options per output
    /// ([`Model::loss_per_output`]).
    pub fn forward_backward_per_output(
        &mut self,
        inputs: &[Tensor],
        targets: &[Labels],
        opts: &[CeOptions],
    ) -> Result<(f64, Vec<Tensor>, BTreeMap<String, Tensor>)> {
        let mut g = Graph::new(self.backend.clone());
        let vars: Vec<Var> = inputs.iter().map(|t| g.input(t.clone())).collect();
        let outs = self.forward(&mut g, &vars, true)?;
        let loss = self.loss_per_output(&mut g, &outs, targets, opts)?;
        // The step's one read-back on a device backend.
        let lv = g.value(loss).try_data()?[0] as f64;
        let grads = g.backward(loss)?.named(&g);
        let outs = outs.iter().map(|&o| g.value(o).clone()).collect();
        Ok((lv, outs, grads))
    }
    /// One training step (train-mode forward, loss, backward, Adam update); returns the loss.
    pub fn train_step(
        &mut self,
        inputs: &[Tensor],
        targets: &[Labels],
        opts: &CeOptions,
        opt: &mut Adam,
    ) -> Result<f64> {
        on_pool(|| {
            let (loss, _, grads) = self.forward_backward(inputs, targets, opts)?;
            let backend = self.backend.clone();
            opt.step(backend.as_ref(), &mut self.params, &grads)?;
            Ok(loss)
        })
    }
    /// Eval-mode forward (running statistics, nothing updated): the raw logits.
    pub fn predict(&mut self, inputs: &[Tensor]) -> Result<Vec<Tensor>> {
        on_pool(|| {
            let mut g = Graph::new(self.backend.clone());
            let vars: Vec<Var> = inputs.iter().map(|t| g.input(t.clone())).collect();
            let outs = self.forward(&mut g, &vars, false)?;
            Ok(outs.iter().map(|&o| g.value(o).clone()).collect())
        })
    }
    /// Eval-mode class probabilities: the softmax over classes of each output
    /// (for the hierarchical model: occupancy, then semantic probabilities).
    pub fn predict_probs(&mut self, inputs: &[Tensor]) -> Result<Vec<Tensor>> {
        self.predict(inputs)?
            .iter()
            .map(Tensor::softmax_dim1)
            .collect()
    }
    /// Saves every parameter and buffer under its state-dict name.
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut meta = BTreeMap::new();
        meta.insert("format".to_string(), "l2m-nn state dict".to_string());
        meta.insert("width".to_string(), self.config.width.to_string());
        meta.insert("arch".to_string(), format!("{:?}", self.config.arch));
        self.params.save_safetensors(path, Some(meta))
    }
    /// Loads a checkpoint (ours or a PyTorch state dict with these names);
    /// checks every name and shape and reports the first missing or wrong one.
    /// Unknown extra tensors are an error with `strict`.
    pub fn load(&mut self, path: &Path, strict: bool) -> Result<()> {
        self.params.load_safetensors(path, strict)
    }
}

/// Runs `f` on a worker of rayon's pool (directly when already on one). The
/// ops of a step then hand their second half to the other worker, which is
/// usually still spinning from the op before, instead of waking the pool
/// from outside and putting the calling thread to sleep for every op (a
/// futex round trip per op, measured as 5-16 % of a step's CPU samples).
/// The work split is unchanged, so results are too.
/// Inside [`crate::sequential`], `f` runs on the calling thread.
fn on_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    if crate::cpu::gemm::is_sequential() {
        f()
    } else {
        rayon::scope(|_| f())
    }
}
