//! `replay FILE`: a recorded stream (`.jsonl`, an MCAP recording) or BT.CPP's
//! own log (`.btlog`, `.db3`/`.btdb`) re-emitted through the same types and
//! shown in the console's views (a tree's run on the watch screen's
//! timeline), or printed as the live session was (readable) or as JSON lines.

use super::exit::Exit;
use anyhow::Result;
use clap::Args;
use moa_console::session::{read_stream, Bus, Event};
use moa_console::ui::headless::{Printer, Style};
use std::path::PathBuf;

#[derive(Args)]
pub struct ReplayArgs {
    /// A JSON-lines stream written by `run`, `plan`, `exec` or `bt run` with
    /// --json (.jsonl), an MCAP recording (.mcap), or BT.CPP's own log:
    /// FileLogger2's .btlog or SqliteLogger's .db3/.btdb.
    stream: PathBuf,
    /// JSON lines out (each line read back and written again).
    #[arg(long)]
    json: bool,
}

/// What `replay` reads, by the file's extension.
const KINDS: &str = ".jsonl (or .json), .mcap, .btlog (FileLogger2), .db3 or .btdb (SqliteLogger)";

pub fn replay(a: ReplayArgs) -> Result<Exit> {
    let shown = a.stream.display().to_string();
    let text = match a.stream.extension().and_then(|e| e.to_str()) {
        Some("btlog" | "db3" | "btdb") => {
            let runs = moa_console::monitor::btlog_read::read(&a.stream)?;
            let mut events = vec![Event::header("replay", None)];
            events.extend(runs.into_iter().map(Event::Exec));
            return show_log(events, a.json, &shown);
        }
        // A recording holds the stream in its /moa/stream channel.
        Some("mcap") => {
            moa_console::monitor::foxglove::stream_lines(&a.stream).map_err(anyhow::Error::msg)?
        }
        Some("jsonl" | "json") => moa_console::input::read_text(&a.stream)?,
        _ => anyhow::bail!("{shown}: replay reads {KINDS}; not this file's extension"),
    };
    let events = read_stream(&text, &shown).map_err(anyhow::Error::msg)?;
    show(events, a.json, &shown)
}

/// A BT.CPP log: in the console's views on a terminal, else every transition
/// printed (none dropped, as a live run's slow reader may).
fn show_log(events: Vec<Event>, json: bool, title: &str) -> Result<Exit> {
    use std::io::{IsTerminal, Write};
    if !json && std::io::stdin().is_terminal() && std::io::stdout().is_terminal() {
        return watch(events, title);
    }
    let style = if json {
        Style::Json
    } else {
        Style::Readable { exec_trace: true }
    };
    let mut out = std::io::LineWriter::new(std::io::stdout().lock());
    let mut trace = None;
    for e in &events {
        if let Event::Exec(s) = e {
            if let moa_console::exec::ExecEvent::RunStarted { nodes, .. } = &s.event {
                trace = Some(moa_console::ui::headless::Trace::new(nodes));
            }
        }
        if let Some(line) = moa_console::ui::headless::printer::log_line(e, style, trace.as_ref()) {
            writeln!(out, "{line}")?;
        }
    }
    out.flush()?;
    Ok(Exit::Done)
}

/// On a terminal (and without --json) the recording opens in the console's
/// views, read-only; else it is printed.
pub fn show(events: Vec<Event>, json: bool, title: &str) -> Result<Exit> {
    use std::io::IsTerminal;
    if !json && std::io::stdin().is_terminal() && std::io::stdout().is_terminal() {
        if is_tree_only(&events) {
            return watch(events, title);
        }
        moa_console::ui::tui::review(
            events,
            &format!("review of {title}"),
            moa_console::ui::tui::TuiOptions::from_env(false),
            false,
        )?;
        return Ok(Exit::Done);
    }
    print(events, json)?;
    Ok(Exit::Done)
}

/// A stream of a tree's run alone (`exec`, `bt run`, another tool's): its
/// events hold a run and no planning dialogue (a session's recording opens in
/// the review, which shows its dialogue and repairs too).
fn is_tree_only(events: &[Event]) -> bool {
    let run = events.iter().any(|e| {
        matches!(e, Event::Exec(s) if matches!(s.event, moa_console::exec::ExecEvent::RunStarted { .. }))
    });
    run && !events.iter().any(|e| matches!(e, Event::Dialogue(_)))
}

/// The watch screen with the recording's timeline (step, jump, play).
fn watch(events: Vec<Event>, title: &str) -> Result<Exit> {
    let ui = moa_console::ui::tui::TuiOptions::from_env(false);
    moa_console::ui::tui::watch::watch_replay(events, &format!("replay {title}"), &ui)?;
    Ok(Exit::Done)
}

pub fn print(events: Vec<Event>, json: bool) -> Result<()> {
    let bus = Bus::new();
    let style = if json {
        Style::Json
    } else {
        Style::Readable { exec_trace: true }
    };
    let printer = Printer::start(&bus, style, None, || {});
    for e in events {
        bus.emit(e);
    }
    bus.close();
    printer.finish()?;
    Ok(())
}
