//! `moa-console bt check|run|estimate|render|fmt`.

use super::exit::Exit;
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use moa_console::bt::dry_run::{parse_behave, Script, ScriptedFactory};
use moa_console::bt::engine::{
    build_tree, BuildError, BuildOptions, Event, ManualClock, Status, Tree,
};
use moa_console::bt::estimate::{self, Rates};
use moa_console::bt::known_leaves::KnownLeaves;
use moa_console::bt::render::{self, Marks};
use moa_console::bt::validate::{self, Report};
use moa_console::bt::xml_write::{write_document, WriteOptions};
use moa_console::bt::{self as btlib, Document};
use moa_console::exec::{ExecEvent, Stamped};
use moa_console::session::event::{DryRunEvent, DryRunLine};
use moa_console::session::Event as SessionEvent;
use moa_console::text::did_you_mean;
use moa_console::ui::headless::{printer, Style, Trace};
use serde_json::json;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

#[derive(Subcommand)]
pub enum BtCommand {
    /// Validate a tree with BT.CPP's load-time rules; every error as file:line:col: message.
    #[command(after_help = "Example:\n  $ moa-console bt check examples/trees/smoothie.xml")]
    Check(CheckArgs),
    /// Dry-run a tree with scripted leaves, one tick at a time (BT.CPP tickExactlyOnce).
    #[command(
        after_help = "Example:\n  $ moa-console bt run examples/trees/smoothie.xml --behave PutOneStrawberryInBlender=F,S --ticks 200"
    )]
    Run(RunArgs),
    /// Estimate end-to-end success from per-attempt success rates (paper Sec. V-C).
    #[command(
        after_help = "Example:\n  $ moa-console bt estimate examples/trees/smoothie.xml --rates examples/rates/table_iv_best.toml"
    )]
    Estimate(EstimateArgs),
    /// Draw the tree as unicode, optionally with the statuses of a `bt run --json` trace.
    #[command(after_help = "Example:\n  $ moa-console bt render examples/trees/smoothie.xml")]
    Render(RenderArgs),
    /// Write a tree as Graphviz DOT, Mermaid or nested JSON (with --trace, each
    /// node's status and counter at that moment).
    #[command(
        after_help = "Example:\n  $ moa-console bt export examples/trees/smoothie.xml --format mermaid"
    )]
    Export(ExportArgs),
    /// Rewrite a tree as normalised XML (`--btcpp`: strict BT.CPP, Selector → Fallback).
    #[command(
        after_help = "Example:\n  $ moa-console bt fmt examples/trees/smoothie.xml --btcpp -o smoothie.btcpp.xml"
    )]
    Fmt(FmtArgs),
    /// Compile a step list (`- PutOneKiwiInBlender x2`, `- Wait 10`, one per line, as
    /// the steps planner writes it) into the paper's idiom over a session's vocabulary.
    #[command(
        after_help = "Example:\n  $ moa-console bt steps examples/sessions/demo.toml steps.txt --title smoothie"
    )]
    Steps(StepsArgs),
}

#[derive(Args)]
pub struct StepsArgs {
    /// The session config whose vocabulary the steps use.
    #[command(flatten)]
    session: super::session_file::SessionFile,
    /// The step list; alone on the line with --config.
    #[arg(value_name = "STEPS.txt")]
    steps: Option<PathBuf>,
    /// The tree's name (the root Sequence's).
    #[arg(long, default_value = "plan", value_name = "NAME")]
    title: String,
}

#[derive(Args)]
pub struct LeavesArg {
    /// Known action/condition IDs (one per line, or TOML); unknown leaf IDs become errors.
    #[arg(long, value_name = "FILE")]
    leaves: Option<PathBuf>,
}

impl LeavesArg {
    fn load(&self) -> Result<Option<KnownLeaves>> {
        self.leaves
            .as_deref()
            .map(KnownLeaves::load)
            .transpose()
            .map_err(Into::into)
    }
}

