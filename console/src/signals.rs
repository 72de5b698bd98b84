//! The signals that end a process by default and that it can catch: each
//! frontend turns every one of them into the operator's stop, so the robot is
//! safe-stopped however the console is asked to go.

/// Every signal whose default action ends the process and that a process may
/// catch and still act on: SIGABRT, SIGTRAP and SIGSYS too, as another process
/// sends them (systemd's `WatchdogSec=` sends SIGABRT). Not SIGKILL and SIGSTOP
/// (they cannot be caught), nor SIGSEGV, SIGILL, SIGFPE and SIGBUS: those are
/// [`on_sent_faults`]' (only another process's sending them is a stop). An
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
        libc::SIGSEGV => "SIGSEGV".into(),
        libc::SIGBUS => "SIGBUS".into(),
        libc::SIGFPE => "SIGFPE".into(),
        libc::SIGILL => "SIGILL".into(),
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

/// The fault signals, which the kernel sends a process for its own fault and
/// another process may send as any other (`kill -SEGV`).
const FAULTS: [i32; 4] = [libc::SIGSEGV, libc::SIGBUS, libc::SIGFPE, libc::SIGILL];

/// The write end of the pipe the fault handler tells the feed thread through.
static FAULT_PIPE: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(-1);

/// The handlers before ours (Rust's stack-overflow report for SIGSEGV and
/// SIGBUS), set before ours is installed and read by it only.
static PREVIOUS: std::sync::OnceLock<Vec<(i32, libc::sigaction)>> = std::sync::OnceLock::new();

/// A fault signal another process sent (its `si_code` is SI_USER, SI_QUEUE or
/// SI_TKILL: at most 0) is passed on, by a byte down the pipe, as a stop; a
/// fault of this process goes back to the handler before ours, and returning
/// runs the faulting instruction again under it (a stack overflow's report,
/// then the default action: a core). Only async-signal-safe calls here.
extern "C" fn on_fault(sig: libc::c_int, info: *mut libc::siginfo_t, _: *mut libc::c_void) {
    // SAFETY: the kernel passes a valid siginfo to an SA_SIGINFO handler.
    let sent = unsafe { info.as_ref() }.is_some_and(|i| i.si_code <= 0);
    let fd = FAULT_PIPE.load(std::sync::atomic::Ordering::SeqCst);
    if sent && fd >= 0 {
        let byte = sig as u8;
        // SAFETY: write(2) of one byte from the stack; a full pipe drops it
        // (a stop is already on its way).
        unsafe { libc::write(fd, (&byte as *const u8).cast(), 1) };
        return;
    }
    let previous = PREVIOUS
        .get()
        .and_then(|p| p.iter().find(|(s, _)| *s == sig))
        .map(|(_, a)| a as *const libc::sigaction);
    // SAFETY: sigaction(2) and signal(2) are async-signal-safe.
    unsafe {
        match previous {
            Some(a) => libc::sigaction(sig, a, std::ptr::null_mut()),
            None => {
                libc::signal(sig, libc::SIG_DFL);
                0
            }
        };
    }
}

/// From now on SIGSEGV, SIGBUS, SIGFPE and SIGILL that another process sends
/// call `stop` (on a thread of its own, once per signal) instead of ending the
/// process with the robot commanded; a real fault of the process still ends
/// it as before. Once per process; a second call is refused.
pub fn on_sent_faults(stop: fn(i32)) -> std::io::Result<()> {
    let mut fds = [0; 2];
    // SAFETY: pipe2 writes two descriptors into the array.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC | libc::O_NONBLOCK) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    let [read, write] = fds;
    // The reading end blocks: the feed thread waits on it.
    // SAFETY: fcntl on a descriptor this function owns.
    unsafe { libc::fcntl(read, libc::F_SETFL, 0) };
    let mut previous = Vec::new();
    for sig in FAULTS {
        // SAFETY: reads the current action into a zeroed struct.
        let mut old: libc::sigaction = unsafe { std::mem::zeroed() };
        if unsafe { libc::sigaction(sig, std::ptr::null(), &mut old) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
        previous.push((sig, old));
    }
    if PREVIOUS.set(previous).is_err() {
        return Err(std::io::Error::other(
            "the fault handlers are installed already",
        ));
    }
    FAULT_PIPE.store(write, std::sync::atomic::Ordering::SeqCst);
    std::thread::Builder::new()
        .name("fault-signals".into())
        .spawn(move || {
            let mut byte = 0u8;
            // SAFETY: read(2) of one byte into a local.
            while unsafe { libc::read(read, (&mut byte as *mut u8).cast(), 1) } == 1 {
                stop(i32::from(byte));
            }
        })?;
    for sig in FAULTS {
        // SAFETY: installs a handler that makes only async-signal-safe calls;
        // SA_ONSTACK so a stack overflow still reaches Rust's report.
        let mut act: libc::sigaction = unsafe { std::mem::zeroed() };
        act.sa_sigaction = on_fault as *const () as usize;
        act.sa_flags = libc::SA_SIGINFO | libc::SA_ONSTACK | libc::SA_RESTART;
        unsafe { libc::sigemptyset(&mut act.sa_mask) };
        if unsafe { libc::sigaction(sig, &act, std::ptr::null_mut()) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}
