//! `attach [HOST:]PORT`: watch a BehaviorTree.CPP executor that runs a
//! `Groot2Publisher` (or a console serving `--groot2`): on a terminal the
//! watch screen, live; else its transitions as the readable trace or as JSON
//! lines (`--json`, the same events as `exec --json`), or one snapshot of its
//! tree (`--once`). On the way out the hooks set through it are removed and
//! its recording stopped.

use super::exit::Exit;
use anyhow::Result;
use clap::Args;
use moa_console::exec::{ExecEvent, Stamped};
use moa_console::monitor::groot2_client::{self as client, Feed, Options, Remote};
use moa_console::session::Event;
use moa_console::ui::headless::printer::log_line;
use moa_console::ui::headless::{Style, Trace};
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Args)]
pub struct AttachArgs {
    /// The executor's Groot2 port: PORT or HOST:PORT (HOST 127.0.0.1 when
    /// left out); its publisher is on PORT + 1.
    #[arg(value_name = "[HOST:]PORT", value_parser = target)]
    target: (String, u16),
    /// Polls a second, 1-50; never faster than the executor answers.
    #[arg(long, value_name = "HZ", default_value_t = 20.0, value_parser = rate)]
    rate: f64,
    /// JSON lines out: the executor's tree and transitions as `exec --json`'s
    /// events (RUN_STARTED, TRANSITION, RUN_ENDED), one a line, flushed.
    #[arg(long, conflicts_with = "once")]
    json: bool,
    /// Print the tree once with every node's status now, then leave.
    #[arg(long)]
    once: bool,
    /// Leave after this many seconds (not on the watch screen: `q` there).
    #[arg(long = "for", value_name = "SECONDS", value_parser = seconds)]
    for_s: Option<f64>,
    /// How long one request may wait for its reply, in seconds.
    #[arg(long, value_name = "SECONDS", default_value_t = 2.0, value_parser = seconds)]
    timeout: f64,
}

/// `PORT`, `HOST:PORT` or `[V6]:PORT`; the port leaves room for the publisher.
fn target(s: &str) -> Result<(String, u16), String> {
    let (host, port) = match s.rsplit_once(':') {
        Some((h, p)) => (h.trim_start_matches('[').trim_end_matches(']'), p),
        None => ("127.0.0.1", s),
    };
    let port: u16 = port
        .parse()
        .map_err(|_| format!("{port:?} is not a port (1-65534)"))?;
    if port == 0 || port == u16::MAX {
        return Err(format!(
            "{port}: the port must be 1-65534 (the publisher is on port + 1)"
        ));
    }
    if host.is_empty() {
        return Err("no host before the ':'".into());
    }
    Ok((host.to_string(), port))
}

fn rate(s: &str) -> Result<f64, String> {
    let r: f64 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
    if !(Options::MIN_RATE..=Options::MAX_RATE).contains(&r) {
        return Err(format!(
            "{r} Hz: between {} and {} a second",
            Options::MIN_RATE,
            Options::MAX_RATE
        ));
    }
    Ok(r)
}

fn seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
    if !(v > 0.0 && v <= 1e7) {
        return Err(format!("{v}: more than 0 seconds, at most 10,000,000"));
    }
    Ok(v)
}

fn options(a: &AttachArgs) -> Options {
    let mut o = Options::new(&a.target.0, a.target.1);
    o.rate_hz = a.rate;
    o.timeout = Duration::from_secs_f64(a.timeout);
    o
}

/// The executor's events and its requests: what a view of it takes (the
/// TUI's attach opens on this).
pub fn source(a: &AttachArgs) -> (Receiver<Feed>, Remote) {
    let attached = client::attach(options(a));
    (attached.feed, attached.remote)
}

