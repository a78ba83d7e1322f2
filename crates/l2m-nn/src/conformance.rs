//! Conformance against the PyTorch fixtures of `datasets/fixtures/` (format in
//! its README): [`run_fixture`] reads a fixture, recomputes every expected
//! key with our code, writes them to a safetensors file and compares them
//! with the fixture using the README's tolerance rule ([`compare`]).
//!
//! What is computed, per the README: one train-mode forward from `param.*`
//! (giving `out.*` and `buffer_after.*`), the loss (`out.loss`), one backward
//! pass (`grad.*`, `grad.input.*`; driven by the loss for models and
//! `cross_entropy`, by `input.dy` for the other ops), a separate eval-mode
//! forward from the initial `param.*` (`out_eval.*`), and one Adam step from
//! `param.*` fed the **fixture's** `grad.*` (`adam1.*`; `adam1..3` for `op_adam`).

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use safetensors::SafeTensors;
use safetensors::tensor::Dtype;

use crate::autograd::{Graph, Var};
use crate::backend::{Backend, CeOptions, Device, PoolParams, backend_for};
use crate::error::{NnError, Result};
use crate::model::{Architecture, Model, ModelConfig};
use crate::modules::{BN_EPS, BN_MOMENTUM, BasicBlock, Cbr, Forward, init_bn, init_conv};
use crate::optim::{Adam, AdamConfig};
use crate::params::{
    ParamKind, ParamStore, read_file, st_err, view_to_labels, view_to_tensor, write_safetensors,
};
use crate::rng::SplitMix64;
use crate::tensor::{Labels, Tensor};

/// A fixture file in memory.
#[derive(Clone, Debug)]
pub struct Fixture {
    /// The file it came from.
    pub path: String,
    /// `__metadata__`.
    pub metadata: BTreeMap<String, String>,
    /// Every F32/F64 tensor by name.
    pub tensors: BTreeMap<String, Tensor>,
    /// Every I64 tensor (targets) by name.
    pub labels: BTreeMap<String, Labels>,
}

impl Fixture {
    /// Reads a fixture (or any safetensors file of f32/f64/i64 tensors).
    pub fn load(path: &Path) -> Result<Self> {
        let file = path.display().to_string();
        let bytes = read_file(path)?;
        let (_, header) = SafeTensors::read_metadata(&bytes).map_err(|e| st_err(&file, e))?;
        let metadata: BTreeMap<String, String> = header
            .metadata()
            .as_ref()
            .map(|m| m.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
            .unwrap_or_default();
        let st = SafeTensors::deserialize(&bytes)
            .map_err(|e| crate::params::st_read_err(&file, &bytes, e))?;
        let (mut tensors, mut labels) = (BTreeMap::new(), BTreeMap::new());
        for (name, view) in st.tensors() {
            if view.dtype() == Dtype::I64 {
                labels.insert(name.clone(), view_to_labels(&file, &name, &view)?);
            } else {
                tensors.insert(name.clone(), view_to_tensor(&file, &name, &view)?);
            }
        }
        Ok(Self {
            path: file,
            metadata,
            tensors,
            labels,
        })
    }
    fn meta(&self, key: &str) -> Result<&str> {
        self.metadata
            .get(key)
            .map(String::as_str)
            .ok_or_else(|| NnError::Metadata {
                file: self.path.clone(),
                key: key.into(),
                problem: "missing".into(),
            })
    }
    fn meta_parse<T: std::str::FromStr>(&self, key: &str) -> Result<T> {
        let v = self.meta(key)?;
        v.parse().map_err(|_| NnError::Metadata {
            file: self.path.clone(),
            key: key.into(),
            problem: format!("cannot parse `{v}`"),
        })
    }
    fn meta_or<T: std::str::FromStr>(&self, key: &str, default: T) -> Result<T> {
        if self.metadata.contains_key(key) {
            self.meta_parse(key)
        } else {
            Ok(default)
        }
    }
    fn tensor(&self, name: &str) -> Result<&Tensor> {
        self.tensors
            .get(name)
            .ok_or_else(|| NnError::MissingTensor {
                file: self.path.clone(),
                name: name.into(),
                expected: vec![],
            })
    }
    fn label(&self, name: &str) -> Result<&Labels> {
        self.labels.get(name).ok_or_else(|| NnError::MissingTensor {
            file: self.path.clone(),
            name: name.into(),
            expected: vec![],
        })
    }
    /// The expected keys (README §3): `out.`, `out_eval.`, `grad.`, `buffer_after.`, `adam<digits>.`.
    pub fn expected_keys(&self) -> Vec<String> {
        self.tensors
            .keys()
            .filter(|k| group_of(k).is_some())
            .cloned()
            .collect()
    }
}

/// The comparison group of an expected key, or `None` for inputs.
pub fn group_of(key: &str) -> Option<Group> {
    let head = key.split('.').next()?;
    if key.starts_with("grad.input.") {
        return Some(Group::Out);
    }
    match head {
        "out" | "out_eval" | "buffer_after" => Some(Group::Out),
        "grad" => Some(Group::Grad),
        h if h.len() > 4 && h.starts_with("adam") && h[4..].chars().all(|c| c.is_ascii_digit()) => {
            Some(Group::Adam)
        }
        _ => None,
    }
}

/// Tolerance groups of README §6.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Group {
    /// `out`, `out_eval`, `buffer_after`, `grad.input`.
    Out,
    /// `grad.<param>`.
    Grad,
    /// `adam<s>`.
    Adam,
}

