//! `replay RUN.jsonl`: a recorded stream re-emitted through the same types and
//! printed as the live session was (readable) or as JSON lines.

use super::frontend::{Printer, Style};
use anyhow::{Context, Result};
use clap::Args;
use moa_console::session::{read_stream, Bus, Event};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args)]
pub struct ReplayArgs {
    /// A JSON-lines stream written by `run`, `plan`, `exec` or `bt run` with --json.
    stream: PathBuf,
    /// JSON lines out (each line read back and written again).
    #[arg(long)]
    json: bool,
}

pub fn replay(a: ReplayArgs) -> Result<ExitCode> {
    let text = std::fs::read_to_string(&a.stream)
        .with_context(|| format!("cannot read {}", a.stream.display()))?;
    let events = read_stream(&text, &a.stream.display().to_string()).map_err(anyhow::Error::msg)?;
    print(events, a.json)?;
    Ok(ExitCode::SUCCESS)
}

pub fn print(events: Vec<Event>, json: bool) -> Result<()> {
    let bus = Bus::new();
    let style = if json {
        Style::Json
    } else {
        Style::Readable { exec_trace: true }
    };
    let printer = Printer::start(&bus, style);
    for e in events {
        bus.emit(e);
    }
    bus.close();
    printer.finish()?;
    Ok(())
}
