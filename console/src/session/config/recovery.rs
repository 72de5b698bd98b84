//! `[recovery]` of a session file: whether and how far a failed step is
//! repaired (docs/recovery.md); the rounds themselves are `session::recovery`.

use serde::{Deserialize, Serialize};

/// `[recovery] mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RecoveryMode {
    /// The planner proposes, the operator decides.
    #[default]
    Ask,
    /// The planner's repair is taken when it validates and its estimate
    /// passes; the operator is told.
    Auto,
    /// No repair: the staff fallback runs (the paper's behaviour).
    Off,
}

/// `[recovery]` of a session file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecoverySettings {
    pub mode: RecoveryMode,
    /// Repairs per run.
    pub max_repairs: u32,
    /// Repairs per failing action in a run.
    pub max_per_node: u32,
    /// Seconds the round may take (the planner's repair, its questions and
    /// the experts' answers; the operator's own time not counted); over it,
    /// the repair is not offered.
    pub budget_s: f64,
    /// Send the camera frames the checkers judged the last attempt on with
    /// the repair prompt (JPEG), for a planner model that reads images.
    pub images: bool,
}

impl Default for RecoverySettings {
    fn default() -> Self {
        RecoverySettings {
            mode: RecoveryMode::Ask,
            max_repairs: 2,
            max_per_node: 1,
            budget_s: 300.0,
            images: false,
        }
    }
}

/// Bounds of `[recovery]`'s numbers: a run is not a planning session.
const MAX_REPAIRS: u32 = 20;
const BUDGET_S: std::ops::RangeInclusive<f64> = 1.0..=3600.0;
impl RecoverySettings {
    pub fn check(&self) -> Result<(), String> {
        if self.max_repairs > MAX_REPAIRS || self.max_per_node > MAX_REPAIRS {
            return Err(format!(
                "[recovery] max_repairs and max_per_node: at most {MAX_REPAIRS} (got {} and {})",
                self.max_repairs, self.max_per_node
            ));
        }
        if !BUDGET_S.contains(&self.budget_s) {
            return Err(format!(
                "[recovery] budget_s: {} is not in [{}, {}] seconds",
                crate::text::number(self.budget_s),
                BUDGET_S.start(),
                BUDGET_S.end()
            ));
        }
        Ok(())
    }
}
