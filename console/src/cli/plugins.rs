//! `plugins list`: what loads from the plugin directories, and what is refused
//! and why.

use super::exit::Exit;
use anyhow::{bail, Result};
use clap::{Args, Subcommand};
use moa_console::plugins::Registry;
use moa_console::session::SessionConfig;
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum PluginsCommand {
    /// What loaded from the plugin directories, and what was refused and why.
    #[command(
        after_help = "Examples:\n  $ moa-console plugins list --dir target/debug\n  $ moa-console plugins list examples/sessions/sim-aloha.toml --json"
    )]
    List(ListArgs),
}

#[derive(Args)]
pub struct ListArgs {
    /// A plugin directory (repeatable).
    #[arg(long = "dir", value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Take the plugin directories (and pins) of this session config too.
    #[command(flatten)]
    session: super::session_file::SessionFile,
    /// One JSON object: api_version, loaded, failed.
    #[arg(long)]
    json: bool,
    /// Exit 0 even when a directory is missing or a library was refused.
    #[arg(long)]
    allow_refused: bool,
}

pub fn plugins(cmd: PluginsCommand) -> Result<Exit> {
    let PluginsCommand::List(a) = cmd;
    let mut dirs = Vec::new();
    let mut pins = None;
    if let Some(c) = a.session.optional("plugins list")? {
        let c = SessionConfig::load(&c)?;
        dirs.extend(c.plugin_dirs);
        pins = c.plugin_sha256;
    }
    dirs.extend(a.dirs.iter().cloned());
    if dirs.is_empty() {
        bail!("no plugin directory: give --dir DIR or a SESSION.toml");
    }
    let reg: Registry = moa_console::plugins::load_dirs_pinned(&dirs, pins.as_ref());
    // A plugin's CI relies on this: a missing directory or a refused library fails.
    let status = Exit::ok_if(reg.failures.is_empty() || a.allow_refused);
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
