//! Stages a command leaves out because its input does not need them (`synth`, `process`,
//! `report`): each is said on stderr and listed, with its reason, in the command's JSON
//! output (`synth.json`, `process.json`, `stats.json`).

use serde::Serialize;

/// A stage a command left out, and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Skipped {
    /// The stage (`calibration_views`, `solver`, `microstructure`, `triangulation`, …).
    pub stage: String,
    /// Why it was not needed.
    pub reason: String,
}

impl Skipped {
    /// A skipped stage.
    pub fn new(stage: &str, reason: impl Into<String>) -> Self {
        Skipped {
            stage: stage.into(),
            reason: reason.into(),
        }
    }
}
