//! `l2m merge OUT IN...`: joins the shard folders of one `eval` run
//! (`eval --shard i/n`, all `n` of them, any order) into `OUT`, which then
//! holds what the unsharded run writes: `run.json`, `episodes.jsonl` in the
//! run's order and `summary.md` (`l2m_runner::runlog::merge`). Shard folders
//! of a `map-eval` run (they hold `map_metrics.json`) are summed house by
//! house into the unsharded run's tables.

use std::path::PathBuf;

use anyhow::{Context, Result};
use l2m_runner::runlog::{RECORDS_FILE, merge, write_merged};
use l2m_runner::{summarize, summary_markdown};

/// Merge the shard folders of one eval run into the unsharded run's folder.
#[derive(clap::Args)]
pub struct Args {
    /// The merged run's folder.
    out: PathBuf,
    /// The shard folders (`eval --shard i/n --out DIR`), all n of them.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        if self
            .inputs
            .first()
            .is_some_and(|d| d.join(crate::cmd::map_eval::MAP_METRICS_FILE).is_file())
        {
            let md = crate::cmd::map_eval::merge_shards(&self.out, &self.inputs)?;
            println!("{md}");
            eprintln!(
                "[merge] wrote {}",
                self.out
                    .join(crate::cmd::map_eval::MAP_METRICS_FILE)
                    .display()
            );
            return Ok(());
        }
        let merged = merge(&self.inputs)
            .with_context(|| format!("merging {} shard folders", self.inputs.len()))?;
        write_merged(&self.out, &merged)?;
        let (manifest, lines) = &merged;
        let records: Vec<_> = lines.iter().map(|(r, _)| r.clone()).collect();
        let mut md = summary_markdown(&manifest.method, &summarize(&records));
        md.push_str(&format!(
            "\nMerged from {} shards: `{}`.\n",
            self.inputs.len(),
            std::env::args().collect::<Vec<_>>().join(" ")
        ));
        l2m_core::fsio::write_atomic(self.out.join("summary.md"), md.as_bytes())?;
        println!("{md}");
        eprintln!(
            "[merge] wrote {} ({} episodes) and summary.md",
            self.out.join(RECORDS_FILE).display(),
            records.len()
        );
        Ok(())
    }
}
