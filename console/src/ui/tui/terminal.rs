//! The real terminal: taken in raw mode and given back on every exit path,
//! its keys read on a thread of its own (which sees a hang-up), and every
//! terminating signal as one feed.

use crossterm::event::Event as TermEvent;
use std::time::Duration;

/// Restores the terminal however the loop is left (an error, a return).
pub struct Restore;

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
pub fn take_terminal() -> std::io::Result<ratatui::DefaultTerminal> {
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

/// Every terminating signal (a hang-up, `kill`, SIGUSR1 …) as one feed: the
/// console ends the way a stop key ends it.
pub fn signal_feed() -> tokio::sync::mpsc::UnboundedReceiver<i32> {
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
pub struct Keyboard {
    pub events: tokio::sync::mpsc::UnboundedReceiver<std::io::Result<TermEvent>>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// How long the keyboard thread waits for input before it looks again for a
/// hang-up or the loop's end.
const KEY_WAIT: Duration = Duration::from_millis(50);

impl Keyboard {
    pub fn start() -> Keyboard {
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
