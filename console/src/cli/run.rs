//! `run`: one session from instruction to executed tree, headless.

use super::exec::{closing_lines, ExecFlags};
use super::exit::Exit;
use super::interrupt::{on_interrupt, said_stopped, stopped_by};
use super::plan::{answers_file, headless_operator};
use anyhow::{bail, Result};
use clap::Args;
use moa_console::session::{
    ExecOptions, PlanOutcome, Runner, RunnerOptions, SessionConfig, SessionOutcome, Start,
};
use moa_console::ui::headless;
use moa_console::ui::tui::{self, TuiOptions};
use std::io::IsTerminal;
use std::path::PathBuf;

#[derive(Args)]
pub struct RunArgs {
    #[command(flatten)]
    session: super::session_file::SessionFile,
    /// The task, as the operator would type it.
    #[arg(long, required_unless_present = "resume")]
    instruction: Option<String>,
    /// Continue a session that stopped or was killed: nothing answered is asked
    /// again; a run that did not end goes on from its stop, or runs again from
    /// its first step, only on the operator's word. The first run's --out,
    /// --runs, --seed, --time-scale, --record and monitors are kept unless given.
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
    /// Where tree versions are written (`DIR/SESSION/vN.xml`, `final.xml`)
    /// [default: plans; a resumed session: as its first run].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// Exit status: `Exit::of_session` (0 the tree ran and succeeded, 1 it
/// failed or could not run, 3 operator answers are missing, 4 the turn cap was
/// reached, 5 the operator declined the tree, 130 stopped by the operator).
pub fn run(a: RunArgs) -> Result<Exit> {
    let config_path = a.session.path("run")?;
    super::plan::one_stdout_format(a.answers.as_deref(), a.run.json)?;
    let config = SessionConfig::load(&config_path)?;
    // A resumed session runs as its first run did, unless told otherwise.
    let kept = match &a.resume {
        Some(id) => moa_console::session::kept_options(&config, id).map_err(anyhow::Error::msg)?,
        None => None,
    };
    let opts = a.run.options_over(&config, kept.as_ref())?;
    let out = a
        .out
        .clone()
        .or_else(|| kept.as_ref().map(|k| k.out_dir.clone()))
        .unwrap_or_else(|| PathBuf::from("plans"));
    let mut runner = Runner::new(
        config,
        RunnerOptions::for_file("run", &config_path, out.clone())?,
    );
    // Before planning: a recording and a Foxglove client see the dialogue too.
    // A resumed session's start once it is known that something happens (the
    // session runner's choice): a resume that moves nothing records nothing.
    if a.resume.is_none() {
        runner.start_monitors(&opts.monitors)?;
    }
    let start = match (&a.resume, &a.instruction) {
        (Some(id), _) => Start::Resume { id: id.clone() },
        (None, Some(i)) => Start::New {
            instruction: i.clone(),
        },
        (None, None) => bail!("give --instruction or --resume ID"),
    };
    on_interrupt(&runner)?;
    // On a terminal, with nobody else answering, the operator is at the keyboard.
    let terminal = std::io::stdin().is_terminal() && std::io::stdout().is_terminal();
    if terminal && !a.headless && !a.run.json && a.answers.is_none() {
        // In the console the run is watched in the robot's own time unless told.
        if a.run.speed.is_none() {
            opts.watch.set(1.0);
        }
        return tui(runner, start, opts, &a, (&config_path, &out));
    }
    let file = answers_file(a.answers.as_deref())?;
    let driven = headless::drive(runner, a.run.style(opts.runs), start, |runner| {
        let mut operator = headless_operator(a.answers.as_deref(), file, None, runner)?;
        anyhow::Ok(runner.run_session(operator.as_mut(), &opts)?)
    })?;
    let resume = |id: &str| super::session_file::resume_command("run", &config_path, id);
    let id = driven.session.clone().unwrap_or_default();
    match &driven.outcome {
        SessionOutcome::Planned(PlanOutcome::Stopped) => said_stopped(
            "the answers given so far are kept",
            driven.session.as_deref().map(resume).as_deref(),
        ),
        SessionOutcome::Declined if !a.run.json => {
            outln!("not executed: the operator declined (resume with --resume {id})")?
        }
        SessionOutcome::NotRestarted { summary } => errln!(
            "session {id}: its run did not end ({summary}) and was left as it was (the answers say neither continue nor restart): {} --answers FILE with continue = true under [run] goes on from the stop, restart = true runs it from the first step; or --answers - and answer the ASK_RESTART",
            resume(&id)
        ),
        SessionOutcome::AlreadyExecuted => bail!(
            "session {id} has already executed its tree; start a new session, or run the tree with exec"
        ),
        SessionOutcome::Executed(out) => {
            if out.stopped {
                said_stopped(
                    "the tree was halted and the robot safe-stopped",
                    driven.session.as_deref().map(resume).as_deref(),
                );
            }
            closing_lines(out, driven.printed, &a.run, opts.runs, &driven.ended)?;
        }
        _ => {}
    }
    Ok(Exit::of_session(&driven.outcome))
}

fn tui(
    runner: Runner,
    start: Start,
    opts: ExecOptions,
    a: &RunArgs,
    (config, out): (&std::path::Path, &std::path::Path),
) -> Result<Exit> {
    let instruction = a.instruction.clone().unwrap_or_default();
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
    let trees = end
        .session
        .as_deref()
        .map_or(out.to_path_buf(), |s| out.join(s));
    errln!("{}", farewell(&end, config, &trees));
    if end.signalled {
        match stopped_by() {
            Some(sig) => {
                errln!("stopped by {sig}: the robot was stopped and the session left resumable")
            }
            None => errln!(
                "the terminal went away: the robot was stopped and the session left resumable"
            ),
        }
    }
    super::exit::of_tui(&end).map_err(|e| anyhow::anyhow!("{e}"))
}

/// The one line the terminal keeps once the console has left the screen:
/// the session, how it ended, the robot's state, the files written, and how
/// to resume it when it can be.
fn farewell(end: &tui::TuiEnd, config: &std::path::Path, trees: &std::path::Path) -> String {
    use moa_console::session::SessionOutcome;
    let id = end.session.as_deref().unwrap_or("(none)");
    let result = match (&end.result, end.signalled) {
        (_, true) => "stopped by a signal or a lost terminal",
        (Some(r), false) => r.as_str(),
        (None, false) => "left before its end",
    };
    let mut files = vec![format!("{}/", trees.display())];
    files.extend(end.files.iter().cloned());
    let mut line = format!(
        "session {id} · {result} · robot {} · files {}",
        end.robot.trim_start_matches(['▶', '⏸', '■', '○', ' ']),
        files.join(", ")
    );
    let finished = match &end.outcome {
        Some(Ok(SessionOutcome::Executed(out))) => !out.stopped,
        Some(Ok(SessionOutcome::AlreadyExecuted)) => true,
        _ => false,
    };
    if end.session.is_some() && !finished {
        line += &format!(
            " · resume: {}",
            super::session_file::resume_command("run", config, id)
        );
    }
    line
}

/// `moa-console` alone, on a terminal: the stored sessions; review one, or
/// resume it with the config it last ran with.
pub fn browse() -> Result<Exit> {
    use moa_console::session::Store;
    use moa_console::ui::tui::sessions::Choice;
    if !(std::io::stdin().is_terminal() && std::io::stdout().is_terminal()) {
        bail!("no command given: see moa-console --help (the sessions browser needs a terminal)");
    }
    let store = Store::open(&moa_console::session::default_path())?;
    let rows = store.sessions()?;
    let ui = TuiOptions {
        log: super::logging::path(),
        ..TuiOptions::from_env(true)
    };
    // A review goes back to the list (at its session); q there quits.
    let mut selected = 0;
    let choice = loop {
        match tui::browse(&rows, &ui, selected)? {
            Some(Choice::Review(id)) => {
                selected = rows.iter().position(|r| r.id == id).unwrap_or(0);
                let title = format!("review of session {id}");
                let ui = TuiOptions::from_env(false);
                if !tui::review(store.events(&id)?, &title, ui, true)? {
                    return Ok(Exit::Done);
                }
            }
            other => break other,
        }
    };
    match choice {
        None | Some(Choice::Review(_)) => Ok(Exit::Done),
        Some(Choice::Resume(id)) => {
            let row = store.session(&id)?;
            let Some(path) = row.config_path.map(PathBuf::from).filter(|p| p.exists()) else {
                bail!(
                    "session {id} has no config file on record (or it moved): moa-console run SESSION.toml --resume {id}"
                );
            };
            drop(store);
            let config = SessionConfig::load(&path)?;
            // As `run --resume` with no flags: as the first run ran, watched
            // in the robot's own time.
            let kept =
                moa_console::session::kept_options(&config, &id).map_err(anyhow::Error::msg)?;
            let opts = super::exec::ExecFlags::default().options_over(&config, kept.as_ref())?;
            opts.watch.set(1.0);
            let out = kept.map_or_else(|| PathBuf::from("plans"), |k| k.out_dir);
            // Its monitors start once something happens (as `run --resume`).
            let runner = Runner::new(config, RunnerOptions::for_file("run", &path, out.clone())?);
            on_interrupt(&runner)?;
            let end = tui::run(runner, Start::Resume { id }, opts, &row.instruction, ui)?;
            let trees = end.session.as_deref().map_or(out.clone(), |s| out.join(s));
            errln!("{}", farewell(&end, &path, &trees));
            super::exit::of_tui(&end).map_err(|e| anyhow::anyhow!("{e}"))
        }
    }
}