#[derive(Args)]
pub struct CheckArgs {
    /// The tree (BT.CPP v4 XML; `<include>`s are read relative to it).
    #[arg(value_name = "TREE.xml")]
    tree: PathBuf,
    #[command(flatten)]
    leaves: LeavesArg,
    /// One JSON object: diagnostics and summary.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct RunArgs {
    /// The tree (BT.CPP v4 XML; `<include>`s are read relative to it).
    #[arg(value_name = "TREE.xml")]
    tree: PathBuf,
    /// KEY=SEQ: the leaf whose name (tried first) or ID is KEY plays SEQ, a comma
    /// list of S|F|R each optionally *N; the last value repeats. Default S.
    #[arg(long, value_name = "KEY=SEQ")]
    behave: Vec<String>,
    /// Stop after this many ticks if the root is still RUNNING.
    #[arg(long, default_value_t = 20)]
    ticks: u64,
    /// Simulated time between ticks, for Delay, Timeout and Sleep.
    #[arg(long, default_value_t = 100, value_name = "MS")]
    tick_ms: u64,
    /// JSON lines: LEAF_TICK, HALTED, TRANSITION, COUNTER and ROOT events.
    #[arg(long)]
    json: bool,
    /// Also print every status transition in the readable trace.
    #[arg(long)]
    transitions: bool,
    /// NAME=N: a scripting enum the tree's scripts read as the integer N
    /// (BT.CPP's registerScriptingEnum).
    #[arg(long = "enum", value_name = "NAME=N", value_parser = parse_enum)]
    enums: Vec<(String, i64)>,
    #[command(flatten)]
    leaves: LeavesArg,
}

#[derive(Args)]
pub struct EstimateArgs {
    /// The tree (BT.CPP v4 XML; `<include>`s are read relative to it).
    #[arg(value_name = "TREE.xml")]
    tree: PathBuf,
    /// TOML: leaf ID = per-attempt success probability, optional `default = P`.
    #[arg(
        long,
        value_name = "FILE",
        required_unless_present = "from_runs",
        conflicts_with = "from_runs"
    )]
    rates: Option<PathBuf>,
    /// Take the rates from recorded runs instead (`exec` outcomes, JSON lines).
    #[arg(long, value_name = "OUTCOMES.jsonl")]
    from_runs: Option<PathBuf>,
    /// With --from-runs: only this policy's attempts.
    #[arg(long, value_name = "NAME", requires = "from_runs")]
    policy: Option<String>,
    /// Nodes below this probability are listed, weakest first.
    #[arg(long, default_value_t = estimate::DEFAULT_THRESHOLD, value_name = "P")]
    threshold: f64,
    /// Leaf IDs that escalate to staff and so count as task failure.
    #[arg(long, value_name = "ID", default_values_t = [estimate::DEFAULT_ESCALATION.to_string()])]
    escalation: Vec<String>,
    /// One JSON object: the estimate and the nodes below the threshold.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    leaves: LeavesArg,
}

#[derive(Args)]
pub struct RenderArgs {
    /// The tree (BT.CPP v4 XML; `<include>`s are read relative to it).
    #[arg(value_name = "TREE.xml")]
    tree: PathBuf,
    #[command(flatten)]
    at: TraceArgs,
    /// An SVG picture instead of text lines (a figure for a report).
    #[arg(long)]
    svg: bool,
}

/// A recorded run whose statuses and counters a picture shows.
#[derive(Args)]
pub struct TraceArgs {
    /// A recorded run of this tree: a `bt run --json` trace, an `exec --json`
    /// or `run --json` stream, or an MCAP recording (`--mcap`).
    #[arg(long, value_name = "FILE")]
    trace: Option<PathBuf>,
    /// With a `bt run` trace: the state right after this tick (default: the end).
    #[arg(long, value_name = "N")]
    at_tick: Option<u64>,
    /// With an `exec` stream or a recording: the state at this time of the run,
    /// seconds (default: the end).
    #[arg(long, value_name = "S")]
    at_time: Option<f64>,
}

#[derive(Args)]
pub struct ExportArgs {
    /// The tree (BT.CPP v4 XML; `<include>`s are read relative to it).
    #[arg(value_name = "TREE.xml")]
    tree: PathBuf,
    /// dot, mermaid or json.
    #[arg(long, value_name = "FORMAT")]
    format: moa_console::bt::export::Format,
    #[command(flatten)]
    at: TraceArgs,
}

