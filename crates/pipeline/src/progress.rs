//! One progress display for every long step: a bar on a terminal, hidden when quiet, and a
//! line every 20 s in a log (no terminal) when the bar has a label.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// A progress bar over a count of `unit`s.
pub struct Bar {
    bar: ProgressBar,
    label: Option<String>,
    unit: String,
    last_line: Mutex<Instant>,
}

/// How often a log gets a line when no bar can be drawn.
const LOG_EVERY: Duration = Duration::from_secs(20);

impl Bar {
    /// A bar over `total` units, hidden when `quiet`.
    pub fn new(total: u64, unit: &str, quiet: bool) -> Self {
        let bar = if quiet {
            ProgressBar::hidden()
        } else {
            styled(
                ProgressBar::new(total),
                &format!("{{bar:40}} {{pos}}/{{len}} {unit} ({{eta}}) {{msg}}"),
            )
        };
        Self {
            bar,
            label: None,
            unit: unit.into(),
            last_line: Mutex::new(Instant::now()),
        }
    }

    /// A bar named `[label]`; where no terminal shows it (a log), a line every 20 s instead.
    pub fn labelled(label: &str, total: u64, unit: &str) -> Self {
        let template = format!("[{label}] {{bar:30}} {{pos}}/{{len}} {unit} ({{eta}}) {{msg}}");
        Self {
            bar: styled(ProgressBar::new(total.max(1)), &template),
            label: Some(label.into()),
            unit: unit.into(),
            last_line: Mutex::new(Instant::now()),
        }
    }

    /// Moves to `pos` with a message (made only when someone will read it).
    pub fn set(&self, pos: u64, message: impl FnOnce() -> String) {
        self.bar.set_position(pos);
        if !self.bar.is_hidden() {
            self.bar.set_message(message());
            return;
        }
        let Some(label) = &self.label else { return };
        let mut last = self.last_line.lock().unwrap_or_else(|e| e.into_inner());
        if last.elapsed() >= LOG_EVERY {
            *last = Instant::now();
            let len = self.bar.length().unwrap_or(0);
            println!("[{label}] {pos}/{len} {} {}", self.unit, message());
        }
    }

    /// Moves on by `n` units.
    pub fn inc(&self, n: u64) {
        self.bar.inc(n);
    }

    /// Changes the total, once it is known.
    pub fn set_length(&self, total: u64) {
        self.bar.set_length(total);
    }

    /// Removes the bar (its work is done or failed).
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

fn styled(bar: ProgressBar, template: &str) -> ProgressBar {
    if let Ok(style) = ProgressStyle::with_template(template) {
        bar.set_style(style);
    }
    bar
}
