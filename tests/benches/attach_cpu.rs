//! What watching a big executor costs the console (issue 40 item 7): a
//! 2,000-node tree in BT.CPP's own executor (behaviortreepy's Groot2Publisher,
//! tests/btcpp/big_executor.py, ticking at 50 Hz with statuses changing every
//! tick) polled at 20 Hz by
//! - `moa-console attach PORT` on its watch screen, in a pseudo-terminal (80×24),
//! - `moa-console attach PORT --json`, stdout to /dev/null,
//! - and, side by side, `btview tui` (in a pty) and `btview echo --json` at
//!   `--poll-hz 20` when the reference Python has btview.
//!
//! Each row: the process's CPU time (utime + stime from /proc/PID/stat) over
//! `MOA_BENCH_SECONDS` (default 10) of wall time after a 3 s warm-up, as a
//! share of one core; the load average beside it.
//!
//! `cargo bench -p moa-e2e-tests --bench attach_cpu` (or `--profile dev` to
//! time the debug build: `MOA_BENCH_CONSOLE` names another console binary).
//! Needs the reference Python (`make btcpp-venv`).

#[cfg(unix)]
mod bench {
    use moa_e2e_tests::{built, reference_python};
    use std::io::{BufRead, BufReader, Read, Write};
    use std::path::{Path, PathBuf};
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};

    fn seconds() -> f64 {
        std::env::var("MOA_BENCH_SECONDS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(10.0)
    }

    /// A port whose next port is free too (the publisher's).
    fn free_pair() -> u16 {
        loop {
            let a = std::net::TcpListener::bind("0.0.0.0:0").unwrap();
            let p = a.local_addr().unwrap().port();
            if p < u16::MAX - 1 && std::net::TcpListener::bind(("0.0.0.0", p + 1)).is_ok() {
                return p;
            }
        }
    }

    /// utime + stime of `pid`, in seconds.
    fn cpu(pid: u32) -> f64 {
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
        // The fields after the command's closing parenthesis: state is the
        // first, utime and stime the 12th and 13th.
        let rest = stat.rsplit_once(')').map_or("", |r| r.1);
        let f: Vec<&str> = rest.split_whitespace().collect();
        let ticks: f64 = f.get(11).and_then(|v| v.parse().ok()).unwrap_or(0.0)
            + f.get(12).and_then(|v| v.parse().ok()).unwrap_or(0.0);
        // SAFETY: sysconf reads a constant.
        ticks / unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64
    }

    fn load() -> String {
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .split_whitespace()
            .next()
            .unwrap_or("?")
            .to_string()
    }

    /// The share of one core `pid` used over the measured seconds.
    fn share(pid: u32) -> (f64, String) {
        std::thread::sleep(Duration::from_secs(3));
        let (c0, t0) = (cpu(pid), Instant::now());
        std::thread::sleep(Duration::from_secs_f64(seconds()));
        let used = cpu(pid) - c0;
        (used / t0.elapsed().as_secs_f64() * 100.0, load())
    }

    /// `program args` in an 80×24 pty, its output read and dropped; the
    /// share of one core it used.
    fn in_pty(program: &Path, args: &[&str], check: &str) -> (f64, String) {
        use portable_pty::{native_pty_system, CommandBuilder, PtySize};
        let pty = native_pty_system()
            .openpty(PtySize {
                rows: 24,
                cols: 80,
                pixel_width: 0,
                pixel_height: 0,
            })
            .unwrap();
        let mut cmd = CommandBuilder::new(program);
        cmd.args(args);
        cmd.env("NO_COLOR", "1");
        cmd.env("TERM", "xterm-256color");
        let dir = tempfile::tempdir().unwrap();
        cmd.env("XDG_STATE_HOME", dir.path());
        let mut child = pty.slave.spawn_command(cmd).unwrap();
        drop(pty.slave);
        let mut reader = pty.master.try_clone_reader().unwrap();
        let seen = std::sync::Arc::new(std::sync::Mutex::new(vt100::Parser::new(24, 80, 0)));
        let s = seen.clone();
        std::thread::spawn(move || {
            let mut buf = [0u8; 16384];
            while let Ok(n) = reader.read(&mut buf) {
                if n == 0 {
                    break;
                }
                s.lock().unwrap().process(&buf[..n]);
            }
        });
        let pid = child.process_id().expect("a pid");
        let r = share(pid);
        let screen = seen.lock().unwrap().screen().contents();
        assert!(
            screen.contains(check),
            "{program:?} shows no `{check}`:\n{screen}"
        );
        let _ = child.kill();
        let _ = child.wait();
        r
    }

    /// `program args` with stdout to /dev/null; the share of one core.
    fn headless(program: &Path, args: &[&str]) -> (f64, String) {
        let mut child = Command::new(program)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let r = share(child.id());
        let _ = child.kill();
        let _ = child.wait();
        r
    }

    fn console() -> PathBuf {
        std::env::var_os("MOA_BENCH_CONSOLE")
            .map(PathBuf::from)
            .unwrap_or_else(|| built("moa-console"))
    }

    pub fn main() {
        let Some(py) = reference_python() else { return };
        let port = free_pair();
        let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("btcpp/big_executor.py");
        let mut ex = Command::new(&py)
            .arg(script)
            .args([&port.to_string(), "2000"])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("the executor starts");
        let mut ready = String::new();
        BufReader::new(ex.stdout.as_mut().unwrap())
            .read_line(&mut ready)
            .unwrap();
        let nodes: serde_json::Value = serde_json::from_str(&ready).expect("ready");
        let p = port.to_string();
        let console = console();
        println!(
            "{} nodes in BT.CPP's executor at 50 Hz, polled at 20 Hz; {console:?}; {} s a row",
            nodes["nodes"],
            seconds()
        );
        let row = |what: &str, (pct, load): (f64, String)| {
            println!("{what}: {pct:.1} % of one core (load {load})");
        };
        row(
            "moa-console attach, watch screen 80×24",
            in_pty(
                &console,
                &["attach", &p, "--rate", "20"],
                &format!("tree · {} nodes", nodes["nodes"]),
            ),
        );
        row(
            "moa-console attach --json",
            headless(&console, &["attach", &p, "--rate", "20", "--json"]),
        );
        let btview = py.with_file_name("btview");
        if btview.exists() {
            row(
                "btview tui",
                in_pty(
                    &btview,
                    &["tui", "-p", &p, "--poll-hz", "20", "--no-color"],
                    &format!("{} nodes", nodes["nodes"]),
                ),
            );
            row(
                "btview echo --json",
                headless(&btview, &["echo", "-p", &p, "--poll-hz", "20", "--json"]),
            );
        } else {
            println!("btview: not in the reference Python ({btview:?}): no row");
        }
        // The executor's own cost, for scale.
        row("the executor (python, BT.CPP)", share(ex.id()));
        let _ = writeln!(ex.stdin.as_mut().unwrap(), "quit");
        let _ = ex.wait();
    }
}

fn main() {
    #[cfg(unix)]
    bench::main();
}