#[derive(Args)]
pub struct FmtArgs {
    /// The tree (BT.CPP v4 XML; `<include>`s are read relative to it).
    #[arg(value_name = "TREE.xml")]
    tree: PathBuf,
    /// Strict BT.CPP output: Selector becomes Fallback, BTCPP_format="4" is added.
    #[arg(long)]
    btcpp: bool,
    /// Write the trees of `<include>`d files into this one, in place of the includes.
    #[arg(long)]
    inline_includes: bool,
    /// Rewrite a BT.CPP v3 tree as v4 (as BT.CPP's convert_v3_to_v4.py does);
    /// each change is listed on stderr.
    #[arg(long)]
    upgrade: bool,
    /// Write here instead of stdout.
    #[arg(short, long, value_name = "FILE")]
    output: Option<PathBuf>,
}

pub fn run(cmd: BtCommand) -> Result<Exit> {
    let (name, tree) = match &cmd {
        BtCommand::Check(a) => ("check", Some(&a.tree)),
        BtCommand::Run(a) => ("run", Some(&a.tree)),
        BtCommand::Estimate(a) => ("estimate", Some(&a.tree)),
        BtCommand::Render(a) => ("render", Some(&a.tree)),
        BtCommand::Export(a) => ("export", Some(&a.tree)),
        BtCommand::Fmt(a) => ("fmt", Some(&a.tree)),
        BtCommand::Steps(a) => ("steps", a.steps.as_ref()),
    };
    let tree = tree.map(|t| t.display().to_string()).unwrap_or_default();
    tracing::info!(command = name, tree = %tree, "bt");
    match cmd {
        BtCommand::Check(a) => check(a),
        BtCommand::Run(a) => dry_run(a),
        BtCommand::Estimate(a) => estimate_cmd(a),
        BtCommand::Render(a) => render_cmd(a),
        BtCommand::Export(a) => export_cmd(a),
        BtCommand::Fmt(a) => fmt(a),
        BtCommand::Steps(a) => steps(a),
    }
}

/// `bt steps`: the step list's tree on stdout; an error names the line.
fn steps(a: StepsArgs) -> Result<Exit> {
    use moa_console::dialogue::steps;
    let (file, path) = a.session.and(a.steps.as_deref(), "bt steps", "STEPS.txt")?;
    let config = moa_console::session::SessionConfig::load(&file)?;
    let v = config.planner_vocabulary().map_err(anyhow::Error::msg)?;
    let text = moa_console::input::read_text(&path)?;
    let list = steps::parse(&text, &v).with_context(|| path.display().to_string())?;
    let xml = steps::compile(&list, &v, &a.title)?;
    outln!("{}", xml.trim_end())?;
    Ok(Exit::Done)
}

fn parse_enum(s: &str) -> std::result::Result<(String, i64), String> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| format!("'{s}': write NAME=N"))?;
    let value: i64 = value
        .trim()
        .parse()
        .map_err(|_| format!("'{s}': {value:?} is not a whole number"))?;
    if let Some(problem) = moa_console::bt::schema::name_problem(name, false) {
        return Err(format!("'{s}': {problem}"));
    }
    Ok((name.to_string(), value))
}

/// Reads a tree; a malformed file gives its one error as a diagnostic.
fn load(path: &Path) -> Result<std::result::Result<Document, moa_console::bt::Diagnostic>> {
    match btlib::load_file(path) {
        Ok(doc) => Ok(Ok(doc)),
        Err(btlib::ReadError::Io { file, message }) => bail!("cannot read {file}: {message}"),
        Err(e) => Ok(Err(e.to_diagnostic())),
    }
}

/// Reads a tree, printing its syntax error (file:line:col) when it is malformed.
pub(super) fn load_or_report(path: &Path) -> Result<Option<Document>> {
    Ok(match load(path)? {
        Ok(doc) => Some(doc),
        Err(e) => {
            outln!("{e}")?;
            None
        }
    })
}

fn print_warnings(report: &Report) {
    for d in report.diagnostics.iter().filter(|d| !d.is_error()) {
        errln!("{d}");
    }
}

