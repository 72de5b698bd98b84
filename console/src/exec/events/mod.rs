//! What an execution reports, in order: the engine's node events interleaved with
//! what the leaves did (policy started, chunk budget ran out, verdicts, alerts).

mod failure;

use crate::bt::engine::{Category, HookKind, HookPosition, NodeEvent, Status};
pub use failure::{Attempt, FailureContext, ImageRef, VerdictLine};
use serde::{Deserialize, Serialize};

/// A condition checker's word, as events carry it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum VerdictKind {
    #[serde(rename = "holds")]
    Holds,
    #[serde(rename = "does not hold")]
    DoesNotHold,
    #[serde(rename = "uncertain")]
    Uncertain,
}

impl From<moa_plugin_api::Verdict> for VerdictKind {
    fn from(v: moa_plugin_api::Verdict) -> VerdictKind {
        match v {
            moa_plugin_api::Verdict::Holds => VerdictKind::Holds,
            moa_plugin_api::Verdict::DoesNotHold => VerdictKind::DoesNotHold,
            moa_plugin_api::Verdict::Uncertain => VerdictKind::Uncertain,
        }
    }
}

impl VerdictKind {
    pub fn as_str(self) -> &'static str {
        match self {
            VerdictKind::Holds => "holds",
            VerdictKind::DoesNotHold => "does not hold",
            VerdictKind::Uncertain => "uncertain",
        }
    }
}

impl std::fmt::Display for VerdictKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One node of the executed tree, for a live view built from the stream alone.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct NodeRow {
    pub uid: u32,
    pub parent: Option<u32>,
    pub kind: Category,
    pub id: String,
    pub name: Option<String>,
    /// Line in the tree file (1-based).
    pub line: u32,
    /// A Repeat's literal `num_cycles` (absent for a blackboard value and on
    /// every other node): a stream's reader plans the steps below it from
    /// the rows alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub num_cycles: Option<u32>,
}

/// What became of a plugin instance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InstanceState {
    /// A call overran its budget or was stopped in flight; the instance takes no
    /// more calls.
    Abandoned,
    /// Its worker thread ended.
    Gone,
}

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
    /// The robot edge refused a target; the robot holds.
    Refused,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, strum::VariantNames)]
