//! Reverse-mode automatic differentiation: a [`Graph`] records every op
//! applied to [`Var`]s (the tape), keeps the values each backward rule needs,
//! and [`Graph::backward`] walks the tape in reverse, calling the backend's
//! backward kernels and adding up gradients of values used more than once.

use std::collections::BTreeMap;
use std::sync::Arc;

use crate::backend::{Backend, BnBatchStats, CeOptions, ConvParams, PoolIndices, PoolParams};
use crate::error::{NnError, Result};
use crate::tensor::{Labels, Tensor, check_same};

/// A handle to a value recorded in a [`Graph`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Var(usize);

#[derive(Debug)]
enum Op {
    Leaf,
    Conv {
        x: Var,
        w: Var,
        b: Option<Var>,
        p: ConvParams,
    },
    /// Batch norm with batch statistics; `relu`: followed by a ReLU (one op).
    BnTrain {
        x: Var,
        gamma: Var,
        beta: Var,
        stats: BnBatchStats,
        relu: bool,
    },
    BnEval {
        x: Var,
        gamma: Var,
        beta: Var,
        mean: Tensor,
        var: Tensor,
        eps: f32,
        relu: bool,
    },
    Relu {
        x: Var,
    },
    MaxPool {
        x: Var,
        argmax: PoolIndices,
        p: PoolParams,
    },
    /// a + b; `relu`: max(a + b, 0) (one op).
    Add {
        a: Var,
        b: Var,
        relu: bool,
    },
    Concat {
        a: Var,
        b: Var,
        ca: usize,
    },
    Upsample {
        x: Var,
    },
    CrossEntropy {
        logits: Var,
        dlogits: Tensor,
    },
}

#[derive(Debug)]
struct Node {
    value: Tensor,
    op: Op,
    needs_grad: bool,
}

/// The tape of one forward pass. Parameters are bound by name
/// ([`Graph::param`]) so gradients can be read back by name.
#[derive(Debug)]
pub struct Graph {
    backend: Arc<dyn Backend>,
    nodes: Vec<Node>,
    params: BTreeMap<String, Var>,
}

/// Gradients from one backward pass, indexed by [`Var`].
#[derive(Debug)]
pub struct Gradients {
    grads: Vec<Option<Tensor>>,
    params: BTreeMap<String, Var>,
}

impl Gradients {
    /// dL/dv, or `None` when `v` does not influence the loss or needs no gradient.
    pub fn get(&self, v: Var) -> Option<&Tensor> {
        self.grads.get(v.0).and_then(|g| g.as_ref())
    }
    /// Takes dL/dv out.
    pub fn take(&mut self, v: Var) -> Option<Tensor> {
        self.grads.get_mut(v.0).and_then(|g| g.take())
    }
    /// Gradients of every bound parameter, by name (zeros for a parameter that
    /// was bound but did not influence the loss).
    pub fn named(mut self, graph: &Graph) -> BTreeMap<String, Tensor> {
        let params = std::mem::take(&mut self.params);
        params
            .into_iter()
            .map(|(name, v)| {
                let g = self
                    .take(v)
                    .unwrap_or_else(|| Tensor::zeros(graph.value(v).shape()));
                (name, g)
            })
            .collect()
    }
}

