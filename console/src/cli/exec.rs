//! `exec`: run a tree on the session's robot, headless; the flags `run` shares.

use super::bt::load_or_report;
use super::exit::Exit;
use super::interrupt::{on_interrupt, said_stopped};
use anyhow::{bail, Context, Result};
use clap::Args;
use moa_console::exec::{record, TimeScale};
use moa_console::session::runner::ExecOutcome;
use moa_console::session::{ExecOptions, Runner, RunnerOptions, SessionConfig, Start};
use moa_console::ui::headless::{self, Printed, Style};
use std::path::PathBuf;

#[derive(Args)]
pub struct ExecArgs {
    #[command(flatten)]
    file: super::session_file::SessionFile,
    /// The tree to run (BT.CPP v4 XML); alone on the line with --config.
    #[arg(value_name = "TREE.xml")]
    tree: Option<PathBuf>,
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
#[derive(Args, Default)]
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
    /// Watch a run on the simulated clock at this pace: 0.5, 1 (the robot's own
    /// time), 4, … up to 100, or max [default: max headless, 1 in the terminal UI].
    /// The run's ticks and results are the same at any pace.
    #[arg(long, value_name = "X|max", value_parser = parse_speed)]
    pub speed: Option<f64>,
    /// Run the tree this many times, seeds N, N+1, … (a fresh robot each run)
    /// [default: 1; a resumed session: as its first run].
    #[arg(long, value_name = "K")]
    pub runs: Option<u32>,
    /// Append node outcomes here (default: the config's exec.record, else the data dir).
    #[arg(long, value_name = "FILE", conflicts_with = "no_record")]
    record: Option<PathBuf>,
    /// Do not record outcomes.
    #[arg(long)]
    no_record: bool,
    /// Serve Groot2's protocol (Groot2, btview) on this address [default:
    /// 127.0.0.1:1667]; its publisher takes the next port.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:1667")]
    groot2: Option<String>,
    /// Let Groot2 clients set breakpoints and replace hooks (watching only
    /// without it); each hook and each result it changes is in the stream.
    #[arg(long)]
    groot2_hooks: bool,
    /// Write BT.CPP's FileLogger2 log of each run (FILE.btlog; Groot2 replays it).
    /// A file already there is refused, a symbolic link always.
    #[arg(long, value_name = "FILE.btlog")]
    btlog: Option<PathBuf>,
    /// Replace the --btlog files that are already there.
    #[arg(long)]
    btlog_overwrite: bool,
    /// Write BT.CPP's SqliteLogger database (FILE.db3 or FILE.btdb; the
    /// session's runs append). A file already there is refused, a symbolic link
    /// always.
    #[arg(long, value_name = "FILE.db3")]
    btdb: Option<PathBuf>,
    /// Add this session's runs to a --btdb database that is already there.
    #[arg(long)]
    btdb_append: bool,
    /// Serve Foxglove's WebSocket protocol on this address [default: 127.0.0.1:8765].
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    foxglove: Option<String>,
    /// Record the session (stream, tree, joints, cameras) to this MCAP file.
    /// (`--record` names the outcome record.)
    #[arg(long, value_name = "FILE.mcap")]
    mcap: Option<PathBuf>,
}

impl ExecFlags {
    /// The execution options, the config's values under the flags.
    pub fn options(&self, config: &SessionConfig) -> Result<ExecOptions> {
        self.options_over(config, None)
    }

