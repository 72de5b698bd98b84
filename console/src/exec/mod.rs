//! Execution: action nodes drive a policy and the robot through a control loop,
//! condition nodes are judged on the observations around the last action, and
//! every outcome is recorded per (action ID, policy).
//!
//! It owns its bindings (`bindings::Bindings`: instances, action and condition
//! bindings, `[exec]`) and its events (`RunItem`); a session embeds the one and
//! wraps the other. May import: `bt`, `input`, `plugins`. Never: `session`,
//! `dialogue`, `ui`.

pub mod bindings;
pub mod chunking;
pub mod events;
mod leaves;
pub mod observe;
pub mod record;
pub mod recovery;
mod rig;
mod run;
pub mod safety;
pub mod watch;
mod watchdog;

pub use bindings::{Bindings, ExecSettings, OnBudget};
pub use events::{
    ActionEnd, Continues, ExecEvent, InstanceState, LoopStats, NodeRow, ResumedAt, RunItem,
    Stamped, VerdictKind,
};
pub use leaves::INFORM_STAFF;
pub use observe::{Observer, RobotTap};
pub use run::{
    check_time_scale, ExecError, Executor, RunSummary, StopHandle, RATES_HZ, TIME_SCALES,
};
pub use watch::WatchSpeed;
