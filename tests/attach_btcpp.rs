//! `attach` against an executor nobody here wrote: BT.CPP's own
//! `Groot2Publisher` and `FileLogger2` (behaviortreepy, tests/btcpp/
//! attach_executor.py) running Nav2's navigate_to_pose tree with scripted
//! leaves. What we print is compared with what the executor's own logger
//! recorded; breakpoints and replace hooks set through our client act on it;
//! an executor that goes away and comes back, and a hostile peer, are met;
//! and the watch screen attached in a pty (80×24, NO_COLOR) shows it live and
//! holds it at a breakpoint set from the keyboard.

use moa_console::bt::engine::Status;
use moa_console::exec::ExecEvent;
use moa_console::monitor::groot2_client::{self as client, Feed, Options};
use moa_console::monitor::remote::{HookMode, HookPosition, RemoteExecutor};
use moa_e2e_tests::{built, console_line, reference_python};
use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver};
use std::time::{Duration, Instant};

const WAIT: Duration = Duration::from_secs(30);

fn tests_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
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

/// Lines a child prints, read on a thread of their own.
fn lines(out: impl std::io::Read + Send + 'static) -> Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for l in BufReader::new(out).lines() {
            let Ok(l) = l else { return };
            if tx.send(l).is_err() {
                return;
            }
        }
    });
    rx
}

/// The behaviortreepy executor.
struct Executor {
    child: Child,
    stdin: ChildStdin,
    out: Receiver<String>,
    btlog: PathBuf,
}

impl Executor {
    fn start(py: &Path, port: u16, dir: &Path, scripts: &[&str]) -> Executor {
        let btlog = dir.join(format!("run-{port}.btlog"));
        let corpus = tests_dir().join("corpus/nav2");
        let mut child = Command::new(py)
            .arg(tests_dir().join("btcpp/attach_executor.py"))
            .arg(port.to_string())
            .arg(&btlog)
            .arg(corpus.join("navigate_to_pose_w_replanning_and_recovery.xml"))
            .arg(corpus.join("nav2_tree_nodes.model"))
            .args(scripts)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("the executor starts");
        let stdin = child.stdin.take().unwrap();
        let out = lines(child.stdout.take().unwrap());
        let mut e = Executor {
            child,
            stdin,
            out,
            btlog,
        };
        e.wait_for("ready");
        e
    }

    fn say(&mut self, cmd: &str) {
        writeln!(self.stdin, "{cmd}").expect("the executor reads");
        self.stdin.flush().unwrap();
    }

    /// The next line that has `key`.
    fn wait_for(&mut self, key: &str) -> Value {
        let t0 = Instant::now();
        while t0.elapsed() < WAIT {
            let Ok(l) = self.out.recv_timeout(Duration::from_millis(200)) else {
                continue;
            };
            let v: Value = serde_json::from_str(&l).unwrap_or_else(|e| panic!("{e}: {l}"));
            if v.get(key).is_some() {
                return v;
            }
        }
        panic!("the executor never said {key}");
    }

    /// Its ticks so far, from the file its ticking thread writes (a held
    /// tick holds Python's lock: the executor reads no command then).
    fn ticks(&mut self) -> u64 {
        let mut p = self.btlog.clone().into_os_string();
        p.push(".ticks");
        std::fs::read_to_string(p).map_or(0, |t| t.trim().parse().unwrap_or(0))
    }

    /// (uid, status) of every transition its FileLogger2 wrote.
    fn logged(&mut self) -> Vec<(u64, String)> {
        self.say("flush");
        self.wait_for("flushed");
        let events = moa_console::monitor::btlog_read::read(&self.btlog).expect("the log reads");
        events
            .iter()
            .filter_map(|s| match &s.event {
                ExecEvent::Node(moa_console::bt::engine::NodeEvent::Transition {
                    uid, to, ..
                }) => Some((u64::from(*uid), to.as_str().to_string())),
                _ => None,
            })
            .collect()
    }
}

