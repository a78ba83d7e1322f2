//! Progress of the long commands (`eval`, `map-eval`, `collect`,
//! `collect-active`, the training commands): a bar with the count, the rate
//! and the ETA (indicatif) when standard error is a terminal; nothing when it
//! is not (a log file, a batch job, a test), where each command's closing
//! summary line says what was done. Training off a terminal keeps its log
//! lines (a step line every 2 s and one per epoch).

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::sync::{Arc, Mutex};

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use l2m_ensemble::{TrainEvent, TrainProgress};

/// Where a training run reports: one bar per model being trained (members
/// train side by side) with the loss, the throughput and the ETA, and the
/// epoch summaries above the bars, when standard error is a terminal; log
/// lines when it is not.
pub fn training() -> TrainProgress {
    if !std::io::stderr().is_terminal() {
        return TrainProgress::Lines;
    }
    let multi = MultiProgress::new();
    let bars: Mutex<BTreeMap<String, ProgressBar>> = Mutex::new(BTreeMap::new());
    TrainProgress::Hook(Arc::new(move |kind, event| {
        let name = kind.name();
        match event {
            TrainEvent::Note(n) => {
                let _ = multi.println(format!("[{name}] {n}"));
            }
            TrainEvent::Step {
                epoch,
                step,
                loss,
                samples_per_second,
            } => {
                let mut bars = bars.lock().unwrap_or_else(|e| e.into_inner());
                let bar = bars.entry(name.clone()).or_insert_with(|| {
                    let b = multi.add(ProgressBar::new(step.1));
                    let template =
                        format!("[{name}] {{bar:30}} {{pos}}/{{len}} steps, ETA {{eta}} {{msg}}");
                    if let Ok(style) = ProgressStyle::with_template(&template) {
                        b.set_style(style);
                    }
                    b
                });
                bar.set_length(step.1);
                bar.set_position(step.0);
                bar.set_message(format!(
                    "epoch {}/{} loss {loss:.4} {samples_per_second:.1} samples/s",
                    epoch.0, epoch.1
                ));
                if step.0 >= step.1 {
                    bar.finish_and_clear();
                }
            }
            TrainEvent::Epoch {
                epoch,
                train_loss,
                val_loss,
            } => {
                let val = val_loss.map_or(String::new(), |v| format!(", val loss {v:.4}"));
                let _ = multi.println(format!(
                    "[{name}] epoch {}/{} done: train loss {train_loss:.4}{val}",
                    epoch.0, epoch.1
                ));
            }
        }
    }))
}

/// One command's progress over `total` items.
pub struct Progress {
    bar: ProgressBar,
}

impl Progress {
    /// A bar for `total` items called `unit` (`episodes`, `sequences`),
    /// prefixed `[what]`; hidden when standard error is not a terminal.
    pub fn new(what: &str, total: u64, unit: &str) -> Self {
        let bar = if std::io::stderr().is_terminal() {
            ProgressBar::new(total)
        } else {
            ProgressBar::hidden()
        };
        let template =
            format!("[{what}] {{bar:30}} {{pos}}/{{len}} {unit}, {{per_sec}}, ETA {{eta}} {{msg}}");
        if let Ok(style) = ProgressStyle::with_template(&template) {
            bar.set_style(style);
        }
        Self { bar }
    }

    /// One more item done; `msg` is shown after the ETA (`successes 3`).
    pub fn inc(&self, msg: impl Into<std::borrow::Cow<'static, str>>) {
        self.bar.set_message(msg);
        self.bar.inc(1);
    }

    /// `done` items done (for callbacks that report a count), with `msg`.
    pub fn update(&self, done: u64, msg: impl Into<std::borrow::Cow<'static, str>>) {
        self.bar.set_message(msg);
        self.bar.set_position(done);
    }

    /// Removes the bar (the command's summary line follows).
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}
