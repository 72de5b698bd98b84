//! The operator console in a terminal (ratatui + crossterm on a tokio loop).
//! The session runs on its own thread and reaches the screen only through its
//! events (a display subscription: a lagging screen drops updates, never a
//! control period); the screen reaches the session only through the operator
//! port, the cancel token and the stop handle. Frames are drawn when something
//! changed, at most 10 times a second: events are taken in batches per tick.
//!
//! One loop serves every screen (a live session, a recording under review, the
//! sessions browser): keys, session events, operator requests, ticks and the
//! session's end become one `AppEvent` into the pure `update::update`.

pub mod editor;
pub mod operator;
pub mod sessions;
pub mod state;
pub mod update;
pub mod views;

#[cfg(test)]
mod tests;

#[cfg(test)]
mod log_tail_tests {
    use super::LogTail;
    use std::io::Write;

    #[test]
    fn only_new_whole_lines_are_read_and_truncation_starts_over() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("moa.log");
        std::fs::write(&path, "old line\n").unwrap();
        let mut t = LogTail::new(path.clone());
        assert!(t.poll().is_empty());
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap();
        write!(f, "one\ntwo\nhalf").unwrap();
        assert_eq!(t.poll(), vec!["log: one", "log: two"]);
        writeln!(f, " done").unwrap();
        assert_eq!(t.poll(), vec!["log: half done"]);
        std::fs::write(&path, "fresh\n").unwrap();
        assert_eq!(t.poll(), vec!["log: fresh"]);
    }
}

use crate::session::runner::{ExecOptions, SessionOutcome};
use crate::session::{Event, Runner, SessionError, SessionRow, Start, Stopper, Subscription};
use crossterm::event::{Event as TermEvent, KeyEventKind};
use operator::{Pending, Reply, TuiOperator};
use sessions::Choice;
use state::App;
use std::io::Write;
use std::sync::mpsc;
use std::time::Duration;
use update::{AppEvent, Command};

/// The slow tick: events are applied and the screen redrawn at most this often.
pub const TICK: Duration = Duration::from_millis(100);

/// Display updates the screen may lag behind before they are dropped.
const QUEUE: usize = 8192;

#[derive(Debug, Clone)]
pub struct TuiOptions {
    /// Colour as well as symbols and bold/reverse (off with NO_COLOR or TERM=dumb).
    pub colour: bool,
    /// Ring the terminal bell when an alert arrives.
    pub bell: bool,
    /// The console's log file: its new lines go to the log pane.
    pub log: Option<std::path::PathBuf>,
}

/// The new lines of a growing log file, read a bounded amount per tick.
struct LogTail {
    path: std::path::PathBuf,
    offset: u64,
}

/// Bytes read from the log per tick at most: a runaway log cannot stall the screen.
const LOG_READ: u64 = 64 * 1024;

impl LogTail {
    /// From the file's current end: this session's lines only.
    fn new(path: std::path::PathBuf) -> LogTail {
        let offset = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        LogTail { path, offset }
    }

    fn poll(&mut self) -> Vec<String> {
        use std::io::{Read, Seek, SeekFrom};
        let Ok(mut f) = std::fs::File::open(&self.path) else {
            return Vec::new();
        };
        let len = f.metadata().map(|m| m.len()).unwrap_or(0);
        if len < self.offset {
            // Rotated or truncated: start again.
            self.offset = 0;
        }
        if len == self.offset || f.seek(SeekFrom::Start(self.offset)).is_err() {
            return Vec::new();
        }
        let mut buf = Vec::new();
        let _ = f.take(LOG_READ).read_to_end(&mut buf);
        // Whole lines only; the rest is read next time.
        let Some(end) = buf.iter().rposition(|b| *b == b'\n') else {
            return Vec::new();
        };
        self.offset += end as u64 + 1;
        String::from_utf8_lossy(&buf[..end])
            .lines()
            .map(|l| format!("log: {l}"))
            .collect()
    }
}