impl Drop for Executor {
    fn drop(&mut self) {
        let _ = writeln!(self.stdin, "quit");
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `moa-console attach` with its stdout and stderr as lines.
struct Attach {
    child: Child,
    out: Receiver<String>,
    err: Receiver<String>,
}

impl Attach {
    fn start(args: &[&str]) -> Attach {
        let dir = tempfile::tempdir().unwrap();
        let mut child = Command::new(built("moa-console"))
            .arg("attach")
            .args(args)
            .env("XDG_STATE_HOME", dir.path())
            .env("NO_COLOR", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("attach starts");
        let out = lines(child.stdout.take().unwrap());
        let err = lines(child.stderr.take().unwrap());
        Attach { child, out, err }
    }

    /// JSON lines until one is `event`; all of them, that one last.
    fn until(&mut self, event: &str) -> Vec<Value> {
        let t0 = Instant::now();
        let mut got = Vec::new();
        while t0.elapsed() < WAIT {
            let Ok(l) = self.out.recv_timeout(Duration::from_millis(200)) else {
                continue;
            };
            let v: Value = serde_json::from_str(&l).unwrap_or_else(|e| panic!("{e}: {l}"));
            let done = v["event"] == event;
            got.push(v);
            if done {
                return got;
            }
        }
        panic!("attach never printed {event}; got {got:?}");
    }

    /// SIGINT, then its exit status and the JSON lines left.
    fn interrupt(mut self) -> (i32, Vec<Value>, Vec<String>) {
        // SAFETY: a signal to our own child.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGINT) };
        let status = self.child.wait().unwrap();
        let rest = self
            .out
            .try_iter()
            .map(|l| serde_json::from_str(&l).unwrap())
            .collect();
        (
            status.code().unwrap_or(-1),
            rest,
            self.err.try_iter().collect(),
        )
    }
}

fn transitions(events: &[Value]) -> Vec<(u64, String)> {
    events
        .iter()
        .filter(|e| e["event"] == "TRANSITION")
        .map(|e| {
            (
                e["uid"].as_u64().unwrap(),
                e["to"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

/// Waits until `f` holds (30 s at most).
fn eventually(what: &str, mut f: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while t0.elapsed() < WAIT {
        if f() {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("never: {what}");
}

#[test]
fn attach_json_prints_the_transitions_the_executors_own_logger_recorded() {
    let Some(py) = reference_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let port = free_pair();
    let mut ex = Executor::start(&py, port, dir.path(), &["FollowPath=RRS", "Spin=F"]);
    let mut attach = Attach::start(&[&port.to_string(), "--json", "--rate", "50"]);
    let started = attach.until("RUN_STARTED");
    assert_eq!(started[0]["event"], "STREAM", "{started:?}");
    let nodes = started.last().unwrap()["nodes"].as_array().unwrap().clone();
    assert_eq!(nodes.len(), 38, "every node of navigate_to_pose");
    assert_eq!(nodes[0]["name"], "NavigateRecovery");
    ex.say("go");
    assert_eq!(ex.wait_for("done")["done"], "SUCCESS");
    let logged = ex.logged();
    // The last transitions reach us with the next poll.
    let mut seen = Vec::new();
    eventually("every logged transition printed", || {
        seen.extend(
            attach
                .out
                .try_iter()
                .map(|l| serde_json::from_str::<Value>(&l).unwrap()),
        );
        transitions(&seen).len() >= logged.len()
    });
    let (code, rest, _) = attach.interrupt();
    seen.extend(rest);
    assert!(logged.len() > 40, "{} transitions logged", logged.len());
    assert_eq!(transitions(&seen), logged, "node by node, in order");
    let end = seen.last().unwrap();
    assert_eq!(
        (end["event"].as_str(), end["status"].as_str()),
        (Some("RUN_ENDED"), Some("SUCCESS"))
    );
    assert_eq!(code, 130, "stopped by SIGINT");
    // Each transition says where it came from: the status before.
    let mut last = std::collections::HashMap::new();
    for e in seen.iter().filter(|e| e["event"] == "TRANSITION") {
        let from = last.insert(e["uid"].as_u64(), e["to"].clone());
        assert_eq!(from.unwrap_or(Value::from("IDLE")), e["from"], "{e}");
    }
}

#[test]
fn attach_once_shows_every_nodes_status_as_the_executor_has_it() {
    let Some(py) = reference_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let port = free_pair();
    let mut ex = Executor::start(&py, port, dir.path(), &["FollowPath=wait"]);
    ex.say("go");
    ex.wait_for("waiting");
    // FollowPath holds the tree RUNNING: nothing changes any more.
    eventually("a few more ticks", || ex.ticks() > 5);
    let logged = ex.logged();
    let out = Command::new(built("moa-console"))
        .args(["attach", &port.to_string(), "--once"])
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let shown: Vec<&str> = text.lines().collect();
    assert_eq!(shown.len(), 38, "{text}");
    // Each node's last status in the log; uids run depth-first as the lines do.
    let mut now = std::collections::BTreeMap::new();
    let mut was = std::collections::BTreeMap::new();
    for (uid, status) in &logged {
        if status != "IDLE" {
            was.insert(*uid, status.clone());
        }
        now.insert(*uid, status.clone());
    }
    for (k, line) in shown.iter().enumerate() {
        let uid = k as u64 + 1;
        let expect = match (now.get(&uid).map(String::as_str), was.get(&uid)) {
            (None, _) => None,
            (Some("IDLE"), Some(w)) => Some(format!("(was {w})")),
            (Some(s), _) => Some(s.to_string()),
        };
        match expect {
            Some(mark) => assert!(line.ends_with(&mark), "uid {uid}: {line:?}, want {mark}"),
            None => assert!(
                !line.contains("RUNNING") && !line.contains("(was"),
                "uid {uid}: {line:?}"
            ),
        }
    }
    assert!(text.contains("FollowPath  ● RUNNING"), "{text}");
}

/// The node table of the first RUN_STARTED.
fn nodes_of(feed: &Receiver<Feed>) -> Vec<moa_console::exec::NodeRow> {
    let t0 = Instant::now();
    while t0.elapsed() < WAIT {
        let Ok(Feed::Exec(s)) = feed.recv_timeout(Duration::from_millis(200)) else {
            continue;
        };
        if let ExecEvent::RunStarted { nodes, .. } = s.event {
            return nodes;
        }
    }
    panic!("no RUN_STARTED");
}

/// The uid of the node whose ID is `id`.
fn uid_of(nodes: &[moa_console::exec::NodeRow], id: &str) -> u16 {
    let n = nodes
        .iter()
        .find(|n| n.id == id)
        .expect("the node is in the tree");
    n.uid as u16
}

#[test]
fn a_breakpoint_holds_the_executors_tick_and_resume_releases_it() {
    let Some(py) = reference_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let port = free_pair();
    let mut ex = Executor::start(&py, port, dir.path(), &["FollowPath=RS"]);
    let attached = client::attach(Options::new("127.0.0.1", port));
    let mut remote = attached.remote;
    let uid = uid_of(&nodes_of(&attached.feed), "ComputePathToPose");
    remote
        .set_hook(uid, HookPosition::Before, HookMode::Breakpoint)
        .expect("the breakpoint is set");
    let hooks = remote.hooks().unwrap();
    assert_eq!(hooks.len(), 1, "{hooks:?}");
    assert_eq!((hooks[0].uid, hooks[0].mode), (uid, HookMode::Breakpoint));
    ex.say("go");
    eventually("the breakpoint reached", || remote.held_at() == Some(uid));
    let held = ex.ticks();
    // Past BT.CPP's 5 s heartbeat delay: our polls keep the hook enabled.
    std::thread::sleep(Duration::from_secs(6));
    assert_eq!(ex.ticks(), held, "the tick stays at the node");
    remote.resume(uid, HookPosition::Before).expect("resumed");
    assert_eq!(remote.held_at(), None);
    eventually("the tick goes on", || ex.ticks() > held);
    remote.remove_hook(uid, HookPosition::Before).unwrap();
    remote.resume_all().unwrap();
    assert_eq!(ex.wait_for("done")["done"], "SUCCESS");
    assert!(remote.hooks().unwrap().is_empty());
}

#[test]
fn a_replace_hook_with_failure_changes_the_executors_result_and_our_hooks_go_when_we_quit() {
    let Some(py) = reference_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let port = free_pair();
    let mut ex = Executor::start(&py, port, dir.path(), &[]);
    let attached = client::attach(Options::new("127.0.0.1", port));
    let mut remote = attached.remote;
    let nodes = nodes_of(&attached.feed);
    let uid = uid_of(&nodes, "FollowPath");
    remote
        .set_hook(
            uid,
            HookPosition::Before,
            HookMode::Replace(Status::Failure),
        )
        .unwrap();
    // A breakpoint on a node the run never reaches: it must go too.
    let backup = uid_of(&nodes, "BackUp");
    remote
        .set_hook(backup, HookPosition::Before, HookMode::Breakpoint)
        .unwrap();
    assert_eq!(remote.hooks().unwrap().len(), 2);
    ex.say("go");
    // FollowPath "fails" every time (BT.CPP skips its tick and returns the
    // hook's status): its RecoveryNode stood in by a Sequence fails, and so
    // does the tree, where every leaf succeeding gives SUCCESS.
    assert_eq!(ex.wait_for("done")["done"], "FAILURE");
    let logged = ex.logged();
    let of_it: Vec<&str> = logged
        .iter()
        .filter(|(u, _)| *u == u64::from(uid))
        .map(|(_, s)| s.as_str())
        .collect();
    // Its own tick would have said SUCCESS.
    assert_eq!(
        of_it,
        ["FAILURE", "IDLE"],
        "the hook's result, never the leaf's"
    );
    remote.close();
    let mut other = moa_e2e_tests::groot2::Client::connect(port);
    let dump = other.ask(b'D', None);
    assert_eq!(
        String::from_utf8_lossy(&dump[1]),
        "[]",
        "no hook left behind"
    );
}

#[test]
fn an_executor_that_goes_away_is_said_once_and_attach_picks_it_up_again() {
    let Some(py) = reference_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let port = free_pair();
    let mut ex = Executor::start(&py, port, dir.path(), &["FollowPath=wait"]);
    let mut attach = Attach::start(&[&port.to_string(), "--json", "--rate", "10"]);
    attach.until("RUN_STARTED");
    ex.child.kill().unwrap();
    ex.child.wait().unwrap();
    let ended = attach.until("RUN_ENDED");
    assert_eq!(ended.last().unwrap()["stopped"], true);
    // Several retries' worth of silence.
    std::thread::sleep(Duration::from_secs(3));
    let mut ex2 = Executor::start(&py, port, dir.path(), &["FollowPath=wait"]);
    let again = attach.until("RUN_STARTED");
    assert_eq!(again.last().unwrap()["nodes"].as_array().unwrap().len(), 38);
    ex2.say("go");
    ex2.wait_for("waiting");
    attach.until("TRANSITION");
    let (_, _, err) = attach.interrupt();
    let gone: Vec<&String> = err.iter().filter(|l| l.contains("not answering")).collect();
    assert_eq!(gone.len(), 1, "{err:?}");
    assert!(
        gone[0].starts_with(&format!("executor at 127.0.0.1:{port} not answering: "))
            && gone[0].contains("; retrying in "),
        "{}",
        gone[0]
    );
    assert!(err.iter().any(|l| l.contains("answering again")), "{err:?}");
    drop(ex);
}

#[test]
fn an_executor_that_never_answers_exits_6() {
    let port = free_pair();
    let out = Command::new(built("moa-console"))
        .args(["attach", &port.to_string(), "--once", "--timeout", "1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(6));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("executor at 127.0.0.1:{port} not answering")),
        "{err}"
    );
    let out = Command::new(built("moa-console"))
        .args(["attach", &port.to_string(), "--json", "--for", "1.5"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(6));
    let usage = Command::new(built("moa-console"))
        .args(["attach", "65535"])
        .output()
        .unwrap();
    assert_eq!(usage.status.code(), Some(2));
}

#[test]
fn a_hostile_peer_gets_a_named_error_and_no_panic() {
    let Some(py) = reference_python() else { return };
    for (mode, want, code) in [
        (
            "huge_frame",
            "a frame of 1099511627776 bytes (at most 16777216)",
            1,
        ),
        (
            "huge_xml",
            "a frame of 4294967296 bytes (at most 16777216)",
            1,
        ),
        (
            "bad_status",
            "a malformed reply to STATUS: 4 bytes, not 3 per node",
            1,
        ),
        ("bad_xml", "FULLTREE:", 1),
    ] {
        let port = free_pair();
        let mut peer = Command::new(&py)
            .arg(tests_dir().join("btcpp/hostile_groot2.py"))
            .args([&port.to_string(), mode])
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let mut ready = String::new();
        BufReader::new(peer.stdout.as_mut().unwrap())
            .read_line(&mut ready)
            .unwrap();
        let out = Command::new(built("moa-console"))
            .args(["attach", &port.to_string(), "--once", "--timeout", "3"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(code), "{mode}: {err}");
        assert!(err.contains(want), "{mode}: {err}");
        assert!(!err.contains("panicked"), "{mode}: {err}");
        let _ = peer.kill();
        let _ = peer.wait();
    }
    // Bad MessagePack through the RemoteExecutor.
    let port = free_pair();
    let mut peer = Command::new(&py)
        .arg(tests_dir().join("btcpp/hostile_groot2.py"))
        .args([&port.to_string(), "bad_msgpack"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut ready = String::new();
    BufReader::new(peer.stdout.as_mut().unwrap())
        .read_line(&mut ready)
        .unwrap();
    let attached = client::attach(Options::new("127.0.0.1", port));
    let mut remote = attached.remote;
    nodes_of(&attached.feed);
    let e = remote.blackboard("MainTree").unwrap_err();
    assert!(e.contains("BLACKBOARD: malformed MessagePack"), "{e}");
    remote.close();
    let _ = peer.kill();
    let _ = peer.wait();
}

/// `moa-console attach` in a pseudo-terminal (80×24, NO_COLOR), its screen
/// kept by a terminal emulator.
#[cfg(unix)]
struct Pty {
    writer: Box<dyn Write + Send>,
    _master: Box<dyn portable_pty::MasterPty + Send>,
    child: Box<dyn portable_pty::Child + Send + Sync>,
    screen: std::sync::Arc<std::sync::Mutex<vt100::Parser>>,
}

#[cfg(unix)]
impl Pty {
    fn start(dir: &Path, args: &[&str]) -> Pty {
        let line = console_line(&[&["attach"], args].concat());
        let moa_e2e_tests::TestPty {
            master,
            writer,
            mut reader,
            child,
        } = moa_e2e_tests::open_pty(dir, &format!("{line}; echo \"EXIT=$?\"; sleep 1"));
        let screen = std::sync::Arc::new(std::sync::Mutex::new(vt100::Parser::new(24, 80, 0)));
        let s = screen.clone();
        std::thread::spawn(move || {
            let mut buf = [0u8; 8192];
            while let Ok(n) = std::io::Read::read(&mut reader, &mut buf) {
                if n == 0 {
                    break;
                }
                s.lock().unwrap().process(&buf[..n]);
            }
        });
        Pty {
            writer,
            _master: master,
            child,
            screen,
        }
    }

    fn text(&self) -> String {
        self.screen.lock().unwrap().screen().contents()
    }

    /// The screen once `f` holds for it (30 s at most).
    fn until(&self, what: &str, f: impl Fn(&str) -> bool) -> String {
        let t0 = Instant::now();
        loop {
            let text = self.text();
            if f(&text) {
                return text;
            }
            assert!(t0.elapsed() < WAIT, "never: {what}; the screen:\n{text}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn wait_for(&self, what: &str) -> String {
        self.until(what, |t| t.contains(what))
    }

    fn keys(&mut self, s: &str) {
        self.writer.write_all(s.as_bytes()).unwrap();
        self.writer.flush().unwrap();
        std::thread::sleep(Duration::from_millis(60));
    }
}

#[cfg(unix)]
impl Drop for Pty {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The tree pane's rows by uid: its border says which rows it shows
/// ("6-16 of 38"), each row below the top border one uid on.
#[cfg(unix)]
fn tree_rows(screen: &str) -> Option<Vec<(u64, String)>> {
    let lines: Vec<&str> = screen.lines().collect();
    let top = lines.iter().position(|l| l.starts_with("┌ tree"))?;
    let (bottom, first) = lines.iter().enumerate().skip(top + 1).find_map(|(i, l)| {
        let l = l.strip_prefix('└')?;
        let note = l.rsplit_once(" of ")?.0;
        let first: u64 = note.rsplit_once(' ')?.1.split_once('-')?.0.parse().ok()?;
        Some((i, first))
    })?;
    Some(
        lines[top + 1..bottom]
            .iter()
            .enumerate()
            .map(|(k, l)| (first + k as u64, l.to_string()))
            .collect(),
    )
}

/// Nav2's navigate_to_pose in BT.CPP's own executor, watched on the watch
/// screen: every node's status as the executor's FileLogger2 recorded it,
/// `/` search, the running list, the transitions, the blackboard; a
/// breakpoint set with `b` holds the executor's tick, `c` lets it go on, and
/// `q` leaves no hook behind.
#[cfg(unix)]
#[test]
fn the_watch_screen_attached_to_navigate_to_pose_shows_it_live_and_holds_it() {
    let Some(py) = reference_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let port = free_pair();
    let mut ex = Executor::start(&py, port, dir.path(), &["FollowPath=wait"]);
    let mut tui = Pty::start(dir.path(), &[&port.to_string()]);
    tui.wait_for("tree · 38 nodes");
    tui.wait_for(" 0 running");
    // Live: the run starts after the screen opened.
    ex.say("go");
    ex.wait_for("waiting");
    eventually("a few more ticks", || ex.ticks() > 5);
    let logged = ex.logged();
    let (mut now, mut was) = (
        std::collections::BTreeMap::new(),
        std::collections::BTreeMap::new(),
    );
    for (uid, status) in &logged {
        if status != "IDLE" {
            was.insert(*uid, status.clone());
        }
        now.insert(*uid, status.clone());
    }
    let running = now.values().filter(|s| *s == "RUNNING").count();
    tui.wait_for(&format!(" {running} running"));
    // Every node, a page at a time.
    let mut seen = std::collections::BTreeMap::new();
    tui.keys("g");
    loop {
        let last = seen.keys().next_back().copied().unwrap_or(0);
        let screen = tui.until("the next page of the tree", |t| {
            tree_rows(t).is_some_and(|r| r.last().is_some_and(|(u, _)| *u > last))
        });
        for (uid, line) in tree_rows(&screen).unwrap() {
            seen.insert(uid, line);
        }
        if seen.len() >= 38 {
            break;
        }
        tui.keys("\x1b[6~"); // PgDn
    }
    assert_eq!(seen.len(), 38);
    for (uid, line) in &seen {
        let (mark, words) = match (now.get(uid).map(String::as_str), was.get(uid)) {
            (Some("RUNNING"), _) => ('●', "● RUNNING".to_string()),
            (Some("SUCCESS"), _) => ('✔', "✔ SUCCESS".into()),
            (Some("FAILURE"), _) => ('✘', "✘ FAILURE".into()),
            (Some("IDLE"), Some(w)) => (' ', format!("(last time: {w})")),
            (None | Some("IDLE"), None) | (None, Some(_)) => (' ', String::new()),
            (Some(s), _) => panic!("uid {uid}: {s}"),
        };
        assert_eq!(line.chars().nth(1), Some(mark), "uid {uid}: {line}");
        assert!(line.contains(&words), "uid {uid}: `{words}`: {line}");
        if words.is_empty() {
            assert!(
                !line.contains("RUNNING") && !line.contains("last time"),
                "{line}"
            );
        }
    }
    // The running list: as many as the executor runs, the leaf among them.
    let screen = tui.wait_for(&format!("running now ({running})"));
    assert!(
        screen
            .lines()
            .any(|l| l.contains("since") && l.contains("NavigateWithReplanning/FollowPath")),
        "{screen}"
    );
    // Search: the RecoveryNode named FollowPath first, then the leaf.
    tui.keys("/FollowPath");
    tui.wait_for("/FollowPath▏");
    tui.keys("\r");
    let screen = tui.wait_for("/FollowPath 1 of ");
    assert!(
        screen.contains("NavigateRecovery/NavigateWithReplanning/FollowPath "),
        "{screen}"
    );
    // The transitions pane: the executor's, the leaf going RUNNING.
    tui.keys("\t");
    let screen = tui.wait_for(" transitions (");
    assert!(
        screen
            .lines()
            .any(|l| l.contains(" FollowPath  IDLE → RUNNING")),
        "{screen}"
    );
    // The blackboard: collapsed, then expanded.
    tui.keys("\t");
    let screen = tui.wait_for(" blackboard of ");
    assert!(
        screen.contains(r#"goal  string  "map 3.0 1.5 0.0""#),
        "{screen}"
    );
    tui.keys("e");
    let screen = tui.wait_for("goal (string):");
    assert!(screen.contains(r#"  "map 3.0 1.5 0.0""#), "{screen}");
    assert!(screen.contains("number_recoveries (integer):"), "{screen}");
    // A breakpoint before the selected node holds the executor's tick.
    tui.keys("b");
    let screen = tui.wait_for(" · HELD at uid ");
    let held = ex.ticks();
    std::thread::sleep(Duration::from_secs(6));
    assert_eq!(ex.ticks(), held, "the tick stays at the node: {screen}");
    tui.keys("\t");
    let hooks = tui.wait_for(" hooks (1)");
    assert!(hooks.contains("before  breakpoint · ours"), "{hooks}");
    // c: the tick goes on (to the breakpoint again, next tick).
    tui.keys("c");
    eventually("the tick goes on", || ex.ticks() > held);
    // q: the hook taken off, the executor ticking on its own.
    // (a key that lands while the screen is busy is pressed again)
    let mut left = String::new();
    for _ in 0..10 {
        tui.keys("q");
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_millis(1500) && !left.contains("EXIT=") {
            std::thread::sleep(Duration::from_millis(20));
            left = tui.text();
        }
        if left.contains("EXIT=") {
            break;
        }
    }
    assert!(left.contains("EXIT=0"), "{left}");
    let mut other = moa_e2e_tests::groot2::Client::connect(port);
    let dump = other.ask(b'D', None);
    assert_eq!(
        String::from_utf8_lossy(&dump[1]),
        "[]",
        "no hook left behind"
    );
    let after = ex.ticks();
    eventually("the executor ticks on", || ex.ticks() > after + 3);
}
