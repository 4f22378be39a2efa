//! [`Progress`]: an `indicatif` bar on a terminal, plain lines otherwise.

use std::io::{IsTerminal, Write};

use indicatif::{ProgressBar, ProgressStyle};

/// Reports progress: items done (training steps, episodes, batches), their rate, the last
/// eval return when there is one, and the ETA.
pub struct Progress {
    bar: Option<ProgressBar>,
    total: u64,
    plain_every: u64,
    enabled: bool,
    unit: &'static str,
}

impl Progress {
    /// A reporter for `total` steps; silent when `enabled` is false, a bar when stderr is
    /// a terminal, else a plain line every tenth of the run.
    pub fn new(total: u64, enabled: bool) -> Self {
        Self::counting(total, enabled, "steps")
    }

    /// As [`Progress::new`], counting `unit` (a plural noun, e.g. `episodes`).
    pub fn counting(total: u64, enabled: bool, unit: &'static str) -> Self {
        let bar = (enabled && std::io::stderr().is_terminal()).then(|| {
            let bar = ProgressBar::new(total);
            let style = ProgressStyle::with_template(&format!(
                "{{bar:30.cyan/blue}} {{pos}}/{{len}} {unit} | {{msg}} | ETA {{eta}}"
            ))
            .unwrap_or_else(|_| ProgressStyle::default_bar());
            bar.set_style(style);
            bar.set_message("-");
            bar
        });
        Self {
            bar,
            total,
            plain_every: (total / 10).max(1),
            enabled,
            unit,
        }
    }

    /// Reports that `step` items are done at `sps` per second, with the last eval return
    /// (`None` before the first evaluation, or where there is none).
    pub fn update(&self, step: u64, sps: f64, last_eval: Option<f64>) {
        let unit = self.unit;
        let eval = last_eval.map_or_else(String::new, |r| format!(" | eval {r:.1}"));
        match &self.bar {
            // Redrawing is rate-limited by indicatif; formatting is not: skip most steps.
            Some(bar) if step.is_multiple_of(64) || step == self.total => {
                bar.set_position(step);
                bar.set_message(format!("{sps:.0} {unit}/s{eval}"));
            }
            Some(_) => {}
            None if self.enabled
                && (step.is_multiple_of(self.plain_every) || step == self.total) =>
            {
                let eta = if sps > 0.0 {
                    (self.total - step) as f64 / sps
                } else {
                    0.0
                };
                // A closed stderr must not stop training: ignore write errors.
                let _ = writeln!(
                    std::io::stderr(),
                    "{step}/{} {unit} | {sps:.0} {unit}/s{eval} | ETA {eta:.0}s",
                    self.total
                );
            }
            None => {}
        }
    }

    /// Prints a line without breaking the bar.
    pub fn println(&self, line: &str) {
        match &self.bar {
            Some(bar) => bar.println(line),
            None if self.enabled => {
                let _ = writeln!(std::io::stderr(), "{line}");
            }
            None => {}
        }
    }

    /// Clears the bar.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}
