//! `exec`: run a tree on the session's robot; `stats`: success rates per action
//! and policy from recorded runs; `plugins list`.

use super::bt::load_or_report;
use super::frontend::{stopper, Printed, Printer, Style};
use super::interrupt::{said_stopped, stopped_status};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use moa_console::bt::engine::Status;
use moa_console::exec::record;
use moa_console::plugins::Registry;
use moa_console::session::runner::ExecOutcome;
use moa_console::session::{ExecOptions, Runner, RunnerOptions, SessionConfig, Start};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args)]
pub struct ExecArgs {
    tree: PathBuf,
    /// The session config (robot, policies, checkers, bindings).
    #[arg(long, value_name = "SESSION.toml")]
    config: PathBuf,
    #[command(flatten)]
    run: ExecFlags,
    /// More plugin directories, after the config's.
    #[arg(long = "plugin-dir", value_name = "DIR")]
    plugin_dirs: Vec<PathBuf>,
    /// Also record the outcomes under this planning session in the session store.
    #[arg(long, value_name = "ID")]
    session: Option<String>,
}

/// How a tree is executed: shared by `exec` and `run`.
#[derive(Args)]
pub struct ExecFlags {
    /// Seed for the plugins' randomness (default: the config's `seed`, else 0).
    #[arg(long, value_name = "N")]
    seed: Option<u64>,
    /// Events as JSON lines instead of the readable trace.
    #[arg(long)]
    pub json: bool,
    /// 0 runs on a simulated clock as fast as the plugins answer; 1 is real time.
    #[arg(long, value_name = "X")]
    time_scale: Option<f64>,
    /// Run the tree this many times, seeds N, N+1, … (a fresh robot each run).
    #[arg(long, default_value_t = 1, value_name = "K")]
    pub runs: u32,
    /// Append node outcomes here (default: the config's exec.record, else the data dir).
    #[arg(long, value_name = "FILE", conflicts_with = "no_record")]
    record: Option<PathBuf>,
    /// Do not record outcomes.
    #[arg(long)]
    no_record: bool,
}

impl ExecFlags {
    /// The execution options, the config's values under the flags.
    pub fn options(&self, config: &SessionConfig) -> Result<ExecOptions> {
        if self.runs == 0 {
            bail!("--runs must be at least 1");
        }
        let time_scale = self.time_scale.unwrap_or(config.bindings.exec.time_scale);
        let time_scale = moa_console::exec::check_time_scale(time_scale).map_err(|why| {
            anyhow::anyhow!(
                "--time-scale {}: {why}",
                moa_plugin_api::diagnostics::number(time_scale)
            )
        })?;
        Ok(ExecOptions {
            runs: self.runs,
            seed: self.seed.or(config.seed).unwrap_or(0),
            time_scale,
            record: (!self.no_record).then(|| {
                self.record
                    .clone()
                    .or_else(|| config.bindings.exec.record.clone())
                    .unwrap_or_else(record::default_path)
            }),
        })
    }

    /// JSON lines, or the readable trace (per event for a single run).
    pub fn style(&self) -> Style {
        if self.json {
            Style::Json
        } else {
            Style::Readable {
                exec_trace: self.runs == 1,
            }
        }
    }
}

#[derive(Args)]
pub struct StatsArgs {
    /// Recorded outcomes (default: the data dir's outcomes.jsonl).
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand)]
pub enum PluginsCommand {
    /// What loaded from the plugin directories, and what was refused and why.
    List(ListArgs),
}

#[derive(Args)]
pub struct ListArgs {
    /// A plugin directory (repeatable).
    #[arg(long = "dir", value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Take the plugin directories of this session config too.
    #[arg(long, value_name = "SESSION.toml")]
    config: Option<PathBuf>,
    #[arg(long)]
    json: bool,
    /// Exit 0 even when a directory is missing or a library was refused.
    #[arg(long)]
    allow_refused: bool,
}

/// Exit status of `exec`: 0 the tree succeeded, 1 it failed or could not run,
/// 130 the operator stopped it.
pub fn exec(a: ExecArgs) -> Result<ExitCode> {
    let config = SessionConfig::load(&a.config)?;
    let opts = a.run.options(&config)?;
    let Some(doc) = load_or_report(&a.tree)? else {
        return Ok(ExitCode::from(1));
    };
    let config_file = a.config.display().to_string();
    let mut runner = Runner::new(
        config,
        RunnerOptions {
            command: "exec",
            out_dir: PathBuf::from("plans"),
            extra_plugin_dirs: a.plugin_dirs.clone(),
            config_text: String::new(),
            config_path: None,
        },
    );
    let printer = Printer::start(runner.bus(), a.run.style(), stopper(&runner));
    let start = match &a.session {
        Some(id) => Start::Attach { id: id.clone() },
        None => Start::Detached,
    };
    let outcome = (|| -> Result<ExecOutcome> {
        runner.begin(start)?;
        super::interrupt::on_interrupt(&runner)?;
        let out = runner
            .execute(&doc, &opts, None)
            .with_context(|| format!("cannot run {} on {config_file}", doc.file))?;
        Ok(out.unwrap_or_default())
    })();
    // The work's own error first: a store that fails says so there with how to go on.
    let finished = runner.finish();
    let printed = printer.finish();
    let out = outcome?;
    finished?;
    let printed = printed?;
    if out.stopped {
        said_stopped("the tree was halted and the robot safe-stopped", None);
    }
    finish_exec(&out, printed, &a.run)
}

