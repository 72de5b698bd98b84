//! The robot is safe at every edge (docs/safety.md), on the real binary with
//! sim-aloha's command log as the witness of what reached the motors: every
//! terminating signal stops the robot first, a closed stdout stops the run, a
//! command log (the motors) is driven by one console at a time, numbers that
//! become durations are refused with their range before anything moves, and
//! no target a policy makes up reaches the motors unbounded.

use moa_e2e_tests::{console_in, example, json_lines, plugin_dir, read_until_event};
use serde_json::Value;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// sim-aloha's smoothie session with its command log, `exec` lines appended.
fn session(dir: &Path, robot_extra: &str, exec_extra: &str) -> PathBuf {
    let sim = example("sessions/sim-aloha.toml");
    let tables = &sim[sim.find("[robot]").unwrap()..];
    let tables = tables.replace(
        "config = { world = \"default\", rate_hz = 50.0,",
        &format!("config = {{ world = \"default\", rate_hz = 50.0, command_log = \"motors.jsonl\", {robot_extra}"),
    );
    // `[exec]` is the example's last table: each `key = value` of `exec_extra`
    // replaces the example's line of that key, or is added.
    let mut tables = tables;
    for line in exec_extra.lines().filter(|l| l.contains('=')) {
        let key = format!("\n{} =", line.split('=').next().unwrap().trim());
        let exec_at = tables.find("[exec]").unwrap();
        match tables[exec_at..].find(&key).map(|a| a + exec_at) {
            Some(at) => {
                let end = tables[at + 1..]
                    .find('\n')
                    .map_or(tables.len(), |e| at + 1 + e);
                tables.replace_range(at + 1..end, line);
            }
            None => tables = format!("{}\n{line}\n", tables.trim_end()),
        }
    }
    let text = format!(
        "plugin_dirs = [{:?}]\nstore = \"sessions.sqlite\"\ndefault_policy = \"skills\"\ndefault_checker = \"truth\"\n{tables}\n",
        dir.display().to_string()
    );
    let path = dir.join("session.toml");
    std::fs::write(&path, text).unwrap();
    std::fs::write(
        dir.join("tree.xml"),
        std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/trees/smoothie.xml"),
        )
        .unwrap(),
    )
    .unwrap();
    path
}

