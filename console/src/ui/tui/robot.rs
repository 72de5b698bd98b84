//! What the robot is doing, derived once from the state: the top line's fixed
//! field, the execution panel's first line and the fallback screen all show
//! this one value, so no panel can contradict another. Also the monitors and
//! recordings the session has on (`groot2 :1667 · foxglove :8765 · mcap …`).

use super::state::{App, Prompt};
use crate::monitor::settings::Monitors;

/// Why a run holds the robot where it is.
#[derive(Debug, Clone, PartialEq)]
pub enum Hold {
    /// A failed step is being repaired (the step's path).
    Repair(String),
    /// A monitor's breakpoint (node id, who set it).
    Breakpoint(String, String),
    /// The run waits on the operator's word.
    Operator,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Robot {
    /// A run is under way (the action running, if one is).
    Moving(Option<String>),
    Holding(Hold),
    /// A stop was asked for and the run has not said it stopped yet.
    Stopping,
    /// The tree was halted and the robot safe-stopped this long after the request.
    SafeStopped(f64),
    /// No run is under way.
    Idle,
}

impl Robot {
    /// Of the console's state: the one place this is decided.
    pub fn of(app: &App) -> Robot {
        let e = &app.exec;
        if let Some(ms) = e.stopped_ms {
            return Robot::SafeStopped(ms);
        }
        if !app.executing {
            return Robot::Idle;
        }
        if app.stop_requested {
            return Robot::Stopping;
        }
        match &e.paused {
            Some((path, by)) if by == "recovery" => Robot::Holding(Hold::Repair(path.clone())),
            Some((id, by)) => Robot::Holding(Hold::Breakpoint(id.clone(), by.clone())),
            None if app.prompt.is_some() && !matches!(app.prompt, Some(Prompt::Repair(_))) => {
                Robot::Holding(Hold::Operator)
            }
            None => Robot::Moving(e.action.as_ref().map(|a| a.name.clone())),
        }
    }

    /// The top line's field: short, and never cut.
    pub fn short(&self) -> String {
        match self {
            Robot::Moving(_) => "▶ moving".into(),
            Robot::Holding(Hold::Repair(_)) => "⏸ holding: repair".into(),
            Robot::Holding(Hold::Breakpoint(_, by)) => format!("⏸ holding: breakpoint ({by})"),
            Robot::Holding(Hold::Operator) => "⏸ holding: operator".into(),
            Robot::Stopping => "■ stopping…".into(),
            Robot::SafeStopped(ms) => format!("■ safe-stopped {ms:.1} ms after the request"),
            Robot::Idle => "○ idle".into(),
        }
    }

    /// In full, for the execution panel and the fallback screen.
    pub fn long(&self) -> String {
        match self {
            Robot::Moving(Some(a)) => format!("▶ the robot moves: {a}"),
            Robot::Moving(None) => "▶ the robot moves (between actions)".into(),
            Robot::Holding(Hold::Repair(path)) => {
                format!("⏸ the robot holds: the plan is being repaired at {path}")
            }
            Robot::Holding(Hold::Breakpoint(id, by)) => {
                format!("⏸ the robot holds: {by}'s breakpoint at {id}")
            }
            Robot::Holding(Hold::Operator) => "⏸ the robot holds: waiting for your word".into(),
            Robot::Stopping => "■ stopping: the tree halts, the robot safe-stops".into(),
            Robot::SafeStopped(ms) => {
                format!("■ tree halted and robot safe-stopped {ms:.1} ms after the request")
            }
            Robot::Idle => "○ the robot is idle".into(),
        }
    }
}

/// The monitors and recordings on, as the top line names them.
pub fn monitors(m: &Monitors) -> Vec<String> {
    let file = |p: &std::path::Path| {
        p.file_name()
            .map_or_else(|| p.display().to_string(), |f| f.to_string_lossy().into())
    };
    let mut out = Vec::new();
    if let Some(a) = m.groot2 {
        out.push(format!("groot2 :{}", a.port()));
    }
    if let Some(a) = m.foxglove {
        out.push(format!("foxglove :{}", a.port()));
    }
    if let Some(p) = &m.mcap {
        out.push(format!("mcap {}", file(p)));
    }
    if let Some(p) = &m.btlog {
        out.push(format!("btlog {}", file(p)));
    }
    if let Some(p) = &m.btdb {
        out.push(format!("btdb {}", file(p)));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_monitors_are_named_by_port_and_file() {
        let m = Monitors {
            groot2: Some("127.0.0.1:1667".parse().unwrap()),
            foxglove: Some("0.0.0.0:8765".parse().unwrap()),
            mcap: Some("/tmp/x/run.mcap".into()),
            ..Monitors::default()
        };
        assert_eq!(
            monitors(&m),
            ["groot2 :1667", "foxglove :8765", "mcap run.mcap"]
        );
        assert!(monitors(&Monitors::default()).is_empty());
    }

    #[test]
    fn a_stop_outranks_a_hold_and_ends_as_safe_stopped() {
        let mut app = App::new("x", false, false);
        assert_eq!(Robot::of(&app), Robot::Idle);
        app.executing = true;
        app.exec.paused = Some(("/root/step".into(), "recovery".into()));
        assert_eq!(
            Robot::of(&app),
            Robot::Holding(Hold::Repair("/root/step".into()))
        );
        app.stop_requested = true;
        assert_eq!(Robot::of(&app), Robot::Stopping);
        app.exec.stopped_ms = Some(4.6);
        app.executing = false;
        assert_eq!(Robot::of(&app), Robot::SafeStopped(4.6));
        assert_eq!(
            Robot::of(&app).short(),
            "■ safe-stopped 4.6 ms after the request"
        );
    }
}
