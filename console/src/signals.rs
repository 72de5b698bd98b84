//! The signals that end a process by default and that it can catch: each
//! frontend turns every one of them into the operator's stop, so the robot is
//! safe-stopped however the console is asked to go.

/// Every signal whose default action ends the process and that a process may
/// catch and still act on: SIGABRT, SIGTRAP and SIGSYS too, as another process
/// sends them (systemd's `WatchdogSec=` sends SIGABRT). Not SIGKILL and SIGSTOP
/// (they cannot be caught), nor SIGSEGV, SIGILL, SIGFPE and SIGBUS (faults of
/// the process itself: a handler that returns meets the fault again). An
/// abort of the process's own (`abort()`, a failed allocation) ends it once
/// the handler returns, whatever it is: there the robot's controller must
/// stop the arm (docs/safety.md). SIGPIPE is ignored by Rust, and a closed
/// pipe is reported by the write that meets it.
pub fn terminating_signals() -> Vec<i32> {
    let mut s = vec![
        libc::SIGINT,
        libc::SIGTERM,
        libc::SIGHUP,
        libc::SIGQUIT,
        libc::SIGUSR1,
        libc::SIGUSR2,
        libc::SIGALRM,
        libc::SIGVTALRM,
        libc::SIGPROF,
        libc::SIGXCPU,
        libc::SIGABRT,
        libc::SIGTRAP,
        libc::SIGSYS,
    ];
    #[cfg(target_os = "linux")]
    {
        s.extend([libc::SIGIO, libc::SIGPWR, libc::SIGSTKFLT]);
        s.extend(libc::SIGRTMIN()..=libc::SIGRTMAX());
    }
    s
}

/// The name of a signal for the operator's line.
pub fn signal_name(sig: i32) -> String {
    match sig {
        libc::SIGINT => "SIGINT".into(),
        libc::SIGTERM => "SIGTERM".into(),
        libc::SIGHUP => "SIGHUP".into(),
        libc::SIGQUIT => "SIGQUIT".into(),
        libc::SIGUSR1 => "SIGUSR1".into(),
        libc::SIGUSR2 => "SIGUSR2".into(),
        libc::SIGALRM => "SIGALRM".into(),
        libc::SIGVTALRM => "SIGVTALRM".into(),
        libc::SIGPROF => "SIGPROF".into(),
        libc::SIGXCPU => "SIGXCPU".into(),
        libc::SIGABRT => "SIGABRT".into(),
        libc::SIGTRAP => "SIGTRAP".into(),
        libc::SIGSYS => "SIGSYS".into(),
        #[cfg(target_os = "linux")]
        libc::SIGIO => "SIGIO".into(),
        #[cfg(target_os = "linux")]
        libc::SIGPWR => "SIGPWR".into(),
        #[cfg(target_os = "linux")]
        libc::SIGSTKFLT => "SIGSTKFLT".into(),
        n => format!("signal {n}"),
    }
}

/// The last terminating signal received (0: none), for the exit status.
static LAST_SIGNAL: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(0);

/// Notes that `sig` arrived (the frontend's handler calls this first).
pub fn received(sig: i32) {
    LAST_SIGNAL.store(sig, std::sync::atomic::Ordering::SeqCst);
}

/// The exit status for a stopped session: 130 as for Ctrl-C, or 128 + the
/// signal that stopped it.
pub fn stopped_status() -> u8 {
    match LAST_SIGNAL.load(std::sync::atomic::Ordering::SeqCst) {
        0 | libc::SIGINT => 130,
        n => (128 + n).clamp(129, 255) as u8,
    }
}

/// Whether a signal other than Ctrl-C stopped the session, and which.
pub fn stopped_by() -> Option<String> {
    match LAST_SIGNAL.load(std::sync::atomic::Ordering::SeqCst) {
        0 | libc::SIGINT => None,
        n => Some(signal_name(n)),
    }
}
