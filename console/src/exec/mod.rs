//! Execution: action nodes drive a policy and the robot through a control loop,
//! condition nodes are judged on the observations around the last action, and
//! every outcome is recorded per (action ID, policy).

pub mod chunking;
pub mod events;
mod leaves;
pub mod record;
mod rig;
mod run;
pub mod safety;
mod watchdog;

// The session config lives with the session; execution reads its bindings.
pub use crate::session::config::{self as config, ConfigError, OnBudget, SessionConfig};
pub use events::{ActionEnd, ExecEvent, InstanceState, LoopStats, NodeRow, Stamped, VerdictKind};
pub use leaves::INFORM_STAFF;
pub use run::{
    check_time_scale, ExecError, Executor, RunSummary, StopHandle, RATES_HZ, TIME_SCALES,
};
