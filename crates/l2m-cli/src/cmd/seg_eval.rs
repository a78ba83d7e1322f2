//! `l2m seg-eval`: pixel-level quality of an image segmenter on a collected
//! dataset (the stored RGB frames against their ground-truth image labels).
//!
//! Per class: recall ("accuracy" as the map metrics name it), IoU and F1
//! from the 27-class confusion matrix, plus the means over the 9 map-metric
//! classes (reference §2.5) and the overall pixel accuracy. This is the
//! check to run on a new segmenter before training map predictors on its
//! projections: a class the segmenter never predicts can only be
//! hallucinated by the predictor.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use l2m_core::classes::NUM_SEMANTIC;
use l2m_ensemble::{ImageSegmenter, Segmenter};
use l2m_record::dataset::DatasetReader;
use l2m_runner::mapeval::{ConfusionMatrix, MapScores};

use crate::data;

/// Segmenter pixel metrics on a dataset's frames.
#[derive(clap::Args)]
pub struct Args {
    /// Segmenter directory (default: the bundled small segmenter).
    #[arg(long)]
    segmenter: Option<PathBuf>,
    /// Collected dataset (MCAP) whose frames are scored, normally the
    /// validation split (houses never seen in training).
    #[arg(long)]
    data: PathBuf,
    /// Score only the first N sequences (0: all).
    #[arg(long, default_value_t = 0)]
    limit: usize,
    /// Write the confusion matrix and scores as JSON here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// cpu, gpu or auto (the backend of the segmenter).
    #[arg(long, default_value = "cpu")]
    device: String,
}

/// The scores and the matrix they come from.
#[derive(serde::Serialize)]
struct Report<'a> {
    segmenter: String,
    data: String,
    frames: usize,
    /// All 27 classes, with the number of true pixels of each.
    per_class: Vec<(l2m_runner::mapeval::ClassScores, u64)>,
    /// The 9 map-metric classes.
    semantic: &'a MapScores,
    confusion: &'a ConfusionMatrix,
}

impl Args {
    pub fn run(self) -> Result<()> {
        let t0 = Instant::now();
        let dir = self.segmenter.unwrap_or_else(data::default_segmenter_dir);
        data::require_model_dir(&dir, "segmenter.json", "segmenter")?;
        let device: l2m_nn::Device = self.device.parse()?;
        let backend = l2m_nn::backend_for(device)?;
        let mut seg = ImageSegmenter::load(&dir, backend)
            .with_context(|| format!("loading the segmenter from {}", dir.display()))?;
        let mut reader = DatasetReader::open(&self.data)
            .with_context(|| format!("opening dataset {}", self.data.display()))?;
        let n = match self.limit {
            0 => reader.len(),
            l => l.min(reader.len()),
        };
        if n == 0 {
            bail!("{}: the dataset holds no sequence", self.data.display());
        }
        let mut cm = ConfusionMatrix::semantic();
        let mut frames = 0;
        for (i, sequence) in reader.sequences()?.take(n).enumerate() {
            for f in sequence? {
                let pred = seg.segment_labels(&f.rgb)?;
                if (pred.width, pred.height) != (f.labels.width, f.labels.height) {
                    bail!(
                        "{}: sequence {} step {}: labels are {}x{}, the segmenter gives {}x{}",
                        self.data.display(),
                        f.sequence_id,
                        f.step,
                        f.labels.width,
                        f.labels.height,
                        pred.width,
                        pred.height
                    );
                }
                cm.accumulate(&f.labels.data, &pred.data).with_context(|| {
                    format!(
                        "{}: sequence {} step {}",
                        self.data.display(),
                        f.sequence_id,
                        f.step
                    )
                })?;
                frames += 1;
            }
            if (i + 1) % 20 == 0 {
                eprintln!("  {}/{n} sequences, {frames} frames", i + 1);
            }
        }
        let semantic = cm.semantic_scores();
        println!(
            "segmenter {} on {} ({frames} frames, {:.1} s)",
            dir.display(),
            self.data.display(),
            t0.elapsed().as_secs_f64()
        );
        println!("| class | pixels | recall (%) | IoU (%) | F1 (%) |");
        println!("|---|---|---|---|---|");
        let mut per_class = Vec::with_capacity(NUM_SEMANTIC);
        for k in 0..NUM_SEMANTIC {
            let s = cm.class_scores(k);
            let r = cm.row_sum(k);
            if r > 0 || cm.col_sum(k) > 0 {
                println!(
                    "| {} | {r} | {:.1} | {:.1} | {:.1} |",
                    s.name,
                    100.0 * s.accuracy,
                    100.0 * s.iou,
                    100.0 * s.f1
                );
            }
            per_class.push((s, r));
        }
        println!(
            "9 map-metric classes: mean recall {:.1} %, mean IoU {:.1} %, mean F1 {:.1} %; \
             pixel accuracy (27 classes) {:.1} %",
            100.0 * semantic.mean_accuracy,
            100.0 * semantic.mean_iou,
            100.0 * semantic.mean_f1,
            100.0 * cm.pixel_accuracy()
        );
        if let Some(out) = &self.out {
            let report = Report {
                segmenter: dir.display().to_string(),
                data: self.data.display().to_string(),
                frames,
                per_class,
                semantic: &semantic,
                confusion: &cm,
            };
            let json = serde_json::to_vec_pretty(&report)?;
            l2m_core::fsio::write_atomic(out, &json)
                .with_context(|| format!("writing {}", out.display()))?;
            println!("wrote {}", out.display());
        }
        Ok(())
    }
}
