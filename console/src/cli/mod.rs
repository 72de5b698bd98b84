//! Command-line interface (clap): each command has its own file, which parses
//! its arguments, picks a frontend (`ui::headless` or `ui::tui`) and prints; the
//! session is driven by the library, and the exit status is the outcome's.
//! Errors are `anyhow` here and typed in the library; output goes through
//! `out.rs` (sanitised, a closed pipe is an error, never a panic).

#[macro_use]
mod out;
mod attach;
mod bt;
mod eval;
mod exec;
mod exit;
mod interrupt;
mod logging;
mod plan;
mod plugins;
mod replay;
mod run;
mod session_file;
mod sessions;
mod stats;

use clap::{Parser, Subcommand};
use exit::Exit;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "moa-console",
    version,
    about = "Operator console for LLM-planned BehaviorTree.CPP trees run by learned policies",
    long_about = "Operator console for LLM-planned BehaviorTree.CPP trees run by learned policies.\n\nWith no command, on a terminal: the sessions browser (the stored sessions, newest first, to review one or resume it).",
    after_help = exit::TABLE
)]
struct Cli {
    /// Write the log here instead of the default state directory.
    #[arg(long, global = true, value_name = "FILE")]
    log_file: Option<std::path::PathBuf>,
    /// Without one, on a terminal: the sessions browser (the stored sessions,
    /// to review or resume).
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Behavior trees: check, dry-run, estimate, render, format.
    #[command(subcommand)]
    Bt(bt::BtCommand),
    /// Compare trees: tree edit distance and the paper's tables.
    #[command(subcommand)]
    Eval(eval::EvalCommand),
    /// Execute a tree on the session's robot, policies and checkers (headless).
    #[command(
        after_help = "Examples:\n  $ moa-console exec examples/sessions/sim-aloha.toml examples/trees/smoothie.xml --seed 1\n  (the older spelling works too: exec TREE.xml --config SESSION.toml)"
    )]
    Exec(exec::ExecArgs),
    /// Per-action success rates by policy from recorded runs (the paper's Table IV form).
    #[command(after_help = "Example:\n  $ moa-console stats --record outcomes.jsonl")]
    Stats(stats::StatsArgs),
    /// One session from instruction to executed tree; on a terminal it opens the operator console.
    ///
    /// Plan, accept, estimate, execute. On a terminal it opens the operator
    /// console (the TUI); with --answers, --json or --headless, or off a
    /// terminal, it runs headless and prints the readable trace (or JSON lines).
    #[command(
        after_help = "Examples:\n  $ moa-console run examples/sessions/demo.toml --instruction \"Make a smoothie\"\n  $ moa-console run examples/sessions/demo.toml --instruction \"Make a smoothie\" --answers examples/sessions/demo-answers.toml\n  $ moa-console run examples/sessions/demo.toml --resume ID"
    )]
    Run(run::RunArgs),
    /// Plan a tree in dialogue: planner, expert cascade, operator answers (headless).
    #[command(
        after_help = "Example:\n  $ moa-console plan examples/sessions/plan-smoothie.toml --instruction \"Make a smoothie\" --answers examples/sessions/smoothie-answers.toml"
    )]
    Plan(plan::PlanArgs),
    /// Review a recording (.jsonl, .mcap, .btlog, .db3) in the console's views, or print it.
    ///
    /// A JSON-lines stream (any command's --json), an MCAP recording or
    /// BT.CPP's own log (FileLogger2's .btlog, SqliteLogger's .db3/.btdb): on a
    /// terminal it opens in the console's views, read-only; else it is printed
    /// as the live session showed it (JSON lines with --json).
    #[command(
        after_help = "Examples:\n  $ moa-console replay run.mcap\n  $ moa-console replay run.jsonl --json"
    )]
    Replay(replay::ReplayArgs),
    /// Watch a BehaviorTree.CPP executor (its Groot2Publisher) from the terminal.
    ///
    /// Connects to the executor's Groot2 port (REQ; its publisher on PORT + 1),
    /// fetches its tree, polls its statuses and recorded transitions, and
    /// prints them as the readable trace, as JSON lines (--json, the events of
    /// `exec --json`) or as one snapshot of the tree (--once). Hooks set
    /// through it are removed when it leaves. Over SSH: forward both ports.
    #[command(
        after_help = "Examples:\n  $ moa-console attach 1667 --once\n  $ moa-console attach robot:1667 --json --for 10\n  (over SSH: ssh -L 1667:localhost:1667 -L 1668:localhost:1668 robot, then attach 1667)"
    )]
    Attach(attach::AttachArgs),
    /// The session store: list, show, export, replay.
    #[command(subcommand)]
    Sessions(sessions::SessionsCommand),
    /// Plugin libraries: what loads, what is refused and why.
    #[command(subcommand)]
    Plugins(plugins::PluginsCommand),
}

