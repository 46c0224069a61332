//! Progress on a terminal for `world`: a bar of denoising steps per planning attempt with
//! an ETA, spinners for the kernel-rate probe and the execution, a bar of GIF frames. Drawn on stderr, and hidden when
//! stderr is not a terminal or the report goes to stdout as JSON (`--json`).

use std::io::IsTerminal;
use std::time::Duration;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::planner::Progress;

/// The progress display of one `world` run.
pub struct Bars {
    bar: ProgressBar,
}

impl Bars {
    /// A display on stderr, or a hidden one (`hidden`, or stderr is not a terminal).
    pub fn new(hidden: bool) -> Bars {
        let target = if hidden || !std::io::stderr().is_terminal() {
            ProgressDrawTarget::hidden()
        } else {
            ProgressDrawTarget::stderr()
        };
        let bar = ProgressBar::with_draw_target(Some(1), target);
        bar.set_style(
            ProgressStyle::with_template(
                "planning {msg} [{bar:30}] {pos}/{len} denoising steps · {elapsed} · ETA {eta}",
            )
            .expect("the progress template is valid")
            .progress_chars("=> "),
        );
        Bars { bar }
    }

    /// Show a spinner with `what` (work without a step count: physics, rendering) until
    /// the next call or [`Bars::finish`].
    pub fn phase(&self, what: &str) {
        self.bar.set_style(
            ProgressStyle::with_template("{spinner} {msg} · {elapsed}")
                .expect("the spinner template is valid"),
        );
        self.bar.reset_elapsed();
        self.bar.set_message(what.to_string());
        self.bar.enable_steady_tick(Duration::from_millis(120));
    }

    /// `done` of `total` GIF frames are encoded (a bar with an ETA).
    pub fn frames(&self, done: usize, total: usize) {
        if done == 0 {
            self.bar.disable_steady_tick();
            self.bar.set_style(
                ProgressStyle::with_template(
                    "rendering the GIF [{bar:30}] {pos}/{len} frames · {elapsed} · ETA {eta}",
                )
                .expect("the progress template is valid")
                .progress_chars("=> "),
            );
            self.bar.reset_elapsed();
            self.bar.reset_eta();
            self.bar.set_length(total as u64);
        }
        self.bar.set_position(done as u64);
    }

    /// Remove the display (before the summary is printed).
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl Progress for Bars {
    fn attempt(&self, attempt: usize, of: usize) {
        // the clock keeps running while a step (or a whole GPU plan, one submission) works
        self.bar.enable_steady_tick(Duration::from_millis(200));
        self.bar.set_position(0);
        self.bar.reset_eta();
        self.bar.set_message(if of > 1 {
            format!("(attempt {attempt} of at most {of})")
        } else {
            String::new()
        });
    }

    fn iteration(&self, done: usize, total: usize) {
        self.bar.set_length(total as u64);
        self.bar.set_position(done as u64);
    }
}

impl Drop for Bars {
    fn drop(&mut self) {
        // an error path leaves no half-drawn bar behind
        self.bar.finish_and_clear();
    }
}
