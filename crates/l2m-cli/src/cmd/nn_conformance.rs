//! `l2m nn-conformance`: run a PyTorch fixture through our kernels.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use l2m_nn::backend::Device;

/// Read a fixture (an op or model named in its metadata), run the forward
/// pass in train and eval mode, the loss, the backward pass and one Adam
/// step with our code, write the same `out.*`, `out_eval.*`, `out.loss`,
/// `grad.*`, `buffer_after.*` and `adam1.*` keys to OUT, and compare them
/// with the fixture's values under its tolerances.
#[derive(clap::Args)]
pub struct Args {
    /// Fixture file (safetensors, the format of datasets/fixtures/README.md).
    #[arg(long)]
    fixture: PathBuf,
    /// Output file (safetensors) for the values our code computes.
    #[arg(long)]
    out: PathBuf,
    /// Backend: cpu, gpu (wgpu) or auto.
    #[arg(long, default_value = "cpu")]
    device: String,
}

impl Args {
    pub fn run(self) -> Result<()> {
        let device: Device = self
            .device
            .parse()
            .with_context(|| format!("--device {}", self.device))?;
        let report = l2m_nn::conformance::run_fixture(&self.fixture, &self.out, device)
            .with_context(|| format!("running fixture {}", self.fixture.display()))?;
        println!("{}", report.summary());
        eprintln!("wrote {}", self.out.display());
        if !report.passed() {
            bail!("{} key(s) outside tolerance", report.failures().len());
        }
        Ok(())
    }
}
