//! `exec`: run a tree on the session's robot; `stats`: success rates per action
//! and policy from recorded runs; `plugins list`.

use super::bt::load_or_report;
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use moa_console::bt::engine::{Category, Status};
use moa_console::bt::render;
use moa_console::exec::{record, ExecEvent, Executor, SessionConfig, Stamped, StopHandle};
use moa_console::llm::{build_provider, Provider, Router};
use moa_console::plugins::{load_dirs, Registry};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

#[derive(Args)]
pub struct ExecArgs {
    tree: PathBuf,
    /// The session config (robot, policies, checkers, bindings).
    #[arg(long, value_name = "SESSION.toml")]
    config: PathBuf,
    /// Seed for the plugins' randomness (default: the config's `seed`, else 0).
    #[arg(long, value_name = "N")]
    seed: Option<u64>,
    /// Events as JSON lines instead of the readable trace.
    #[arg(long)]
    json: bool,
    /// 0 runs on a simulated clock as fast as the plugins answer; 1 is real time.
    #[arg(long, value_name = "X")]
    time_scale: Option<f64>,
    /// Run the tree this many times, seeds N, N+1, … (a fresh robot each run).
    #[arg(long, default_value_t = 1, value_name = "K")]
    runs: u32,
    /// Append node outcomes here (default: the config's exec.record, else the data dir).
    #[arg(long, value_name = "FILE", conflicts_with = "no_record")]
    record: Option<PathBuf>,
    /// Do not record outcomes.
    #[arg(long)]
    no_record: bool,
    /// More plugin directories, after the config's.
    #[arg(long = "plugin-dir", value_name = "DIR")]
    plugin_dirs: Vec<PathBuf>,
    /// Also record the outcomes under this planning session in the session store.
    #[arg(long, value_name = "ID")]
    session: Option<String>,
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
}

