//! How a tree is executed: the options every frontend builds (the CLI from the
//! config with its flags over it) and the runner reads.

use std::path::PathBuf;

/// How a tree is executed: runs, seeds, clock and where outcomes go.
#[derive(Debug, Clone)]
pub struct ExecOptions {
    pub runs: u32,
    pub seed: u64,
    pub time_scale: crate::exec::TimeScale,
    /// Outcomes appended here (what `stats` reads); None records nothing there.
    pub record: Option<PathBuf>,
    /// The pace a simulated run is watched at (the TUI's speed keys change it).
    pub watch: crate::exec::WatchSpeed,
    /// Groot2 / Foxglove servers and BT.CPP log files for the runs.
    pub monitors: crate::monitor::settings::Monitors,
}
