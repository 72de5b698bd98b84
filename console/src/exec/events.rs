//! What an execution reports, in order: the engine's node events interleaved with
//! what the leaves did (policy started, chunk budget ran out, verdicts, alerts).

use crate::bt::engine::{Counter, Status};
use crate::plugins::PluginEvent;
use serde::{Deserialize, Serialize};

/// How an action ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ActionEnd {
    /// The policy said done.
    Done,
    /// The execution budget ran out.
    Budget,
    /// A plugin call failed or returned garbage.
    Fault,
    /// Halted by the tree or the operator.
    Halted,
}

#[derive(Debug, Clone, Serialize)]
#[serde(tag = "event", rename_all = "SCREAMING_SNAKE_CASE")]
pub enum ExecEvent {
    RunStarted {
        tree: String,
        seed: u64,
        robot: String,
        rate_hz: f64,
        time_scale: f64,
    },
    ActionStarted {
        uid: u32,
        id: String,
        name: String,
        policy: String,
        /// Attempt k of n under the nearest RetryUntilSuccessful (n −1: forever).
        #[serde(skip_serializing_if = "Option::is_none")]
        attempt: Option<(i32, i32)>,
    },
    ActionEnded {
        uid: u32,
        id: String,
        policy: String,
        status: Status,
        end: ActionEnd,
        steps: u64,
        duration_s: f64,
    },
    Verdict {
        uid: u32,
        id: String,
        checker: String,
        verdict: &'static str,
        reason: String,
        status: Status,
    },
    /// InformStaffProblem: the operator must step in.
    OperatorAlert {
        uid: u32,
        name: String,
    },
    /// A plugin call failed; the node it served fails.
    PluginFault {
        uid: u32,
        error: String,
    },
    Plugin(PluginEvent),
    Transition {
        uid: u32,
        id: String,
        from: Status,
        to: Status,
    },
    Counter {
        uid: u32,
        id: String,
        #[serde(flatten)]
        counter: Counter,
    },
    Halted {
        uid: u32,
        id: String,
    },
    /// The operator stopped the run; `latency_ms` from the request to a halted tree.
    Stopped {
        latency_ms: f64,
    },
    RunEnded {
        status: Status,
        stopped: bool,
        ticks: u64,
        sim_time_s: f64,
        wall_time_s: f64,
        #[serde(rename = "loop")]
        loop_stats: LoopStats,
    },
}

/// Control-loop timing. Periods are measured only when the loop is paced by the
/// wall clock (time_scale > 0).
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct LoopStats {
    pub nominal_period_ms: f64,
    pub periods: usize,
    pub rate_hz: f64,
    pub jitter_p50_ms: f64,
    pub jitter_p99_ms: f64,
    pub jitter_max_ms: f64,
}

impl LoopStats {
    /// Jitter is |measured period − nominal period|.
    pub fn from_periods(nominal_s: f64, periods_s: &[f64]) -> LoopStats {
        let mut jitter: Vec<f64> = periods_s.iter().map(|p| (p - nominal_s).abs()).collect();
        jitter.sort_by(f64::total_cmp);
        let q = |f: f64| {
            if jitter.is_empty() {
                0.0
            } else {
                jitter[((jitter.len() - 1) as f64 * f).round() as usize] * 1e3
            }
        };
        let mean = if periods_s.is_empty() {
            0.0
        } else {
            periods_s.iter().sum::<f64>() / periods_s.len() as f64
        };
        LoopStats {
            nominal_period_ms: nominal_s * 1e3,
            periods: periods_s.len(),
            rate_hz: if mean > 0.0 { 1.0 / mean } else { 0.0 },
            jitter_p50_ms: q(0.5),
            jitter_p99_ms: q(0.99),
            jitter_max_ms: q(1.0),
        }
    }
}

/// An event with the simulated (or scaled wall) time it happened at.
#[derive(Debug, Clone, Serialize)]
pub struct Stamped {
    pub t: f64,
    #[serde(flatten)]
    pub event: ExecEvent,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jitter_quantiles_are_distances_from_the_nominal_period() {
        let s = LoopStats::from_periods(0.02, &[0.020, 0.021, 0.019, 0.025]);
        assert_eq!(s.periods, 4);
        assert!((s.jitter_max_ms - 5.0).abs() < 1e-9, "{s:?}");
        assert!((s.jitter_p50_ms - 1.0).abs() < 1e-9, "{s:?}");
        assert!((s.rate_hz - 1.0 / 0.02125).abs() < 1e-6);
    }
}
