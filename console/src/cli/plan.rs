//! `plan`: the planning dialogue, headless.

use super::exit::Exit;
use super::interrupt::{on_interrupt, said_stopped};
use anyhow::{bail, Context, Result};
use clap::Args;
use moa_console::session::operators::{
    AnswersFile, FileOperator, RecordedOperator, SessionOperator, StdinOperator,
};
use moa_console::session::{PlanOutcome, Runner, RunnerOptions, SessionConfig, Start};
use moa_console::ui::headless::{self, Style};
use std::path::PathBuf;

#[derive(Args)]
pub struct PlanArgs {
    #[command(flatten)]
    session: super::session_file::SessionFile,
    /// The task, as the operator would type it.
    #[arg(long, required_unless_present_any = ["resume", "replay"])]
    instruction: Option<String>,
    /// Operator answers: a TOML file, or `-` for JSON lines on stdin.
    #[arg(long, value_name = "FILE|-")]
    answers: Option<String>,
    /// Continue a session that stopped; nothing answered is asked again.
    #[arg(long, value_name = "ID", conflicts_with = "replay")]
    resume: Option<String>,
    /// Re-run a recorded session as a new one: every model reply and operator
    /// answer from the recording, no model called (a differing request is an error).
    #[arg(long, value_name = "ID", conflicts_with_all = ["instruction", "answers"])]
    replay: Option<String>,
    /// Events as JSON lines.
    #[arg(long)]
    json: bool,
    /// Where tree versions are written (`DIR/SESSION/vN.xml`, `final.xml`).
    #[arg(long, value_name = "DIR", default_value = "plans")]
    out: PathBuf,
}

/// `--answers -` asks its questions as JSON events on stdout: without
/// --json they would be mixed with the readable lines, so it is refused.
pub(super) fn one_stdout_format(answers: Option<&str>, json: bool) -> Result<()> {
    if answers == Some("-") && !json {
        bail!("--answers - asks its questions as JSON lines on stdout: add --json (or give --answers FILE for the readable trace)");
    }
    Ok(())
}

/// The operator a headless frontend has: a recording (replay), stdin, a file, or none.
/// An answers file read before the session opens, so that one that does not
/// read leaves no session behind.
pub(super) fn answers_file(answers: Option<&str>) -> Result<Option<FileOperator>> {
    match answers {
        Some(path) if path != "-" => {
            Ok(Some(FileOperator::load(path).map_err(anyhow::Error::msg)?))
        }
        _ => Ok(None),
    }
}

pub(super) fn headless_operator(
    answers: Option<&str>,
    file: Option<FileOperator>,
    replay: Option<&str>,
    runner: &Runner,
) -> Result<Box<dyn SessionOperator>> {
    if let Some(file) = file {
        return Ok(Box::new(file));
    }
    Ok(match (replay, answers) {
        (Some(recorded), _) => Box::new(RecordedOperator {
            store: runner
                .store()
                .context("a replay needs the session store")?
                .clone(),
            session: recorded.to_string(),
        }),
        (None, Some("-")) => Box::new(StdinOperator {
            bus: runner.bus().clone(),
        }),
        (None, Some(path)) => Box::new(FileOperator::load(path).map_err(anyhow::Error::msg)?),
        (None, None) => Box::new(FileOperator(AnswersFile::default())),
    })
}

/// Exit status: `Exit::of_plan` (0 planned, 3 operator questions left
/// unanswered: resume with more answers, 4 the turn cap was reached, 130
/// stopped by the operator); 1 an error.
pub fn plan(a: PlanArgs) -> Result<Exit> {
    let file = a.session.path("plan")?;
    one_stdout_format(a.answers.as_deref(), a.json)?;
    let config = SessionConfig::load(&file)?;
    let runner = Runner::new(
        config,
        RunnerOptions::for_file("plan", &file, a.out.clone())?,
    );
    let style = if a.json {
        Style::Json
    } else {
        Style::Readable { exec_trace: true }
    };
    let start = match (&a.resume, &a.replay, &a.instruction) {
        (Some(id), _, _) => Start::Resume { id: id.clone() },
        (None, Some(id), _) => Start::Replay { id: id.clone() },
        (None, None, Some(i)) => Start::New {
            instruction: i.clone(),
        },
        (None, None, None) => bail!("give --instruction, --resume ID or --replay ID"),
    };
    let answers = answers_file(a.answers.as_deref())?;
    on_interrupt(&runner)?;
    let driven = headless::drive(runner, style, start, |runner| {
        let mut operator =
            headless_operator(a.answers.as_deref(), answers, a.replay.as_deref(), runner)?;
        anyhow::Ok(runner.plan(operator.as_mut())?)
    })?;
    if let PlanOutcome::Stopped = driven.outcome {
        let resume = |id: &str| super::session_file::resume_command("plan", &file, id);
        said_stopped(
            "the answers given so far are kept",
            driven.session.as_deref().map(resume).as_deref(),
        );
    }
    Ok(Exit::of_plan(&driven.outcome))
}