/// The one place an outcome becomes the process's status (`exit::TABLE`).
pub fn main() -> ExitCode {
    outcome().into()
}

fn outcome() -> Exit {
    // A file-size limit (RLIMIT_FSIZE) would kill the console mid-write; ignored,
    // the write fails with EFBIG and the store's error says so in one line.
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to "ignore" installs no handler code.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    let cli = Cli::parse();
    if let Err(e) = interrupt::install() {
        errln!("error: {e}");
        return Exit::Failed;
    }
    let _guard = logging::init(cli.log_file.as_deref());
    let Some(command) = cli.command else {
        return match run::browse() {
            Ok(code) => code,
            Err(e) => {
                errln!("error: {}", said_once(&e));
                Exit::Failed
            }
        };
    };
    let result = match command {
        Command::Bt(cmd) => bt::run(cmd),
        Command::Eval(cmd) => eval::run(cmd),
        Command::Exec(a) => exec::exec(a),
        Command::Stats(a) => stats::stats(a),
        Command::Plugins(cmd) => plugins::plugins(cmd),
        Command::Run(a) => run::run(a),
        Command::Plan(a) => plan::plan(a),
        Command::Replay(a) => replay::replay(a),
        Command::Attach(a) => attach::attach(a),
        Command::Sessions(cmd) => sessions::sessions(cmd),
    };
    match result {
        Ok(code) => code,
        // Nobody reads stdout any more (`| head`, a dead SSH pipe): a run was
        // safe-stopped by the printer; say so once where someone may see it.
        Err(e) if out::is_broken_pipe(&e) => {
            tracing::warn!("stdout closed: {}", said_once(&e));
            errln!("error: stdout was closed (broken pipe); anything running was stopped");
            Exit::BrokenPipe
        }
        Err(e) => {
            let line = said_once(&e);
            tracing::error!("{}", moa_console::secrets::redact(&line));
            errln!("error: {line}");
            Exit::Failed
        }
    }
}

/// An error and its causes, each said once: most of the library's errors already
/// include their cause's text, which anyhow's `{:#}` would repeat.
fn said_once(e: &anyhow::Error) -> String {
    let mut out = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !out.contains(&c) {
            out = format!("{out}: {c}");
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    /// Every command and subcommand, by its full name.
    fn walk(cmd: &clap::Command, name: String, out: &mut Vec<(String, clap::Command)>) {
        for sub in cmd.get_subcommands() {
            walk(sub, format!("{name} {}", sub.get_name()), out);
        }
        out.push((name, cmd.clone()));
    }

    /// `--help` of every command says what each argument is for, and every
    /// command that runs (one without subcommands) shows one example.
    #[test]
    fn every_argument_has_help_and_every_command_an_example() {
        let mut all = Vec::new();
        walk(&super::Cli::command(), "moa-console".into(), &mut all);
        let mut missing = Vec::new();
        for (name, cmd) in &all {
            for arg in cmd.get_arguments() {
                let builtin = ["help", "version"].contains(&arg.get_id().as_str());
                if !builtin && arg.get_help().is_none() && arg.get_long_help().is_none() {
                    missing.push(format!("{name}: {} has no help", arg.get_id()));
                }
            }
            if cmd.get_about().is_none() && name != "moa-console" {
                missing.push(format!("{name}: no about"));
            }
            let leaf = cmd.get_subcommands().next().is_none();
            let example = cmd
                .get_after_help()
                .is_some_and(|h| h.to_string().contains(&format!("$ {name}")));
            if leaf && !example {
                missing.push(format!("{name}: no example (`$ {name} …` in after_help)"));
            }
        }
        assert!(all.len() > 20, "{} commands", all.len());
        assert!(missing.is_empty(), "{}", missing.join("\n"));
    }

    fn long_help(path: &[&str]) -> String {
        let mut cmd = super::Cli::command();
        for name in path {
            cmd = cmd.find_subcommand(name).unwrap().clone();
        }
        cmd.render_long_help().to_string()
    }

    /// What an operator has to find in `--help` without reading the docs.
    #[test]
    fn the_help_says_where_the_console_opens_and_what_replay_reads() {
        assert!(long_help(&[]).contains("With no command, on a terminal: the sessions browser"));
        let run = long_help(&["run"]);
        assert!(
            run.contains("on a terminal it opens the operator console"),
            "{run}"
        );
        assert!(run.contains("Usage: run [OPTIONS] [SESSION.toml]"), "{run}");
        let replay = long_help(&["replay"]);
        assert!(
            replay.contains("MCAP") && replay.contains("console's views"),
            "{replay}"
        );
        for cmd in ["plan", "exec"] {
            let h = long_help(&[cmd]);
            assert!(
                h.contains("[SESSION.toml]") && h.contains("--config <SESSION.toml>"),
                "{h}"
            );
        }
    }
}
