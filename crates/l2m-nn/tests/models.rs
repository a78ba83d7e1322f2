//! Model construction (parameter counts against the fixtures README §5.7),
//! checkpoints (round trip and typed errors), and hand-computed op values.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

mod common;
use std::sync::Arc;

use l2m_nn::backend::{Backend, CeOptions, PoolParams};
use l2m_nn::conformance::{Fixture, compare};
use l2m_nn::cpu::CpuBackend;
use l2m_nn::model::{Architecture, Model, ModelConfig};
use l2m_nn::optim::{Adam, AdamConfig};
use l2m_nn::params::ParamKind;
use l2m_nn::{Labels, NnError, Tensor};

fn cpu() -> Arc<dyn Backend> {
    Arc::new(CpuBackend::new())
}

fn counts(arch: Architecture, width: f64) -> ((usize, usize), (usize, usize)) {
    let m = Model::new(ModelConfig { arch, width }, 1, cpu()).unwrap();
    (
        m.params().count(ParamKind::Trainable),
        m.params().count(ParamKind::Buffer),
    )
}

#[test]
fn parameter_counts_match_the_reference_table() {
    let block = Architecture::ResnetUnetBlock { n_in: 3, n_out: 3 };
    let seg = Architecture::ResnetUnet { n_in: 3, n_out: 27 };
    let hier = Architecture::Hierarchical {
        n_occ: 3,
        n_sem: 27,
        segm_channels: 1,
    };
    assert_eq!(counts(block, 1.0), ((87, 5_016_963), (50, 7_168)));
    assert_eq!(counts(block, 0.25), ((87, 317_283), (50, 1_792)));
    assert_eq!(counts(hier, 0.25), ((178, 635_932), (102, 3_586)));
    assert_eq!(counts(seg, 1.0), ((110, 17_806_235), (64, 14_336)));
    assert_eq!(counts(seg, 0.25), ((110, 1_118_459), (64, 3_584)));
}

