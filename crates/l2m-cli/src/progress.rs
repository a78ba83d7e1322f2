//! Progress of the long commands (`eval`, `map-eval`, `collect`,
//! `collect-active`): a bar with the count, the rate and the ETA (indicatif)
//! when standard error is a terminal; nothing when it is not (a log file, a
//! batch job, a test), where each command's closing summary line says what
//! was done.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressStyle};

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
