//! `run`: one session from instruction to executed tree, headless.

use super::exec::{finish_exec, ExecFlags};
use super::frontend::{stopper, Printer};
use super::interrupt::{on_interrupt, said_stopped, stopped_by, stopped_status};
use super::plan::{config_text, headless_operator};
use anyhow::{bail, Result};
use clap::Args;
use moa_console::session::{
    PlanOutcome, Runner, RunnerOptions, SessionConfig, SessionOutcome, Start,
};
use moa_console::ui::tui::{self, TuiOptions};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args)]
pub struct RunArgs {
    /// The session config: models, experts, vocabulary, robot, policies, checkers.
    #[arg(value_name = "SESSION.toml")]
    config: PathBuf,
    /// The task, as the operator would type it.
    #[arg(long, required_unless_present = "resume")]
    instruction: Option<String>,
    /// Continue a session that stopped or was killed: nothing answered is asked
    /// again, and an interrupted execution runs again only on the operator's word.
    #[arg(long, value_name = "ID", conflicts_with = "instruction")]
    resume: Option<String>,
    /// Operator answers and decisions: a TOML file, or `-` for JSON lines on stdin.
    #[arg(long, value_name = "FILE|-")]
    answers: Option<String>,
    #[command(flatten)]
    run: ExecFlags,
    /// Never open the terminal UI, even on a terminal.
    #[arg(long)]
    headless: bool,
    /// No bell when an alert arrives (terminal UI).
    #[arg(long)]
    no_bell: bool,
    /// Where tree versions are written (`DIR/SESSION/vN.xml`, `final.xml`).
    #[arg(long, value_name = "DIR", default_value = "plans")]
    out: PathBuf,
}

/// Exit status: 0 the tree ran and succeeded, 1 it failed or could not run, 3
/// operator answers are missing, 4 the turn cap was reached, 5 the operator
/// declined the tree, 130 stopped by the operator.
pub fn run(a: RunArgs) -> Result<ExitCode> {
    let config = SessionConfig::load(&a.config)?;
    let opts = a.run.options(&config)?;
    let mut runner = Runner::new(
        config,
        RunnerOptions {
            command: "run",
            out_dir: a.out.clone(),
            extra_plugin_dirs: Vec::new(),
            config_text: config_text(&a.config)?,
            config_path: Some(a.config.clone()),
        },
    );
    let start = match (&a.resume, &a.instruction) {
        (Some(id), _) => Start::Resume { id: id.clone() },
        (None, Some(i)) => Start::New {
            instruction: i.clone(),
        },
        (None, None) => bail!("give --instruction or --resume ID"),
    };
    // On a terminal, with nobody else answering, the operator is at the keyboard.
    let terminal = std::io::stdin().is_terminal() && std::io::stdout().is_terminal();
    if terminal && !a.headless && !a.run.json && a.answers.is_none() {
        return tui(runner, start, opts, &a);
    }
    let printer = Printer::start(runner.bus(), a.run.style(), stopper(&runner));
    let resume = format!("moa-console run {} --resume", a.config.display());
    let outcome = (|| -> Result<SessionOutcome> {
        runner.begin(start)?;
        on_interrupt(&runner)?;
        let mut operator = headless_operator(a.answers.as_deref(), None, &runner)?;
        Ok(runner.run_session(operator.as_mut(), &opts)?)
    })();
    let session = runner.session_id().map(str::to_string);
    // The session's own error first: a store that fails says so there with how to go on.
    let finished = runner.finish();
    let printed = printer.finish();
    let outcome = outcome?;
    finished?;
    let printed = printed?;
    Ok(match outcome {
        SessionOutcome::Planned(PlanOutcome::NeedOperator { .. }) => ExitCode::from(3),
        SessionOutcome::Planned(PlanOutcome::Stopped) => {
            said_stopped(
                "the answers given so far are kept",
                session.map(|id| format!("{resume} {id}")).as_deref(),
            );
            ExitCode::from(stopped_status())
        }
        SessionOutcome::Planned(PlanOutcome::Planned { .. }) => ExitCode::from(4),
        SessionOutcome::Declined => {
            if !a.run.json {
                outln!(
                    "not executed: the operator declined (resume with --resume {})",
                    session.unwrap_or_default()
                )?;
            }
            ExitCode::from(5)
        }
        SessionOutcome::NotRestarted => {
            let id = session.unwrap_or_default();
            errln!(
                "session {id}: its interrupted run was not repeated (the answers do not say restart); to repeat it: {resume} {id} --answers FILE with restart = true under [run], or --answers - and answer the ASK_RESTART"
            );
            ExitCode::from(5)
        }
        SessionOutcome::AlreadyExecuted => {
            bail!(
                "session {} has already executed its tree; start a new session, or run the tree with exec",
                session.unwrap_or_default()
            )
        }
        SessionOutcome::Executed(out) => {
            if out.stopped {
                said_stopped(
                    "the tree was halted and the robot safe-stopped",
                    session.map(|id| format!("{resume} {id}")).as_deref(),
                );
            }
            finish_exec(&out, printed, &a.run)?
        }
    })
}

