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
pub mod keys;
pub mod nav;
pub mod operator;
pub mod prompts;
pub mod robot;
pub mod sessions;
pub mod state;
mod terminal;
pub mod update;
pub mod views;
pub mod watch;

#[cfg(test)]
mod loop_tests;
#[cfg(test)]
mod nav_tests;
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
use ratatui::backend::Backend;
use ratatui::Terminal;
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
#[derive(Default)]
pub struct TuiEnd {
    /// The session's result, when it ran to an end.
    pub outcome: Option<Result<SessionOutcome, SessionError>>,
    /// A terminating signal (a hang-up, SIGTERM …) ended it (the session is left resumable).
    pub signalled: bool,
    /// The session's id, once the stream named it.
    pub session: Option<String>,
    /// The robot's state as the console last showed it (`robot::Robot::short`).
    pub robot: String,
    /// The files the session said it wrote (recordings).
    pub files: Vec<String>,
    /// How the session ended, in the words of the bar's closing line.
    pub result: Option<String>,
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
    let (watch, time_scale) = (opts.watch.clone(), opts.time_scale.get());
    let monitors = robot::monitors(&opts.monitors);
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
            let mut operator = TuiOperator::new(op_tx);
            let r = runner
                .begin(start)
                .and_then(|()| runner.run_session(&mut operator, &opts));
            let ended = runner.end(&match &r {
                Ok(o) => crate::session::Ends::ending(o),
                Err(e) => crate::session::Ending::Failed(e.to_string()),
            });
            let finished = runner.finish();
            let _ = done_tx.send(Done {
                outcome: match (r, finished) {
                    (Ok(o), Ok(())) => Ok(o),
                    (Err(e), _) | (Ok(_), Err(e)) => Err(e),
                },
                ended,
            });
        })?;
    let mut app = App::new(instruction, ui.colour, ui.bell);
    app.speed = watch.get();
    app.time_scale = Some(time_scale);
    app.monitors = monitors;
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
        if let Ok(d) = done.recv() {
            feeds.outcome = Some(d.outcome);
            feeds.ended = Some(d.ended);
        }
    }
    let _ = session.join();
    // Events the loop had not taken yet (the stop's, the run's end) count too.
    if let Some(sub) = &feeds.sub {
        while let Ok(e) = sub.rx.try_recv() {
            update::apply(&mut app, &e.event);
        }
    }
    let result = feeds.outcome.as_ref().map(|r| match (r, &feeds.ended) {
        (Ok(o), e) => self::ended(o, e.as_ref()),
        (Err(e), _) => format!("session failed: {e}"),
    });
    Ok(TuiEnd {
        outcome: feeds.outcome,
        signalled: match ended {
            Ok(ended) => ended?.signalled,
            Err(panic) => std::panic::resume_unwind(panic),
        },
        result,
        robot: robot::Robot::of(&app).short(),
        session: app.session.clone(),
        files: app.files.clone(),
    })
}

/// A recorded session through the same views, read-only: step through its
/// events one by one, back and forth, or play them. Opened `from_browser`,
/// q and Esc go back to it: true when they did.
pub fn review(
    events: Vec<Event>,
    title: &str,
    ui: TuiOptions,
    from_browser: bool,
) -> std::io::Result<bool> {
    let mut app = App::new(title, ui.colour, false);
    app.review = Some((0, events.len(), false));
    app.nav.marks = nav::marks(&events);
    app.nav.from_browser = from_browser;
    let mut feeds = Feeds {
        recording: events,
        ..Feeds::default()
    };
    Ok(event_loop(&mut app, &mut feeds, None)?.back)
}