impl Graph {
    /// An empty tape running on `backend`.
    pub fn new(backend: Arc<dyn Backend>) -> Self {
        Self {
            backend,
            nodes: Vec::new(),
            params: BTreeMap::new(),
        }
    }
    /// The backend the ops run on.
    pub fn backend(&self) -> &Arc<dyn Backend> {
        &self.backend
    }
    /// Number of recorded values.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }
    /// True when nothing is recorded.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }
    fn push(&mut self, value: Tensor, op: Op, needs_grad: bool) -> Var {
        self.nodes.push(Node {
            value,
            op,
            needs_grad,
        });
        Var(self.nodes.len() - 1)
    }
    fn ng(&self, v: Var) -> bool {
        self.nodes[v.0].needs_grad
    }
    /// The value of `v`.
    pub fn value(&self, v: Var) -> &Tensor {
        &self.nodes[v.0].value
    }
    /// A leaf; `requires_grad` decides whether its gradient is computed.
    /// The value moves into the backend's store once here
    /// ([`Backend::adopt`]), not at every op that reads it.
    pub fn leaf(&mut self, t: Tensor, requires_grad: bool) -> Var {
        let t = self.backend.adopt(t);
        self.push(t, Op::Leaf, requires_grad)
    }
    /// A leaf without gradient (data).
    pub fn input(&mut self, t: Tensor) -> Var {
        self.leaf(t, false)
    }
    /// Binds a trainable parameter by name (once per graph; later calls
    /// return the same [`Var`]).
    pub fn param(&mut self, name: &str, value: &Tensor) -> Var {
        if let Some(&v) = self.params.get(name) {
            return v;
        }
        let v = self.leaf(value.clone(), true);
        self.params.insert(name.to_string(), v);
        v
    }
    /// The parameters bound so far, by name.
    pub fn bound_params(&self) -> &BTreeMap<String, Var> {
        &self.params
    }
    /// 2-d cross-correlation, optional bias.
    pub fn conv2d(&mut self, x: Var, w: Var, b: Option<Var>, p: ConvParams) -> Result<Var> {
        let y = self
            .backend
            .conv2d(self.value(x), self.value(w), b.map(|b| self.value(b)), p)?;
        let ng = self.ng(x) || self.ng(w) || b.is_some_and(|b| self.ng(b));
        Ok(self.push(y, Op::Conv { x, w, b, p }, ng))
    }
    /// Train-mode batch norm; returns the output and the batch statistics
    /// (the caller updates running statistics from them).
    pub fn batch_norm_train(
        &mut self,
        x: Var,
        gamma: Var,
        beta: Var,
        eps: f32,
    ) -> Result<(Var, BnBatchStats)> {
        self.bn_train(x, gamma, beta, eps, false)
    }
    /// Train-mode batch norm followed by a ReLU, as one op (one kernel on
    /// the wgpu backend; the same values as the two ops on the CPU).
    pub fn batch_norm_relu_train(
        &mut self,
        x: Var,
        gamma: Var,
        beta: Var,
        eps: f32,
    ) -> Result<(Var, BnBatchStats)> {
        self.bn_train(x, gamma, beta, eps, true)
    }
    fn bn_train(
        &mut self,
        x: Var,
        gamma: Var,
        beta: Var,
        eps: f32,
        relu: bool,
    ) -> Result<(Var, BnBatchStats)> {
        let (xv, gv, bv) = (self.value(x), self.value(gamma), self.value(beta));
        let (y, stats) = if relu {
            self.backend.batch_norm_relu_train(xv, gv, bv, eps)?
        } else {
            self.backend.batch_norm_train(xv, gv, bv, eps)?
        };
        let ng = self.ng(x) || self.ng(gamma) || self.ng(beta);
        let out = self.push(
            y,
            Op::BnTrain {
                x,
                gamma,
                beta,
                stats: stats.clone(),
                relu,
            },
            ng,
        );
        Ok((out, stats))
    }
    /// Eval-mode batch norm with the given running statistics.
    pub fn batch_norm_eval(
        &mut self,
        x: Var,
        gamma: Var,
        beta: Var,
        mean: &Tensor,
        var: &Tensor,
        eps: f32,
    ) -> Result<Var> {
        self.bn_eval(x, gamma, beta, [mean, var], eps, false)
    }
    /// Eval-mode batch norm followed by a ReLU, as one op.
    pub fn batch_norm_relu_eval(
        &mut self,
        x: Var,
        gamma: Var,
        beta: Var,
        mean: &Tensor,
        var: &Tensor,
        eps: f32,
    ) -> Result<Var> {
        self.bn_eval(x, gamma, beta, [mean, var], eps, true)
    }
    fn bn_eval(
        &mut self,
        x: Var,
        gamma: Var,
        beta: Var,
        [mean, var]: [&Tensor; 2],
        eps: f32,
        relu: bool,
    ) -> Result<Var> {
        let (xv, gv, bv) = (self.value(x), self.value(gamma), self.value(beta));
        let y = if relu {
            self.backend
                .batch_norm_relu_eval(xv, gv, bv, mean, var, eps)?
        } else {
            self.backend.batch_norm_eval(xv, gv, bv, mean, var, eps)?
        };
        let ng = self.ng(x) || self.ng(gamma) || self.ng(beta);
        Ok(self.push(
            y,
            Op::BnEval {
                x,
                gamma,
                beta,
                mean: mean.clone(),
                var: var.clone(),
                eps,
                relu,
            },
            ng,
        ))
    }
    /// max(x, 0).
    pub fn relu(&mut self, x: Var) -> Var {
        let y = self.backend.relu(self.value(x));
        let ng = self.ng(x);
        self.push(y, Op::Relu { x }, ng)
    }
    /// Max pool (−∞ padding).
    pub fn max_pool2d(&mut self, x: Var, p: PoolParams) -> Result<Var> {
        let (y, argmax) = self.backend.max_pool2d(self.value(x), p)?;
        let ng = self.ng(x);
        Ok(self.push(y, Op::MaxPool { x, argmax, p }, ng))
    }
    /// a + b.
    pub fn add(&mut self, a: Var, b: Var) -> Result<Var> {
        let y = self.backend.add(self.value(a), self.value(b))?;
        let ng = self.ng(a) || self.ng(b);
        Ok(self.push(y, Op::Add { a, b, relu: false }, ng))
    }
    /// max(a + b, 0), as one op (a residual block's add and ReLU).
    pub fn add_relu(&mut self, a: Var, b: Var) -> Result<Var> {
        let y = self.backend.add_relu(self.value(a), self.value(b))?;
        let ng = self.ng(a) || self.ng(b);
        Ok(self.push(y, Op::Add { a, b, relu: true }, ng))
    }
    /// Channel concatenation, `a` first.
    pub fn concat(&mut self, a: Var, b: Var) -> Result<Var> {
        let y = self.backend.concat_channels(self.value(a), self.value(b))?;
        let ca = self.value(a).shape()[1];
        let ng = self.ng(a) || self.ng(b);
        Ok(self.push(y, Op::Concat { a, b, ca }, ng))
    }
    /// Bilinear ×2 upsampling, align_corners = true.
    pub fn upsample2x(&mut self, x: Var) -> Result<Var> {
        let y = self.backend.upsample_bilinear2x(self.value(x))?;
        let ng = self.ng(x);
        Ok(self.push(y, Op::Upsample { x }, ng))
    }
    /// Mean softmax cross-entropy; the result is a shape-[1] loss.
    pub fn cross_entropy(&mut self, logits: Var, target: &Labels, opts: &CeOptions) -> Result<Var> {
        let (loss, dlogits) = self
            .backend
            .cross_entropy(self.value(logits), target, opts)?;
        let ng = self.ng(logits);
        Ok(self.push(loss, Op::CrossEntropy { logits, dlogits }, ng))
    }

