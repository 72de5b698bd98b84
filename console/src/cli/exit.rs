//! The exit statuses as `--help` lists them, and the console's end as one of
//! them. The map from an outcome to its status is the library's
//! (`session/exit.rs`): the session's last event carries the same code.

use moa_console::session::SessionError;
use moa_console::ui::tui::TuiEnd;

/// The status table `--help` shows (clap's own 2 included).
pub const TABLE: &str = "\
Exit status:
  0    done (a single run succeeded; an evaluation's runs all finished)
  1    the input is invalid or the work failed (the error says what and where)
  2    usage error (an unknown flag or a missing argument)
  3    planning needs the operator (headless, no answer for a question)
  4    the dialogue reached its turn cap; the tree is the last draft
  5    not executed: the tree was declined, or an interrupted run was neither
       continued nor restarted
  6    attach: the executor never answered
  130  stopped (Ctrl-C, q, Ctrl-S); 128+N when signal N stopped it
  141  stdout was closed (broken pipe); anything running was stopped";

pub use moa_console::session::exit::Exit;

/// The console's end as headless would give it; a session that a signal
/// or the operator ended before its outcome is a stopped one. `Err` is the
/// session's own error, for `main` to say.
pub fn of_tui(end: &TuiEnd) -> Result<Exit, &SessionError> {
    match (&end.outcome, end.signalled) {
        (_, true) | (None, _) => Ok(Exit::Stopped),
        (Some(Ok(o)), false) => Ok(Exit::of_session(o)),
        (Some(Err(e)), false) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use moa_console::bt::engine::Status;
    use moa_console::session::outcome::RunResult;
    use moa_console::session::{ExecOutcome, PlanOutcome, SessionOutcome};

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

    fn code(s: &SessionOutcome) -> u8 {
        Exit::of_session(s).code()
    }

    #[test]
    fn one_run_exits_0_only_on_success_and_an_evaluation_once_all_runs_finished() {
        assert_eq!(code(&executed(vec![run(Status::Success)], false)), 0);
        assert_eq!(code(&executed(vec![run(Status::Failure)], false)), 1);
        assert_eq!(code(&executed(Vec::new(), false)), 1);
        let eval = vec![run(Status::Failure), run(Status::Success)];
        assert_eq!(code(&executed(eval.clone(), false)), 0);
        // No signal in this process: a stop is Ctrl-C's 130.
        assert_eq!(code(&executed(eval, true)), 130);
        assert_eq!(code(&SessionOutcome::Declined), 5);
        let left = SessionOutcome::NotRestarted {
            summary: String::new(),
        };
        assert_eq!(code(&left), 5);
        assert_eq!(code(&SessionOutcome::AlreadyExecuted), 1);
        let asks = PlanOutcome::NeedOperator {
            turn: 1,
            questions: Vec::new(),
        };
        assert_eq!(code(&SessionOutcome::Planned(asks)), 3);
    }

    #[test]
    fn a_console_ended_by_a_signal_or_before_its_outcome_is_stopped() {
        let done = |outcome, signalled| TuiEnd {
            outcome,
            signalled,
            ..TuiEnd::default()
        };
        let ok = || Some(Ok(SessionOutcome::Declined));
        let ended = |end: TuiEnd| of_tui(&end).ok();
        assert_eq!(ended(done(ok(), false)), Some(Exit::NotExecuted));
        assert_eq!(ended(done(ok(), true)), Some(Exit::Stopped));
        assert_eq!(ended(done(None, false)), Some(Exit::Stopped));
    }

    #[test]
    fn the_help_table_lists_every_code() {
        let all = [
            Exit::Done,
            Exit::Failed,
            Exit::NeedOperator,
            Exit::TurnCap,
            Exit::NotExecuted,
            Exit::Stopped,
            Exit::BrokenPipe,
            Exit::NotAnswering,
        ];
        for e in all {
            let row = format!("\n  {:<5}", e.code());
            assert!(
                TABLE.contains(&row),
                "{e:?} ({}) is not in the table",
                e.code()
            );
        }
        assert!(TABLE.contains("\n  2    usage"));
    }
}