/// (rtol, scale_rel, global_rel, abs_floor) for a tolerance class and group.
pub fn tolerance(class_is_model: bool, g: Group) -> (f64, f64, f64, f64) {
    match (class_is_model, g) {
        (false, Group::Out) => (1e-4, 1e-6, 0.0, 1e-5),
        (false, Group::Grad) => (1e-4, 1e-6, 1e-6, 1e-5),
        (false, Group::Adam) => (1e-6, 0.0, 0.0, 1e-6),
        (true, Group::Out) => (1e-3, 1e-3, 0.0, 1e-5),
        (true, Group::Grad) => (1e-3, 1e-3, 1e-5, 0.0),
        (true, Group::Adam) => (1e-6, 0.0, 0.0, 1e-6),
    }
}

/// The comparison result of one key.
#[derive(Clone, Debug)]
pub struct KeyReport {
    /// The key.
    pub key: String,
    /// Max |cand − ref|.
    pub max_abs_err: f64,
    /// Max over elements of |cand − ref| / (atol + rtol·|ref|); ≤ 1 passes.
    pub tol_ratio: f64,
    /// Max |ref| (S).
    pub scale: f64,
    /// Whether every element is within tolerance (false when missing or misshapen).
    pub passed: bool,
    /// Why it failed without numbers (missing key, shape), if so.
    pub problem: Option<String>,
}

/// The comparison of a whole fixture.
#[derive(Clone, Debug)]
pub struct Report {
    /// Fixture path.
    pub fixture: String,
    /// Metadata `kind`.
    pub kind: String,
    /// One entry per expected key, in name order.
    pub keys: Vec<KeyReport>,
}