impl TuiOptions {
    pub fn from_env(bell: bool) -> TuiOptions {
        let no_color = std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty());
        let dumb = std::env::var("TERM").is_ok_and(|t| t == "dumb");
        TuiOptions {
            colour: !no_color && !dumb,
            bell,
            log: None,
        }
    }
}

/// How the console ended.
pub struct TuiEnd {
    /// The session's result, when it ran to an end.
    pub outcome: Option<Result<SessionOutcome, SessionError>>,
    /// A terminating signal (a hang-up, SIGTERM …) ended it (the session is left resumable).
    pub signalled: bool,
}

impl TuiEnd {
    /// The session outcome's exit status, as headless gives it; a session that
    /// a signal or the operator ended before its outcome is a stopped one.
    /// `Err` is the session's own error, for the frontend to say.
    pub fn exit_code(&self) -> Result<u8, &SessionError> {
        match (&self.outcome, self.signalled) {
            (_, true) | (None, _) => Ok(crate::signals::stopped_status()),
            (Some(Ok(o)), false) => Ok(o.exit_code()),
            (Some(Err(e)), false) => Err(e),
        }
    }
}

/// Restores the terminal however the loop is left (an error, a return).
struct Restore;

impl Drop for Restore {
    fn drop(&mut self) {
        give_terminal_back();
    }
}

/// The full screen, in raw mode, with bracketed paste. Not `ratatui::try_init`:
/// its panic hook and `ratatui::restore` report a failed restore with
/// `eprintln!`, which panics when the terminal is gone (a dropped SSH
/// connection, `tmux kill-server`), and a panic while panicking aborts the
/// process before the robot is safe-stopped.
fn take_terminal() -> std::io::Result<ratatui::DefaultTerminal> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            give_terminal_back();
            previous(info);
        }));
    });
    crossterm::terminal::enable_raw_mode()?;
    crossterm::execute!(
        std::io::stdout(),
        crossterm::terminal::EnterAlternateScreen,
        crossterm::event::EnableBracketedPaste
    )?;
    ratatui::Terminal::new(ratatui::backend::CrosstermBackend::new(std::io::stdout()))
}

/// Gives the terminal back as it was; each step is tried whatever the one
/// before did, and a terminal that is gone has nothing to give back to.
fn give_terminal_back() {
    let _ = crossterm::terminal::disable_raw_mode();
    let _ = crossterm::execute!(
        std::io::stdout(),
        crossterm::event::DisableBracketedPaste,
        crossterm::terminal::LeaveAlternateScreen,
        crossterm::cursor::Show
    );
}

/// Runs `runner` from `start` with the operator at this terminal until they quit.
pub fn run(
    runner: Runner,
    start: Start,
    opts: ExecOptions,
    instruction: &str,
    ui: TuiOptions,
) -> std::io::Result<TuiEnd> {
    let sub = runner.bus().subscribe_display("tui", QUEUE);
    let calls = runner.calls_in_flight();
    let (watch, time_scale) = (opts.watch.clone(), opts.time_scale);
    let stopper = runner.stopper();
    let (op_tx, op_rx) = tokio::sync::mpsc::unbounded_channel::<Pending>();
    let (done_tx, done_rx) = mpsc::channel();
    let session = std::thread::Builder::new()
        .name("session".into())
        // The tree ticks here: its depth may reach the engine's bound (1,024
        // SubTree levels take about 7 MiB of stack in a debug build), as on
        // the main thread of a headless run (8 MiB).
        .stack_size(16 << 20)
        .spawn(move || {
            let mut runner = runner;
            let mut operator = TuiOperator { ui: op_tx };
            let r = runner
                .begin(start)
                .and_then(|()| runner.run_session(&mut operator, &opts));
            let finished = runner.finish();
            let _ = done_tx.send(match (r, finished) {
                (Ok(o), Ok(())) => Ok(o),
                (Err(e), _) | (Ok(_), Err(e)) => Err(e),
            });
        })?;
    let mut app = App::new(instruction, ui.colour, ui.bell);
    app.speed = watch.get();
    app.time_scale = Some(time_scale);
    let mut feeds = Feeds {
        sub: Some(sub),
        requests: Some(op_rx),
        done: Some(done_rx),
        tail: ui.log.clone().map(LogTail::new),
        calls: Some(calls),
        watch: Some(watch),
        ..Feeds::default()
    };
    let ended = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        event_loop(&mut app, &mut feeds, Some(&stopper))
    }));
    // However the loop was left (a quit, a signal, a terminal that can no
    // longer be drawn on, a fault of the console itself), the session ends on
    // its own after a stop: the robot is safe-stopped and what was recorded is
    // written before the process goes.
    if let Some(done) = feeds.done.take() {
        stopper.stop();
        feeds.outcome = done.recv().ok();
    }
    let _ = session.join();
    Ok(TuiEnd {
        outcome: feeds.outcome,
        signalled: match ended {
            Ok(ended) => ended?.signalled,
            Err(panic) => std::panic::resume_unwind(panic),
        },
    })
}

