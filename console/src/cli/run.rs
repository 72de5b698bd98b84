//! `run`: one session from instruction to executed tree, headless.

use super::exec::summarize;
use super::frontend::{Printer, Style};
use super::plan::{config_text, headless_operator, on_interrupt};
use anyhow::{bail, Result};
use clap::Args;
use moa_console::bt::engine::Status;
use moa_console::exec::record;
use moa_console::session::{
    ExecOptions, PlanOutcome, Runner, RunnerOptions, SessionConfig, SessionOutcome, Start,
};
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
    /// Events as JSON lines (session::Event, the first line the stream's version).
    #[arg(long)]
    json: bool,
    /// Seed for the plugins' randomness (default: the config's `seed`, else 0).
    #[arg(long, value_name = "N")]
    seed: Option<u64>,
    /// Run the tree this many times, seeds N, N+1, …
    #[arg(long, default_value_t = 1, value_name = "K")]
    runs: u32,
    /// 0 runs on a simulated clock as fast as the plugins answer; 1 is real time.
    #[arg(long, value_name = "X")]
    time_scale: Option<f64>,
    /// Append node outcomes here (default: the config's exec.record, else the data dir).
    #[arg(long, value_name = "FILE", conflicts_with = "no_record")]
    record: Option<PathBuf>,
    #[arg(long)]
    no_record: bool,
    /// Where tree versions are written (`DIR/SESSION/vN.xml`, `final.xml`).
    #[arg(long, value_name = "DIR", default_value = "plans")]
    out: PathBuf,
}

/// Exit status: 0 the tree ran and succeeded, 1 it failed or could not run, 3
/// operator answers are missing, 4 the turn cap was reached, 5 the operator
/// declined the tree, 130 stopped by the operator.
pub fn run(a: RunArgs) -> Result<ExitCode> {
    if a.runs == 0 {
        bail!("--runs must be at least 1");
    }
    let config = SessionConfig::load(&a.config)?;
    let time_scale = a.time_scale.unwrap_or(config.exec.time_scale);
    if !(time_scale.is_finite() && time_scale >= 0.0) {
        bail!("--time-scale {time_scale}: use 0 (simulated clock) or a positive factor");
    }
    let opts = ExecOptions {
        runs: a.runs,
        seed: a.seed.or(config.seed).unwrap_or(0),
        time_scale,
        record: (!a.no_record).then(|| {
            a.record
                .clone()
                .or_else(|| config.exec.record.clone())
                .unwrap_or_else(record::default_path)
        }),
    };
    let mut runner = Runner::new(
        config,
        RunnerOptions {
            command: "run",
            out_dir: a.out.clone(),
            extra_plugin_dirs: Vec::new(),
            config_text: config_text(&a.config)?,
        },
    );
    let style = if a.json {
        Style::Json
    } else {
        Style::Readable {
            exec_trace: a.runs == 1,
        }
    };
    let printer = Printer::start(runner.bus(), style);
    let start = match (&a.resume, &a.instruction) {
        (Some(id), _) => Start::Resume { id: id.clone() },
        (None, Some(i)) => Start::New {
            instruction: i.clone(),
        },
        (None, None) => bail!("give --instruction or --resume ID"),
    };
    let outcome = (|| -> Result<SessionOutcome> {
        runner.begin(start)?;
        on_interrupt(&runner)?;
        let mut operator = headless_operator(a.answers.as_deref(), None, &runner)?;
        Ok(runner.run_session(operator.as_mut(), &opts)?)
    })();
    let session = runner.session_id().map(str::to_string);
    runner.finish()?;
    let printed = printer.finish()?;
    let outcome = outcome?;
    Ok(match outcome {
        SessionOutcome::Planned(PlanOutcome::NeedOperator { .. }) => ExitCode::from(3),
        SessionOutcome::Planned(PlanOutcome::Stopped) => ExitCode::from(130),
        SessionOutcome::Planned(PlanOutcome::Planned { .. }) => ExitCode::from(4),
        SessionOutcome::Declined => {
            if !a.json {
                println!(
                    "not executed: the operator declined (resume with --resume {})",
                    session.unwrap_or_default()
                );
            }
            ExitCode::from(5)
        }
        SessionOutcome::AlreadyExecuted => {
            bail!(
                "session {} has already executed its tree; start a new session, or run the tree with exec",
                session.unwrap_or_default()
            )
        }
        SessionOutcome::Executed(out) => {
            if !a.json {
                summarize(&out, printed, a.runs)?;
            }
            if out.stopped {
                ExitCode::from(130)
            } else if a.runs == 1 && out.runs.last().map(|r| r.status) != Some(Status::Success) {
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            }
        }
    })
}