/// What the motors got: every line of the command log.
fn motors(dir: &Path) -> Vec<Value> {
    std::fs::read_to_string(dir.join("motors.jsonl"))
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn exec(dir: &Path, extra: &[&str]) -> Command {
    let mut c = console_in(dir);
    c.args([
        "exec",
        "tree.xml",
        "--config",
        "session.toml",
        "--json",
        "--no-record",
    ])
    .args(extra);
    c
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([&format!("-{sig}"), &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{sig}");
}

/// SIGTERM (kill, systemd, docker stop), SIGHUP (a dropped SSH session) and
/// SIGUSR1 killed `exec` with the robot mid-motion: the command log ended on a
/// command, with no safe stop after it. Each now takes the Ctrl-C path.
#[cfg(unix)]
#[test]
fn every_terminating_signal_safe_stops_the_robot_mid_motion() {
    for (sig, code) in [
        ("TERM", 143),
        ("HUP", 129),
        ("USR1", 138),
        ("QUIT", 131),
        // Abort-class signals another process sends (systemd's watchdog: SIGABRT).
        ("ABRT", 134),
        ("TRAP", 133),
        ("SYS", 159),
        ("STKFLT", 144),
        // Fault signals another process sends (a fault of its own still ends it).
        ("SEGV", 139),
        ("BUS", 135),
        ("FPE", 136),
        ("ILL", 132),
    ] {
        let dir = plugin_dir(&["sim-aloha"]);
        session(dir.path(), "", "");
        let mut child = exec(dir.path(), &["--time-scale", "1"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut out = BufReader::new(child.stdout.take().unwrap());
        read_until_event(&mut out, "ACTION_STARTED");
        std::thread::sleep(Duration::from_millis(300));
        signal(&child, sig);
        let rest = read_until_event(&mut out, "RUN_ENDED");
        let status = child.wait().unwrap();
        let mut err = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
        assert_eq!(status.code(), Some(code), "SIG{sig}: {err}");
        assert!(
            rest.iter().any(|e| e["event"] == "STOPPED"),
            "SIG{sig}: no STOPPED event"
        );
        assert_eq!(
            err.trim(),
            format!("stopped by SIG{sig}: the tree was halted and the robot safe-stopped"),
            "SIG{sig}"
        );
        let log = motors(dir.path());
        assert!(log.iter().any(|l| l.get("command").is_some()), "it moved");
        assert_eq!(
            log.last().unwrap()["safe_stop"],
            true,
            "SIG{sig}: the last thing the motors got is the safe stop"
        );
    }
}

/// Where the console cannot act (SIGKILL; an abort of its own, as a failed
/// allocation; a console that hangs), the robot's own controller stops the
/// arm: sim-aloha's with `command_timeout_ms`, the reference for every driver.
/// The motors' log ends on the controller's safe stop after `kill -9` and
/// after an abort mid-run; a console stopped with SIGSTOP is timed out and the
/// arm stopped, and once it goes on the run does too.
#[cfg(unix)]
#[test]
fn the_robots_controller_stops_the_arm_when_the_console_cannot() {
    let last_by = |dir: &Path| -> String {
        // The controller writes after the console is gone: a short wait for it.
        let t0 = std::time::Instant::now();
        loop {
            let log = motors(dir);
            if let Some(by) = log.last().and_then(|l| l["by"].as_str()) {
                return by.to_string();
            }
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "no controller stop: {:?}",
                log.last()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    // kill -9 mid-motion.
    let dir = plugin_dir(&["sim-aloha"]);
    session(dir.path(), "command_timeout_ms = 300,", "");
    let (mut child, _out) = moving(dir.path());
    signal(&child, "KILL");
    child.wait().unwrap();
    let log = motors(dir.path());
    assert!(log.iter().any(|l| l.get("command").is_some()), "it moved");
    assert_eq!(last_by(dir.path()), "controller: the console is gone");
    assert_eq!(motors(dir.path()).last().unwrap()["safe_stop"], true);

    // SIGSTOP: the console hangs with the arm commanded; the controller times
    // it out; SIGCONT, and a stop then ends the run the console's way.
    let dir = plugin_dir(&["sim-aloha"]);
    session(dir.path(), "command_timeout_ms = 300,", "");
    let (mut child, mut out) = moving(dir.path());
    signal(&child, "STOP");
    assert_eq!(last_by(dir.path()), "controller: no command for 0.300 s");
    signal(&child, "CONT");
    std::thread::sleep(Duration::from_millis(200));
    signal(&child, "TERM");
    read_until_event(&mut out, "RUN_ENDED");
    assert_eq!(child.wait().unwrap().code(), Some(143));
    let log = motors(dir.path());
    let last = log.last().unwrap();
    assert_eq!(last["safe_stop"], true, "{last}");
    assert!(
        last.get("by").is_none(),
        "the console's own safe stop: {last}"
    );

    // A checker that aborts the process after an action moved the arm.
    let dir = plugin_dir(&["sim-aloha", "fixture"]);
    session(dir.path(), "command_timeout_ms = 300,", "");
    let text = std::fs::read_to_string(dir.path().join("session.toml"))
        .unwrap()
        .replace("default_checker = \"truth\"", "default_checker = \"abort\"");
    std::fs::write(
        dir.path().join("session.toml"),
        format!("{text}\n[checkers.abort]\nplugin = \"fixture\"\nconfig = {{ on = \"check\", do = \"abort\" }}\n"),
    )
    .unwrap();
    std::fs::write(
        dir.path().join("tree.xml"),
        r#"<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M"><Sequence><Action ID="SwitchBlenderOn"/><Condition ID="IsBlenderOn"/></Sequence></BehaviorTree></root>"#,
    )
    .unwrap();
    let status = exec(dir.path(), &[])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(status.signal(), Some(libc::SIGABRT), "{status:?}");
    assert!(motors(dir.path())
        .iter()
        .any(|l| l.get("command").is_some()));
    assert_eq!(last_by(dir.path()), "controller: the console is gone");
}

/// The process's memory, kB (`VmRSS`).
fn rss_kb(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

/// The slow-reader tree: a script rewrites a 1 MiB string every tick beside
/// ten cycles of two switches.
#[cfg(target_os = "linux")]
fn slow_reader_tree(dir: &Path) {
    let doubling: String = (0..20).map(|_| "<Script code=\"s := s .. s\"/>").collect();
    std::fs::write(
        dir.join("tree.xml"),
        format!(
            r#"<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M"><Sequence>
            <Script code="s := 'x'"/>{doubling}
            <ReactiveSequence><Script code="t := s"/><Repeat num_cycles="10"><Sequence><Action ID="SwitchBlenderOn"/><Action ID="SwitchBlenderOff"/></Sequence></Repeat></ReactiveSequence>
            </Sequence></BehaviorTree></root>"#
        ),
    )
    .unwrap();
}

/// `exec` run with nobody reading its stdout for 4 s, then SIGTERM: its RSS
/// grew by less than 100 MB, it was gone within 2 s of the signal, said
/// STOPPED, and the robot was safe-stopped. Returns every line it printed.
#[cfg(target_os = "linux")]
fn unread_then_stopped(mut exec: Command, dir: &Path) -> Vec<String> {
    use std::io::{BufRead, Read};
    let mut child = exec
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pid = child.id();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut header = String::new();
    out.read_line(&mut header).unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let before = rss_kb(pid);
    // Nobody reads for 4 s: 200 ticks of 1 MiB writes.
    std::thread::sleep(Duration::from_secs(4));
    let after = rss_kb(pid);
    assert!(
        after < before + 100_000,
        "RSS grew from {before} kB to {after} kB while stdout was not read"
    );
    signal(&child, "TERM");
    let t0 = Instant::now();
    let mut rest = String::new();
    out.read_to_string(&mut rest).unwrap();
    let status = child.wait().unwrap();
    let took = t0.elapsed();
    assert_eq!(status.code(), Some(143));
    assert!(
        took < Duration::from_secs(2),
        "the process took {took:?} to leave"
    );
    let lines: Vec<String> = std::iter::once(header.trim_end().to_string())
        .chain(rest.lines().map(str::to_string))
        .collect();
    assert!(lines
        .iter()
        .any(|l| serde_json::from_str::<Value>(l).unwrap()["event"] == "STOPPED"));
    assert_eq!(motors(dir).last().unwrap()["safe_stop"], true);
    lines
}

/// A reader slower than the run (`--json` into a pipe nobody reads) while a
/// script rewrites a 1 MiB string every tick: an event carries at most 4 KiB
/// of a written value, so the queue to stdout stays small (past 10,000 events
/// waiting, display events are dropped and the drop is said: `session/bus.rs`),
/// and after SIGTERM the process is gone within 2 s, the robot safe-stopped.
#[cfg(target_os = "linux")]
#[test]
fn a_slow_reader_of_the_stream_costs_bounded_memory_and_a_stop_is_quick() {
    let dir = plugin_dir(&["sim-aloha"]);
    session(dir.path(), "", "");
    slow_reader_tree(dir.path());
    let lines = unread_then_stopped(exec(dir.path(), &["--time-scale", "1"]), dir.path());
    let lines: Vec<Value> = lines
        .iter()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let writes: Vec<&Value> = lines
        .iter()
        .filter(|e| e["event"] == "BLACKBOARD_WRITE" && e["key"] == "t")
        .collect();
    assert!(writes
        .iter()
        .all(|e| e["value"].as_str().unwrap_or_default().len() < 4200));
}

/// The same slow reader as the reproduction ran it: with a Groot2 server, a
/// `.btdb`, outcomes recorded and the session store on. Memory stays bounded,
/// the exit after SIGTERM takes less than 2 s, and the store kept every event
/// of the run: its stream is gapless, and it holds every event stdout had to
/// print (all but the display-only ones, which stdout may drop) and more.
#[cfg(target_os = "linux")]
#[test]
fn a_slow_reader_with_groot2_a_btdb_and_the_store_on_loses_no_recorded_event() {
    use moa_console::session::{Event, Store};
    use moa_console::ui::headless::printer::display_only;
    let dir = plugin_dir(&["sim-aloha"]);
    session(dir.path(), "", "");
    slow_reader_tree(dir.path());
    let db = dir.path().join("sessions.sqlite");
    let id = Store::open(&db)
        .unwrap()
        .create_session("a slow reader", "")
        .unwrap();
    let groot2 = format!("127.0.0.1:{}", 23_000 + (std::process::id() % 1000) * 4);
    let mut c = console_in(dir.path());
    c.args(["exec", "tree.xml", "--config", "session.toml", "--json"])
        .args(["--record", "outcomes.jsonl", "--time-scale", "1"])
        .args(["--groot2", &groot2, "--btdb", "run.db3", "--session", &id]);
    let lines = unread_then_stopped(c, dir.path());
    assert!(dir.path().join("run.db3").exists(), "the .btdb was written");
    // The printer's own closing line (what it dropped) is no event of the run.
    let printed: Vec<Event> = lines
        .iter()
        .filter(|l| !l.contains("stdout was slower than the run"))
        .map(|l| Event::from_json_line(l).unwrap())
        .collect();
    let stored = Store::open(&db).unwrap().events(&id).unwrap();
    let recorded = |v: &[Event]| v.iter().filter(|e| !display_only(e)).count();
    assert!(recorded(&printed) > 0);
    assert_eq!(
        recorded(&stored),
        recorded(&printed),
        "the store kept every event that is not display-only"
    );
    assert!(stored.len() >= printed.len());
    let seqs: Vec<i64> = {
        let c = rusqlite::Connection::open(&db).unwrap();
        let mut st = c
            .prepare("SELECT seq FROM events WHERE session = ?1 ORDER BY stream, seq")
            .unwrap();
        st.query_map([&id], |r| r.get(0))
            .unwrap()
            .map(Result::unwrap)
            .collect()
    };
    assert!(
        seqs.windows(2).all(|w| w[1] == w[0] + 1),
        "the store's stream has no gap"
    );
}

/// `exec` in real time, some periods into its first action.
fn moving(dir: &Path) -> (Child, BufReader<std::process::ChildStdout>) {
    let mut child = exec(dir, &["--time-scale", "1"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    read_until_event(&mut out, "ACTION_STARTED");
    std::thread::sleep(Duration::from_millis(300));
    (child, out)
}

/// Signals in a burst (a second and third within the safe stop, as a
/// supervisor that sends SIGTERM twice) do not skip the safe stop.
#[cfg(unix)]
#[test]
fn a_burst_of_signals_does_not_skip_the_safe_stop() {
    let dir = plugin_dir(&["sim-aloha"]);
    session(dir.path(), "", "");
    let (mut child, mut out) = moving(dir.path());
    for _ in 0..3 {
        signal(&child, "TERM");
    }
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut out, &mut rest).unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(143));
    let log = motors(dir.path());
    assert_eq!(log.last().unwrap()["safe_stop"], true, "{:?}", log.last());
}

/// `exec … | head -1` drove the robot to the end of the tree and only then
/// complained: the run is stopped when stdout goes, with one line.
#[cfg(unix)]
#[test]
fn a_closed_stdout_stops_the_run_with_one_line() {
    let dir = plugin_dir(&["sim-aloha"]);
    session(dir.path(), "", "");
    let t0 = Instant::now();
    let mut child = exec(dir.path(), &["--time-scale", "1"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    read_until_event(&mut out, "ACTION_STARTED");
    drop(out);
    let status = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert!(
        t0.elapsed() < Duration::from_secs(20),
        "it ran on for {:?} (the smoothie takes 48 s)",
        t0.elapsed()
    );
    assert_eq!(status.code(), Some(141), "{err}");
    assert_eq!(
        err.trim(),
        "error: stdout was closed (broken pipe); anything running was stopped"
    );
    assert_eq!(motors(dir.path()).last().unwrap()["safe_stop"], true);
    // A command with nothing to stop says the same and never panics.
    let mut list = console_in(dir.path())
        .args(["bt", "render", "tree.xml"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(list.stdout.take());
    let out = list.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_ne!(out.status.code(), Some(101), "{err}");
}

/// Two consoles on one command log (one robot) both drove it: the step
/// counter went backwards. The second is refused before it moves anything.
#[cfg(unix)]
#[test]
fn a_second_console_on_the_same_robot_is_refused() {
    let dir = plugin_dir(&["sim-aloha"]);
    session(dir.path(), "", "");
    let mut first = exec(dir.path(), &["--time-scale", "1"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(first.stdout.take().unwrap());
    read_until_event(&mut out, "ACTION_STARTED");
    let moved = motors(dir.path()).len();
    let second = exec(dir.path(), &["--time-scale", "1"]).output().unwrap();
    let err = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!(
            "the robot is held by process {} on host",
            first.id()
        )) && err.contains("one robot instance drives it at a time")
            && err.lines().count() == 1,
        "{err}"
    );
    signal(&first, "INT");
    first.wait().unwrap();
    // The steps the motors saw only ever went forwards.
    let steps: Vec<u64> = motors(dir.path())
        .iter()
        .filter(|l| l.get("command").is_some())
        .filter_map(|l| l["step"].as_u64())
        .collect();
    assert!(steps.len() >= moved);
    assert!(steps.windows(2).all(|w| w[0] < w[1]), "{steps:?}");
    // Once the first is gone, the robot is free.
    let third = exec(dir.path(), &[]).output().unwrap();
    assert!(
        third.status.success(),
        "{}",
        String::from_utf8_lossy(&third.stderr)
    );
}

/// `--time-scale 1e300` panicked after the first motion command, `1e-20` hung,
/// `1e20` reported a run of 18446744073 s; `budget_s = 1e-300` and a robot at
/// `rate_hz = 1e-9` were accepted. Each is refused with its range, and the
/// motors never moved.
#[test]
fn numbers_that_become_durations_are_refused_with_their_range_before_motion() {
    let dir = plugin_dir(&["sim-aloha"]);
    session(dir.path(), "", "");
    for scale in ["1e300", "1e-300", "1e-20", "1e20", "-1", "nan"] {
        let flag = format!("--time-scale={scale}");
        let out = exec(dir.path(), &[&flag]).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{scale}: {err}");
        assert!(
            err.contains(
                "use 0 (the simulated clock, as fast as possible) or a factor from 0.01 to 100"
            ),
            "{scale}: {err}"
        );
        assert_eq!(err.lines().count(), 1, "{err}");
    }
    session(dir.path(), "", "budget_s = 1e-300");
    let out = exec(dir.path(), &[]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("exec.budget_s = 1e-300: give a number of seconds from 0.001 to 1000000"),
        "{err}"
    );
    session(dir.path(), "", "time_scale = 1e20");
    let err = String::from_utf8_lossy(&exec(dir.path(), &[]).output().unwrap().stderr).to_string();
    assert!(err.contains("exec.time_scale = 1e20: use 0"), "{err}");
    let sim = session(dir.path(), "", "");
    let text = std::fs::read_to_string(&sim)
        .unwrap()
        .replace("rate_hz = 50.0", "rate_hz = 1e-9");
    std::fs::write(&sim, text).unwrap();
    let err = String::from_utf8_lossy(&exec(dir.path(), &[]).output().unwrap().stderr).to_string();
    assert!(err.contains("rate_hz = 1e-9: give 1 to 1000"), "{err}");
    assert!(motors(dir.path()).is_empty(), "nothing moved");
    // `nan` in a plugin's config named no place ("invalid type: null").
    let text = std::fs::read_to_string(&sim)
        .unwrap()
        .replace("rate_hz = 1e-9", "rate_hz = nan");
    std::fs::write(&sim, text).unwrap();
    let err = String::from_utf8_lossy(&exec(dir.path(), &[]).output().unwrap().stderr).to_string();
    assert!(
        err.contains("robot.config.rate_hz = NaN: a number must be finite"),
        "{err}"
    );
}

/// A policy-driven tree on sim-aloha without a platform spec: nothing bounded
/// the targets (openpi's 1e30 reached the motors for 150 steps). sim-aloha
/// declares its limits now and the console holds every target to them.
#[test]
fn without_a_platform_spec_the_robots_own_limits_bound_every_target() {
    let dir = plugin_dir(&["sim-aloha", "fixture"]);
    let text = format!(
        "plugin_dirs = [{:?}]\ndefault_policy = \"wild\"\n[robot]\nplugin = \"sim-aloha\"\nconfig = {{ world = \"w\", command_log = \"motors.jsonl\" }}\n[policies.wild]\nplugin = \"fixture\"\nconfig = {{ wild = 1e30, horizon = 4, steps = 20 }}\n",
        dir.path().display().to_string()
    );
    std::fs::write(dir.path().join("session.toml"), text).unwrap();
    std::fs::write(
        dir.path().join("tree.xml"),
        r#"<root BTCPP_format="4" main_tree_to_execute="T"><BehaviorTree ID="T"><Action ID="Wave"/></BehaviorTree><TreeNodesModel><Action ID="Wave"/></TreeNodesModel></root>"#,
    )
    .unwrap();
    let out = exec(dir.path(), &[]).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let events = json_lines(&out.stdout);
    assert!(events.iter().any(|e| e["event"] == "CLAMPED"));
    let bounds = moa_plugin_api::aloha_joint_bounds();
    let rows: Vec<Vec<f64>> = motors(dir.path())
        .iter()
        .filter_map(|l| l["command"].as_array().cloned())
        .map(|r| r.iter().map(|v| v.as_f64().unwrap()).collect())
        .collect();
    assert!(!rows.is_empty());
    for row in &rows {
        for (v, b) in row.iter().zip(&bounds) {
            assert!((b.min..=b.max).contains(v), "{v} outside {b:?}");
        }
    }
}

/// A robot that declares no limits, with no platform spec: a policy-driven
/// tree is refused before anything moves unless the session says
/// `unbounded = true`; even then nothing that is not finite is sent.
#[test]
fn a_robot_without_limits_runs_policies_only_when_the_session_says_unbounded() {
    let dir = plugin_dir(&["fixture"]);
    let config = |exec: &str| {
        format!(
            "plugin_dirs = [{:?}]\ndefault_policy = \"p\"\n[robot]\nplugin = \"fixture\"\nconfig = {{ bounds = false }}\n[policies.p]\nplugin = \"fixture\"\nconfig = {{ wild = 3.0 }}\n{exec}",
            dir.path().display().to_string()
        )
    };
    std::fs::write(
        dir.path().join("tree.xml"),
        r#"<root BTCPP_format="4" main_tree_to_execute="T"><BehaviorTree ID="T"><Action ID="Work"/></BehaviorTree><TreeNodesModel><Action ID="Work"/></TreeNodesModel></root>"#,
    )
    .unwrap();
    std::fs::write(dir.path().join("session.toml"), config("")).unwrap();
    let out = exec(dir.path(), &[]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("refused before the robot moved: robot 'fixture' declares no joint limits and the session gives no exec.platform")
            && err.contains("Work (tree.xml:1:")
            && err.contains("exec.unbounded = true"),
        "{err}"
    );
    std::fs::write(
        dir.path().join("session.toml"),
        config("[exec]\nunbounded = true\n"),
    )
    .unwrap();
    let out = exec(dir.path(), &[]).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// ACT ensembling with m = −10 (in range) overflowed its weights at step 71 and
/// sent NaN on; only sim-aloha's own check stopped it. The weights are
/// normalised now: the run ends with every target finite and in bounds.
#[test]
fn ensembling_with_a_steep_weight_sends_only_finite_targets() {
    let dir = plugin_dir(&["sim-aloha", "fixture"]);
    let text = format!(
        "plugin_dirs = [{:?}]\ndefault_policy = \"p\"\n[robot]\nplugin = \"sim-aloha\"\nconfig = {{ world = \"w\", command_log = \"motors.jsonl\" }}\n[policies.p]\nplugin = \"fixture\"\nconfig = {{ horizon = 100, steps = 150 }}\n[exec]\nexecution = \"ensemble\"\nensemble_m = -10\n",
        dir.path().display().to_string()
    );
    std::fs::write(dir.path().join("session.toml"), text).unwrap();
    std::fs::write(
        dir.path().join("tree.xml"),
        r#"<root BTCPP_format="4" main_tree_to_execute="T"><BehaviorTree ID="T"><Action ID="Work"/></BehaviorTree><TreeNodesModel><Action ID="Work"/></TreeNodesModel></root>"#,
    )
    .unwrap();
    let out = exec(dir.path(), &[]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let rows: Vec<Value> = motors(dir.path())
        .into_iter()
        .filter(|l| l.get("command").is_some())
        .collect();
    assert!(rows.len() > 71, "{} rows; {err}", rows.len());
    for r in &rows {
        assert!(
            r["command"]
                .as_array()
                .unwrap()
                .iter()
                .all(|v| v.as_f64().is_some_and(f64::is_finite)),
            "{r}"
        );
    }
    assert!(out.status.success(), "{err}");
}

/// An internal fault during execution (here the frontend's own event sink
/// panicking mid-action) safe-stops the robot before the panic goes on.
#[test]
fn a_fault_inside_the_run_safe_stops_the_robot_first() {
    use moa_console::exec::{Executor, StopHandle};
    use moa_console::session::config::SessionConfig;
    let dir = plugin_dir(&["sim-aloha"]);
    let path = session(dir.path(), "", "time_scale = 0");
    let mut config = SessionConfig::load(&path).unwrap();
    config.plugin_dirs = vec![dir.path().to_path_buf()];
    let tree = std::fs::read_to_string(dir.path().join("tree.xml")).unwrap();
    let doc = moa_console::bt::parse_document(&tree, "tree.xml").unwrap();
    let registry = moa_console::plugins::load_dirs(&config.plugin_dirs);
    let mut ex = Executor::prepare(
        &doc,
        &config.bindings,
        &registry,
        0,
        moa_console::exec::TimeScale::SIMULATED,
    )
    .unwrap();
    let stop = StopHandle::new();
    let mut commands_at_fault = 0;
    let unwound = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut steps = 0;
        let _ = ex.run(&registry, &stop, &mut |e| {
            let v = serde_json::to_value(&e).unwrap();
            if v["event"] == "TRANSITION" {
                steps += 1;
                if steps == 40 {
                    commands_at_fault = motors(dir.path()).len();
                    panic!("a fault in the frontend");
                }
            }
        });
    }));
    assert!(unwound.is_err(), "the sink's panic went on");
    assert!(commands_at_fault > 0, "the robot had moved");
    let log = motors(dir.path());
    assert_eq!(log.last().unwrap()["safe_stop"], true, "{:?}", log.last());
    assert!(!stop.is_driving(), "waiters are told the robot is stopped");
}
