//! `plan`: the planning dialogue, headless. `sessions`: what the store holds.

use super::frontend::{stopper, Printer, Style};
use super::interrupt::{said_stopped, stopped_status};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use moa_console::session::operators::{
    AnswersFile, FileOperator, RecordedOperator, SessionOperator, StdinOperator,
};
use moa_console::session::{self, PlanOutcome, Runner, RunnerOptions, SessionConfig, Start, Store};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args)]
pub struct PlanArgs {
    #[arg(long, value_name = "SESSION.toml")]
    config: PathBuf,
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

#[derive(Subcommand)]
pub enum SessionsCommand {
    /// Every session in the store.
    List(StoreArg),
    /// One session: its answers and trees.
    Show(IdArg),
    /// One session as JSON: answers, trees, LLM exchanges.
    Export(IdArg),
    /// Re-emit a session's recorded event stream (JSON lines with --json).
    Replay(ReplayArgs),
}

#[derive(Args)]
pub struct ReplayArgs {
    id: String,
    #[arg(long, value_name = "FILE")]
    store: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct StoreArg {
    /// The session store (default: the data dir's sessions.sqlite).
    #[arg(long, value_name = "FILE")]
    store: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct IdArg {
    id: String,
    #[arg(long, value_name = "FILE")]
    store: Option<PathBuf>,
}

/// The operator a headless frontend has: a recording (replay), stdin, a file, or none.
pub(super) fn headless_operator(
    answers: Option<&str>,
    replay: Option<&str>,
    runner: &Runner,
) -> Result<Box<dyn SessionOperator>> {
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

pub(super) fn config_text(path: &Path) -> Result<String> {
    Ok(moa_console::input::read_text(path)?)
}

/// Exit status: 0 planned, 1 error, 3 operator questions left unanswered (resume
/// with more answers), 4 the turn cap was reached, 130 stopped by the operator.
pub fn plan(a: PlanArgs) -> Result<ExitCode> {
    let config = SessionConfig::load(&a.config)?;
    let mut runner = Runner::new(
        config,
        RunnerOptions {
            command: "plan",
            out_dir: a.out.clone(),
            extra_plugin_dirs: Vec::new(),
            config_text: config_text(&a.config)?,
            config_path: Some(a.config.clone()),
        },
    );
    let style = if a.json {
        Style::Json
    } else {
        Style::Readable { exec_trace: true }
    };
    let printer = Printer::start(runner.bus(), style, stopper(&runner));
    let start = match (&a.resume, &a.replay, &a.instruction) {
        (Some(id), _, _) => Start::Resume { id: id.clone() },
        (None, Some(id), _) => Start::Replay { id: id.clone() },
        (None, None, Some(i)) => Start::New {
            instruction: i.clone(),
        },
        (None, None, None) => bail!("give --instruction, --resume ID or --replay ID"),
    };
    let resume = format!("moa-console plan --config {} --resume", a.config.display());
    let outcome = (|| -> Result<PlanOutcome> {
        runner.begin(start)?;
        super::interrupt::on_interrupt(&runner)?;
        let mut operator = headless_operator(a.answers.as_deref(), a.replay.as_deref(), &runner)?;
        Ok(runner.plan(operator.as_mut())?)
    })();
    let session = runner.session_id().map(str::to_string);
    // The dialogue's own error first: a store that fails says so there with how to go on.
    let finished = runner.finish();
    let printed = printer.finish();
    let outcome = outcome?;
    finished?;
    printed?;
    Ok(match outcome {
        PlanOutcome::Planned { turn_cap: true, .. } => ExitCode::from(4),
        PlanOutcome::Planned { .. } => ExitCode::SUCCESS,
        PlanOutcome::NeedOperator { .. } => ExitCode::from(3),
        PlanOutcome::Stopped => {
            said_stopped(
                "the answers given so far are kept",
                session.map(|id| format!("{resume} {id}")).as_deref(),
            );
            ExitCode::from(stopped_status())
        }
    })
}

pub fn sessions(cmd: SessionsCommand) -> Result<ExitCode> {
    // Read only: listing or exporting never creates a store or writes to one.
    let path = |p: &Option<PathBuf>| p.clone().unwrap_or_else(session::default_path);
    let open = |p: &Option<PathBuf>| -> Result<Store> {
        let at = path(p);
        Store::open_read_only(&at)?.ok_or_else(|| {
            anyhow::anyhow!(
                "no session store at {} (no session was recorded there)",
                at.display()
            )
        })
    };
    match cmd {
        SessionsCommand::List(a) => {
            let s = match Store::open_read_only(&path(&a.store))? {
                Some(store) => store.sessions()?,
                None => Vec::new(),
            };
            if a.json {
                outln!("{}", serde_json::to_string(&s)?)?;
            } else {
                for r in s {
                    outln!(
                        "{}  {:<9} ρ {:<5} {}",
                        r.id,
                        r.status,
                        r.rho
                            .map(|v| format!("{v:.2}"))
                            .unwrap_or_else(|| "–".into()),
                        r.instruction
                    )?;
                }
            }
        }
        SessionsCommand::Show(a) => {
            let st = open(&a.store)?;
            let s = st.session(&a.id)?;
            outln!("{}: \"{}\" ({})", s.id, s.instruction, s.status)?;
            for r in st.answers(&a.id)? {
                outln!(
                    "  turn {} {} {} → {} [{}, {}]",
                    r.turn,
                    r.label,
                    r.question,
                    r.text,
                    r.by,
                    r.status
                )?;
            }
            for (v, t, _, _) in st.trees(&a.id)? {
                outln!("  tree v{v} (turn {t})")?;
            }
        }
        SessionsCommand::Replay(a) => {
            let events = open(&a.store)?.events(&a.id)?;
            return super::replay::show(events, a.json, &format!("session {}", a.id));
        }
        SessionsCommand::Export(a) => {
            outln!(
                "{}",
                serde_json::to_string_pretty(&open(&a.store)?.export(&a.id)?)?
            )?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