#[serde(tag = "event", rename_all = "SCREAMING_SNAKE_CASE")]
#[strum(serialize_all = "SCREAMING_SNAKE_CASE")]
pub enum ExecEvent {
    RunStarted {
        tree: String,
        seed: u64,
        robot: String,
        rate_hz: f64,
        time_scale: f64,
        /// The node table, uid order.
        #[serde(default)]
        nodes: Vec<NodeRow>,
        /// The session's tree version it runs (0: none, a tree file of `exec`).
        #[serde(default, skip_serializing_if = "is_zero")]
        version: u32,
        /// This run goes on with an earlier one that stopped: the tree's state
        /// from its last checkpoint, the clock from where it stopped.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        continues: Option<Continues>,
    },
    ActionStarted {
        uid: u32,
        id: String,
        name: String,
        policy: String,
        /// Attempt k of n under the nearest RetryUntilSuccessful (n −1: forever).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        attempt: Option<(i32, i32)>,
        /// Cycle k of n under the nearest Repeat.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cycle: Option<(i32, i32)>,
        /// The action's execution budget, seconds.
        #[serde(default)]
        budget_s: f64,
        /// What a language-conditioned policy is told (the binding's, else the name).
        #[serde(default)]
        instruction: String,
    },
    ActionEnded {
        uid: u32,
        id: String,
        policy: String,
        status: Status,
        end: ActionEnd,
        /// Control periods the action ran.
        steps: u64,
        duration_s: f64,
        /// Periods the robot held its last target because a chunk was late.
        #[serde(default)]
        held: u64,
        /// Targets the robot edge clamped.
        #[serde(default)]
        clamps: u64,
    },
    /// The robot edge moved a joint target onto its limit (the first time per
    /// joint and action; `ACTION_ENDED.clamps` counts them all).
    Clamped {
        uid: u32,
        joint: String,
        wanted: f64,
        sent: f64,
        why: String,
    },
    /// The robot edge refused a target: the action fails, the robot holds.
    Refused {
        uid: u32,
        id: String,
        reason: String,
    },
    /// A chunk came late: the robot held its last target for `held` periods.
    PolicyLate { uid: u32, policy: String, held: u64 },
    Verdict {
        uid: u32,
        id: String,
        checker: String,
        verdict: VerdictKind,
        reason: String,
        status: Status,
    },
    /// InformStaffProblem: the operator must step in.
    OperatorAlert { uid: u32, name: String },
    /// A plugin call failed; the node it served fails.
    PluginFault { uid: u32, error: String },
    /// A plugin instance stopped taking calls.
    PluginStatus {
        plugin: String,
        instance: String,
        state: InstanceState,
        reason: String,
    },
    /// Control-loop timing of the last second (real-time runs, at most 1 Hz).
    Loop {
        rate_hz: f64,
        jitter_p99_ms: f64,
        periods: usize,
    },
    /// A monitor's breakpoint (`by`: "Groot2") holds the tree before or after
    /// `uid`: the robot holds its last target, no policy is asked.
    BreakpointHeld { uid: u32, id: String, by: String },
    /// The breakpoint at `uid` was unlocked or removed; the tree goes on.
    /// `why` when the console let go (it held as long as it may).
    BreakpointReleased {
        uid: u32,
        by: String,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        why: Option<String>,
    },
    /// The operator let a monitor (`by`: "Groot2") change what the tree does
    /// in this run: breakpoints, each held at most `hold_s`, and replace hooks.
    MonitorHooks { by: String, hold_s: f64 },
    /// A monitor put a hook on `uid`: a breakpoint, or a replace hook that
    /// returns `status` instead of the node's tick (SKIPPED: it ticks).
    HookSet {
        uid: u32,
        id: String,
        kind: HookKind,
        position: HookPosition,
        status: Status,
        by: String,
    },
    /// A hook came off `uid`; `why` says by whom or what.
    HookRemoved {
        uid: u32,
        id: String,
        kind: HookKind,
        position: HookPosition,
        why: String,
        by: String,
    },
    /// A hook decided a tick of `uid`: `status` instead of the node's own
    /// (`times` ticks since the last such event; 1 unless the loop fell behind).
    HookApplied {
        uid: u32,
        id: String,
        kind: HookKind,
        status: Status,
        by: String,
        #[serde(default = "one", skip_serializing_if = "is_one")]
        times: u32,
    },
    /// A step failed for good (its retries spent, its staff fallback next):
    /// the robot holds while a repair is made.
    RecoveryStarted { failure: FailureContext },
    /// The run goes on after a recovery: at the repaired subtree (`replaced`:
    /// the uid it took the place of; `nodes`: the new tree's table, whose
    /// uids the events from here on use), or at the staff fallback when no
    /// repair was taken (`note` says why).
    RunResumed {
        at: ResumedAt,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        replaced: Option<u32>,
        tree: String,
        /// The session's tree version of the repaired tree (0: none).
        #[serde(default)]
        version: u32,
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        nodes: Vec<NodeRow>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        note: Option<String>,
    },
    /// The operator stopped the run; `latency_ms` from the request to a halted tree.
    Stopped { latency_ms: f64 },
    /// The tree's state after a step ended (an action completed) or a repair
    /// went in: what a stopped or killed run goes on from, so that no finished
    /// step is done again. Written to the store before the next tick.
    Checkpoint {
        state: crate::bt::engine::Checkpoint,
    },
    /// An action ended with `status`, said the moment it did (before the tree
    /// goes on, so before its checkpoint) and written to the store at once: a
    /// run killed before the next checkpoint does not do it again.
    StepDone {
        uid: u32,
        id: String,
        status: Status,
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
    /// The tree's own events (`TRANSITION`, `COUNTER`, `HALTED`), in the one
    /// shape every stream gives them.
    #[serde(untagged)]
    Node(NodeEvent),
}

fn is_zero(v: &u32) -> bool {
    *v == 0
}

fn one() -> u32 {
    1
}

fn is_one(v: &u32) -> bool {
    *v == 1
}

/// Where a continued run takes up an earlier one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Continues {
    /// The earlier run's clock when it stopped (this run's clock starts there).
    pub stopped_at: f64,
    /// The earlier run's clock at the checkpoint the tree's state is from.
    pub checkpoint_at: f64,
    /// The actions that were under way and start again: uid and ID.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub restarted: Vec<(u32, String)>,
}

/// The node a run resumes at.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ResumedAt {
    pub uid: u32,
    pub id: String,
    pub path: String,
}

/// Control-loop timing. Periods are measured only when the loop is paced by the
/// wall clock (time_scale > 0).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct LoopStats {
    pub nominal_period_ms: f64,
    pub periods: usize,
    pub rate_hz: f64,
    pub jitter_p50_ms: f64,
    pub jitter_p99_ms: f64,
    pub jitter_max_ms: f64,
    /// Times the watchdog held the robot (no command for two periods).
    #[serde(default)]
    pub watchdog_holds: u64,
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
            watchdog_holds: 0,
        }
    }
}

/// An event with the simulated (or scaled wall) time it happened at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stamped {
    pub t: f64,
    #[serde(flatten)]
    pub event: ExecEvent,
}

/// What a run hands its caller, in the order it happened: its own events and
/// what the plugins emitted meanwhile. The session wraps these into its stream.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum RunItem {
    Exec(Stamped),
    Plugin(crate::plugins::PluginEvent),
}

impl RunItem {
    pub fn exec(t: f64, event: ExecEvent) -> RunItem {
        RunItem::Exec(Stamped { t, event })
    }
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
