//! How the process ends: every terminating signal it can catch (SIGINT, SIGTERM
//! from `kill`, systemd or `docker stop`, SIGHUP from a dropped SSH session,
//! SIGQUIT, SIGUSR1/2, the timer and real-time signals, and SIGSEGV, SIGBUS,
//! SIGFPE and SIGILL when another process sends them) takes the operator's stop
//! path, and so does a panic on any thread. The first cancels the dialogue and
//! stops the robot (the session stays resumable); the second says what is
//! happening; a third leaves, but only once no run drives the robot.

use anyhow::Result;
use moa_console::session::{Runner, Stopper};
pub use moa_console::signals::stopped_by;
use moa_console::signals::{signal_name, terminating_signals};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;

/// The session a signal stops, and the signals counted since it was set.
struct Interrupt {
    stopper: Stopper,
    count: u32,
}

static INTERRUPT: Mutex<Option<Interrupt>> = Mutex::new(None);

/// A command without a session (`attach`): the first signal raises this flag
/// (the command leaves on its own, tidily), a second leaves at once.
static FLAG: Mutex<Option<(Arc<AtomicBool>, u32)>> = Mutex::new(None);

/// How long a process that is asked to leave waits for a safe stop in
/// progress: more than any robot call budget a lab would give a stop.
const SAFE_STOP_WAIT: Duration = Duration::from_secs(10);

/// The one line a stopped command leaves on stderr: what stopped it, what was
/// kept, and the command that resumes it.
pub fn said_stopped(kept: &str, resume: Option<&str>) {
    let by = stopped_by().map_or_else(|| "stopped".to_string(), |s| format!("stopped by {s}"));
    match resume {
        Some(cmd) => errln!("{by}: {kept}; resume with: {cmd}"),
        None => errln!("{by}: {kept}"),
    }
}

/// Installs the handler thread and the panic hook once per process; both act
/// on the session set with [`on_interrupt`].
pub fn install() -> Result<()> {
    static INSTALLED: OnceLock<Result<(), String>> = OnceLock::new();
    INSTALLED
        .get_or_init(|| {
            let mut signals = signal_hook::iterator::Signals::new(terminating_signals())
                .map_err(|e| e.to_string())?;
            std::thread::Builder::new()
                .name("signals".into())
                .spawn(move || {
                    for sig in signals.forever() {
                        received(sig);
                    }
                })
                .map_err(|e| e.to_string())?;
            // `kill -SEGV` and the like from another process stop as the others do.
            moa_console::signals::on_sent_faults(received).map_err(|e| e.to_string())?;
            let previous = std::panic::take_hook();
            std::panic::set_hook(Box::new(move |info| {
                // An internal fault anywhere: the robot is stopped before the
                // report (the run's own guard safe-stops a panicking run).
                stop_session();
                previous(info);
            }));
            Ok(())
        })
        .clone()
        .map_err(|e| anyhow::anyhow!("cannot install the signal handlers: {e}"))
}

/// Signals and panics stop `runner`'s session from now on.
pub fn on_interrupt(runner: &Runner) -> Result<()> {
    install()?;
    *INTERRUPT.lock().unwrap_or_else(|e| e.into_inner()) = Some(Interrupt {
        stopper: runner.stopper(),
        count: 0,
    });
    Ok(())
}

/// Signals raise `flag` from now on (a command that runs no session).
pub fn on_interrupt_flag(flag: Arc<AtomicBool>) -> Result<()> {
    install()?;
    *FLAG.lock().unwrap_or_else(|e| e.into_inner()) = Some((flag, 0));
    Ok(())
}

/// Stops the session, if one is set (from the panic hook).
pub fn stop_session() {
    // try_lock: a panic while the slot is held must not deadlock its own hook.
    if let Ok(slot) = INTERRUPT.try_lock() {
        if let Some(i) = slot.as_ref() {
            i.stopper.stop();
        }
    }
}

fn received(sig: i32) {
    moa_console::signals::received(sig);
    if let Some((flag, count)) = FLAG.lock().unwrap_or_else(|e| e.into_inner()).as_mut() {
        *count += 1;
        if *count == 1 {
            flag.store(true, Ordering::Release);
            return;
        }
        leave()
    }
    let mut slot = INTERRUPT.lock().unwrap_or_else(|e| e.into_inner());
    let Some(i) = slot.as_mut() else {
        // No session yet: nothing moves, nothing to record.
        leave()
    };
    i.count += 1;
    match i.count {
        1 => {
            i.stopper.stop();
            if sig != libc::SIGINT {
                tracing::warn!("{}: stopping the session", signal_name(sig));
            }
        }
        2 => errln!(
            "stopping: the robot is being safe-stopped and the session recorded; once more leaves as soon as the robot is stopped"
        ),
        _ => {
            let stopper = i.stopper.clone();
            drop(slot);
            if !stopper.wait_safe(SAFE_STOP_WAIT) {
                errln!(
                    "the robot's safe stop did not finish in {} s: leaving anyway",
                    SAFE_STOP_WAIT.as_secs()
                );
            }
            leave()
        }
    }
}

/// Leaves now, the terminal given back first if a full-screen view has it.
fn leave() -> ! {
    use std::io::IsTerminal;
    if std::io::stdout().is_terminal()
        && crossterm::terminal::is_raw_mode_enabled().unwrap_or(false)
    {
        let _ = crossterm::terminal::disable_raw_mode();
        let _ = crossterm::execute!(
            std::io::stdout(),
            crossterm::terminal::LeaveAlternateScreen,
            crossterm::cursor::Show
        );
    }
    std::process::exit(i32::from(super::exit::Exit::Stopped.code()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use moa_console::session::{RunnerOptions, SessionConfig};
    use std::path::PathBuf;

    #[test]
    fn a_second_session_in_one_process_takes_over_the_signals() {
        let runner = || {
            let config = SessionConfig::parse("", "s.toml").unwrap();
            Runner::new(
                config,
                RunnerOptions {
                    command: "plan",
                    out_dir: PathBuf::from("plans"),
                    extra_plugin_dirs: Vec::new(),
                    config_text: String::new(),
                    config_path: None,
                },
            )
        };
        let (first, second) = (runner(), runner());
        on_interrupt(&first).unwrap();
        // Installing twice must not fail (a process may run several sessions).
        on_interrupt(&second).unwrap();
        stop_session();
        assert!(second.cancel_token().is_cancelled());
        assert!(second.stop_handle().is_stopped());
        assert!(!first.cancel_token().is_cancelled());
    }
}