/// Builds with scripted leaves; invalid trees print every error and give exit 1.
fn build(
    doc: &Document,
    factory: &mut ScriptedFactory,
    known: Option<&KnownLeaves>,
    clock: ManualClock,
) -> Result<std::result::Result<(Tree, Report), ()>> {
    match build_tree(
        doc,
        factory,
        BuildOptions {
            known_leaves: known,
            clock: Box::new(clock),
        },
    ) {
        Ok(t) => Ok(Ok(t)),
        Err(BuildError::Invalid(diags)) => {
            for d in &diags {
                if d.is_error() {
                    outln!("{d}")?;
                } else {
                    errln!("{d}");
                }
            }
            Ok(Err(()))
        }
        Err(e) => Err(e.into()),
    }
}

fn check(a: CheckArgs) -> Result<Exit> {
    let known = a.leaves.load()?;
    let doc = match load(&a.tree)? {
        Ok(doc) => doc,
        Err(e) => {
            if a.json {
                outln!(
                    "{}",
                    json!({"ok": false, "file": e.file, "diagnostics": [e], "summary": null})
                )?;
            } else {
                outln!("{e}")?;
            }
            return Ok(Exit::Failed);
        }
    };
    let report = validate::validate(
        &doc,
        &validate::Options {
            known_leaves: known.as_ref(),
        },
    );
    let ok = !report.has_errors();
    tracing::info!(file = %doc.file, errors = report.errors().count(), "checked");
    if a.json {
        outln!(
            "{}",
            json!({"ok": ok, "file": doc.file, "diagnostics": report.diagnostics, "summary": report.summary})
        )?;
    } else {
        // stdout carries the contract (errors, or the one summary line); warnings go to stderr.
        for d in &report.diagnostics {
            if d.is_error() {
                outln!("{d}")?;
            } else {
                errln!("{d}");
            }
        }
        let s = &report.summary;
        if ok {
            let main = s
                .main_tree
                .as_deref()
                .map(|m| format!(", main tree {m}"))
                .unwrap_or_default();
            outln!(
                "{}: ok: {} tree{}, {} nodes, {} leaves{main} ({} nodes expanded)",
                doc.file,
                s.trees,
                if s.trees == 1 { "" } else { "s" },
                s.nodes,
                s.leaves,
                s.expanded_nodes
            )?;
        } else {
            let n = report.errors().count();
            errln!("{}: {n} error{}", doc.file, if n == 1 { "" } else { "s" });
        }
    }
    Ok(Exit::ok_if(ok))
}

fn dry_run(a: RunArgs) -> Result<Exit> {
    let known = a.leaves.load()?;
    let behaves: Vec<(String, Script)> = a
        .behave
        .iter()
        .map(|b| parse_behave(b))
        .collect::<std::result::Result<_, _>>()
        .map_err(anyhow::Error::msg)?;
    let Some(doc) = load_or_report(&a.tree)? else {
        return Ok(Exit::Failed);
    };
    let clock = ManualClock::new();
    let mut factory = ScriptedFactory::new(behaves);
    let Ok((mut tree, report)) = build(&doc, &mut factory, known.as_ref(), clock.clone())? else {
        return Ok(Exit::Failed);
    };
    tree.set_enums(a.enums.iter().cloned());
    print_warnings(&report);
    let unused = factory.unused_keys();
    if !unused.is_empty() {
        let names: Vec<&str> = tree
            .infos()
            .iter()
            .flat_map(|i| [i.id.as_str()].into_iter().chain(i.name.as_deref()))
            .collect();
        let lines: Vec<String> = unused
            .iter()
            .map(|k| {
                format!(
                    "--behave {k}: no leaf has this name or ID{}",
                    did_you_mean(k, names.iter().copied())
                )
            })
            .collect();
        bail!("{}", lines.join("\n"));
    }
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut last = Status::Idle;
    let mut ticks = 0;
    // Every line through the session's printer, which names the nodes from
    // the tree's table, built once.
    let style = if a.json {
        Style::Json
    } else {
        Style::Readable { exec_trace: true }
    };
    let trace = Trace::new(tree.infos());
    let print = |out: &mut dyn Write, e: SessionEvent| -> std::io::Result<()> {
        match printer::line(&e, style, Some(&trace)) {
            Some(line) => writeln!(out, "{line}"),
            None => Ok(()),
        }
    };
    print(&mut out, SessionEvent::header("bt run", None))?;
    for t in 1..=a.ticks {
        ticks = t;
        let result = tree.tick_exactly_once();
        let events: Vec<Event> = tree.drain_events().collect();
        for e in &events {
            // The readable trace shows transitions when asked to.
            if a.json || a.transitions || !matches!(e, Event::Transition { .. }) {
                let node = DryRunEvent::Node(tree.describe(e));
                print(&mut out, dry_run_line(t, node))?;
            }
        }
        match result {
            Ok(s) => {
                last = s;
                print(&mut out, dry_run_line(t, DryRunEvent::Root { status: s }))?;
                if s.is_completed() {
                    break;
                }
            }
            Err(e) => {
                out.flush()?;
                tree.halt_tree();
                tracing::warn!(tick = t, error = %e, "tick failed; tree halted");
                bail!("tick {t}: {e}");
            }
        }
        clock.advance(Duration::from_millis(a.tick_ms));
    }
    tracing::info!(ticks, status = %last, "dry run finished");
    if !a.json {
        if last.is_completed() {
            writeln!(
                out,
                "{last} after {ticks} tick{}",
                if ticks == 1 { "" } else { "s" }
            )?;
        } else {
            writeln!(
                out,
                "still {last} after {ticks} ticks (raise --ticks to go on)"
            )?;
        }
    }
    out.flush()?;
    Ok(Exit::Done)
}

