//! How a session ended: what planning and execution give the frontends (the
//! exit status of each is `session/exit.rs`'s).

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
