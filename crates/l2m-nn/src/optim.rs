//! Adam (as `torch.optim.Adam`, weight decay 0, no amsgrad) with an
//! exponential learning-rate schedule (as `torch.optim.lr_scheduler.ExponentialLR`).

use std::collections::BTreeMap;

use crate::backend::{AdamItem, AdamStep, Backend};
use crate::error::{NnError, Result};
use crate::params::{ParamKind, ParamStore};
use crate::tensor::Tensor;

/// Adam hyper-parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamConfig {
    /// Initial learning rate (reference: 2e-4).
    pub lr: f32,
    /// β1 (reference: 0.5).
    pub beta1: f32,
    /// β2 (reference: 0.999).
    pub beta2: f32,
    /// ε, added outside the square root (1e-8).
    pub eps: f32,
    /// Factor applied to the learning rate by [`Adam::decay_lr`] (reference: 0.99 per epoch).
    pub lr_decay: f32,
    /// L2 weight decay added to the gradient, as `torch.optim.Adam`'s
    /// `weight_decay` (reference: 0).
    pub weight_decay: f32,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 2e-4,
            beta1: 0.5,
            beta2: 0.999,
            eps: 1e-8,
            lr_decay: 0.99,
            weight_decay: 0.0,
        }
    }
}

#[derive(Clone, Debug)]
struct Moments {
    m: Tensor,
    v: Tensor,
    t: u64,
}

/// The Adam optimiser with per-parameter moments, keyed by parameter name.
#[derive(Clone, Debug)]
pub struct Adam {
    cfg: AdamConfig,
    lr: f32,
    state: BTreeMap<String, Moments>,
}

impl Adam {
    /// A fresh optimiser (m = v = 0).
    pub fn new(cfg: AdamConfig) -> Self {
        Self {
            cfg,
            lr: cfg.lr,
            state: BTreeMap::new(),
        }
    }
    /// The current learning rate.
    pub fn lr(&self) -> f32 {
        self.lr
    }
    /// The configuration.
    pub fn config(&self) -> &AdamConfig {
        &self.cfg
    }
    /// Steps taken for parameter `name` (0 if never updated).
    pub fn steps(&self, name: &str) -> u64 {
        self.state.get(name).map_or(0, |m| m.t)
    }
    /// One exponential-decay step of the learning rate: lr ← lr · `lr_decay`.
    pub fn decay_lr(&mut self) {
        self.lr *= self.cfg.lr_decay;
    }
    /// Updates every trainable entry of `params` that has a gradient in `grads`
    /// (entries without one are skipped, as PyTorch skips `grad = None`).
    /// A gradient for an unknown or non-trainable name, or of the wrong shape, is an error.
    pub fn step(
        &mut self,
        backend: &dyn Backend,
        params: &mut ParamStore,
        grads: &BTreeMap<String, Tensor>,
    ) -> Result<()> {
        for name in grads.keys() {
            match params.kind(name) {
                Some(ParamKind::Trainable) => {}
                Some(ParamKind::Buffer) => {
                    return Err(NnError::Invalid(format!(
                        "adam: `{name}` is a buffer, not trainable"
                    )));
                }
                None => {
                    return Err(NnError::Invalid(format!(
                        "adam: gradient for unknown parameter `{name}`"
                    )));
                }
            }
        }
        for name in grads.keys() {
            let p = params.get_mut(name)?;
            let st = self.state.entry(name.clone()).or_insert_with(|| Moments {
                m: Tensor::zeros(p.shape()),
                v: Tensor::zeros(p.shape()),
                t: 0,
            });
            st.t += 1;
        }
        let moments = self
            .state
            .iter_mut()
            .filter(|(k, _)| grads.contains_key(*k));
        let tensors = params.iter_mut().filter(|(k, _, _)| grads.contains_key(*k));
        let items: Vec<AdamItem<'_>> = tensors
            .zip(moments)
            .map(|((k, p, _), (km, st))| {
                debug_assert_eq!(k, km.as_str());
                AdamItem {
                    p,
                    g: &grads[km],
                    m: &mut st.m,
                    v: &mut st.v,
                    t: st.t,
                }
            })
            .collect();
        let cfg = self.cfg;
        let h = AdamStep {
            lr: self.lr,
            beta1: cfg.beta1,
            beta2: cfg.beta2,
            eps: cfg.eps,
            t: 1,
            weight_decay: cfg.weight_decay,
        };
        backend.adam_update_all(items, h)?;
        Ok(())
    }
}