/// A recorded session through the same views, read-only: step through its
/// events one by one, or play them.
pub fn review(events: Vec<Event>, title: &str, ui: TuiOptions) -> std::io::Result<()> {
    let mut app = App::new(title, ui.colour, false);
    app.review = Some((0, events.len(), false));
    let mut feeds = Feeds {
        recording: events,
        ..Feeds::default()
    };
    event_loop(&mut app, &mut feeds, None)?;
    Ok(())
}

/// The stored sessions (newest first) until the operator opens one or quits.
pub fn browse(rows: &[SessionRow], ui: &TuiOptions) -> std::io::Result<Option<Choice>> {
    let mut app = App::new("", ui.colour, false);
    app.browse = Some(state::Browse {
        rows: rows.to_vec(),
        selected: 0,
    });
    Ok(event_loop(&mut app, &mut Feeds::default(), None)?.choice)
}

/// Where a console's events come from besides the keyboard, the tick and the
/// signals.
#[derive(Default)]
struct Feeds {
    /// The live session's display subscription.
    sub: Option<Subscription>,
    /// The session's requests to the operator.
    requests: Option<tokio::sync::mpsc::UnboundedReceiver<Pending>>,
    /// The session's outcome, until it has come.
    done: Option<mpsc::Receiver<Result<SessionOutcome, SessionError>>>,
    outcome: Option<Result<SessionOutcome, SessionError>>,
    tail: Option<LogTail>,
    /// A recording under review, shown a `Step` at a time.
    recording: Vec<Event>,
    /// The live session's model calls in flight.
    calls: Option<crate::session::InFlight>,
    /// The live run's pace, which the speed keys set.
    watch: Option<crate::exec::WatchSpeed>,
}

impl Feeds {
    /// What the slow tick brings: the session's events in a batch, the log's
    /// new lines, and the session's end.
    fn tick(&mut self) -> Vec<AppEvent> {
        let mut out = Vec::new();
        if let Some(sub) = &self.sub {
            while let Ok(e) = sub.rx.try_recv() {
                out.push(AppEvent::Session(e.event.clone()));
            }
        }
        out.push(AppEvent::Tick {
            log: self.tail.as_mut().map(LogTail::poll).unwrap_or_default(),
            dropped: self.sub.as_ref().map_or(0, |s| s.dropped()),
            calls: self.calls.as_ref().map(crate::session::InFlight::snapshot),
        });
        let Some(done) = &self.done else {
            return out;
        };
        match done.try_recv() {
            Ok(r) => {
                out.push(AppEvent::End(match &r {
                    Ok(o) => ended(o),
                    Err(e) => format!("session failed: {e}"),
                }));
                self.outcome = Some(r);
                self.done = None;
            }
            // The session's thread panicked (the panic hook has restored the
            // terminal already): leave.
            Err(mpsc::TryRecvError::Disconnected) => {
                self.done = None;
                out.push(AppEvent::Gone);
            }
            Err(mpsc::TryRecvError::Empty) => {}
        }
        out
    }
}

async fn request(
    rx: &mut Option<tokio::sync::mpsc::UnboundedReceiver<Pending>>,
) -> Option<Pending> {
    match rx {
        Some(rx) => rx.recv().await,
        None => std::future::pending().await,
    }
}