impl Report {
    /// True when every key passed.
    pub fn passed(&self) -> bool {
        self.keys.iter().all(|k| k.passed)
    }
    /// The keys that failed.
    pub fn failures(&self) -> Vec<&KeyReport> {
        self.keys.iter().filter(|k| !k.passed).collect()
    }
    /// The worst key by tolerance ratio.
    pub fn worst(&self) -> Option<&KeyReport> {
        self.keys
            .iter()
            .max_by(|a, b| a.tol_ratio.total_cmp(&b.tol_ratio))
    }
    /// A multi-line human-readable summary.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "{} ({}): {} of {} keys pass",
            self.fixture,
            self.kind,
            self.keys.iter().filter(|k| k.passed).count(),
            self.keys.len()
        );
        if let Some(w) = self.worst() {
            s += &format!(
                "; worst {} tol_ratio {:.3e} max_abs_err {:.3e}",
                w.key, w.tol_ratio, w.max_abs_err
            );
        }
        for k in self.failures() {
            s += &format!(
                "\n  FAIL {}: {}",
                k.key,
                k.problem.clone().unwrap_or_else(|| format!(
                    "max_abs_err {:.3e} tol_ratio {:.3e} scale {:.3e}",
                    k.max_abs_err, k.tol_ratio, k.scale
                ))
            );
        }
        s
    }
}

/// Compares candidate tensors with a fixture's expected keys using README §6.
pub fn compare(fixture: &Fixture, candidate: &BTreeMap<String, Tensor>) -> Result<Report> {
    let kind = fixture.meta("kind")?.to_string();
    let is_model = match fixture.meta("tolerance_class")? {
        "model" => true,
        "op" => false,
        other => {
            return Err(NnError::Metadata {
                file: fixture.path.clone(),
                key: "tolerance_class".into(),
                problem: format!("`{other}` is neither op nor model"),
            });
        }
    };
    let gmax = fixture
        .tensors
        .iter()
        .filter(|(k, _)| group_of(k) == Some(Group::Grad))
        .fold(0.0f64, |m, (_, t)| m.max(t.max_abs() as f64));
    let mut keys = Vec::new();
    for key in fixture.expected_keys() {
        let r = &fixture.tensors[&key];
        let g = group_of(&key).expect("expected key");
        let s = r.max_abs() as f64;
        let Some(c) = candidate.get(&key) else {
            keys.push(KeyReport {
                key,
                max_abs_err: f64::INFINITY,
                tol_ratio: f64::INFINITY,
                scale: s,
                passed: false,
                problem: Some("missing from the candidate".into()),
            });
            continue;
        };
        if c.shape() != r.shape() {
            let problem = Some(format!("shape {:?}, expected {:?}", c.shape(), r.shape()));
            keys.push(KeyReport {
                key,
                max_abs_err: f64::INFINITY,
                tol_ratio: f64::INFINITY,
                scale: s,
                passed: false,
                problem,
            });
            continue;
        }
        let (rtol, scale_rel, global_rel, floor) = tolerance(is_model, g);
        let atol = floor.max(scale_rel * s).max(global_rel * gmax);
        let (mut err, mut ratio) = (0.0f64, 0.0f64);
        for (&cv, &rv) in c.data().iter().zip(r.data()) {
            let e = (cv as f64 - rv as f64).abs();
            let e = if e.is_nan() { f64::INFINITY } else { e };
            err = err.max(e);
            ratio = ratio.max(e / (atol + rtol * (rv as f64).abs()));
        }
        keys.push(KeyReport {
            key,
            max_abs_err: err,
            tol_ratio: ratio,
            scale: s,
            passed: ratio <= 1.0,
            problem: None,
        });
    }
    Ok(Report {
        fixture: fixture.path.clone(),
        kind,
        keys,
    })
}

/// Reads the fixture at `input`, computes every expected key on `device`
/// (`Device::Cpu` is the reference), writes them as F32 to `output`
/// (safetensors, same key names), and returns the comparison with the fixture.
///
/// Errors: unreadable files, an unknown `kind`, missing metadata or tensors,
/// parameters whose names or shapes do not match the model. A numerical
/// mismatch is not an error: inspect [`Report::passed`].
pub fn run_fixture(input: &Path, output: &Path, device: Device) -> Result<Report> {
    let fixture = Fixture::load(input)?;
    let backend = backend_for(device)?;
    let computed = compute(&fixture, backend)?;
    let mut meta = BTreeMap::new();
    meta.insert("source_fixture".to_string(), fixture.path.clone());
    meta.insert(
        "computed_by".to_string(),
        format!("l2m-nn {} ({:?})", env!("CARGO_PKG_VERSION"), device),
    );
    write_safetensors(output, &computed, Some(meta))?;
    compare(&fixture, &computed)
}

