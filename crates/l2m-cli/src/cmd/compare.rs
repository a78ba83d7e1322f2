//! `l2m compare A B`: the paired comparison of two evaluation runs over
//! their common episodes (`l2m_runner::paired`): Success with its
//! discordant counts and exact sign test, SPL, Soft SPL and DTS as mean
//! paired differences B − A with 95 % cluster-bootstrap intervals over
//! houses, and the verdict.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use l2m_runner::{BootstrapOptions, Comparison, EpisodeRecord, Verdict, compare, read_jsonl};

/// Compare two runs (eval output folders or `episodes.jsonl` files) episode
/// by episode.
#[derive(clap::Args)]
pub struct Args {
    /// The reference run A: an eval output folder or its `episodes.jsonl`.
    a: PathBuf,
    /// The run B compared with it.
    b: PathBuf,
    /// Also write the comparison as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Bootstrap resamples.
    #[arg(long, default_value_t = 10_000)]
    resamples: usize,
    /// The bootstrap's seed.
    #[arg(long, default_value_t = 2022)]
    seed: u64,
}

/// The records of a run given as a folder (its `episodes.jsonl`) or a file.
pub fn load_run(path: &Path) -> Result<Vec<EpisodeRecord>> {
    let file = if path.is_dir() {
        path.join("episodes.jsonl")
    } else {
        path.to_path_buf()
    };
    let recs = read_jsonl(&file).with_context(|| format!("reading the run {}", path.display()))?;
    anyhow::ensure!(
        !recs.is_empty(),
        "{}: no episode records (expected one JSON object per line)",
        file.display()
    );
    Ok(recs)
}

fn pct(x: f64) -> String {
    format!("{:.1}", 100.0 * x)
}

fn signed_pct(x: f64) -> String {
    format!("{:+.1}", 100.0 * x)
}

/// The comparison as a Markdown table (rates and SPLs in percent, DTS in
/// metres).
pub fn markdown(c: &Comparison, a: &str, b: &str, opts: &BootstrapOptions) -> String {
    let v = c.verdicts();
    let mut s = format!(
        "B = {b} against A = {a}: {} paired episodes over {} houses; {:.0} % intervals from a cluster bootstrap over houses ({} resamples, seed {}).\n\n",
        c.n,
        c.houses,
        100.0 * opts.level,
        opts.resamples,
        opts.seed
    );
    s.push_str("| measure | A | B | B - A | 95 % interval | sign test | verdict |\n");
    s.push_str("|---|---|---|---|---|---|---|\n");
    let sc = &c.success;
    s.push_str(&format!(
        "| Success (%) | {} | {} | {} | [{}, {}] | p = {:.3} (A only {}, B only {}) | {} |\n",
        pct(sc.a),
        pct(sc.b),
        signed_pct(sc.diff),
        signed_pct(sc.ci[0]),
        signed_pct(sc.ci[1]),
        sc.p,
        sc.a_only,
        sc.b_only,
        v[0].words()
    ));
    for (name, m, verdict) in [
        ("SPL (%)", &c.spl, v[1]),
        ("Soft SPL (%)", &c.soft_spl, v[2]),
    ] {
        s.push_str(&format!(
            "| {name} | {} | {} | {} | [{}, {}] | | {} |\n",
            pct(m.a),
            pct(m.b),
            signed_pct(m.diff),
            signed_pct(m.ci[0]),
            signed_pct(m.ci[1]),
            verdict.words()
        ));
    }
    let d = &c.dts;
    s.push_str(&format!(
        "| DTS (m, lower is better) | {:.3} | {:.3} | {:+.3} | [{:+.3}, {:+.3}] | | {} |\n",
        d.a,
        d.b,
        d.diff,
        d.ci[0],
        d.ci[1],
        v[3].words()
    ));
    if !c.unpaired.is_empty() {
        s.push_str(&format!(
            "\nLeft out, in one run only ({}): {}\n",
            c.unpaired.len(),
            c.unpaired.join(", ")
        ));
    }
    if v.iter().all(|x| *x == Verdict::NotDistinguishable) {
        s.push_str("\nNo measure tells the two runs apart on these episodes.\n");
    }
    s
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        let (a, b) = (load_run(&self.a)?, load_run(&self.b)?);
        let opts = BootstrapOptions {
            resamples: self.resamples,
            seed: self.seed,
            ..BootstrapOptions::default()
        };
        let c = compare(&a, &b, &opts)
            .with_context(|| format!("comparing {} with {}", self.b.display(), self.a.display()))?;
        println!(
            "{}",
            markdown(
                &c,
                &self.a.display().to_string(),
                &self.b.display().to_string(),
                &opts
            )
        );
        if let Some(path) = &self.json {
            let text = serde_json::to_string_pretty(&c)?;
            l2m_core::fsio::write_atomic(path, text.as_bytes())?;
            eprintln!("[compare] wrote {}", path.display());
        }
        Ok(())
    }
}