    /// The execution options of a resumed session: the flags given now, else
    /// what its first run was given (`kept`), else the config's values.
    pub fn options_over(
        &self,
        config: &SessionConfig,
        kept: Option<&moa_console::session::KeptOptions>,
    ) -> Result<ExecOptions> {
        let runs = self.runs.or(kept.map(|k| k.runs)).unwrap_or(1);
        if runs == 0 {
            bail!("--runs must be at least 1");
        }
        // Each source is checked where it is read: the config when it
        // loaded, the flag and a kept run's here; the executor trusts the value.
        let time_scale = match (self.time_scale, kept) {
            (Some(flag), _) => TimeScale::new(flag).map_err(|why| {
                anyhow::anyhow!(
                    "--time-scale {}: {why}",
                    moa_plugin_api::diagnostics::number(flag)
                )
            })?,
            (None, Some(k)) => TimeScale::new(k.time_scale).map_err(|why| {
                anyhow::anyhow!(
                    "the first run's time scale {}: {why}",
                    moa_plugin_api::diagnostics::number(k.time_scale)
                )
            })?,
            (None, None) => {
                TimeScale::new(config.bindings.exec.time_scale).map_err(anyhow::Error::msg)?
            }
        };
        // The config's paths are relative to it; a flag's to where it was typed.
        let mut monitors = match kept {
            Some(k) => k.monitors().map_err(|e| anyhow::anyhow!("{e}"))?,
            None => config
                .monitor
                .resolve(&config.bindings.base_dir, "[monitor]")
                .map_err(|e| anyhow::anyhow!("{}: {e}", config.bindings.file))?,
        };
        let addr = |flag: &str, a: &str| {
            moa_console::monitor::settings::parse_addr(a)
                .map_err(|e| anyhow::anyhow!("--{flag} {a}: {e}"))
        };
        if let Some(a) = &self.groot2 {
            monitors.groot2 = Some(addr("groot2", a)?);
        }
        monitors.groot2_hooks |= self.groot2_hooks;
        let hooks_from = if self.groot2_hooks {
            "--groot2-hooks".to_string()
        } else {
            format!("{} [monitor] groot2_hooks", config.bindings.file)
        };
        monitors
            .check(&hooks_from)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        if let Some(a) = &self.foxglove {
            monitors.foxglove = Some(addr("foxglove", a)?);
        }
        monitors.mcap = self.mcap.clone().or(monitors.mcap);
        monitors.btlog = self.btlog.clone().or(monitors.btlog);
        monitors.btdb = self.btdb.clone().or(monitors.btdb);
        monitors.btlog_overwrite |= self.btlog_overwrite;
        monitors.btdb_append |= self.btdb_append;
        let record = match (self.no_record, &self.record, kept) {
            (true, _, _) => None,
            (false, Some(r), _) => Some(r.clone()),
            (false, None, Some(k)) => k.record.clone(),
            (false, None, None) => Some(
                config
                    .bindings
                    .exec
                    .record
                    .clone()
                    .unwrap_or_else(record::default_path),
            ),
        };
        Ok(ExecOptions {
            monitors,
            runs,
            seed: self
                .seed
                .or(kept.map(|k| k.seed))
                .or(config.seed)
                .unwrap_or(0),
            time_scale,
            watch: moa_console::exec::WatchSpeed::new(self.speed.unwrap_or(0.0)),
            record,
        })
    }

    /// JSON lines, or the readable trace (per event for a single run).
    pub fn style(&self, runs: u32) -> Style {
        if self.json {
            Style::Json
        } else {
            Style::Readable {
                exec_trace: runs == 1,
            }
        }
    }
}

/// `--speed`: `max`, or a factor in (0, 100].
fn parse_speed(s: &str) -> Result<f64, String> {
    if s == "max" {
        return Ok(0.0);
    }
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 && x <= 100.0 => Ok(x),
        _ => Err(format!(
            "'{s}': give max, or a factor above 0 and at most 100 (1 is the robot's own time)"
        )),
    }
}

/// Exit status of `exec`: `Exit::of_exec` (0 the tree succeeded, or
/// several runs finished; 1 it failed or could not run; 130 stopped).
pub fn exec(a: ExecArgs) -> Result<Exit> {
    let (file, tree) = a.file.and(a.tree.as_deref(), "exec", "TREE.xml")?;
    let config = SessionConfig::load(&file)?;
    let opts = a.run.options(&config)?;
    let Some(doc) = load_or_report(&tree)? else {
        return Ok(Exit::Failed);
    };
    let config_file = file.display().to_string();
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
    runner.start_monitors(&opts.monitors)?;
    let start = match &a.session {
        Some(id) => Start::Attach { id: id.clone() },
        None => Start::Detached,
    };
    on_interrupt(&runner)?;
    let driven = headless::drive(runner, a.run.style(opts.runs), start, |runner| {
        let out = runner
            .execute(&doc, &opts, None)
            .with_context(|| format!("cannot run {} on {config_file}", doc.file))?;
        anyhow::Ok(out.unwrap_or_default())
    })?;
    let out = driven.outcome;
    if out.stopped {
        said_stopped("the tree was halted and the robot safe-stopped", None);
    }
    closing_lines(&out, driven.printed, &a.run, opts.runs, &driven.ended)?;
    Ok(Exit::of_exec(&out))
}

/// The closing lines of an execution, unless the output is JSON.
pub(super) fn closing_lines(
    out: &ExecOutcome,
    printed: Printed,
    flags: &ExecFlags,
    runs: u32,
    ended: &moa_console::session::SessionEnded,
) -> Result<()> {
    if !flags.json {
        headless::summary::write(out, printed, runs, ended)?;
    }
    Ok(())
}