/// One line of a dry run's stream.
fn dry_run_line(tick: u64, event: DryRunEvent) -> SessionEvent {
    SessionEvent::DryRun(DryRunLine { tick, event })
}

fn estimate_cmd(a: EstimateArgs) -> Result<Exit> {
    let known = a.leaves.load()?;
    if !(0.0..=1.0).contains(&a.threshold) {
        bail!(
            "--threshold {} is not a probability between 0 and 1",
            a.threshold
        );
    }
    let rates = match (&a.rates, &a.from_runs) {
        (Some(path), _) => {
            let text = moa_console::input::read_text(path)?;
            Rates::from_toml(&text, &path.display().to_string())?
        }
        (None, Some(path)) => recorded_rates(path, a.policy.as_deref())?,
        (None, None) => bail!("give --rates FILE or --from-runs FILE"),
    };
    let Some(doc) = load_or_report(&a.tree)? else {
        return Ok(Exit::Failed);
    };
    let mut factory = ScriptedFactory::default();
    let Ok((tree, report)) = build(&doc, &mut factory, known.as_ref(), ManualClock::new())? else {
        return Ok(Exit::Failed);
    };
    print_warnings(&report);
    let opts = estimate::Options {
        escalation: a.escalation,
        threshold: a.threshold,
    };
    let est = estimate::estimate(&tree, &rates, &opts)?;
    if a.json {
        outln!("{}", serde_json::to_string(&est)?)?;
        return Ok(Exit::Done);
    }
    outln!("estimated end-to-end success: {:.3}", est.estimate)?;
    if est.weak.is_empty() {
        outln!("no node below {:.2}", est.threshold)?;
    } else {
        outln!("nodes below {:.2}, weakest first:", est.threshold)?;
        for n in &est.weak {
            let (glyph, label) = tree
                .info(n.uid)
                .map(|i| (render::glyph(i), render::label(i)))
                .unwrap_or(("", n.id.clone()));
            outln!(
                "  {:.3}  uid {:>3} {glyph} {label}  ({}:{})",
                n.p,
                n.uid,
                doc.file,
                n.span
            )?;
        }
    }
    Ok(Exit::Done)
}

/// The tree of `path` and the marks `at` asks for; None when it does not load
/// (already reported).
fn tree_and_marks(path: &Path, at: &TraceArgs) -> Result<Option<(Tree, Option<Marks>)>> {
    let Some(doc) = load_or_report(path)? else {
        return Ok(None);
    };
    let mut factory = ScriptedFactory::default();
    let Ok((tree, _)) = build(&doc, &mut factory, None, ManualClock::new())? else {
        return Ok(None);
    };
    if let Some(t) = at.at_time.filter(|t| !t.is_finite() || *t < 0.0) {
        bail!("--at-time {t}: give a time of the run in seconds, 0 or more");
    }
    let marks = match &at.trace {
        Some(p) => Some(read_trace(p, &tree, at.at_tick, at.at_time)?),
        None => None,
    };
    Ok(Some((tree, marks)))
}