/// The thing under test, built from the fixture metadata.
enum Subject {
    Conv {
        stride: usize,
        padding: usize,
        bias: bool,
    },
    Bn,
    Relu,
    MaxPool(PoolParams),
    Upsample,
    Concat,
    Cbr(Cbr),
    Block(BasicBlock),
}

impl Subject {
    fn inputs(&self) -> &'static [&'static str] {
        if matches!(self, Subject::Concat) {
            &["a", "b"]
        } else {
            &["x"]
        }
    }
    fn forward(&self, f: &mut Forward<'_>, xs: &[Var]) -> Result<Var> {
        let x = xs[0];
        match self {
            Subject::Conv {
                stride,
                padding,
                bias,
            } => f.conv("", x, *stride, *padding, *bias),
            Subject::Bn => f.bn("", x),
            Subject::Relu => Ok(f.graph.relu(x)),
            Subject::MaxPool(p) => f.graph.max_pool2d(x, *p),
            Subject::Upsample => f.graph.upsample2x(x),
            Subject::Concat => f.graph.concat(xs[0], xs[1]),
            Subject::Cbr(c) => c.forward(f, x),
            Subject::Block(b) => b.forward(f, x),
        }
    }
}

fn load_params(fx: &Fixture, store: &mut ParamStore) -> Result<()> {
    let names: Vec<String> = fx
        .tensors
        .keys()
        .filter_map(|k| k.strip_prefix("param."))
        .map(String::from)
        .collect();
    store.assign_from(
        &fx.path,
        |n| fx.tensors.get(&format!("param.{n}")).cloned(),
        &names,
        true,
    )
}

fn adam_from(fx: &Fixture, prefix: &str) -> Result<AdamConfig> {
    let k = |s: &str| format!("{prefix}{s}");
    Ok(AdamConfig {
        lr: fx.meta_or(&k("lr"), 2e-4)?,
        beta1: fx.meta_or(&k("beta1"), 0.5)?,
        beta2: fx.meta_or(&k("beta2"), 0.999)?,
        eps: fx.meta_or(&k("eps"), 1e-8)?,
        lr_decay: 1.0,
        weight_decay: fx.meta_or(&k("weight_decay"), 0.0)?,
    })
}

/// Adam from the initial parameters fed the fixture's `grad.<p>`.
fn adam1(
    fx: &Fixture,
    backend: &dyn Backend,
    init: &ParamStore,
    out: &mut BTreeMap<String, Tensor>,
) -> Result<()> {
    let grads: BTreeMap<String, Tensor> = init
        .trainable_names()
        .into_iter()
        .filter_map(|n| fx.tensors.get(&format!("grad.{n}")).map(|g| (n, g.clone())))
        .collect();
    if grads.is_empty() {
        return Ok(());
    }
    let mut params = init.clone();
    let mut opt = Adam::new(adam_from(fx, "adam_")?);
    opt.step(backend, &mut params, &grads)?;
    for n in grads.keys() {
        out.insert(format!("adam1.{n}"), params.get(n)?.clone());
    }
    Ok(())
}