    /// Backward pass from a loss of shape [1] (seed dL/dloss = 1).
    pub fn backward(&self, loss: Var) -> Result<Gradients> {
        let shape = self.value(loss).shape().to_vec();
        if shape.iter().product::<usize>() != 1 {
            return Err(NnError::Invalid(format!(
                "backward: loss must have one element, has shape {shape:?}"
            )));
        }
        self.backward_with(loss, Tensor::full(&shape, 1.0))
    }

    /// Backward pass with an explicit upstream gradient dL/d`root` (so
    /// L = Σ root ⊙ seed).
    pub fn backward_with(&self, root: Var, seed: Tensor) -> Result<Gradients> {
        check_same(self.value(root).shape(), seed.shape(), "backward seed")?;
        let be = &self.backend;
        let mut grads: Vec<Option<Tensor>> = (0..self.nodes.len()).map(|_| None).collect();
        grads[root.0] = Some(seed);
        let acc = |grads: &mut [Option<Tensor>], v: Var, g: Tensor| -> Result<()> {
            match &mut grads[v.0] {
                Some(e) => be.accumulate(e, &g),
                slot @ None => {
                    *slot = Some(g);
                    Ok(())
                }
            }
        };
        for i in (0..=root.0).rev() {
            let node = &self.nodes[i];
            if !node.needs_grad || matches!(node.op, Op::Leaf) {
                continue;
            }
            let Some(mut g) = grads[i].take() else {
                continue;
            };
            // A fused ReLU first: the gradient passes where the output is
            // positive (exactly where its input was, as relu_backward's).
            if matches!(
                node.op,
                Op::BnTrain { relu: true, .. }
                    | Op::BnEval { relu: true, .. }
                    | Op::Add { relu: true, .. }
            ) {
                g = be.relu_backward(&node.value, &g)?;
            }
            match &node.op {
                Op::Leaf => {}
                Op::Conv { x, w, b, p } => {
                    let r = be.conv2d_backward(
                        self.value(*x),
                        self.value(*w),
                        &g,
                        *p,
                        b.is_some(),
                        self.ng(*x),
                    )?;
                    if let Some(dx) = r.dx {
                        acc(&mut grads, *x, dx)?;
                    }
                    if self.ng(*w) {
                        acc(&mut grads, *w, r.dw)?;
                    }
                    if let (Some(b), Some(db)) = (b, r.db)
                        && self.ng(*b)
                    {
                        acc(&mut grads, *b, db)?;
                    }
                }
                Op::BnTrain {
                    x,
                    gamma,
                    beta,
                    stats,
                    ..
                } => {
                    let (dx, dg, db) = be.batch_norm_train_backward(
                        self.value(*x),
                        self.value(*gamma),
                        stats,
                        &g,
                    )?;
                    self.acc3(&mut grads, [*x, *gamma, *beta], [dx, dg, db], acc)?;
                }
                Op::BnEval {
                    x,
                    gamma,
                    beta,
                    mean,
                    var,
                    eps,
                    ..
                } => {
                    let (dx, dg, db) = be.batch_norm_eval_backward(
                        self.value(*x),
                        self.value(*gamma),
                        mean,
                        var,
                        *eps,
                        &g,
                    )?;
                    self.acc3(&mut grads, [*x, *gamma, *beta], [dx, dg, db], acc)?;
                }
                Op::Relu { x } => acc(&mut grads, *x, be.relu_backward(self.value(*x), &g)?)?,
                Op::MaxPool { x, argmax, p } => acc(
                    &mut grads,
                    *x,
                    be.max_pool2d_backward(self.value(*x).shape(), argmax, &g, *p)?,
                )?,
                Op::Add { a, b, .. } => {
                    if self.ng(*a) && self.ng(*b) {
                        acc(&mut grads, *a, g.clone())?;
                        acc(&mut grads, *b, g)?;
                    } else if self.ng(*a) {
                        acc(&mut grads, *a, g)?;
                    } else if self.ng(*b) {
                        acc(&mut grads, *b, g)?;
                    }
                }
                Op::Concat { a, b, ca } => {
                    let (ga, gb) = be.split_channels(&g, *ca)?;
                    if self.ng(*a) {
                        acc(&mut grads, *a, ga)?;
                    }
                    if self.ng(*b) {
                        acc(&mut grads, *b, gb)?;
                    }
                }
                Op::Upsample { x } => acc(
                    &mut grads,
                    *x,
                    be.upsample_bilinear2x_backward(self.value(*x).shape(), &g)?,
                )?,
                Op::CrossEntropy { logits, dlogits } => {
                    // The seed is a host scalar (1 or a loss scale) unless a
                    // caller seeds with a device tensor: then it is read back.
                    let s = g.try_data()?[0];
                    let d = if s == 1.0 {
                        dlogits.clone()
                    } else {
                        be.scale(dlogits, s)?
                    };
                    acc(&mut grads, *logits, d)?;
                }
            }
        }
        // Intermediate gradients were consumed above; leaves keep theirs.
        Ok(Gradients {
            grads,
            params: self.params.clone(),
        })
    }

    fn acc3(
        &self,
        grads: &mut [Option<Tensor>],
        vars: [Var; 3],
        gs: [Tensor; 3],
        acc: impl Fn(&mut [Option<Tensor>], Var, Tensor) -> Result<()>,
    ) -> Result<()> {
        for (v, g) in vars.into_iter().zip(gs) {
            if self.ng(v) {
                acc(grads, v, g)?;
            }
        }
        Ok(())
    }
}
