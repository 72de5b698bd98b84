//! `stats`: per-attempt success rates by action and policy from recorded runs
//! (the paper's Table IV form).

use super::exit::Exit;
use anyhow::Result;
use clap::Args;
use moa_console::exec::record;
use std::path::PathBuf;

#[derive(Args)]
pub struct StatsArgs {
    /// Recorded outcomes (default: the data dir's outcomes.jsonl).
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// One JSON array of rows: action_id, policy, successes, attempts, rate,
    /// std_error.
    #[arg(long)]
    json: bool,
}

pub fn stats(a: StatsArgs) -> Result<Exit> {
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
    Ok(Exit::Done)
}