/// Exit status of `exec`: 0 the tree succeeded, 1 it failed or could not run,
/// 130 the operator stopped it.
pub fn exec(a: ExecArgs) -> Result<ExitCode> {
    if a.runs == 0 {
        bail!("--runs must be at least 1");
    }
    let config = SessionConfig::load(&a.config)?;
    let time_scale = a.time_scale.unwrap_or(config.exec.time_scale);
    if !(time_scale.is_finite() && time_scale >= 0.0) {
        bail!("--time-scale {time_scale}: use 0 (simulated clock) or a positive factor");
    }
    let Some(doc) = load_or_report(&a.tree)? else {
        return Ok(ExitCode::from(1));
    };
    let mut dirs = config.plugin_dirs.clone();
    dirs.extend(a.plugin_dirs.iter().cloned());
    let mut registry = load_dirs(&dirs);
    for f in &registry.failures {
        eprintln!("warning: plugin {}: {}", f.path.display(), f.reason);
    }
    let record_path = (!a.no_record).then(|| {
        a.record
            .clone()
            .or_else(|| config.exec.record.clone())
            .unwrap_or_else(record::default_path)
    });
    let store = match &a.session {
        Some(id) => {
            let s = super::plan::open_store(&config)?;
            s.session(id)?;
            Some((Arc::new(s), id.clone()))
        }
        None => None,
    };
    // Checkers (a VLM judge) and policies may ask the session's models; with a
    // session, each exchange is recorded under it like the planner's.
    if !config.models.is_empty() {
        let mut providers: BTreeMap<String, Arc<dyn Provider>> = BTreeMap::new();
        for (name, m) in &config.models {
            providers.insert(name.clone(), build_provider(name, m)?);
        }
        let mut router = Router::new(providers);
        if let Some((s, id)) = &store {
            router = router.with_recorder(s.clone().exchange_recorder(id.clone()));
        }
        registry.set_llm(Arc::new(router));
    }
    let stop = StopHandle::new();
    {
        let stop = stop.clone();
        // A second Ctrl-C leaves at once.
        ctrlc::set_handler(move || {
            if stop.is_stopped() {
                std::process::exit(130);
            }
            stop.stop();
        })
        .context("cannot install the Ctrl-C handler")?;
    }
    let seed0 = a.seed.or(config.seed).unwrap_or(0);
    let stdout = std::io::stdout();
    let mut out = std::io::LineWriter::new(stdout.lock());
    let mut all_lines = Vec::new();
    let mut succeeded = 0;
    let mut unaided = 0;
    let mut last = Status::Idle;
    for k in 0..a.runs {
        let seed = seed0 + k as u64;
        let mut executor = Executor::prepare(&doc, &config, &registry, seed, time_scale)
            .with_context(|| format!("cannot prepare {} on {}", doc.file, a.config.display()))?;
        let mut trace = Trace::default();
        let mut write_err = None;
        let verbose = a.runs == 1;
        let summary = {
            let tree = executor.tree_infos();
            let mut sink = |s: &Stamped| {
                trace.observe(s);
                let r = if a.json {
                    serde_json::to_string(s)
                        .map_err(std::io::Error::other)
                        .and_then(|j| writeln!(out, "{j}"))
                } else if verbose {
                    match readable(s, &tree) {
                        Some(line) => writeln!(out, "{line}"),
                        None => Ok(()),
                    }
                } else {
                    Ok(())
                };
                if let Err(e) = r {
                    write_err.get_or_insert(e);
                }
            };
            executor.run(&registry, &stop, &mut sink)
        };
        if let Some(e) = write_err {
            return Err(e).context("cannot write the trace");
        }
        let summary = summary?;
        trace.add_outcomes(&summary.outcomes);
        last = summary.status;
        if summary.status == Status::Success {
            succeeded += 1;
            if trace.alerts == 0 {
                unaided += 1;
            }
        }
        let run_id = format!("{}-{seed}", std::process::id());
        all_lines.extend(summary.record_lines(&run_id, &doc.file, seed));
        if !a.json {
            if verbose {
                writeln!(out)?;
                write!(out, "{}", trace.table(&executor.tree_infos()))?;
                writeln!(
                    out,
                    "{} after {:.2} s ({} ticks){}",
                    summary.status,
                    summary.sim_time_s,
                    summary.ticks,
                    if summary.loop_stats.periods > 0 {
                        format!(
                            "; loop {:.1} Hz, jitter p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
                            summary.loop_stats.rate_hz,
                            summary.loop_stats.jitter_p50_ms,
                            summary.loop_stats.jitter_p99_ms,
                            summary.loop_stats.jitter_max_ms
                        )
                    } else {
                        String::new()
                    }
                )?;
            } else {
                writeln!(
                    out,
                    "run {:>3} (seed {seed}): {} after {:.1} s, {} staff alert{}",
                    k + 1,
                    summary.status,
                    summary.sim_time_s,
                    trace.alerts,
                    if trace.alerts == 1 { "" } else { "s" }
                )?;
            }
        }
        if summary.stopped {
            break;
        }
    }
    if let Some((s, id)) = &store {
        s.record_outcomes(id, &all_lines)?;
    }
    if let Some(path) = &record_path {
        record::append(path, &all_lines)?;
        tracing::info!(path = %path.display(), n = all_lines.len(), "outcomes recorded");
    }
    if !a.json && a.runs > 1 {
        writeln!(
            out,
            "\n{succeeded}/{} runs ended in SUCCESS, {unaided} of them without a staff alert",
            a.runs
        )?;
        write!(
            out,
            "{}",
            record::rates_markdown(&record::rates(&all_lines))
        )?;
    }
    if stop.is_stopped() {
        return Ok(ExitCode::from(130));
    }
    Ok(if a.runs == 1 && last != Status::Success {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// Per-node tallies for the closing table. Actions are tallied from the run's
/// recorded outcomes (ok = its verifying condition held, or, with none after it,
/// it succeeded); conditions, alerts and halted attempts from the events.
#[derive(Default)]
struct Trace {
    nodes: BTreeMap<u32, Tally>,
    alerts: u32,
}

#[derive(Default)]
struct Tally {
    attempts: u32,
    successes: u32,
    failures: u32,
    time_s: f64,
}

impl Tally {
    fn count(&mut self, ok: bool) {
        if ok {
            self.successes += 1;
        } else {
            self.failures += 1;
        }
    }
}

impl Trace {
    fn observe(&mut self, s: &Stamped) {
        match &s.event {
            // Halted attempts are not outcomes: a call, neither ok nor failed.
            ExecEvent::ActionEnded {
                uid,
                end: moa_console::exec::ActionEnd::Halted,
                duration_s,
                ..
            } => {
                let t = self.nodes.entry(*uid).or_default();
                t.attempts += 1;
                t.time_s += duration_s;
            }
            ExecEvent::Verdict { uid, status, .. } => {
                let t = self.nodes.entry(*uid).or_default();
                t.attempts += 1;
                t.count(*status == Status::Success);
            }
            ExecEvent::OperatorAlert { uid, .. } => {
                self.alerts += 1;
                let t = self.nodes.entry(*uid).or_default();
                t.attempts += 1;
                t.count(true);
            }
            _ => {}
        }
    }

    fn add_outcomes(&mut self, outcomes: &[moa_console::exec::record::Outcome]) {
        for o in outcomes {
            let t = self.nodes.entry(o.uid).or_default();
            t.attempts += 1;
            t.time_s += o.duration_s;
            t.count(o.success);
        }
    }

    fn table(&self, tree: &TreeInfos) -> String {
        let mut s = format!(
            "{:<50} {:>5} {:>3} {:>5} {:>7}\n",
            "node (action ok = verified)", "calls", "ok", "fail", "time"
        );
        for (uid, t) in &self.nodes {
            let label = tree.label(*uid);
            s += &format!(
                "{:<50} {:>5} {:>3} {:>5} {:>6.2}s\n",
                label.chars().take(50).collect::<String>(),
                t.attempts,
                t.successes,
                t.failures,
                t.time_s
            );
        }
        s
    }
}

/// What the readable trace needs of the tree, detached from the executor's borrow.
struct TreeInfos {
    labels: BTreeMap<u32, String>,
}

impl TreeInfos {
    fn label(&self, uid: u32) -> String {
        self.labels
            .get(&uid)
            .cloned()
            .unwrap_or_else(|| format!("uid {uid}"))
    }
}

trait TreeInfosExt {
    fn tree_infos(&self) -> TreeInfos;
}

impl TreeInfosExt for Executor {
    fn tree_infos(&self) -> TreeInfos {
        let tree = self.tree();
        TreeInfos {
            labels: tree
                .infos()
                .iter()
                .map(|i| {
                    let label = if matches!(i.category, Category::Action | Category::Condition) {
                        format!("{} {}", render::glyph(i), i.display_name())
                    } else {
                        format!("{} {}", render::glyph(i), tree.path(i.uid))
                    };
                    (i.uid, label)
                })
                .collect(),
        }
    }
}

fn readable(s: &Stamped, tree: &TreeInfos) -> Option<String> {
    let t = s.t;
    Some(match &s.event {
        ExecEvent::RunStarted {
            tree: file,
            seed,
            robot,
            rate_hz,
            time_scale,
        } => format!(
            "running {file} on {robot} at {rate_hz} Hz (seed {seed}, {})",
            if *time_scale == 0.0 {
                "simulated clock".to_string()
            } else {
                format!("time scale {time_scale}")
            }
        ),
        ExecEvent::ActionStarted {
            id,
            name,
            policy,
            attempt,
            ..
        } => format!(
            "{t:>8.2}s  ▶ {name} [{id} via {policy}]{}",
            attempt
                .map(|(k, n)| if n < 0 {
                    format!(" attempt {k}")
                } else {
                    format!(" attempt {k}/{n}")
                })
                .unwrap_or_default()
        ),
        ExecEvent::ActionEnded {
            id,
            status,
            end,
            steps,
            duration_s,
            ..
        } => format!(
            "{t:>8.2}s  ■ {id} → {status} ({}, {steps} steps, {duration_s:.2} s)",
            serde_json::to_value(end)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default()
        ),
        ExecEvent::Verdict {
            id,
            verdict,
            reason,
            status,
            ..
        } => format!("{t:>8.2}s  ? {id}: {verdict} ({reason}) → {status}"),
        ExecEvent::OperatorAlert { name, .. } => {
            format!("{t:>8.2}s  ! OPERATOR ALERT: {name}")
        }
        ExecEvent::PluginFault { uid, error } => {
            format!("{t:>8.2}s  ✗ {}: {error}", tree.label(*uid))
        }
        ExecEvent::Counter { uid, counter, .. } if counter.done > 0 => format!(
            "{t:>8.2}s  ↻ {} {}",
            tree.label(*uid),
            render::counter_text(*counter, false)
        ),
        ExecEvent::Stopped { latency_ms } => format!(
            "{t:>8.2}s  stopped by the operator: tree halted and robot stopped {latency_ms:.1} ms after the request"
        ),
        ExecEvent::Plugin(p) => format!("{t:>8.2}s  · {} {}: {}", p.plugin, p.kind, p.payload),
        _ => return None,
    })
}

pub fn stats(a: StatsArgs) -> Result<ExitCode> {
    let path = a.record.unwrap_or_else(record::default_path);
    let lines = record::read(&path)?;
    let rows = record::rates(&lines);
    if a.json {
        println!("{}", serde_json::to_string(&rows)?);
    } else if rows.is_empty() {
        println!("no outcomes recorded in {}", path.display());
    } else {
        let runs: std::collections::BTreeSet<&str> = lines.iter().map(|l| l.run.as_str()).collect();
        println!(
            "per-attempt success by action and policy, {} attempts over {} runs ({})\n",
            lines.len(),
            runs.len(),
            path.display()
        );
        print!("{}", record::rates_markdown(&rows));
    }
    Ok(ExitCode::SUCCESS)
}

pub fn plugins(cmd: PluginsCommand) -> Result<ExitCode> {
    let PluginsCommand::List(a) = cmd;
    let mut dirs = Vec::new();
    if let Some(c) = &a.config {
        dirs.extend(SessionConfig::load(c)?.plugin_dirs);
    }
    dirs.extend(a.dirs.iter().cloned());
    if dirs.is_empty() {
        bail!("no plugin directory: give --dir DIR or --config SESSION.toml");
    }
    let reg: Registry = load_dirs(&dirs);
    if a.json {
        let v = serde_json::json!({
            "api_version": moa_console::plugins::api::API_VERSION,
            "loaded": reg.plugins,
            "failed": reg.failures,
        });
        println!("{v}");
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "plugin-api {}; searched {}",
        moa_console::plugins::api::API_VERSION,
        dirs.iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!("loaded ({}):", reg.plugins.len());
    for p in &reg.plugins {
        println!(
            "  {:<12} {:<8} {:<24} {}",
            p.name,
            p.version,
            p.kinds.join(", "),
            p.path.display()
        );
    }
    if !reg.failures.is_empty() {
        println!("refused ({}):", reg.failures.len());
        for f in &reg.failures {
            println!("  {}: {}", f.path.display(), f.reason);
        }
    }
    Ok(ExitCode::SUCCESS)
}
