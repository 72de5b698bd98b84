//! The signals that end a process by default and that it can catch: each
//! frontend turns every one of them into the operator's stop, so the robot is
//! safe-stopped however the console is asked to go.

/// Every signal whose default action ends the process and that a process may
/// catch (SIGKILL and SIGSTOP cannot be; SIGSEGV, SIGILL, SIGFPE and SIGBUS are
/// faults of the process itself; SIGPIPE is ignored by Rust, and a closed pipe
/// is reported by the write that meets it).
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
    ];
    #[cfg(target_os = "linux")]
    {
        s.extend([libc::SIGIO, libc::SIGPWR]);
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
        n => format!("signal {n}"),
    }
}