fn ce_options(fx: &Fixture) -> Result<CeOptions> {
    let bad = |key: &str, v: &str| NnError::Metadata {
        file: fx.path.clone(),
        key: key.into(),
        problem: format!("cannot parse `{v}`"),
    };
    let class_weights = match fx.metadata.get("class_weights").map(String::as_str) {
        None | Some("none") => None,
        Some(v) => Some(
            v.split(',')
                .map(|s| s.trim().parse::<f32>().map_err(|_| bad("class_weights", v)))
                .collect::<Result<Vec<_>>>()?,
        ),
    };
    let ignore_index = match fx.metadata.get("ignore_index").map(String::as_str) {
        None | Some("none") => None,
        Some(v) => Some(
            v.trim()
                .parse::<i64>()
                .map_err(|_| bad("ignore_index", v))?,
        ),
    };
    if let Some(ls) = fx.metadata.get("label_smoothing")
        && !ls.parse::<f64>().is_ok_and(|v| v == 0.0)
    {
        return Err(NnError::Metadata {
            file: fx.path.clone(),
            key: "label_smoothing".into(),
            problem: format!("`{ls}`: only 0 is supported"),
        });
    }
    Ok(CeOptions {
        class_weights,
        ignore_index,
    })
}

/// Rejects fixtures whose hyper-parameters this implementation does not model
/// (rather than silently computing something else).
fn check_supported(fx: &Fixture) -> Result<()> {
    let unsupported = |key: &str, v: &str, want: &str| NnError::Metadata {
        file: fx.path.clone(),
        key: key.into(),
        problem: format!("`{v}`: only {want} is supported"),
    };
    for key in ["amsgrad", "adam_amsgrad"] {
        if let Some(v) = fx.metadata.get(key)
            && v != "false"
        {
            return Err(unsupported(key, v, "false"));
        }
    }
    for (key, want) in [
        ("bn_eps", BN_EPS as f64),
        ("bn_momentum", BN_MOMENTUM as f64),
    ] {
        if fx.metadata.contains_key(key) {
            let v: f64 = fx.meta_parse(key)?;
            if (v - want).abs() > 1e-6 * want {
                return Err(unsupported(
                    key,
                    fx.meta(key)?,
                    &format!("{:e}", want as f32),
                ));
            }
        }
    }
    Ok(())
}

/// Computes every expected key of a fixture.
pub fn compute(fx: &Fixture, backend: Arc<dyn Backend>) -> Result<BTreeMap<String, Tensor>> {
    check_supported(fx)?;
    let kind = fx.meta("kind")?.to_string();
    let mut out = BTreeMap::new();
    match kind.as_str() {
        "cross_entropy" => {
            let opts = ce_options(fx)?;
            let mut g = Graph::new(backend.clone());
            let z = g.leaf(fx.tensor("input.logits")?.clone(), true);
            let l = g.cross_entropy(z, fx.label("target.y")?, &opts)?;
            out.insert("out.loss".into(), g.value(l).clone());
            let gr = g.backward(l)?;
            out.insert(
                "grad.input.logits".into(),
                gr.get(z).cloned().expect("logits need grad"),
            );
        }
        "adam" => {
            let steps: usize = fx.meta_parse("steps")?;
            let mut params = ParamStore::new();
            for (k, t) in &fx.tensors {
                if let Some(n) = k.strip_prefix("param.") {
                    params.insert(n, t.clone(), ParamKind::Trainable);
                }
            }
            let mut opt = Adam::new(adam_from(fx, "")?);
            for s in 1..=steps {
                let mut grads = BTreeMap::new();
                for n in params.trainable_names() {
                    grads.insert(n.clone(), fx.tensor(&format!("input.grad{s}.{n}"))?.clone());
                }
                opt.step(backend.as_ref(), &mut params, &grads)?;
                for (n, t, _) in params.iter() {
                    out.insert(format!("adam{s}.{n}"), t.clone());
                }
            }
        }
        "resnet_unet" | "resnet_unet_block" | "hierarchical" => {
            model_fixture(fx, &kind, backend, &mut out)?
        }
        _ => op_fixture(fx, &kind, backend, &mut out)?,
    }
    // Write exactly the fixture's expected keys.
    let expected = fx.expected_keys();
    out.retain(|k, _| expected.contains(k));
    Ok(out)
}

