//! The headless frontend: the session's events printed as JSON lines or a
//! readable trace, the operator's answers from a file or stdin (the session's
//! operators), and the closing lines. `drive` runs any session work this way.

pub mod printer;
mod progress;
pub mod summary;

pub use printer::{OutputError, Printed, Printer, Style, Trace};

use crate::session::{Ending, Ends, Runner, SessionEnded, SessionError, Start};

/// What a headless session left: the work's result, what the printer
/// tallied, and the session's id (none for a detached `exec`).
pub struct Driven<T> {
    pub outcome: T,
    pub printed: Printed,
    pub session: Option<String>,
    /// The stream's last event, as it was said.
    pub ended: SessionEnded,
}

/// Runs `work` on `runner` headless: the printer subscribes before anything is
/// emitted (and stops the session when stdout closes), the session begins at
/// `start`, `work` runs, the session says how it ended (`SESSION_ENDED`),
/// then the runner and the printer close in that order.
/// The work's own error comes first: a store that fails says so there, with how
/// to go on.
pub fn drive<T, E>(
    mut runner: Runner,
    style: Style,
    start: Start,
    work: impl FnOnce(&mut Runner) -> Result<T, E>,
) -> Result<Driven<T>, E>
where
    T: Ends,
    E: From<SessionError> + From<OutputError> + std::fmt::Display,
{
    let stopper = runner.stopper();
    let calls = runner.calls_in_flight();
    let printer = Printer::start(runner.bus(), style, Some(calls), move || stopper.stop());
    let outcome = runner
        .begin(start)
        .map_err(E::from)
        .and_then(|()| work(&mut runner));
    let session = runner.session_id().map(str::to_string);
    let ended = runner.end(&match &outcome {
        Ok(o) => o.ending(),
        Err(e) => Ending::Failed(e.to_string()),
    });
    let finished = runner.finish();
    let printed = printer.finish();
    let outcome = outcome?;
    finished?;
    Ok(Driven {
        outcome,
        printed: printed?,
        session,
        ended,
    })
}