fn render_cmd(a: RenderArgs) -> Result<Exit> {
    let Some((tree, marks)) = tree_and_marks(&a.tree, &a.at)? else {
        return Ok(Exit::Failed);
    };
    if a.svg {
        out!(
            "{}",
            moa_console::bt::export::svg(tree.infos(), marks.as_ref())
        )?;
        return Ok(Exit::Done);
    }
    for line in render::render(tree.infos(), marks.as_ref()) {
        outln!("{line}")?;
    }
    Ok(Exit::Done)
}

fn export_cmd(a: ExportArgs) -> Result<Exit> {
    let Some((tree, marks)) = tree_and_marks(&a.tree, &a.at)? else {
        return Ok(Exit::Failed);
    };
    let text = moa_console::bt::export::export(tree.infos(), marks.as_ref(), a.format);
    out!("{text}")?;
    Ok(Exit::Done)
}

/// Replays TRANSITION, HALTED and COUNTER lines of a `bt run --json` trace.
/// The marks a recorded run leaves on `tree` (a `bt run --json` or an
/// `exec --json` stream), up to `at_tick`; read through the one stream reader.
fn read_trace(
    path: &Path,
    tree: &Tree,
    at_tick: Option<u64>,
    at_time: Option<f64>,
) -> Result<Marks> {
    let text = if path.extension().is_some_and(|e| e == "mcap") {
        moa_console::monitor::foxglove::stream_lines(path).map_err(anyhow::Error::msg)?
    } else {
        moa_console::input::read_text(path)?
    };
    let file = path.display().to_string();
    let mut marks = Marks::new(tree.len());
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let event = SessionEvent::from_json_line(line)
            .map_err(|e| anyhow::anyhow!("{file}:{}: {e}", n + 1))?;
        let node = match event {
            SessionEvent::DryRun(DryRunLine { tick, .. }) if at_tick.is_some_and(|t| tick > t) => {
                break
            }
            SessionEvent::DryRun(DryRunLine {
                event: DryRunEvent::Node(node),
                ..
            }) => node,
            SessionEvent::Exec(Stamped { t, .. }) if at_time.is_some_and(|at| t > at) => break,
            SessionEvent::Exec(Stamped {
                event: ExecEvent::Node(node),
                ..
            }) => node,
            _ => continue,
        };
        let uid = node.uid();
        if tree.info(uid).is_none_or(|i| i.id != node.id()) {
            bail!(
                "{file}:{}: uid {uid} is not {} in this tree: the trace belongs to another tree",
                n + 1,
                node.id()
            );
        }
        marks.apply(&node);
    }
    Ok(marks)
}

fn fmt(a: FmtArgs) -> Result<Exit> {
    let Some(mut doc) = load_or_report(&a.tree)? else {
        return Ok(Exit::Failed);
    };
    if a.upgrade {
        for note in moa_console::bt::upgrade::v3_to_v4(&mut doc) {
            errln!("{}", moa_plugin_api::diagnostics::printable(&note));
        }
    }
    let xml = write_document(
        &doc,
        WriteOptions {
            btcpp: a.btcpp,
            inline_includes: a.inline_includes,
        },
    );
    match a.output {
        Some(p) => {
            std::fs::write(&p, xml).with_context(|| format!("cannot write {}", p.display()))?
        }
        None => out!("{xml}")?,
    }
    Ok(Exit::Done)
}

/// Per-action rates from recorded outcomes, pooled over policies unless one is named.
fn recorded_rates(path: &Path, policy: Option<&str>) -> Result<Rates> {
    let mut lines = moa_console::exec::record::read(path)?;
    if let Some(p) = policy {
        lines.retain(|l| l.outcome.policy == p);
        if lines.is_empty() {
            bail!("{}: no outcomes recorded for policy '{p}'", path.display());
        }
    }
    let mut pooled: std::collections::BTreeMap<String, (u64, u64)> = Default::default();
    for l in &lines {
        let e = pooled.entry(l.outcome.action_id.clone()).or_default();
        e.1 += 1;
        e.0 += l.outcome.success as u64;
    }
    Ok(Rates {
        by_id: pooled
            .into_iter()
            .map(|(id, (s, n))| (id, s as f64 / n as f64))
            .collect(),
        default: None,
    })
}
