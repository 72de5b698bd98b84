//! What a step that failed for good leaves for its repair: its attempts, the
//! checkers' verdicts and frames, and the tree around it; carried in the
//! failure's event and read by the recovery round.

use super::{ActionEnd, VerdictKind};
use crate::bt::engine::Status;
use serde::{Deserialize, Serialize};

/// One attempt of an action inside the failed step, with what the checkers
/// said of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Attempt {
    pub uid: u32,
    pub action: String,
    pub policy: String,
    /// Attempt k of n under the nearest RetryUntilSuccessful.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attempt: Option<(i32, i32)>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end: Option<ActionEnd>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub status: Option<Status>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub verdicts: Vec<VerdictLine>,
    /// A plugin fault or a refusal at the robot edge, if one ended it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VerdictLine {
    pub condition: String,
    pub checker: String,
    pub verdict: VerdictKind,
    pub reason: String,
}

/// A camera frame a checker judged the last attempt on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageRef {
    /// "before" or "after" the last attempt.
    pub phase: String,
    pub camera: String,
    pub width: u32,
    pub height: u32,
    /// The pixels, row-major, 3 bytes each (RGB) or 1 (mono); not in the stream.
    #[serde(skip)]
    pub pixels: Vec<u8>,
    #[serde(skip)]
    pub rgb: bool,
}

impl ImageRef {
    /// The frames of an observation, for the record of a failure.
    pub fn of(phase: &str, obs: &moa_plugin_api::Observation) -> Vec<ImageRef> {
        obs.images
            .iter()
            .map(|i| ImageRef {
                phase: phase.to_string(),
                camera: i.camera.to_string(),
                width: i.width,
                height: i.height,
                pixels: i.data.to_vec(),
                rgb: i.encoding == moa_plugin_api::ImageEncoding::Rgb8,
            })
            .collect()
    }
}

/// What a planner needs to repair the plan at the failure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailureContext {
    /// The smallest subtree holding the failure: the step's Fallback, or the
    /// failed step whose FAILURE would end the run.
    pub uid: u32,
    pub id: String,
    pub path: String,
    /// Where it is written (line:col of the running tree's file).
    pub line: u32,
    pub col: u32,
    /// The node the run holds at: the staff fallback, or (no staff fallback
    /// catching it) the failed step itself, its FAILURE kept.
    pub staff_uid: u32,
    /// The action that failed last, if one did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failed_action: Option<String>,
    pub attempts: Vec<Attempt>,
    /// Conditions judged in the step before any attempt (its preconditions).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub checks: Vec<VerdictLine>,
    /// Actions that already succeeded in this run (not to be redone).
    pub succeeded: Vec<String>,
    /// The root blackboard, as strings.
    pub blackboard: Vec<(String, Option<String>)>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub images: Vec<ImageRef>,
}

impl FailureContext {
    /// Each attempt as one line: the action, its policy, how it ended, what
    /// the checkers said.
    pub fn attempt_lines(&self) -> Vec<String> {
        self.attempts
            .iter()
            .map(|a| {
                let mut s = format!("{} with {}", a.action, a.policy);
                if let Some((k, n)) = a.attempt {
                    s += &format!(" (attempt {k} of {n})");
                }
                if let Some(st) = a.status {
                    s += &format!(", ended {st}");
                }
                for v in &a.verdicts {
                    s += &format!("; {} {}: {}", v.condition, v.verdict, v.reason);
                }
                if let Some(f) = &a.fault {
                    s += &format!("; {f}");
                }
                s
            })
            .collect()
    }

    /// One line for a log or a prompt: which step failed, how often, why.
    pub fn summary(&self) -> String {
        let why: Vec<String> = self
            .checks
            .iter()
            .filter(|v| v.verdict != VerdictKind::Holds)
            .map(|v| format!("{} {}: {}", v.condition, v.verdict, v.reason))
            .chain(self.attempts.iter().flat_map(|a| {
                a.verdicts
                    .iter()
                    .filter(|v| v.verdict != VerdictKind::Holds)
                    .map(|v| format!("{} {}: {}", v.condition, v.verdict, v.reason))
                    .chain(a.fault.clone())
                    .collect::<Vec<_>>()
            }))
            .collect();
        // After a resume the retry counter (restored from the checkpoint)
        // counts attempts this process never saw: the larger count is the tree's.
        let counted = self
            .attempts
            .last()
            .and_then(|a| a.attempt)
            .map_or(0, |(k, _)| usize::try_from(k).unwrap_or(0));
        let tried = self.attempts.len().max(counted);
        let mut s = match &self.failed_action {
            Some(what) => format!("{what} failed after {tried} attempt{}", plural(tried)),
            None => format!("{} failed before any attempt", self.path),
        };
        if let Some(last) = why.last() {
            s += &format!(" ({last})");
        }
        s
    }
}

fn plural(n: usize) -> &'static str {
    if n == 1 {
        ""
    } else {
        "s"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Resumed in its third attempt, the process saw one attempt; the retry
    /// counter (restored from the checkpoint) says three, as the tree does.
    #[test]
    fn the_summary_counts_the_attempts_before_a_resume() {
        let context = |attempt: Option<(i32, i32)>| -> FailureContext {
            serde_json::from_value(serde_json::json!({
                "uid": 3, "id": "Fallback", "path": "Main/strawberry", "line": 4, "col": 5,
                "staff_uid": 9, "failed_action": "PutOneStrawberryInBlender",
                "attempts": [{ "uid": 5, "action": "PutOneStrawberryInBlender",
                               "policy": "skills", "attempt": attempt }],
                "checks": [], "succeeded": [], "blackboard": [], "images": []
            }))
            .unwrap()
        };
        assert!(context(Some((3, 3)))
            .summary()
            .starts_with("PutOneStrawberryInBlender failed after 3 attempts"));
        assert!(context(None)
            .summary()
            .starts_with("PutOneStrawberryInBlender failed after 1 attempt"));
    }
}