fn op_fixture(
    fx: &Fixture,
    kind: &str,
    backend: Arc<dyn Backend>,
    out: &mut BTreeMap<String, Tensor>,
) -> Result<()> {
    let mut store = ParamStore::new();
    let mut rng = SplitMix64::new(0);
    let cin = |fx: &Fixture| fx.meta_parse::<usize>("c_in");
    let subject = match kind {
        "conv2d" => {
            let (ci, co, k): (usize, usize, usize) =
                (cin(fx)?, fx.meta_parse("c_out")?, fx.meta_parse("kernel")?);
            let bias = fx.meta("bias")? == "true";
            for (key, want) in [("dilation", "1"), ("groups", "1")] {
                if let Some(v) = fx.metadata.get(key)
                    && v != want
                {
                    return Err(NnError::Metadata {
                        file: fx.path.clone(),
                        key: key.into(),
                        problem: format!("`{v}`: only {want} is supported"),
                    });
                }
            }
            init_conv(&mut store, "", co, ci, k, bias, &mut rng);
            Subject::Conv {
                stride: fx.meta_parse("stride")?,
                padding: fx.meta_parse("padding")?,
                bias,
            }
        }
        "batchnorm2d" => {
            init_bn(&mut store, "", fx.meta_parse("channels")?);
            Subject::Bn
        }
        "relu" => Subject::Relu,
        "maxpool2d" => Subject::MaxPool(PoolParams {
            kernel: fx.meta_parse("kernel")?,
            stride: fx.meta_parse("stride")?,
            padding: fx.meta_parse("padding")?,
        }),
        "upsample_bilinear2x" => Subject::Upsample,
        "concat" => Subject::Concat,
        "conv_bn_relu" => {
            let c = Cbr::new(
                "",
                cin(fx)?,
                fx.meta_parse("c_out")?,
                fx.meta_parse("kernel")?,
                fx.meta_parse("padding")?,
            );
            c.init(&mut store, &mut rng);
            Subject::Cbr(c)
        }
        "basic_block" => {
            let b = BasicBlock::new(
                "",
                cin(fx)?,
                fx.meta_parse("c_out")?,
                fx.meta_parse("stride")?,
            );
            b.init(&mut store, &mut rng);
            Subject::Block(b)
        }
        other => {
            return Err(NnError::Metadata {
                file: fx.path.clone(),
                key: "kind".into(),
                problem: format!("unknown kind `{other}`"),
            });
        }
    };
    load_params(fx, &mut store)?;
    let init = store.clone();
    // Train-mode forward and backward seeded with input.dy.
    let mut g = Graph::new(backend.clone());
    let xs: Vec<Var> = subject
        .inputs()
        .iter()
        .map(|n| Ok(g.leaf(fx.tensor(&format!("input.{n}"))?.clone(), true)))
        .collect::<Result<_>>()?;
    let y = subject.forward(
        &mut Forward {
            graph: &mut g,
            params: &mut store,
            train: true,
        },
        &xs,
    )?;
    out.insert("out.y".into(), g.value(y).clone());
    let dy = fx.tensor("input.dy")?.clone();
    let grads = g.backward_with(y, dy)?;
    for (n, &v) in subject.inputs().iter().zip(&xs) {
        let gx = grads
            .get(v)
            .cloned()
            .unwrap_or_else(|| Tensor::zeros(g.value(v).shape()));
        out.insert(format!("grad.input.{n}"), gx);
    }
    for (n, t) in grads.named(&g) {
        out.insert(format!("grad.{n}"), t);
    }
    for (n, t, k) in store.iter() {
        if k == ParamKind::Buffer {
            out.insert(format!("buffer_after.{n}"), t.clone());
        }
    }
    // Eval-mode forward from the initial parameters.
    let mut eval_store = init.clone();
    let mut ge = Graph::new(backend.clone());
    let xe: Vec<Var> = subject
        .inputs()
        .iter()
        .map(|n| Ok(ge.input(fx.tensor(&format!("input.{n}"))?.clone())))
        .collect::<Result<_>>()?;
    let ye = subject.forward(
        &mut Forward {
            graph: &mut ge,
            params: &mut eval_store,
            train: false,
        },
        &xe,
    )?;
    out.insert("out_eval.y".into(), ge.value(ye).clone());
    adam1(fx, backend.as_ref(), &init, out)
}