pub fn attach(a: AttachArgs) -> Result<Exit> {
    if a.once {
        return once(&a);
    }
    if !a.json && on_terminal() {
        return tui(&a);
    }
    let stop = Arc::new(AtomicBool::new(false));
    super::interrupt::on_interrupt_flag(stop.clone())?;
    let deadline = a.for_s.map(|s| Instant::now() + Duration::from_secs_f64(s));
    let style = if a.json {
        Style::Json
    } else {
        Style::Readable { exec_trace: true }
    };
    let (feed, remote) = source(&a);
    let mut out = Printer::new(style, remote.executor());
    let printed = (|| -> Result<()> {
        out.event(&Event::header("attach", None))?;
        while !stop.load(Ordering::Acquire) && deadline.is_none_or(|d| Instant::now() < d) {
            match feed.recv_timeout(Duration::from_millis(100)) {
                Ok(f) => out.feed(f)?,
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
        }
        Ok(())
    })();
    let answered = remote.answered();
    // Our hooks removed, the recording stopped, the last RUN_ENDED sent.
    remote.close();
    if printed.is_ok() {
        for f in feed.try_iter() {
            out.feed(f)?;
        }
    }
    printed?;
    Ok(if !answered {
        Exit::NotAnswering
    } else if stop.load(Ordering::Acquire) {
        Exit::Stopped
    } else {
        Exit::Done
    })
}

fn on_terminal() -> bool {
    use std::io::IsTerminal;
    std::io::stdin().is_terminal() && std::io::stdout().is_terminal()
}

/// The executor's word as the watch screen takes it: its events as they
/// are, a notice as a warning (the screen's bar shows it).
fn screen_event(f: Feed) -> Event {
    match f {
        Feed::Exec(s) => Event::Exec(s),
        Feed::Notice(line) => Event::warning(None, line),
    }
}

/// The watch screen on the executor until `q` or a signal. The screen takes
/// off the hooks it set (a held breakpoint released first); the client,
/// dropped after it, removes any it could not and stops the recording.
fn tui(a: &AttachArgs) -> Result<Exit> {
    let (feed, remote) = source(a);
    let answered = Arc::new(AtomicBool::new(false));
    let (tx, events) = std::sync::mpsc::channel();
    let seen = answered.clone();
    // Ends when the client's thread does (the screen dropped the client) or
    // the screen is gone.
    std::thread::Builder::new()
        .name("attach-feed".into())
        .spawn(move || {
            for f in feed {
                if matches!(f, Feed::Exec(_)) {
                    seen.store(true, Ordering::Release);
                }
                if tx.send(screen_event(f)).is_err() {
                    break;
                }
            }
        })?;
    let ui = moa_console::ui::tui::TuiOptions::from_env(false);
    let title = format!("attach {}", remote.executor());
    moa_console::ui::tui::watch::watch_live(events, Some(Box::new(remote)), &title, &ui)?;
    Ok(if answered.load(Ordering::Acquire) {
        Exit::Done
    } else {
        Exit::NotAnswering
    })
}

/// The stream printed: every event, each line flushed; notices on stderr.
struct Printer {
    style: Style,
    executor: String,
    trace: Option<Trace>,
    out: std::io::LineWriter<std::io::Stdout>,
}

impl Printer {
    fn new(style: Style, executor: &str) -> Printer {
        Printer {
            style,
            executor: executor.to_string(),
            trace: None,
            out: std::io::LineWriter::new(std::io::stdout()),
        }
    }

    fn feed(&mut self, f: Feed) -> Result<()> {
        match f {
            Feed::Exec(s) => self.event(&Event::Exec(s)),
            Feed::Notice(line) => {
                errln!("{line}");
                Ok(())
            }
        }
    }

    fn event(&mut self, e: &Event) -> Result<()> {
        let mut line = log_line(e, self.style, self.trace.as_ref());
        if let Event::Exec(Stamped {
            event: ExecEvent::RunStarted { nodes, .. },
            ..
        }) = e
        {
            self.trace = Some(Trace::new(nodes));
            // The log reader's line says "replaying"; this is live.
            if !matches!(self.style, Style::Json) {
                line = Some(format!(
                    "attached to {}: {} nodes",
                    self.executor,
                    nodes.len()
                ));
            }
        }
        if let Some(line) = line {
            writeln!(self.out, "{line}")?;
            self.out.flush()?;
        }
        Ok(())
    }
}

/// `--once`: the tree and every node's status now, drawn as the console's
/// views draw it.
fn once(a: &AttachArgs) -> Result<Exit> {
    let o = options(a);
    let events = match client::snapshot(&o) {
        Ok(e) => e,
        Err(e) if e.silent() => {
            errln!("error: executor at {} not answering: {e}", o.executor());
            return Ok(Exit::NotAnswering);
        }
        Err(e) => anyhow::bail!("executor at {}: {e}", o.executor()),
    };
    for line in snapshot_lines(&events) {
        outln!("{line}")?;
    }
    Ok(Exit::Done)
}

/// A RUN_STARTED and its transitions as the tree's lines with their marks.
fn snapshot_lines(events: &[Stamped]) -> Vec<String> {
    use moa_console::bt::render::{render, Marks};
    let Some(ExecEvent::RunStarted { nodes, .. }) = events.first().map(|s| &s.event) else {
        return Vec::new();
    };
    let infos = moa_console::ui::nodes::infos(nodes);
    let mut marks = Marks::new(infos.len());
    for s in &events[1..] {
        if let ExecEvent::Node(n) = &s.event {
            marks.apply(n);
        }
    }
    render(&infos, Some(&marks))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_target_is_a_port_or_a_host_and_port_with_room_for_the_publisher() {
        assert_eq!(target("1667"), Ok(("127.0.0.1".into(), 1667)));
        assert_eq!(target("robot:1700"), Ok(("robot".into(), 1700)));
        assert_eq!(target("[::1]:1667"), Ok(("::1".into(), 1667)));
        assert!(target("65535").unwrap_err().contains("port + 1"));
        assert!(target("robot:").is_err());
        assert!(target(":1667").is_err());
        assert!(rate("0.5").is_err() && rate("51").is_err() && rate("nan").is_err());
        assert_eq!(rate("50"), Ok(50.0));
        assert!(seconds("0").is_err() && seconds("inf").is_err());
    }

    #[test]
    fn the_screen_gets_the_events_as_they_are_and_notices_as_warnings() {
        use moa_console::bt::engine::{NodeEvent, Status};
        let s = Stamped {
            t: 1.5,
            event: ExecEvent::Node(NodeEvent::Transition {
                uid: 3,
                id: "Wait".into(),
                from: Status::Idle,
                to: Status::Running,
            }),
        };
        assert_eq!(screen_event(Feed::Exec(s.clone())), Event::Exec(s));
        let Event::Warning(w) =
            screen_event(Feed::Notice("executor at x:1 answering again".into()))
        else {
            panic!("a notice is a warning");
        };
        assert_eq!(w.message, "executor at x:1 answering again");
        assert_eq!(w.turn, None);
    }
}
