//! How a session ended, and the one exit status every frontend gives for it.
//!
//! | status | meaning |
//! |---|---|
//! | 0 | planned (`plan`), or the tree ran and succeeded; several runs (`--runs K`): all of them finished |
//! | 1 | the tree failed, or could not run |
//! | 3 | operator answers are missing (resume with more) |
//! | 4 | the planner's turn cap was reached |
//! | 5 | the operator declined the tree, or did not restart an interrupted run |
//! | 130, 128 + N | stopped by Ctrl-C, or by signal N |

use crate::bt::engine::Status;
use crate::dialogue::Question;
use crate::exec::record;
use std::path::PathBuf;

/// How the dialogue ended.
#[derive(Debug, Clone)]
pub enum PlanOutcome {
    Planned {
        xml: String,
        path: PathBuf,
        version: u32,
        /// None when no question was asked.
        rho: Option<f64>,
        turns: u32,
        turn_cap: bool,
    },
    /// The operator must answer these; resume with more answers.
    NeedOperator { turn: u32, questions: Vec<Question> },
    /// The operator cancelled; resumable.
    Stopped,
}

/// One execution of the tree.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub seed: u64,
    pub status: Status,
    pub stopped: bool,
    pub ticks: u64,
    pub sim_time_s: f64,
    pub alerts: u32,
    pub outcomes: Vec<record::Outcome>,
    pub loop_stats: crate::exec::LoopStats,
}

#[derive(Debug, Clone, Default)]
pub struct ExecOutcome {
    pub runs: Vec<RunResult>,
    pub lines: Vec<record::RecordLine>,
    pub stopped: bool,
}

/// What `run` did, for the frontend's exit status.
#[derive(Debug, Clone)]
pub enum SessionOutcome {
    Planned(PlanOutcome),
    Declined,
    Executed(ExecOutcome),
    /// The resumed session had already executed its tree to the end.
    AlreadyExecuted,
    /// A run of the resumed session had not ended, and the operator (or an
    /// answers file with neither `continue` nor `restart`) left it; `summary`
    /// says what it had done.
    NotRestarted {
        summary: String,
    },
}

impl PlanOutcome {
    pub fn exit_code(&self) -> u8 {
        match self {
            PlanOutcome::Planned { turn_cap: true, .. } => 4,
            PlanOutcome::Planned { .. } => 0,
            PlanOutcome::NeedOperator { .. } => 3,
            PlanOutcome::Stopped => crate::signals::stopped_status(),
        }
    }
}

impl ExecOutcome {
    /// One run: 0 only if it succeeded. Several runs are an evaluation: 0 once
    /// they all finished, whatever each one's status.
    pub fn exit_code(&self) -> u8 {
        if self.stopped {
            return crate::signals::stopped_status();
        }
        match self.runs.as_slice() {
            [one] if one.status == Status::Success => 0,
            [_] | [] => 1,
            _ => 0,
        }
    }
}

impl SessionOutcome {
    pub fn exit_code(&self) -> u8 {
        match self {
            SessionOutcome::Planned(p) => p.exit_code(),
            SessionOutcome::Declined | SessionOutcome::NotRestarted { .. } => 5,
            SessionOutcome::AlreadyExecuted => 1,
            SessionOutcome::Executed(out) => out.exit_code(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(status: Status) -> RunResult {
        RunResult {
            seed: 0,
            status,
            stopped: false,
            ticks: 1,
            sim_time_s: 0.0,
            alerts: 0,
            outcomes: Vec::new(),
            loop_stats: Default::default(),
        }
    }

    fn executed(runs: Vec<RunResult>, stopped: bool) -> SessionOutcome {
        SessionOutcome::Executed(ExecOutcome {
            runs,
            lines: Vec::new(),
            stopped,
        })
    }

    #[test]
    fn one_run_exits_0_only_on_success_and_an_evaluation_once_all_runs_finished() {
        assert_eq!(executed(vec![run(Status::Success)], false).exit_code(), 0);
        assert_eq!(executed(vec![run(Status::Failure)], false).exit_code(), 1);
        assert_eq!(executed(Vec::new(), false).exit_code(), 1);
        let eval = vec![run(Status::Failure), run(Status::Success)];
        assert_eq!(executed(eval.clone(), false).exit_code(), 0);
        // No signal in this process: a stop is Ctrl-C's 130.
        assert_eq!(executed(eval, true).exit_code(), 130);
        assert_eq!(SessionOutcome::Declined.exit_code(), 5);
        assert_eq!(
            SessionOutcome::NotRestarted {
                summary: String::new()
            }
            .exit_code(),
            5
        );
        assert_eq!(SessionOutcome::AlreadyExecuted.exit_code(), 1);
        assert_eq!(
            SessionOutcome::Planned(PlanOutcome::NeedOperator {
                turn: 1,
                questions: Vec::new()
            })
            .exit_code(),
            3
        );
    }
}
