//! `sessions`: what the store holds (list, show, export, replay); read only.

use super::exit::Exit;
use anyhow::Result;
use clap::{Args, Subcommand};
use moa_console::session::{self, Store};
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum SessionsCommand {
    /// Every session in the store, newest first, with the date it began.
    #[command(after_help = "Example:\n  $ moa-console sessions list --store sessions.sqlite")]
    List(StoreArg),
    /// One session: its answers and trees.
    #[command(after_help = "Example:\n  $ moa-console sessions show ID")]
    Show(IdArg),
    /// One session as JSON: answers, trees, LLM exchanges.
    #[command(after_help = "Example:\n  $ moa-console sessions export ID > session.json")]
    Export(IdArg),
    /// A session's recorded events: in the console's views on a terminal,
    /// else printed (JSON lines with --json).
    #[command(after_help = "Example:\n  $ moa-console sessions replay ID --json")]
    Replay(ReplayArgs),
}

#[derive(Args)]
pub struct ReplayArgs {
    /// The session's id (`sessions list` shows them).
    id: String,
    /// The session store (default: the data dir's sessions.sqlite).
    #[arg(long, value_name = "FILE")]
    store: Option<PathBuf>,
    /// JSON lines out, as the live session's --json wrote them.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct StoreArg {
    /// The session store (default: the data dir's sessions.sqlite).
    #[arg(long, value_name = "FILE")]
    store: Option<PathBuf>,
    /// One JSON array of the sessions (id, created, instruction, status, …).
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct IdArg {
    /// The session's id (`sessions list` shows them).
    id: String,
    /// The session store (default: the data dir's sessions.sqlite).
    #[arg(long, value_name = "FILE")]
    store: Option<PathBuf>,
}

pub fn sessions(cmd: SessionsCommand) -> Result<Exit> {
    // Read only: listing or exporting never creates a store or writes to one.
    let path = |p: &Option<PathBuf>| p.clone().unwrap_or_else(session::default_path);
    let open = |p: &Option<PathBuf>| -> Result<Store> {
        let at = path(p);
        Store::open_read_only(&at)?.ok_or_else(|| {
            anyhow::anyhow!(
                "no session store at {} (no session was recorded there)",
                at.display()
            )
        })
    };
    match cmd {
        SessionsCommand::List(a) => {
            let s = match Store::open_read_only(&path(&a.store))? {
                Some(store) => store.sessions()?,
                None => Vec::new(),
            };
            if a.json {
                outln!("{}", serde_json::to_string(&s)?)?;
            } else {
                // Newest first, as the browser shows them.
                for r in s {
                    outln!(
                        "{}  {}  {:<9} ρ {:<5} {}",
                        r.id,
                        moa_console::ui::tui::sessions::date(&r.created),
                        r.status,
                        r.rho
                            .map(|v| format!("{v:.2}"))
                            .unwrap_or_else(|| "–".into()),
                        r.instruction
                    )?;
                }
            }
        }
        SessionsCommand::Show(a) => {
            let st = open(&a.store)?;
            let s = st.session(&a.id)?;
            outln!("{}: \"{}\" ({})", s.id, s.instruction, s.status)?;
            for r in st.answers(&a.id)? {
                outln!(
                    "  turn {} {} {} → {} [{}, {}]",
                    r.turn,
                    r.label,
                    r.question,
                    r.text,
                    r.by,
                    r.status
                )?;
            }
            for (v, t, _, _) in st.trees(&a.id)? {
                outln!("  tree v{v} (turn {t})")?;
            }
        }
        SessionsCommand::Replay(a) => {
            let events = open(&a.store)?.events(&a.id)?;
            return super::replay::show(events, a.json, &format!("session {}", a.id));
        }
        SessionsCommand::Export(a) => {
            outln!(
                "{}",
                serde_json::to_string_pretty(&open(&a.store)?.export(&a.id)?)?
            )?;
        }
    }
    Ok(Exit::Done)
}