/// Every terminating signal (a hang-up, `kill`, SIGUSR1 …) as one feed: the
/// console ends the way a stop key ends it.
fn signal_feed() -> tokio::sync::mpsc::UnboundedReceiver<i32> {
    let (tx, rx) = tokio::sync::mpsc::unbounded_channel::<i32>();
    for sig in crate::signals::terminating_signals() {
        // tokio keeps no slot for SIGRTMAX; the process-wide handler (which
        // also stops the session) still has it.
        let Ok(mut s) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::from_raw(sig))
        else {
            tracing::debug!("the terminal UI does not listen for signal {sig}");
            continue;
        };
        let tx = tx.clone();
        tokio::spawn(async move {
            while s.recv().await.is_some() {
                if tx.send(sig).is_err() {
                    break;
                }
            }
        });
    }
    rx
}

/// The terminal's input, read on a thread of its own. Not crossterm's
/// `EventStream`: it reads in the caller's `poll`, and once the terminal is
/// gone (a dropped SSH connection, `tmux kill-server`) its read loop spins on
/// end-of-file without returning, so the console's loop never got to the
/// hang-up and the process never left. This thread looks for the hang-up
/// itself before each wait for input and says so as the last item it sends.
struct Keyboard {
    events: tokio::sync::mpsc::UnboundedReceiver<std::io::Result<TermEvent>>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// How long the keyboard thread waits for input before it looks again for a
/// hang-up or the loop's end.
const KEY_WAIT: Duration = Duration::from_millis(50);

impl Keyboard {
    fn start() -> Keyboard {
        let (tx, events) = tokio::sync::mpsc::unbounded_channel();
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let halt = stop.clone();
        let read = move || {
            while !halt.load(std::sync::atomic::Ordering::SeqCst) {
                if terminal_hung_up() {
                    let gone = std::io::Error::other("the terminal hung up");
                    let _ = tx.send(Err(gone));
                    return;
                }
                let ev = match crossterm::event::poll(KEY_WAIT) {
                    Ok(false) => continue,
                    Ok(true) => crossterm::event::read(),
                    Err(e) => Err(e),
                };
                let failed = ev.is_err();
                if tx.send(ev).is_err() || failed {
                    return;
                }
            }
        };
        let thread = std::thread::Builder::new()
            .name("keyboard".into())
            .spawn(read)
            .ok();
        Keyboard {
            events,
            stop,
            thread,
        }
    }
}

impl Drop for Keyboard {
    /// Waits for the thread, so that the next screen's keys are not read by
    /// this one's; but not for long, since a thread caught in a terminal that
    /// went away may never come back.
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::SeqCst);
        let Some(thread) = self.thread.take() else {
            return;
        };
        let t0 = std::time::Instant::now();
        while !thread.is_finished() && t0.elapsed() < KEY_WAIT * 4 {
            std::thread::sleep(Duration::from_millis(5));
        }
        if thread.is_finished() {
            let _ = thread.join();
        }
    }
}

/// Whether the terminal the keys come from has hung up.
fn terminal_hung_up() -> bool {
    use std::os::fd::AsRawFd;
    // crossterm reads stdin when it is a terminal, else /dev/tty (whose
    // hang-up the failed draws report).
    let stdin = std::io::stdin();
    let fd = stdin.as_raw_fd();
    if unsafe { libc::isatty(fd) } != 1 {
        return false;
    }
    let mut p = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd, no wait.
    let n = unsafe { libc::poll(&mut p, 1, 0) };
    n > 0 && p.revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0
}

/// How the loop was left.
#[derive(Default)]
struct Ended {
    /// The terminal went away or a signal came.
    signalled: bool,
    /// The browser's choice.
    choice: Option<Choice>,
}

