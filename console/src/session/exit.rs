//! The process's outcomes and their exit statuses, in one place: every command
//! returns an `Exit`, the CLI's `main` alone turns it into the status, and the
//! session's last event (`SESSION_ENDED`) carries the same code, so a
//! frontend can show it before the process ends. The CLI's `exit.rs` holds the
//! table `--help` prints.

use super::outcome::{ExecOutcome, PlanOutcome, SessionOutcome};
use crate::bt::engine::Status;
use std::process::ExitCode;

/// How the process ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    Done,
    Failed,
    NeedOperator,
    TurnCap,
    NotExecuted,
    /// The operator or a signal stopped the work; the session is resumable.
    Stopped,
    BrokenPipe,
    /// `attach`: the executor never answered.
    NotAnswering,
}

impl Exit {
    pub fn code(self) -> u8 {
        match self {
            Exit::Done => 0,
            Exit::Failed => 1,
            Exit::NeedOperator => 3,
            Exit::TurnCap => 4,
            Exit::NotExecuted => 5,
            Exit::Stopped => crate::signals::stopped_status(),
            Exit::BrokenPipe => 141,
            Exit::NotAnswering => 6,
        }
    }

    /// Done when `ok`, else failed: a check's verdict.
    pub fn ok_if(ok: bool) -> Exit {
        if ok {
            Exit::Done
        } else {
            Exit::Failed
        }
    }

    pub fn of_plan(p: &PlanOutcome) -> Exit {
        match p {
            PlanOutcome::Planned { turn_cap: true, .. } => Exit::TurnCap,
            PlanOutcome::Planned { .. } => Exit::Done,
            PlanOutcome::NeedOperator { .. } => Exit::NeedOperator,
            PlanOutcome::Stopped => Exit::Stopped,
        }
    }

    /// One run: done only if it succeeded. Several runs are an evaluation:
    /// done once they all finished, whatever each one's status.
    pub fn of_exec(out: &ExecOutcome) -> Exit {
        if out.stopped {
            return Exit::Stopped;
        }
        match out.runs.as_slice() {
            [one] => Exit::ok_if(one.status == Status::Success),
            [] => Exit::Failed,
            _ => Exit::Done,
        }
    }

    pub fn of_session(s: &SessionOutcome) -> Exit {
        match s {
            SessionOutcome::Planned(p) => Exit::of_plan(p),
            SessionOutcome::Declined | SessionOutcome::NotRestarted { .. } => Exit::NotExecuted,
            SessionOutcome::AlreadyExecuted => Exit::Failed,
            SessionOutcome::Executed(out) => Exit::of_exec(out),
        }
    }
}

impl From<Exit> for ExitCode {
    fn from(e: Exit) -> ExitCode {
        ExitCode::from(e.code())
    }
}
