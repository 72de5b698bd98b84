//! `replay RUN.jsonl`: a recorded stream re-emitted through the same types and
//! printed as the live session was (readable) or as JSON lines.

use super::exit::Exit;
use anyhow::Result;
use clap::Args;
use moa_console::session::{read_stream, Bus, Event};
use moa_console::ui::headless::{Printer, Style};
use std::path::PathBuf;

#[derive(Args)]
pub struct ReplayArgs {
    /// A JSON-lines stream written by `run`, `plan`, `exec` or `bt run` with
    /// --json, or an MCAP recording (`--mcap`).
    stream: PathBuf,
    /// JSON lines out (each line read back and written again).
    #[arg(long)]
    json: bool,
}

pub fn replay(a: ReplayArgs) -> Result<Exit> {
    // A recording holds the stream in its /moa/stream channel.
    let text = if a.stream.extension().is_some_and(|e| e == "mcap") {
        moa_console::monitor::foxglove::stream_lines(&a.stream).map_err(anyhow::Error::msg)?
    } else {
        moa_console::input::read_text(&a.stream)?
    };
    let events = read_stream(&text, &a.stream.display().to_string()).map_err(anyhow::Error::msg)?;
    show(events, a.json, &a.stream.display().to_string())
}

/// On a terminal (and without --json) the recording opens in the console's
/// views, read-only; else it is printed.
pub fn show(events: Vec<Event>, json: bool, title: &str) -> Result<Exit> {
    use std::io::IsTerminal;
    if !json && std::io::stdin().is_terminal() && std::io::stdout().is_terminal() {
        moa_console::ui::tui::review(
            events,
            &format!("review of {title}"),
            moa_console::ui::tui::TuiOptions::from_env(false),
        )?;
        return Ok(Exit::Done);
    }
    print(events, json)?;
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