fn tui(
    runner: Runner,
    start: Start,
    opts: moa_console::session::ExecOptions,
    a: &RunArgs,
) -> Result<ExitCode> {
    let instruction = a.instruction.clone().unwrap_or_default();
    on_interrupt(&runner)?;
    let end = tui::run(
        runner,
        start,
        opts,
        &instruction,
        TuiOptions {
            log: super::logging::path(),
            ..TuiOptions::from_env(!a.no_bell)
        },
    )?;
    if end.signalled {
        match stopped_by() {
            Some(sig) => {
                errln!("stopped by {sig}: the robot was stopped and the session left resumable")
            }
            None => errln!(
                "the terminal went away: the robot was stopped and the session left resumable"
            ),
        }
        return Ok(ExitCode::from(stopped_status()));
    }
    let Some(outcome) = end.outcome else {
        return Ok(ExitCode::from(stopped_status()));
    };
    Ok(match outcome? {
        SessionOutcome::Planned(PlanOutcome::NeedOperator { .. }) => ExitCode::from(3),
        SessionOutcome::Planned(PlanOutcome::Stopped) => ExitCode::from(stopped_status()),
        SessionOutcome::Planned(PlanOutcome::Planned { .. }) => ExitCode::from(4),
        SessionOutcome::Declined => ExitCode::from(5),
        SessionOutcome::AlreadyExecuted => ExitCode::from(1),
        SessionOutcome::NotRestarted => ExitCode::from(5),
        SessionOutcome::Executed(out) if out.stopped => ExitCode::from(stopped_status()),
        SessionOutcome::Executed(out) => {
            if out
                .runs
                .iter()
                .all(|r| r.status == moa_console::bt::engine::Status::Success)
            {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
    })
}

/// `moa-console` alone, on a terminal: the stored sessions; review one, or
/// resume it with the config it last ran with.
pub fn browse() -> Result<ExitCode> {
    use moa_console::session::Store;
    use moa_console::ui::tui::sessions::{self, Choice};
    if !(std::io::stdin().is_terminal() && std::io::stdout().is_terminal()) {
        bail!("no command given: see moa-console --help (the sessions browser needs a terminal)");
    }
    let store = Store::open(&moa_console::session::default_path())?;
    let mut rows = store.sessions()?;
    rows.reverse();
    let ui = TuiOptions {
        log: super::logging::path(),
        ..TuiOptions::from_env(true)
    };
    match sessions::browse(&rows, &ui)? {
        None => Ok(ExitCode::SUCCESS),
        Some(Choice::Review(id)) => {
            super::replay::show(store.events(&id)?, false, &format!("session {id}"))
        }
        Some(Choice::Resume(id)) => {
            let row = store.session(&id)?;
            let Some(path) = row.config_path.map(PathBuf::from).filter(|p| p.exists()) else {
                bail!(
                    "session {id} has no config file on record (or it moved): moa-console run SESSION.toml --resume {id}"
                );
            };
            drop(store);
            let config = SessionConfig::load(&path)?;
            // As `run --resume` with no flags: one run, the config's seed and clock.
            let opts = moa_console::session::ExecOptions {
                runs: 1,
                seed: config.seed.unwrap_or(0),
                time_scale: config.bindings.exec.time_scale,
                record: Some(
                    config
                        .bindings
                        .exec
                        .record
                        .clone()
                        .unwrap_or_else(moa_console::exec::record::default_path),
                ),
            };
            let runner = Runner::new(
                config,
                RunnerOptions {
                    command: "run",
                    out_dir: PathBuf::from("plans"),
                    extra_plugin_dirs: Vec::new(),
                    config_text: config_text(&path)?,
                    config_path: Some(path),
                },
            );
            on_interrupt(&runner)?;
            let end = tui::run(runner, Start::Resume { id }, opts, &row.instruction, ui)?;
            Ok(match end.outcome {
                Some(Ok(_)) => ExitCode::SUCCESS,
                Some(Err(e)) => return Err(e.into()),
                None => ExitCode::from(stopped_status()),
            })
        }
    }
}
