//! The progress bar of long runs: simulated time, step, steps per second
//! and the estimated time left, on stderr.
//!
//! A solver loop makes one [`Progress`] and reports each finished step:
//!
//! ```ignore
//! let progress = Progress::new(steps);
//! for step in 1..=steps {
//!     // … solve …
//!     progress.step(sim_time, step);
//! }
//! progress.finish();
//! ```
//!
//! The bar is drawn only when stderr is a terminal and `--quiet` was not
//! given ([`init`]); otherwise every call is a no-op. Log lines go through
//! [`LogWriter`], which lifts the bar while a line is written, so the two
//! never share a line; other stderr output should use [`suspend`].

use std::borrow::Cow;
use std::io::{IsTerminal, Write};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Whether bars are drawn (set once by [`init`]).
static ENABLED: AtomicBool = AtomicBool::new(false);

/// The bar on screen, if any, for [`LogWriter`] and [`suspend`].
static ACTIVE: Mutex<Option<ProgressBar>> = Mutex::new(None);

/// Enables bars unless `quiet` or stderr is not a terminal (a pipe, a
/// file, a batch job). Called once by `main`.
pub fn init(quiet: bool) {
    ENABLED.store(!quiet && std::io::stderr().is_terminal(), Ordering::Relaxed);
}

/// Runs `f` with the bar lifted off the screen (for writing to stderr).
pub fn suspend<R>(f: impl FnOnce() -> R) -> R {
    let active = ACTIVE.lock().unwrap_or_else(|e| e.into_inner());
    match active.as_ref() {
        Some(bar) => bar.suspend(f),
        None => f(),
    }
}

/// The progress bar of one run; hidden (every call a no-op) if bars are
/// off. Dropping it unfinished (an error) leaves the bar where it stopped.
pub struct Progress {
    bar: Option<ProgressBar>,
    total: u64,
    started: Instant,
}

impl Progress {
    /// Starts a bar for a run of `total` steps (time steps, iterations,
    /// epochs).
    pub fn new(total: u64) -> Self {
        let bar = ENABLED.load(Ordering::Relaxed).then(|| {
            let style = ProgressStyle::with_template(
                "[{elapsed_precise}] {wide_bar} {percent:>3}% {msg}, ETA {eta}",
            )
            .expect("the template is valid");
            let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr())
                .with_style(style);
            *ACTIVE.lock().unwrap_or_else(|e| e.into_inner()) = Some(bar.clone());
            bar
        });
        Self {
            bar,
            total,
            started: Instant::now(),
        }
    }

    /// Step `step` (counted from 1) is done, at simulated time `sim_time`.
    pub fn step(&self, sim_time: f64, step: u64) {
        let Some(bar) = &self.bar else { return };
        bar.set_position(step.min(self.total));
        bar.set_message(status(
            self.total,
            sim_time,
            step,
            self.started.elapsed().as_secs_f64(),
        ));
    }

    /// The run is over: the bar stays with its last status.
    pub fn finish(self) {
        if let Some(bar) = &self.bar {
            bar.finish();
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        let Some(bar) = self.bar.take() else { return };
        if !bar.is_finished() {
            bar.abandon();
        }
        // One bar at a time: this is the active one.
        *ACTIVE.lock().unwrap_or_else(|e| e.into_inner()) = None;
    }
}

/// `t = 0.120 s, step 12/20, 45.1 steps/s`.
fn status(total: u64, sim_time: f64, step: u64, elapsed: f64) -> Cow<'static, str> {
    let rate = if elapsed > 0.0 {
        step as f64 / elapsed
    } else {
        0.0
    };
    format!(
        "t = {}, step {step}/{total}, {rate:.1} steps/s",
        seconds(sim_time)
    )
    .into()
}

/// Seconds, fixed-point in the usual range and in scientific notation
/// outside it.
fn seconds(t: f64) -> String {
    if t == 0.0 {
        "0 s".into()
    } else if (1e-2..1e4).contains(&t.abs()) {
        format!("{t:.3} s")
    } else {
        format!("{t:.3e} s")
    }
}

/// A `tracing` writer to stderr that lifts the progress bar for each line.
#[derive(Debug, Clone, Copy, Default)]
pub struct LogWriter;

impl Write for LogWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        // The fmt layer hands over one whole formatted event per call.
        suspend(|| std::io::stderr().write(buf))
    }

    fn flush(&mut self) -> std::io::Result<()> {
        std::io::stderr().flush()
    }
}

impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for LogWriter {
    type Writer = LogWriter;

    fn make_writer(&'a self) -> Self::Writer {
        LogWriter
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_shows_time_step_and_rate() {
        assert_eq!(
            status(20, 0.12, 12, 2.0),
            "t = 0.120 s, step 12/20, 6.0 steps/s"
        );
        assert_eq!(
            status(20, 1e-4, 3, 0.0),
            "t = 1.000e-4 s, step 3/20, 0.0 steps/s"
        );
    }

    #[test]
    fn hidden_progress_is_a_no_op() {
        // `init` was not called: bars are off, as for a non-terminal stderr.
        let progress = Progress::new(3);
        assert!(progress.bar.is_none());
        progress.step(0.1, 1);
        progress.finish();
        assert_eq!(suspend(|| 7), 7);
    }
}
