//! Helpers shared by the GPU test files: the shared wgpu context (skipped,
//! or a failure under `L2M_REQUIRE_GPU_ADAPTER=1`, when no adapter exists),
//! the fixture folder, and a seeded SplitMix64 generator with Box-Muller
//! normals. Each test file uses a subset.

#![allow(dead_code)]

use std::path::PathBuf;
use std::sync::OnceLock;

use l2m_nn::gpu::GpuContext;
use l2m_nn::gpu_backend::GpuBackend;

/// The wgpu context shared by a test binary, or `None` (after printing
/// `SKIPPED`) when no adapter exists; panics instead under
/// `L2M_REQUIRE_GPU_ADAPTER=1`.
pub fn ctx() -> Option<&'static GpuContext> {
    static CTX: OnceLock<Result<GpuContext, String>> = OnceLock::new();
    match CTX.get_or_init(|| GpuContext::new().map_err(|e| e.to_string())) {
        Ok(c) => Some(c),
        Err(e) => {
            l2m_nn::gpu_backend::skip_without_adapter(&e);
            None
        }
    }
}

/// True if the GPU backend can be created (same skip / require rule).
pub fn adapter() -> bool {
    match GpuBackend::new() {
        Ok(_) => true,
        Err(e) => {
            l2m_nn::gpu_backend::skip_without_adapter(&e);
            false
        }
    }
}

/// The PyTorch fixture folder: `$L2M_FIXTURES_DIR`, or the repository's
/// own copy, `datasets/fixtures`.
pub fn fixtures_dir() -> PathBuf {
    let dir = std::env::var_os("L2M_FIXTURES_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../datasets/fixtures"
            ))
        });
    assert!(
        dir.is_dir(),
        "fixture folder {} not found (set L2M_FIXTURES_DIR)",
        dir.display()
    );
    dir
}

/// SplitMix64 with Box-Muller normals; deterministic per seed.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn normal(&mut self) -> f32 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        ((-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()) as f32
    }
    pub fn normals(&mut self, n: usize) -> Vec<f32> {
        (0..n).map(|_| self.normal()).collect()
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}
