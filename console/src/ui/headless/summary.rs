//! The closing lines of an execution: the per-node table of a single run, or
//! one line per run and the success rates of several.

use super::printer::Printed;
use crate::bt::engine::Status;
use crate::exec::record;
use crate::session::{ExecOutcome, SessionEnded};
use std::io::Write;

/// Writes the closing lines to stdout (the trace's tallies with the run's
/// outcomes); a single run's end line says what the session's end said of
/// the staff and the steps not verified.
pub fn write(
    out: &ExecOutcome,
    printed: Printed,
    runs: u32,
    ended: &SessionEnded,
) -> std::io::Result<()> {
    let stdout = std::io::stdout();
    let mut w = stdout.lock();
    let mut traces = printed.runs.into_iter();
    let (mut succeeded, mut unaided) = (0, 0);
    for (k, r) in out.runs.iter().enumerate() {
        let mut trace = traces.next().unwrap_or_default();
        trace.add_outcomes(&r.outcomes);
        if r.status == Status::Success {
            succeeded += 1;
            if r.alerts == 0 {
                unaided += 1;
            }
        }
        // A result a monitor's hook gave is no result of the robot's.
        let replaced: u32 = trace.tallies.nodes.values().map(|t| t.replaced).sum();
        let hooked = if replaced > 0 {
            format!(
                " ({} from a {} hook, not from the nodes)",
                super::printer::count(replaced as usize, "result"),
                trace.tallies.hooks_by.as_deref().unwrap_or("monitor")
            )
        } else {
            String::new()
        };
        if runs == 1 {
            writeln!(w)?;
            write!(w, "{}", trace.table())?;
            let l = &r.loop_stats;
            let owed = ended.owed();
            writeln!(
                w,
                "{}{hooked} after {:.2} s ({} ticks){}{}",
                if r.stopped {
                    "stopped by the operator (tree halted, robot safe-stopped)".to_string()
                } else {
                    r.status.to_string()
                },
                r.sim_time_s,
                r.ticks,
                if l.periods > 0 {
                    format!(
                        "; loop {:.1} Hz, jitter p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms{}",
                        l.rate_hz,
                        l.jitter_p50_ms,
                        l.jitter_p99_ms,
                        l.jitter_max_ms,
                        if l.watchdog_holds > 0 {
                            format!("; the watchdog held the robot {} times", l.watchdog_holds)
                        } else {
                            String::new()
                        }
                    )
                } else {
                    String::new()
                },
                if owed.is_empty() {
                    String::new()
                } else {
                    format!(" — {owed}")
                }
            )?;
        } else {
            writeln!(
                w,
                "run {:>3} (seed {}): {}{hooked} after {:.1} s, {}",
                k + 1,
                r.seed,
                if r.stopped {
                    "stopped (robot safe-stopped)".to_string()
                } else {
                    r.status.to_string()
                },
                r.sim_time_s,
                crate::session::ending::handed_to_staff(r.alerts),
            )?;
        }
    }
    if runs > 1 {
        writeln!(
            w,
            "\n{succeeded}/{runs} runs ended in SUCCESS, {unaided} of them with no step handed to staff"
        )?;
        write!(w, "{}", record::rates_markdown(&record::rates(&out.lines)))?;
        let owed = ended.owed();
        if !owed.is_empty() {
            writeln!(w, "over the {runs} runs: {owed}")?;
        }
    }
    Ok(())
}