#[test]
fn segm_channels_widen_only_the_squeeze_and_unet2_inputs() {
    let hier = |segm_channels| Architecture::Hierarchical {
        n_occ: 3,
        n_sem: 27,
        segm_channels,
    };
    let m1 = Model::new(
        ModelConfig {
            arch: hier(1),
            width: 0.25,
        },
        1,
        cpu(),
    )
    .unwrap();
    let mut m8 = Model::new(
        ModelConfig {
            arch: hier(8),
            width: 0.25,
        },
        1,
        cpu(),
    )
    .unwrap();
    let shape = |m: &Model, n: &str| m.params().get(n).unwrap().shape().to_vec();
    assert_eq!(shape(&m1, "layer_imgSegm_in.0.weight"), vec![1, 27, 1, 1]);
    assert_eq!(shape(&m8, "layer_imgSegm_in.0.weight"), vec![8, 27, 1, 1]);
    // unet2 sees cat[occupancy logits (3), squeeze (k)].
    assert_eq!(shape(&m1, "unet2.layer0.0.weight")[1], 4);
    assert_eq!(shape(&m8, "unet2.layer0.0.weight")[1], 11);
    assert_eq!(shape(&m8, "unet2.conv_original_size0.0.weight")[1], 11);
    // Hand count of the extra trainable scalars: squeeze conv 27·7 + bias 7,
    // BN γ/β 2·7; unet2's two input convs (7x7 to 16 and 3x3 to 16 channels
    // at w = 0.25) gain 7 input channels each.
    let (t1, t8) = (
        m1.params().count(ParamKind::Trainable).1,
        m8.params().count(ParamKind::Trainable).1,
    );
    assert_eq!(t8 - t1, 27 * 7 + 7 + 2 * 7 + 7 * 16 * 49 + 7 * 16 * 9);
    // A forward pass takes the 27-channel segmentation as before.
    let occ = Tensor::new(&[1, 3, 16, 16], vec![0.5; 768]).unwrap();
    let segm = Tensor::new(&[1, 27, 16, 16], vec![1.0 / 27.0; 27 * 256]).unwrap();
    let p = m8.predict_probs(&[occ, segm]).unwrap();
    assert_eq!(p[1].shape(), &[1, 27, 16, 16]);
    let e = Model::new(
        ModelConfig {
            arch: hier(0),
            width: 0.25,
        },
        1,
        cpu(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("segm_channels"), "{e}");
}

#[test]
fn init_is_deterministic_per_seed() {
    let cfg = ModelConfig {
        arch: Architecture::ResnetUnetBlock { n_in: 3, n_out: 3 },
        width: 0.125,
    };
    let a = Model::new(cfg, 7, cpu()).unwrap();
    let b = Model::new(cfg, 7, cpu()).unwrap();
    let c = Model::new(cfg, 8, cpu()).unwrap();
    assert_eq!(a.params(), b.params());
    assert_ne!(a.params(), c.params());
}

#[test]
fn checkpoint_round_trip_and_typed_errors() {
    let dir = std::env::temp_dir().join(format!("l2m-nn-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = ModelConfig {
        arch: Architecture::ResnetUnetBlock { n_in: 3, n_out: 3 },
        width: 0.125,
    };
    let a = Model::new(cfg, 1, cpu()).unwrap();
    let path = dir.join("a.safetensors");
    a.save(&path).unwrap();
    let mut b = Model::new(cfg, 2, cpu()).unwrap();
    b.load(&path, true).unwrap();
    assert_eq!(a.params(), b.params());

    // A model of another width: wrong shape, named.
    let mut wide = Model::new(ModelConfig { width: 0.25, ..cfg }, 1, cpu()).unwrap();
    let before = wide.params().clone();
    match wide.load(&path, true) {
        Err(NnError::WrongShape {
            name,
            expected,
            got,
            ..
        }) => {
            assert!(expected != got, "{name}");
        }
        other => panic!("expected WrongShape, got {other:?}"),
    }
    assert_eq!(wide.params(), &before, "a failed load changes nothing");

    // A model with more tensors (n_in differs only in shapes; use the segmenter): missing tensor named.
    let mut seg = Model::new(
        ModelConfig {
            arch: Architecture::ResnetUnet { n_in: 3, n_out: 3 },
            width: 0.125,
        },
        1,
        cpu(),
    )
    .unwrap();
    match seg.load(&path, false) {
        Err(NnError::MissingTensor { name, .. }) => assert!(
            name.starts_with("conv_up3") || name.starts_with("layer4"),
            "{name}"
        ),
        other => panic!("expected MissingTensor, got {other:?}"),
    }
    // Strict load of a checkpoint with an extra tensor.
    let mut extra = a.params().clone();
    extra.insert("bogus.weight", Tensor::zeros(&[1]), ParamKind::Trainable);
    let p2 = dir.join("extra.safetensors");
    extra.save_safetensors(&p2, None).unwrap();
    match b.load(&p2, true) {
        Err(NnError::UnexpectedTensor { name, .. }) => assert_eq!(name, "bogus.weight"),
        other => panic!("expected UnexpectedTensor, got {other:?}"),
    }
    b.load(&p2, false).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn cross_entropy_hand_values() {
    let be = CpuBackend::new();
    // Two positions, two classes: z = (0, 0) → ln 2; z = (ln 3, 0), target 1 → ln 4.
    let z = Tensor::new(&[2, 2], vec![0.0, 0.0, 3f32.ln(), 0.0]).unwrap();
    let t = Labels::new(&[2], vec![0, 1]).unwrap();
    let (l, g) = be.cross_entropy(&z, &t, &CeOptions::default()).unwrap();
    assert!((l.data()[0] as f64 - (2f64.ln() + 4f64.ln()) / 2.0).abs() < 1e-6);
    let want = [(0.5 - 1.0) / 2.0, 0.5 / 2.0, 0.75 / 2.0, (0.25 - 1.0) / 2.0];
    for (a, b) in g.data().iter().zip(want) {
        assert!((*a as f64 - b).abs() < 1e-6, "{a} vs {b}");
    }
    // Weights (1, 3): (1·ln2 + 3·ln4) / 4; ignoring target 1 leaves ln 2.
    let w = CeOptions {
        class_weights: Some(vec![1.0, 3.0]),
        ignore_index: None,
    };
    let (lw, _) = be.cross_entropy(&z, &t, &w).unwrap();
    assert!((lw.data()[0] as f64 - (2f64.ln() + 3.0 * 4f64.ln()) / 4.0).abs() < 1e-6);
    let ig = CeOptions {
        class_weights: None,
        ignore_index: Some(1),
    };
    let (li, gi) = be.cross_entropy(&z, &t, &ig).unwrap();
    assert!((li.data()[0] as f64 - 2f64.ln()).abs() < 1e-6);
    assert_eq!(&gi.data()[2..], &[0.0, 0.0]);
    // Large logits stay finite.
    let zl = Tensor::new(&[1, 2], vec![1000.0, -1000.0]).unwrap();
    let (ll, _) = be
        .cross_entropy(
            &zl,
            &Labels::new(&[1], vec![1]).unwrap(),
            &CeOptions::default(),
        )
        .unwrap();
    assert!((ll.data()[0] as f64 - 2000.0).abs() < 1e-3);
    // Out-of-range targets are an error.
    assert!(
        be.cross_entropy(
            &z,
            &Labels::new(&[2], vec![0, 2]).unwrap(),
            &CeOptions::default()
        )
        .is_err()
    );
}

#[test]
fn max_pool_takes_the_first_maximum_and_pads_with_minus_infinity() {
    let be = CpuBackend::new();
    // 1×1×2×2 of equal negative values: each 3×3/2/1 window sees the whole input.
    let x = Tensor::new(&[1, 1, 2, 2], vec![-1.0, -1.0, -1.0, -1.0]).unwrap();
    let (y, idx) = be
        .max_pool2d(
            &x,
            PoolParams {
                kernel: 3,
                stride: 2,
                padding: 1,
            },
        )
        .unwrap();
    assert_eq!(y.shape(), &[1, 1, 1, 1]);
    assert_eq!(y.data(), &[-1.0]);
    assert_eq!(&idx.to_host().unwrap()[..], &[0]);
    let dx = be
        .max_pool2d_backward(
            x.shape(),
            &idx,
            &Tensor::full(&[1, 1, 1, 1], 2.0),
            PoolParams {
                kernel: 3,
                stride: 2,
                padding: 1,
            },
        )
        .unwrap();
    assert_eq!(dx.data(), &[2.0, 0.0, 0.0, 0.0]);
}

#[test]
fn upsample_align_corners_hand_values() {
    let be = CpuBackend::new();
    // Length 2 → 4 reads u = i/3: 0, 1/3, 2/3, 1.
    let x = Tensor::new(&[1, 1, 1, 2], vec![0.0, 3.0]).unwrap();
    let y = be.upsample_bilinear2x(&x).unwrap();
    assert_eq!(y.shape(), &[1, 1, 2, 4]);
    let want = [0.0, 1.0, 2.0, 3.0];
    for (a, b) in y.data()[..4].iter().zip(want) {
        assert!((a - b).abs() < 1e-6);
    }
    assert_eq!(&y.data()[..4], &y.data()[4..]);
}

#[test]
fn adam_first_step_is_lr_sign_and_decay_scales_lr() {
    let be = CpuBackend::new();
    let mut params = l2m_nn::params::ParamStore::new();
    params.insert(
        "p",
        Tensor::new(&[3], vec![1.0, 1.0, 1.0]).unwrap(),
        ParamKind::Trainable,
    );
    let mut opt = Adam::new(AdamConfig::default());
    let mut g = std::collections::BTreeMap::new();
    g.insert(
        "p".to_string(),
        Tensor::new(&[3], vec![0.5, -2.0, 0.0]).unwrap(),
    );
    opt.step(&be, &mut params, &g).unwrap();
    let p = params.get("p").unwrap().data().to_vec();
    assert!((p[0] - (1.0 - 2e-4)).abs() < 1e-7);
    assert!((p[1] - (1.0 + 2e-4)).abs() < 1e-7);
    assert_eq!(p[2], 1.0);
    opt.decay_lr();
    assert!((opt.lr() - 2e-4 * 0.99).abs() < 1e-12);
    // Buffers are not trainable.
    params.insert("b", Tensor::zeros(&[1]), ParamKind::Buffer);
    let mut gb = std::collections::BTreeMap::new();
    gb.insert("b".to_string(), Tensor::zeros(&[1]));
    assert!(opt.step(&be, &mut params, &gb).is_err());
}

#[test]
fn comparison_flags_a_perturbed_key() {
    let path = common::fixtures_dir().join("op_conv2d_k3_s1_p1_bias.safetensors");
    assert!(
        path.is_file(),
        "fixture {} not found (set L2M_FIXTURES_DIR)",
        path.display()
    );
    let fx = Fixture::load(&path).unwrap();
    let mut cand: std::collections::BTreeMap<String, Tensor> = fx
        .expected_keys()
        .into_iter()
        .map(|k| (k.clone(), fx.tensors[&k].clone()))
        .collect();
    assert!(
        compare(&fx, &cand).unwrap().passed(),
        "the fixture's own values pass"
    );
    // A 1e-2 relative error in one element of out.y fails; so does a missing key.
    let y = cand.get_mut("out.y").unwrap();
    y.data_mut()[3] *= 1.01;
    y.data_mut()[3] += 1e-2;
    let r = compare(&fx, &cand).unwrap();
    assert_eq!(
        r.failures()
            .iter()
            .map(|k| k.key.as_str())
            .collect::<Vec<_>>(),
        vec!["out.y"]
    );
    cand.remove("grad.bias");
    let r = compare(&fx, &cand).unwrap();
    assert_eq!(r.failures().len(), 2);
}

#[test]
fn train_step_updates_parameters_and_buffers_predict_changes_nothing() {
    let cfg = ModelConfig {
        arch: Architecture::Hierarchical {
            n_occ: 3,
            n_sem: 27,
            segm_channels: 1,
        },
        width: 0.0625,
    };
    let mut m = Model::new(cfg, 3, cpu()).unwrap();
    let mut rng = l2m_nn::rng::SplitMix64::new(4);
    let mut rand = |shape: &[usize]| {
        let n: usize = shape.iter().product();
        Tensor::new(shape, (0..n).map(|_| rng.uniform() as f32).collect()).unwrap()
    };
    let (occ, segm) = (rand(&[2, 3, 16, 16]), rand(&[2, 27, 16, 16]));
    let before = m.params().clone();
    let probs = m.predict_probs(&[occ.clone(), segm.clone()]).unwrap();
    assert_eq!(
        m.params(),
        &before,
        "eval-mode forward leaves buffers alone"
    );
    assert_eq!(probs[0].shape(), &[2, 3, 16, 16]);
    assert_eq!(probs[1].shape(), &[2, 27, 16, 16]);
    let s: f32 = (0..27).map(|c| probs[1].data()[c * 256]).sum();
    assert!((s - 1.0).abs() < 1e-5);
    let y_occ = Labels::new(&[2, 16, 16], vec![1; 512]).unwrap();
    let y_sem = Labels::new(&[2, 16, 16], vec![5; 512]).unwrap();
    let mut opt = Adam::new(AdamConfig::default());
    let l0 = m
        .train_step(
            &[occ.clone(), segm.clone()],
            &[y_occ.clone(), y_sem.clone()],
            &CeOptions::default(),
            &mut opt,
        )
        .unwrap();
    assert!(l0.is_finite() && l0 > 0.0);
    let changed = |kind: ParamKind| {
        m.params()
            .iter()
            .filter(|e| e.2 == kind)
            .filter(|(n, t, _)| before.get(n).unwrap() != *t)
            .count()
    };
    assert_eq!(
        changed(ParamKind::Buffer),
        102,
        "every running statistic moves in train mode"
    );
    assert!(changed(ParamKind::Trainable) > 170);
    // Constant targets are easy: the loss falls within a few steps.
    let mut last = l0;
    for _ in 0..5 {
        last = m
            .train_step(
                &[occ.clone(), segm.clone()],
                &[y_occ.clone(), y_sem.clone()],
                &CeOptions::default(),
                &mut opt,
            )
            .unwrap();
    }
    assert!(last < l0, "loss {l0} -> {last}");
    // Checkpoint round trip through from_checkpoint.
    let p = std::env::temp_dir().join(format!("l2m-nn-hier-{}.safetensors", std::process::id()));
    m.save(&p).unwrap();
    let m2 = Model::from_checkpoint(cfg, &p, cpu()).unwrap();
    assert_eq!(m2.params(), m.params());
    let _ = std::fs::remove_file(&p);
}

#[test]
fn adam_weight_decay_is_added_to_the_gradient() {
    // torch.optim.Adam(weight_decay=0.1): g' = g + 0.1·p, so a zero gradient
    // on p = 1 still moves p by lr·g'/(|g'| + eps) ≈ lr after one step.
    let be = CpuBackend::new();
    let mut params = l2m_nn::params::ParamStore::new();
    params.insert(
        "p",
        Tensor::new(&[2], vec![1.0, -2.0]).unwrap(),
        ParamKind::Trainable,
    );
    let mut opt = Adam::new(AdamConfig {
        weight_decay: 0.1,
        ..AdamConfig::default()
    });
    let mut g = std::collections::BTreeMap::new();
    g.insert("p".to_string(), Tensor::zeros(&[2]));
    opt.step(&be, &mut params, &g).unwrap();
    let p = params.get("p").unwrap().data().to_vec();
    assert!((p[0] - (1.0 - 2e-4)).abs() < 1e-7, "{}", p[0]);
    assert!((p[1] - (-2.0 + 2e-4)).abs() < 1e-7, "{}", p[1]);
}

/// The CPU widths (w = 1/8, the small preset: the bundled segmenter at
/// 128 × 128 and the members at 64 × 64 with 27 segmentation channels; and
/// w = 0.25) have no layer wide enough for the default's
/// Winograd path, so its arithmetic, and with it every result computed from
/// the bundled models, is bit for bit that of the GEMM lowerings (implicit
/// GEMM, im2col, and since 2026-12-22 the phase split of the 7 × 7 stride-2
/// stems, which changed those stems' last bits).
#[test]
fn the_cpu_preset_models_compute_exactly_as_with_the_gemm_lowerings() {
    use l2m_nn::cpu::ConvAlgo;
    let hier = |segm_channels| Architecture::Hierarchical {
        n_occ: 3,
        n_sem: 27,
        segm_channels,
    };
    let seg = Architecture::ResnetUnet { n_in: 3, n_out: 27 };
    let (crops, image) = (
        vec![vec![2, 3, 64, 64], vec![2, 27, 64, 64]],
        vec![vec![2, 3, 128, 128]],
    );
    for (arch, shapes, width) in [
        (hier(27), crops.clone(), 0.125),
        (seg, image.clone(), 0.125),
        (hier(1), crops, 0.25),
        (seg, image, 0.25),
    ] {
        let mut rng = 12345u64;
        let inputs: Vec<Tensor> = shapes
            .iter()
            .map(|s| {
                let n: usize = s.iter().product();
                let v = (0..n)
                    .map(|_| {
                        rng = rng
                            .wrapping_mul(6364136223846793005)
                            .wrapping_add(1442695040888963407);
                        (rng >> 40) as f32 / (1u64 << 24) as f32
                    })
                    .collect();
                Tensor::new(s, v).unwrap()
            })
            .collect();
        let run = |algo: ConvAlgo| {
            let be: Arc<dyn Backend> = Arc::new(CpuBackend::with_conv_algo(algo));
            let cfg = ModelConfig { arch, width };
            Model::new(cfg, 7, be).unwrap().predict(&inputs).unwrap()
        };
        let (auto, gemm) = (run(ConvAlgo::Auto), run(ConvAlgo::GemmOnly));
        assert_eq!(auto.len(), gemm.len());
        for (a, g) in auto.iter().zip(&gemm) {
            assert_eq!(
                a.data(),
                g.data(),
                "{arch:?} at w = {width}: outputs differ"
            );
        }
    }
}
