//! Time stepping shared by the dynamic solvers.

use anyhow::Result;
use serde::{Deserialize, Serialize};

use super::check;

/// `[time]`: a fixed step over a simulated duration.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TimeStepping {
    /// Time step Δt in seconds.
    pub dt: f64,
    /// Simulated duration in seconds.
    pub duration: f64,
}

impl TimeStepping {
    /// Checks `dt > 0`, `duration > 0` and `dt ≤ duration`.
    pub fn check(&self) -> Result<()> {
        check::positive("time.dt", self.dt)?;
        check::positive("time.duration", self.duration)?;
        if self.dt > self.duration {
            anyhow::bail!(
                "key `time.dt` = {} is longer than `time.duration` = {}",
                self.dt,
                self.duration
            );
        }
        Ok(())
    }
}