fn model_fixture(
    fx: &Fixture,
    kind: &str,
    backend: Arc<dyn Backend>,
    out: &mut BTreeMap<String, Tensor>,
) -> Result<()> {
    let width: f64 = fx.meta_parse("width")?;
    let arch = match kind {
        "resnet_unet" => Architecture::ResnetUnet {
            n_in: fx.meta_parse("n_in")?,
            n_out: fx.meta_parse("n_out")?,
        },
        "resnet_unet_block" => Architecture::ResnetUnetBlock {
            n_in: fx.meta_parse("n_in")?,
            n_out: fx.meta_parse("n_out")?,
        },
        _ => Architecture::Hierarchical {
            n_occ: fx.meta_or("n_occ", 3)?,
            n_sem: fx.meta_or("n_sem", 27)?,
            segm_channels: fx.meta_or("segm_channels", 1)?,
        },
    };
    let mut model = Model::new(ModelConfig { arch, width }, 0, backend.clone())?;
    load_params(fx, model.params_mut())?;
    let init = model.params().clone();
    let forward_only = fx.metadata.get("forward_only").is_some_and(|v| v == "true");
    let in_names = model.input_names();
    let out_names = model.output_names();
    let inputs: Vec<Tensor> = in_names
        .iter()
        .map(|n| fx.tensor(&format!("input.{n}")).cloned())
        .collect::<Result<_>>()?;
    let targets: Vec<Labels> = if forward_only {
        Vec::new()
    } else {
        let tn: Vec<String> = if out_names.len() == 1 {
            vec!["target.y".into()]
        } else {
            vec!["target.y_occ".into(), "target.y_sem".into()]
        };
        tn.iter()
            .map(|n| fx.label(n).cloned())
            .collect::<Result<_>>()?
    };
    let opts = CeOptions::default();
    // Train-mode pass.
    let mut g = Graph::new(backend.clone());
    let xs: Vec<Var> = inputs
        .iter()
        .map(|t| g.leaf(t.clone(), !forward_only))
        .collect();
    let ys = model.forward(&mut g, &xs, true)?;
    for (n, &y) in out_names.iter().zip(&ys) {
        out.insert(format!("out.{n}"), g.value(y).clone());
    }
    for (n, t, k) in model.params().iter() {
        if k == ParamKind::Buffer {
            out.insert(format!("buffer_after.{n}"), t.clone());
        }
    }
    if !forward_only {
        let loss = model.loss(&mut g, &ys, &targets, &opts)?;
        out.insert("out.loss".into(), g.value(loss).clone());
        let grads = g.backward(loss)?;
        for (n, &v) in in_names.iter().zip(&xs) {
            if let Some(gx) = grads.get(v) {
                out.insert(format!("grad.input.{n}"), gx.clone());
            }
        }
        for (n, t) in grads.named(&g) {
            out.insert(format!("grad.{n}"), t);
        }
    }
    drop(g);
    // Eval-mode pass from the initial parameters.
    *model.params_mut() = init.clone();
    let mut ge = Graph::new(backend.clone());
    let xe: Vec<Var> = inputs.iter().map(|t| ge.input(t.clone())).collect();
    let ye = model.forward(&mut ge, &xe, false)?;
    for (n, &y) in out_names.iter().zip(&ye) {
        out.insert(format!("out_eval.{n}"), ge.value(y).clone());
    }
    if !forward_only {
        let le = model.loss(&mut ge, &ye, &targets, &opts)?;
        out.insert("out_eval.loss".into(), ge.value(le).clone());
    }
    adam1(fx, backend.as_ref(), &init, out)
}
