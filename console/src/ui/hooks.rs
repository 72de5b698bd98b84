//! How both frontends say what a monitor's hooks did: one sentence each,
//! the same in the readable trace and the terminal UI.

use crate::bt::engine::{HookKind, HookPosition, Status};

/// A hook's kind as a sentence names it.
pub fn hook_kind(kind: HookKind) -> &'static str {
    match kind {
        HookKind::Breakpoint => "breakpoint",
        HookKind::Replace => "replace hook",
    }
}

/// A hook put on `node`, as the trace and the TUI say it.
pub fn hook_set(
    node: &str,
    kind: HookKind,
    position: HookPosition,
    status: Status,
    by: &str,
) -> String {
    let at = match position {
        HookPosition::Before => "before",
        HookPosition::After => "after",
    };
    match kind {
        HookKind::Breakpoint => {
            format!("{by} set a breakpoint {at} {node}: the robot will hold there")
        }
        HookKind::Replace if status.is_completed() => format!(
            "{by} set a replace hook on {node} ({at} its tick): {status} instead of its result"
        ),
        HookKind::Replace => {
            format!("{by} set a replace hook on {node} that lets it tick ({status})")
        }
    }
}

/// A result a hook gave instead of `node`'s own.
pub fn hook_applied(node: &str, kind: HookKind, status: Status, by: &str, times: u32) -> String {
    let times = if times > 1 {
        format!(", {times} ticks")
    } else {
        String::new()
    };
    match kind {
        HookKind::Replace => format!("{node}: result replaced by a {by} hook: {status}{times}"),
        HookKind::Breakpoint => {
            format!("{node}: result given by {by} at a breakpoint: {status}{times}")
        }
    }
}