/// The stored sessions (newest first), `selected` first, until the operator
/// opens one or quits.
pub fn browse(
    rows: &[SessionRow],
    ui: &TuiOptions,
    selected: usize,
) -> std::io::Result<Option<Choice>> {
    let mut app = App::new("", ui.colour, false);
    app.browse = Some(state::Browse {
        rows: rows.to_vec(),
        selected: selected.min(rows.len().saturating_sub(1)),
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
    done: Option<mpsc::Receiver<Done>>,
    outcome: Option<Result<SessionOutcome, SessionError>>,
    /// How the session said it ended (`SESSION_ENDED`), once it has.
    ended: Option<crate::session::SessionEnded>,
    tail: Option<LogTail>,
    /// A recording under review, shown a `Step` at a time.
    recording: Vec<Event>,
    /// The live session's model calls in flight.
    calls: Option<crate::calls::InFlight>,
    /// The live run's pace, which the speed keys set.
    watch: Option<crate::exec::WatchSpeed>,
}

impl Feeds {
    /// What the slow tick brings: the session's events in a batch, the log's
    /// new lines, and the session's end.
    fn tick(&mut self, now: std::time::Instant) -> Vec<AppEvent> {
        let mut out = Vec::new();
        if let Some(sub) = &self.sub {
            while let Ok(e) = sub.rx.try_recv() {
                out.push(AppEvent::Session(e.event.clone()));
            }
        }
        out.push(AppEvent::Tick {
            now,
            log: self.tail.as_mut().map(LogTail::poll).unwrap_or_default(),
            dropped: self.sub.as_ref().map_or(0, |s| s.dropped()),
            calls: self.calls.as_ref().map(crate::calls::InFlight::snapshot),
        });
        let Some(done) = &self.done else {
            return out;
        };
        match done.try_recv() {
            Ok(Done { outcome, ended: e }) => {
                let line = match &outcome {
                    Ok(o) => ended(o, Some(&e)),
                    Err(err) => format!("session failed: {err}"),
                };
                // As the stream said it (the display queue may have dropped it).
                let said = crate::session::SessionEvent::SessionEnded(e.clone());
                out.push(AppEvent::Session(Event::Session(said)));
                out.push(AppEvent::End(line));
                self.outcome = Some(outcome);
                self.ended = Some(e);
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

/// What the session's thread hands back when it is over.
struct Done {
    outcome: Result<SessionOutcome, SessionError>,
    ended: crate::session::SessionEnded,
}

/// How the loop was left.
#[derive(Default)]
struct Ended {
    /// The terminal went away or a signal came.
    signalled: bool,
    /// The browser's choice.
    choice: Option<Choice>,
    /// A review opened from the browser was left for it.
    back: bool,
}

/// The one loop of every console screen (live, review, browse) on the real
/// terminal: its keys, the session's requests, the tick and the signals.
fn event_loop(
    app: &mut App,
    feeds: &mut Feeds,
    stopper: Option<&Stopper>,
) -> std::io::Result<Ended> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        let _restore = terminal::Restore;
        let mut screen = terminal::take_terminal()?;
        let mut keys = terminal::Keyboard::start();
        let mut signals = terminal::signal_feed();
        let console = Console::new(&mut screen, app, feeds, stopper);
        console.run(&mut keys.events, &mut signals).await
    })
}

/// The loop's part between its sources and the screen, on any backend: it
/// turns each source into [`AppEvent`]s, [`update::update`] changes the
/// state, it carries out the commands, and draws when something changed.
/// Tests drive it on ratatui's `TestBackend`.
struct Console<'a, B: Backend> {
    terminal: &'a mut Terminal<B>,
    app: &'a mut App,
    feeds: &'a mut Feeds,
    stopper: Option<&'a Stopper>,
    /// Where the pending request's reply goes.
    reply_to: Option<mpsc::SyncSender<Reply>>,
    ended: Ended,
}

/// A backend's error as the loop's own: an io error stays what it was.
fn io_error<E: std::error::Error + Send + Sync + 'static>(e: E) -> std::io::Error {
    let e: Box<dyn std::error::Error + Send + Sync> = Box::new(e);
    match e.downcast::<std::io::Error>() {
        Ok(e) => *e,
        Err(e) => std::io::Error::other(e),
    }
}

impl<'a, B: Backend> Console<'a, B>
where
    B::Error: Send + Sync + 'static,
{
    fn new(
        terminal: &'a mut Terminal<B>,
        app: &'a mut App,
        feeds: &'a mut Feeds,
        stopper: Option<&'a Stopper>,
    ) -> Self {
        Console {
            terminal,
            app,
            feeds,
            stopper,
            reply_to: None,
            ended: Ended::default(),
        }
    }

    /// Until the console is left: `keys` are the terminal's input, `signals`
    /// the terminating ones. The clock is read here, once a tick.
    async fn run(
        mut self,
        keys: &mut tokio::sync::mpsc::UnboundedReceiver<std::io::Result<TermEvent>>,
        signals: &mut tokio::sync::mpsc::UnboundedReceiver<i32>,
    ) -> std::io::Result<Ended> {
        let mut tick = tokio::time::interval(TICK);
        loop {
            self.draw()?;
            let events = tokio::select! {
                ev = keys.recv() => self.terminal_event(ev),
                Some(p) = request(&mut self.feeds.requests) => self.request(p),
                _ = tick.tick() => self.feeds.tick(std::time::Instant::now()),
                Some(_) = signals.recv() => {
                    self.ended.signalled = true;
                    vec![AppEvent::Gone]
                }
            };
            if self.handle(events) {
                return Ok(self.ended);
            }
        }
    }

    /// Draws the state when it changed since the last frame.
    fn draw(&mut self) -> std::io::Result<()> {
        if self.app.dirty {
            let size = self.terminal.size().map_err(io_error)?;
            self.app.small = size.width < views::MIN.0 || size.height < views::MIN.1;
            let app = &*self.app;
            self.terminal
                .draw(|f| views::draw(f, app))
                .map_err(io_error)?;
            self.app.dirty = false;
        }
        Ok(())
    }

    /// What the terminal sent: a key pressed, a paste, a new size; its end
    /// is a hang-up.
    fn terminal_event(&mut self, ev: Option<std::io::Result<TermEvent>>) -> Vec<AppEvent> {
        match ev {
            Some(Ok(TermEvent::Key(k))) if k.kind == KeyEventKind::Press => vec![AppEvent::Key(k)],
            Some(Ok(TermEvent::Paste(text))) => vec![AppEvent::Paste(text)],
            Some(Ok(TermEvent::Resize(..))) => vec![AppEvent::Resize],
            Some(Ok(_)) => Vec::new(),
            // The terminal is gone: as a hang-up.
            Some(Err(_)) | None => {
                self.ended.signalled = true;
                vec![AppEvent::Gone]
            }
        }
    }

    /// The session asks: its reply goes back where it came from.
    fn request(&mut self, (r, tx): Pending) -> Vec<AppEvent> {
        self.reply_to = Some(tx);
        vec![AppEvent::Request(r)]
    }

    /// A batch of events through [`update::update`], each command carried
    /// out. True when the console is left (a pending request is told so).
    fn handle(&mut self, events: Vec<AppEvent>) -> bool {
        let mut quit = false;
        for e in events {
            for c in update::update(self.app, e) {
                quit |= self.command(c);
            }
        }
        if quit {
            if let Some(tx) = self.reply_to.take() {
                let _ = tx.send(Reply::Gone);
            }
        }
        quit
    }

    /// Carries out one command; true when it leaves the console.
    fn command(&mut self, c: Command) -> bool {
        match c {
            Command::Answered(k, text) => {
                if let Some(tx) = &self.reply_to {
                    let _ = tx.send(Reply::Answer(k, text));
                }
            }
            Command::Reply(r) => {
                if let Some(tx) = self.reply_to.take() {
                    let _ = tx.send(r);
                }
            }
            Command::Stop => {
                if let Some(s) = self.stopper {
                    s.stop();
                }
            }
            Command::Bell => {
                let _ = std::io::stdout().write_all(b"\x07");
            }
            Command::Quit => return true,
            Command::Step(n) => {
                let at = self.app.review.map_or(0, |r| r.0);
                for e in self.feeds.recording.iter().skip(at).take(n).cloned() {
                    update::update(self.app, AppEvent::Session(e));
                }
            }
            Command::Seek(k) => nav::seek(self.app, &self.feeds.recording, k),
            Command::Back => {
                self.ended.back = true;
                return true;
            }
            Command::Open(choice) => {
                self.ended.choice = Some(choice);
                return true;
            }
            Command::Speed(s) => {
                if let Some(w) = &self.feeds.watch {
                    w.set(s);
                }
            }
        }
        false
    }
}

/// The bar's closing line for a session that ended (a run's: the session's
/// end line, with its staff hand-offs and unmet steps).
fn ended(o: &SessionOutcome, e: Option<&crate::session::SessionEnded>) -> String {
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
            // Without the session's last event (its thread did not say it),
            // the run's own status.
            Some(r) => match e {
                Some(e) => format!("run ended: {}", e.end_line()),
                None => format!("run ended: {}", r.status),
            },
            None => "no run".into(),
        },
    }
}