/// The closing lines unless JSON, and the exit status of an execution: 0 the
/// tree succeeded (or several runs finished), 1 it failed, 130 stopped.
pub(super) fn finish_exec(
    out: &ExecOutcome,
    printed: Printed,
    flags: &ExecFlags,
) -> Result<ExitCode> {
    if !flags.json {
        summarize(out, printed, flags.runs)?;
    }
    if out.stopped {
        return Ok(ExitCode::from(stopped_status()));
    }
    let last = out.runs.last().map(|r| r.status);
    Ok(if flags.runs == 1 && last != Some(Status::Success) {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// The closing lines: the per-node table of a single run, or one line per run
/// and the rates of several.
pub(super) fn summarize(out: &ExecOutcome, printed: Printed, runs: u32) -> Result<()> {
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
        if runs == 1 {
            writeln!(w)?;
            write!(w, "{}", trace.table())?;
            let l = &r.loop_stats;
            writeln!(
                w,
                "{} after {:.2} s ({} ticks){}",
                r.status,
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
                }
            )?;
        } else {
            writeln!(
                w,
                "run {:>3} (seed {}): {} after {:.1} s, {} staff alert{}",
                k + 1,
                r.seed,
                r.status,
                r.sim_time_s,
                r.alerts,
                if r.alerts == 1 { "" } else { "s" }
            )?;
        }
    }
    if runs > 1 {
        writeln!(
            w,
            "\n{succeeded}/{runs} runs ended in SUCCESS, {unaided} of them without a staff alert"
        )?;
        write!(w, "{}", record::rates_markdown(&record::rates(&out.lines)))?;
    }
    Ok(())
}

pub fn stats(a: StatsArgs) -> Result<ExitCode> {
    let path = a.record.unwrap_or_else(record::default_path);
    let lines = record::read(&path)?;
    let rows = record::rates(&lines);
    if a.json {
        outln!("{}", serde_json::to_string(&rows)?)?;
    } else if rows.is_empty() {
        outln!("no outcomes recorded in {}", path.display())?;
    } else {
        let runs: std::collections::BTreeSet<&str> = lines.iter().map(|l| l.run.as_str()).collect();
        outln!(
            "per-attempt success by action and policy, {} attempts over {} runs ({})\n",
            lines.len(),
            runs.len(),
            path.display()
        )?;
        out!("{}", record::rates_markdown(&rows))?;
    }
    Ok(ExitCode::SUCCESS)
}

pub fn plugins(cmd: PluginsCommand) -> Result<ExitCode> {
    let PluginsCommand::List(a) = cmd;
    let mut dirs = Vec::new();
    let mut pins = None;
    if let Some(c) = &a.config {
        let c = SessionConfig::load(c)?;
        dirs.extend(c.plugin_dirs);
        pins = c.plugin_sha256;
    }
    dirs.extend(a.dirs.iter().cloned());
    if dirs.is_empty() {
        bail!("no plugin directory: give --dir DIR or --config SESSION.toml");
    }
    let reg: Registry = moa_console::plugins::load_dirs_pinned(&dirs, pins.as_ref());
    // A plugin's CI relies on this: a missing directory or a refused library fails.
    let status = if reg.failures.is_empty() || a.allow_refused {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    };
    if a.json {
        let v = serde_json::json!({
            "api_version": moa_console::plugins::api::API_VERSION,
            "loaded": reg.plugins,
            "failed": reg.failures,
        });
        outln!("{v}")?;
        return Ok(status);
    }
    outln!(
        "plugin-api {}; searched {}",
        moa_console::plugins::api::API_VERSION,
        dirs.iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    )?;
    outln!("loaded ({}):", reg.plugins.len())?;
    for p in &reg.plugins {
        outln!(
            "  {:<12} {:<8} api {:<7} {:<24} {}",
            p.manifest.name,
            p.manifest.version,
            p.manifest.api_version,
            p.manifest.kinds.join(", "),
            p.path.display()
        )?;
    }
    if !reg.failures.is_empty() {
        outln!("refused ({}):", reg.failures.len())?;
        for f in &reg.failures {
            outln!("  {}: {}", f.path.display(), f.reason)?;
        }
    }
    Ok(status)
}