/// The one loop of every console screen (live, review, browse): each source
/// becomes an [`AppEvent`], [`update::update`] changes the state, the loop
/// carries out the commands, and draws when something changed.
fn event_loop(
    app: &mut App,
    feeds: &mut Feeds,
    stopper: Option<&Stopper>,
) -> std::io::Result<Ended> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        let _restore = Restore;
        let mut terminal = take_terminal()?;
        let mut keys = Keyboard::start();
        let mut tick = tokio::time::interval(TICK);
        let mut signals = signal_feed();
        let mut reply_to: Option<mpsc::SyncSender<Reply>> = None;
        let mut ended = Ended::default();
        loop {
            if app.dirty {
                terminal.draw(|f| views::draw(f, app))?;
                app.dirty = false;
            }
            let events = tokio::select! {
                ev = keys.events.recv() => match ev {
                    Some(Ok(TermEvent::Key(k))) if k.kind == KeyEventKind::Press => vec![AppEvent::Key(k)],
                    Some(Ok(TermEvent::Paste(text))) => vec![AppEvent::Paste(text)],
                    Some(Ok(TermEvent::Resize(..))) => vec![AppEvent::Resize],
                    Some(Ok(_)) => Vec::new(),
                    // The terminal is gone: as a hang-up.
                    Some(Err(_)) | None => {
                        ended.signalled = true;
                        vec![AppEvent::Gone]
                    }
                },
                Some((r, tx)) = request(&mut feeds.requests) => {
                    reply_to = Some(tx);
                    vec![AppEvent::Request(r)]
                }
                _ = tick.tick() => feeds.tick(),
                Some(_) = signals.recv() => {
                    ended.signalled = true;
                    vec![AppEvent::Gone]
                }
            };
            let mut quit = false;
            for e in events {
                for c in update::update(app, e) {
                    match c {
                        Command::Answered(k, text) => {
                            if let Some(tx) = &reply_to {
                                let _ = tx.send(Reply::Answer(k, text));
                            }
                        }
                        Command::Reply(r) => {
                            if let Some(tx) = reply_to.take() {
                                let _ = tx.send(r);
                            }
                        }
                        Command::Stop => {
                            if let Some(s) = stopper {
                                s.stop();
                            }
                        }
                        Command::Bell => {
                            let _ = std::io::stdout().write_all(b"\x07");
                        }
                        Command::Quit => quit = true,
                        Command::Step(n) => {
                            let at = app.review.map_or(0, |r| r.0);
                            for e in feeds.recording.iter().skip(at).take(n).cloned() {
                                update::update(app, AppEvent::Session(e));
                            }
                        }
                        Command::Open(choice) => {
                            ended.choice = Some(choice);
                            quit = true;
                        }
                        Command::Speed(s) => {
                            if let Some(w) = &feeds.watch {
                                w.set(s);
                            }
                        }
                    }
                }
            }
            if quit {
                if let Some(tx) = reply_to.take() {
                    let _ = tx.send(Reply::Gone);
                }
                return Ok(ended);
            }
        }
    })
}

/// The bar's closing line for a session that ended.
fn ended(o: &SessionOutcome) -> String {
    use crate::session::PlanOutcome;
    match o {
        SessionOutcome::Planned(PlanOutcome::NeedOperator { .. }) => {
            "session waiting for answers (resume it)".into()
        }
        SessionOutcome::Planned(PlanOutcome::Stopped) => "session stopped (resumable)".into(),
        SessionOutcome::Planned(PlanOutcome::Planned { .. }) => {
            "turn cap reached: the planner still has questions".into()
        }
        SessionOutcome::Declined => "not executed: declined".into(),
        SessionOutcome::AlreadyExecuted => "this session already executed its tree".into(),
        SessionOutcome::NotRestarted { summary } => format!(
            "the run that did not end was left as it was ({summary}); resume to go on or restart"
        ),
        SessionOutcome::Executed(out) => match out.runs.last() {
            Some(r) if out.stopped => {
                format!("stopped by the operator after {:.1} s", r.sim_time_s)
            }
            Some(r) => format!(
                "run ended: {} after {:.1} s, {} staff alert{}",
                r.status,
                r.sim_time_s,
                r.alerts,
                if r.alerts == 1 { "" } else { "s" }
            ),
            None => "no run".into(),
        },
    }
}
