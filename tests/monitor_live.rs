//! A live `exec` on sim-aloha watched from outside: PyPI's btview (a Groot2
//! client nobody here wrote) sees the statuses our `--json` stream gives at the
//! same moment; a Groot2 breakpoint holds the robot before an action until it
//! is unlocked, a replace hook fails an action without commanding the robot,
//! and a client that goes silent loses its hooks after 5 s. Foxglove clients
//! over their bounds lose their connection while the run goes on.

use moa_e2e_tests::groot2::{raw, Client};
use moa_e2e_tests::{
    built, console_in, plugin_dir, read_until_event, reference_python, sim_aloha_session,
};
use std::io::{BufReader, Read, Write};
use std::path::Path;
use std::process::{Child, ChildStdout, Command, Stdio};

/// A second and a half of sleep first, so a client can set hooks before the
/// action is reached.
const TREE: &str = r#"<root BTCPP_format="4" main_tree_to_execute="T">
  <BehaviorTree ID="T">
    <Sequence name="one_strawberry">
      <Sleep msec="1500"/>
      <PutOneStrawberryInBlender name="put"/>
      <AlwaysSuccess/>
    </Sequence>
  </BehaviorTree>
</root>"#;
const PUT: u32 = 3;

struct Live {
    child: Child,
    out: BufReader<ChildStdout>,
    _dir: tempfile::TempDir,
    port: u16,
}

impl Drop for Live {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start(port: u16, extra_args: &[&str]) -> Live {
    launch(port, TREE, "", extra_args, true)
}

/// The console on `tree`, `session_extra` appended to its session file,
/// serving Groot2 on `port`; its stdout JSON lines, or the readable trace.
fn launch(port: u16, tree: &str, session_extra: &str, extra_args: &[&str], json: bool) -> Live {
    launch_env(port, tree, session_extra, extra_args, json, &[])
}

/// As `launch`, with `env` set for the console.
fn launch_env(
    port: u16,
    tree: &str,
    session_extra: &str,
    extra_args: &[&str],
    json: bool,
    env: &[(&str, &str)],
) -> Live {
    let dir = plugin_dir(&["sim-aloha"]);
    // The sim's policy succeeds for sure: the test is about the monitor.
    let session = sim_aloha_session(dir.path(), session_extra);
    let text = std::fs::read_to_string(&session).expect("session").replace(
        "PutOneStrawberryInBlender = 0.3",
        "PutOneStrawberryInBlender = 1.0",
    );
    std::fs::write(&session, text).expect("session written");
    let tree_file = dir.path().join("tree.xml");
    std::fs::write(&tree_file, tree).expect("tree written");
    let mut child = console_in(dir.path())
        .arg("exec")
        .arg(&tree_file)
        .arg("--config")
        .arg(&session)
        .args(json.then_some("--json"))
        .args(["--speed", "1", "--no-record", "--groot2"])
        .arg(format!("127.0.0.1:{port}"))
        .args(extra_args)
        .envs(env.iter().copied())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("console starts");
    let out = BufReader::new(child.stdout.take().expect("stdout"));
    Live {
        child,
        out,
        _dir: dir,
        port,
    }
}

/// A run that has started with Groot2's hooks on, a Groot2 client connected.
fn started(offset: u16) -> (Live, Client) {
    let mut live = start(port(offset), &["--groot2-hooks"]);
    read_until_event(&mut live.out, "RUN_STARTED");
    let client = Client::connect(live.port);
    (live, client)
}

fn port(offset: u16) -> u16 {
    20_000 + (std::process::id() % 2000) as u16 * 4 + offset
}

/// Node statuses as the stream has them: uid → what btview prints (`RUNNING`,
/// `IDLE`, `was SUCCESS` for a node reset after it succeeded).
fn statuses(events: &[serde_json::Value]) -> std::collections::BTreeMap<u64, String> {
    let mut s = std::collections::BTreeMap::new();
    for e in events.iter().filter(|e| e["event"] == "TRANSITION") {
        let to = e["to"].as_str().unwrap_or_default();
        let shown = if to == "IDLE" {
            format!("was {}", e["from"].as_str().unwrap_or_default())
        } else {
            to.to_string()
        };
        s.insert(e["uid"].as_u64().unwrap_or(0), shown);
    }
    s
}

fn btview(py: &Path) -> Command {
    let exe = py.parent().expect("venv bin").join("btview");
    let mut c = Command::new(exe);
    c.env("NO_COLOR", "1");
    c
}

#[test]
fn btview_sees_the_held_tree_and_the_robot_waits_at_a_groot2_breakpoint() {
    let Some(py) = reference_python() else { return };
    let mut live = start(port(0), &["--groot2-hooks"]);
    let mut seen = read_until_event(&mut live.out, "RUN_STARTED");
    let mut client = Client::connect(live.port);
    assert_eq!(
        client.insert_hook(PUT, 0, 0, "SKIPPED").len(),
        1,
        "HOOK_INSERT is answered"
    );
    seen.extend(read_until_event(&mut live.out, "BREAKPOINT_HELD"));
    let held = seen.last().expect("held");
    assert_eq!(
        (held["uid"].as_u64(), held["by"].as_str()),
        (Some(3), Some("Groot2"))
    );
    // The tree holds still: btview's picture is the stream's, node by node.
    let snap = btview(&py)
        .args([
            "snapshot",
            "--port",
            &live.port.to_string(),
            "--no-color",
            "--uid",
        ])
        .output()
        .expect("btview runs");
    let text = String::from_utf8_lossy(&snap.stdout);
    assert!(
        snap.status.success(),
        "btview snapshot: {text}{}",
        String::from_utf8_lossy(&snap.stderr)
    );
    let ours = statuses(&seen);
    let line = |name: &str| {
        text.lines()
            .find(|l| l.contains(name))
            .unwrap_or_default()
            .to_string()
    };
    for (uid, name) in [
        (1u64, "one_strawberry"),
        (2, "Sleep"),
        (3, "put"),
        (4, "AlwaysSuccess"),
    ] {
        let shown = ours.get(&uid).map_or("IDLE", String::as_str);
        assert!(
            line(name).ends_with(shown),
            "uid {uid}: stream {shown}, btview: {text}"
        );
    }
    assert_eq!(ours.get(&1).map(String::as_str), Some("RUNNING"));
    assert_eq!(ours.get(&2).map(String::as_str), Some("SUCCESS"));
    assert!(!ours.contains_key(&3), "the held action has not run");
    // Held: no policy asked, no action started, for a while. btview's echo
    // watches the rest of the run.
    let echo = btview(&py)
        .args([
            "echo",
            "--json",
            "--poll-hz",
            "50",
            "--duration",
            "3",
            "--port",
        ])
        .arg(live.port.to_string())
        .stdout(Stdio::piped())
        .spawn()
        .expect("btview echo runs");
    std::thread::sleep(std::time::Duration::from_millis(800));
    client.ask(b'S', None);
    assert_eq!(client.unlock(PUT, 0, "SKIPPED").len(), 1, "unlocked");
    let rest = read_until_event(&mut live.out, "RUN_ENDED");
    let echoed = echo.wait_with_output().expect("btview echo ends");
    let echoed: Vec<serde_json::Value> = String::from_utf8_lossy(&echoed.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    assert!(!echoed.is_empty(), "btview echo saw the run go on");
    // Each status btview saw a node take is one the stream gave it (it polls,
    // so it may miss some; the process ends with the run, so its last poll may
    // be before the end).
    for e in &echoed {
        let uid = e["uid"].as_u64().expect("uid");
        let to = e["to"].as_str().expect("to");
        assert!(
            rest.iter()
                .any(|o| o["event"] == "TRANSITION" && o["uid"] == uid && o["to"] == to),
            "btview saw uid {uid} become {to}, the stream did not: {e}"
        );
    }
    assert_eq!(rest.last().expect("end")["status"], "SUCCESS");
}

#[test]
fn a_replace_hook_fails_an_action_without_commanding_the_robot() {
    if reference_python().is_none() {
        return;
    }
    let (mut live, mut client) = started(2);
    client.insert_hook(PUT, 0, 1, "FAILURE");
    let rest = read_until_event(&mut live.out, "RUN_ENDED");
    assert!(
        !rest.iter().any(|e| e["event"] == "ACTION_STARTED"),
        "the policy was never asked"
    );
    assert!(rest
        .iter()
        .any(|e| e["event"] == "TRANSITION" && e["uid"] == PUT && e["to"] == "FAILURE"));
    assert_eq!(rest.last().expect("end")["status"], "FAILURE");
}

#[test]
fn a_silent_client_loses_its_breakpoints_after_five_seconds() {
    if reference_python().is_none() {
        return;
    }
    let (mut live, mut client) = started(4);
    client.insert_hook(PUT, 0, 0, "SKIPPED");
    let t0 = std::time::Instant::now();
    read_until_event(&mut live.out, "BREAKPOINT_HELD");
    // No request from here on: the hook goes, the run goes on by itself.
    read_until_event(&mut live.out, "BREAKPOINT_RELEASED");
    let waited = t0.elapsed().as_secs_f64();
    assert!(
        (4.5..12.0).contains(&waited),
        "released after {waited:.1} s"
    );
    let rest = read_until_event(&mut live.out, "RUN_ENDED");
    assert_eq!(rest.last().expect("end")["status"], "SUCCESS");
}

/// (uid, status) per transition of a `.btlog`.
fn btlog_transitions(path: &Path) -> Vec<(i64, i64)> {
    let d = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&d[..19], b"BTCPP4-FileLogger2\x01", "{}", path.display());
    let n = i32::from_le_bytes(d[19..23].try_into().expect("4 bytes")) as usize;
    d[31 + n..]
        .chunks(9)
        .map(|r| (i64::from(u16::from_le_bytes([r[6], r[7]])), i64::from(r[8])))
        .collect()
}

#[test]
fn every_run_writes_btcpp_log_files_and_the_database_appends_sessions() {
    let dir = plugin_dir(&["sim-aloha"]);
    let session = sim_aloha_session(dir.path(), "[monitor]\nbtdb = \"runs.db3\"\n");
    let text = std::fs::read_to_string(&session).expect("session");
    std::fs::write(&session, format!("store = \"sessions.sqlite\"\n{text}")).expect("written");
    let store =
        moa_console::session::Store::open(&dir.path().join("sessions.sqlite")).expect("store");
    let id = store.create_session("one strawberry", "").expect("session");
    let tree = dir.path().join("tree.xml");
    std::fs::write(&tree, TREE).expect("tree written");
    let out = console_in(dir.path())
        .arg("exec")
        .arg(&tree)
        .arg("--config")
        .arg(&session)
        .args([
            "--json",
            "--no-record",
            "--runs",
            "2",
            "--btlog",
            "run.btlog",
            "--session",
            &id,
        ])
        .output()
        .expect("console runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The store links each run to its files.
    let linked: Vec<(u32, String, String)> = store
        .recordings(&id)
        .expect("recordings")
        .into_iter()
        .map(|(run, _, kind, path)| {
            let name = Path::new(&path)
                .file_name()
                .expect("a file")
                .to_string_lossy()
                .into_owned();
            (run, kind, name)
        })
        .collect();
    let want = [
        (0, "btlog", "run.btlog"),
        (0, "btdb", "runs.db3"),
        (1, "btlog", "run-1.btlog"),
        (1, "btdb", "runs.db3"),
    ];
    assert_eq!(
        linked,
        want.map(|(r, k, p)| (r, k.to_string(), p.to_string()))
    );
    let db = rusqlite::Connection::open(dir.path().join("runs.db3")).expect("database");
    // The tables as BT.CPP 4.10's SqliteLogger creates them (bt_sqlite_logger.cpp).
    let tables: Vec<String> = db
        .prepare("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")
        .and_then(|mut s| s.query_map([], |r| r.get(0))?.collect())
        .expect("tables");
    assert_eq!(
        tables,
        ["Definitions", "Nodes", "Transitions", "sqlite_sequence"]
    );
    let sessions: Vec<(i64, String)> = db
        .prepare("SELECT session_id, xml_tree FROM Definitions ORDER BY session_id")
        .and_then(|mut s| s.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?.collect())
        .expect("definitions");
    assert_eq!(
        sessions.iter().map(|s| s.0).collect::<Vec<_>>(),
        [1, 2],
        "two runs, appended"
    );
    assert!(sessions[0].1.contains("_uid=\"3\"") && sessions[0].1.contains("<TreeNodesModel>"));
    let paths: Vec<(i64, String)> = db
        .prepare("SELECT node_uid, fullpath FROM Nodes WHERE session_id = 1 ORDER BY node_uid")
        .and_then(|mut s| s.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?.collect())
        .expect("nodes");
    let want = [
        (1, "one_strawberry"),
        (2, "Sleep::2"),
        (3, "put"),
        (4, "AlwaysSuccess::4"),
    ];
    assert_eq!(paths, want.map(|(u, p)| (u, p.to_string())));
    for (k, log) in [(1, "run.btlog"), (2, "run-1.btlog")] {
        let rows: Vec<(i64, i64, i64)> = db
            .prepare("SELECT timestamp, node_uid, state FROM Transitions WHERE session_id = ? ORDER BY timestamp")
            .and_then(|mut s| s.query_map([k], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?.collect())
            .expect("transitions");
        assert!(
            rows.windows(2).all(|w| w[0].0 < w[1].0),
            "timestamps increase strictly"
        );
        let from_db: Vec<(i64, i64)> = rows.iter().map(|r| (r.1, r.2)).collect();
        assert_eq!(
            from_db,
            btlog_transitions(&dir.path().join(log)),
            "run {k}: the database and {log} agree"
        );
        assert!(from_db.contains(&(3, 2)), "run {k}: the action succeeded");
    }
}

#[test]
fn a_log_is_never_written_through_a_link_nor_over_a_file_from_elsewhere() {
    let dir = plugin_dir(&["sim-aloha"]);
    let session = sim_aloha_session(dir.path(), "");
    let tree = dir.path().join("tree.xml");
    std::fs::write(&tree, TREE).expect("tree written");
    let exec = |flags: &[&str]| {
        console_in(dir.path())
            .arg("exec")
            .arg(&tree)
            .arg("--config")
            .arg(&session)
            .args(["--json", "--no-record"])
            .args(flags)
            .output()
            .expect("console runs")
    };
    // Refused before anything moves, in one line naming the file.
    let refused = |flags: &[&str], why: &str| {
        let out = exec(flags);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{flags:?} refused");
        assert_eq!(err.lines().count(), 1, "{flags:?}: one line: {err}");
        assert!(
            err.starts_with("error: ") && err.contains(why),
            "{flags:?}: {err}"
        );
        assert!(
            !String::from_utf8_lossy(&out.stdout).contains("RUN_STARTED"),
            "{flags:?}: nothing ran"
        );
    };
    let ran = |flags: &[&str]| {
        let out = exec(flags);
        assert!(
            out.status.success(),
            "{flags:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let notes = dir.path().join("notes.txt");
    std::fs::write(&notes, "the operator's notes").expect("notes");
    for (link, kind) in [("run.btlog", "--btlog"), ("runs.db3", "--btdb")] {
        std::os::unix::fs::symlink(&notes, dir.path().join(link)).expect("link");
        let why = format!("{link}: a symbolic link; a log is not written through one");
        refused(&[kind, link], &why);
        let told = if kind == "--btlog" {
            "--btlog-overwrite"
        } else {
            "--btdb-append"
        };
        refused(&[kind, link, told], &why);
        std::fs::remove_file(dir.path().join(link)).expect("unlinked");
    }
    assert_eq!(
        std::fs::read_to_string(&notes).expect("notes"),
        "the operator's notes",
        "the link's target is untouched"
    );
    // A file an earlier session wrote: refused unless told.
    ran(&["--btlog", "run.btlog", "--btdb", "runs.db3"]);
    let first = std::fs::read(dir.path().join("run.btlog")).expect("btlog");
    refused(
        &["--btlog", "run.btlog"],
        "run.btlog: already exists; --btlog-overwrite",
    );
    refused(
        &["--btdb", "runs.db3"],
        "runs.db3: already exists; --btdb-append",
    );
    assert_eq!(
        std::fs::read(dir.path().join("run.btlog")).expect("btlog"),
        first
    );
    ran(&[
        "--btlog",
        "run.btlog",
        "--btlog-overwrite",
        "--btdb",
        "runs.db3",
        "--btdb-append",
    ]);
    assert_ne!(
        std::fs::read(dir.path().join("run.btlog")).expect("btlog"),
        first,
        "replaced"
    );
    let db = rusqlite::Connection::open(dir.path().join("runs.db3")).expect("database");
    let sessions: i64 = db
        .query_row("SELECT COUNT(*) FROM Definitions", [], |r| r.get(0))
        .expect("sessions");
    assert_eq!(sessions, 2, "the second session added to the first one's");
}

/// Runs a Python script of tests/btcpp with the reference venv; its JSON out.
fn python_json(py: &Path, script: &str, args: &[String]) -> serde_json::Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("btcpp")
        .join(script);
    let out = Command::new(py)
        .arg(path)
        .args(args)
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "{script}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{script}: {e}"))
}

#[test]
fn foxglove_sees_the_stream_live_and_the_mcap_recording_replays_it() {
    let Some(py) = reference_python() else { return };
    let fox = port(6);
    let mut live = start(
        port(8),
        &[
            "--foxglove",
            &format!("127.0.0.1:{fox}"),
            "--mcap",
            "run.mcap",
        ],
    );
    let client = {
        let py = py.clone();
        std::thread::spawn(move || {
            python_json(&py, "foxglove_client.py", &[fox.to_string(), "20".into()])
        })
    };
    // The whole stream, to the session's last event, as the recording has it.
    let mut events = read_until_event(&mut live.out, "SESSION_ENDED");
    let _ = live.child.wait();
    events.retain(|e| e["event"].is_string());
    let seen = client.join().expect("client");
    let topics: Vec<&str> = seen["channels"]
        .as_array()
        .expect("channels")
        .iter()
        .filter_map(|t| t.as_str())
        .collect();
    for t in [
        "/moa/stream",
        "/moa/tree",
        "/moa/actions",
        "/moa/joints",
        "/moa/targets",
        "/moa/camera/cam_high",
    ] {
        assert!(topics.contains(&t), "{t} advertised: {topics:?}");
    }
    let msgs = seen["messages"].as_array().expect("messages");
    // The same transitions at the same moments: Foxglove's /moa/tree is the
    // stream's tail from when the client subscribed.
    let tree_fox: Vec<&serde_json::Value> = msgs
        .iter()
        .filter(|m| m["topic"] == "/moa/tree")
        .map(|m| &m["json"])
        .collect();
    let tree_ours: Vec<&serde_json::Value> = events
        .iter()
        .filter(|e| e["event"] == "TRANSITION")
        .collect();
    assert!(!tree_fox.is_empty(), "transitions reached Foxglove");
    assert_eq!(
        tree_fox[..],
        tree_ours[tree_ours.len() - tree_fox.len()..],
        "the same transitions, in order"
    );
    for cam in ["cam_high", "cam_left_wrist", "cam_right_wrist"] {
        let topic = format!("/moa/camera/{cam}");
        assert!(
            msgs.iter()
                .any(|m| m["topic"] == topic.as_str() && m["bytes"].as_u64() > Some(100)),
            "frames of every camera came: {topic}"
        );
    }
    assert!(msgs
        .iter()
        .any(|m| m["topic"] == "/moa/joints" && m["json"]["position"].is_object()));
    // The recording, read by Foxglove's own reader: indexed, chunked, typed.
    let mcap = live._dir.path().join("run.mcap");
    let rec = python_json(&py, "mcap_reader.py", &[mcap.display().to_string()]);
    assert_eq!(rec["indexed"], true, "{rec}");
    assert_eq!(
        rec["schemas"]["/moa/camera/cam_high"],
        "foxglove.CompressedImage"
    );
    let stream: Vec<serde_json::Value> = rec["stream"]
        .as_array()
        .expect("stream")
        .iter()
        .map(|l| serde_json::from_str(l.as_str().expect("line")).expect("json line"))
        .collect();
    let kinds = |v: &[serde_json::Value]| {
        v.iter()
            .filter_map(|e| e["event"].as_str().map(str::to_string))
            .collect::<Vec<_>>()
    };
    assert_eq!(
        kinds(&stream),
        kinds(&events),
        "the recording holds the whole stream"
    );
    // And `replay` reads it back as it reads a JSON-lines stream.
    let out = Command::new(built("moa-console"))
        .arg("replay")
        .arg(&mcap)
        .arg("--json")
        .output()
        .expect("replay runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let replayed: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect();
    assert_eq!(kinds(&replayed), kinds(&stream));
    // The picture for a report: the recorded statuses at a moment of the run,
    // while the sleep ran (RUNNING) and at the end.
    let tree = live._dir.path().join("tree.xml");
    let picture = |at: &str| {
        let out = Command::new(built("moa-console"))
            .args(["bt", "render"])
            .arg(&tree)
            .arg("--trace")
            .arg(&mcap)
            .args(["--svg", "--at-time", at])
            .output()
            .expect("bt render runs");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).expect("utf-8")
    };
    let early = picture("0.5");
    assert_eq!(early.matches("<rect").count(), 4);
    assert!(early.contains("Sleep 1500 ms · RUNNING"), "{early}");
    assert!(picture("100").contains("put (PutOneStrawberryInBlender) · was SUCCESS"));
}

// Issue 36: what a local peer can do through Groot2's ports.

/// TREE with a sleep long enough for a test's hostile clients to finish
/// before the run ends (the console exits then, which would close them too).
fn slow_tree(ms: u32) -> String {
    TREE.replace("msec=\"1500\"", &format!("msec=\"{ms}\""))
}

/// `lid_closed` does not hold on the sim's table (the lid is off): the run
/// fails there, unless a hook forges the condition.
const GUARDED: &str = r#"<root BTCPP_format="4" main_tree_to_execute="T">
  <BehaviorTree ID="T">
    <Sequence name="guarded">
      <Sleep msec="1500"/>
      <Condition ID="IsBlenderLidClosed" name="lid_closed"/>
      <PutOneStrawberryInBlender name="put"/>
    </Sequence>
  </BehaviorTree>
</root>"#;
const LID: u32 = 3;

/// The TCP ports process `pid` listens on: its sockets' inodes in
/// /proc/net/tcp and tcp6 in state LISTEN (0A).
fn listening_ports(pid: u32) -> std::collections::BTreeSet<u16> {
    let inodes: std::collections::HashSet<String> = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .expect("the console's fds")
        .filter_map(|e| std::fs::read_link(e.ok()?.path()).ok())
        .filter_map(|l| {
            let l = l.to_string_lossy().into_owned();
            Some(l.strip_prefix("socket:[")?.strip_suffix(']')?.to_string())
        })
        .collect();
    let mut ports = std::collections::BTreeSet::new();
    for table in ["/proc/net/tcp", "/proc/net/tcp6"] {
        let Ok(text) = std::fs::read_to_string(table) else {
            continue;
        };
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split_whitespace().collect();
            if f.len() > 9 && f[3] == "0A" && inodes.contains(f[9]) {
                let port = f[1].rsplit(':').next().map(|p| u16::from_str_radix(p, 16));
                if let Some(Ok(port)) = port {
                    ports.insert(port);
                }
            }
        }
    }
    ports
}

/// Resident memory of process `pid`, kB.
fn rss_kb(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("status");
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .expect("VmRSS")
}

/// Reads until the peer closes (EOF or reset): true if it did within 10 s.
fn closed_by_peer(s: &mut std::net::TcpStream) -> bool {
    s.set_read_timeout(Some(std::time::Duration::from_secs(10)))
        .expect("timeout");
    let mut buf = [0u8; 65536];
    loop {
        match s.read(&mut buf) {
            Ok(0) => return true,
            Ok(_) => {}
            Err(e) => {
                return !matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                )
            }
        }
    }
}

/// The console is still running and serves a new Groot2 client.
fn still_serving(live: &mut Live) {
    assert!(
        live.child.try_wait().expect("child").is_none(),
        "the console is still running"
    );
    let mut client = Client::connect(live.port);
    assert_eq!(client.ask(b'S', None).len(), 2, "a new client is served");
}

#[test]
fn only_the_ports_asked_for_listen_and_a_huge_frame_on_any_drops_that_client_only() {
    let mut live = launch(port(10), &slow_tree(4000), "", &[], true);
    read_until_event(&mut live.out, "RUN_STARTED");
    let ports = listening_ports(live.child.id());
    // Straight after the greeting, a frame that says it is 2^62 bytes long.
    let mut hostile = raw::greeting();
    hostile.push(raw::COMMAND | raw::LONG);
    hostile.extend_from_slice(&(1u64 << 62).to_be_bytes());
    for &p in &ports {
        let mut s = std::net::TcpStream::connect(("127.0.0.1", p)).expect("connects");
        s.write_all(&hostile).expect("sent");
        assert!(closed_by_peer(&mut s), "port {p} closed the hostile client");
    }
    still_serving(&mut live);
    assert_eq!(
        ports,
        [live.port, live.port + 1].into(),
        "the console listens on the Groot2 ports it was given, and no other"
    );
    let rest = read_until_event(&mut live.out, "RUN_ENDED");
    assert_eq!(rest.last().expect("end")["status"], "SUCCESS");
}

#[test]
fn a_client_past_a_message_or_subscription_bound_loses_its_connection_and_the_run_goes_on() {
    let mut live = launch(port(12), &slow_tree(5000), "", &[], true);
    read_until_event(&mut live.out, "RUN_STARTED");
    let pid = live.child.id();
    let rss0 = rss_kb(pid);
    const LIMIT: usize = 64 << 20;
    // A message that never ends: 128 KiB frames, each flagged MORE.
    let mut req = raw::connect(live.port, "REQ");
    let big = raw::frame(raw::MORE, &vec![b'x'; 128 << 10]);
    let sent = raw::write_until_closed(&mut req, &big, LIMIT);
    assert!(
        sent.is_some(),
        "64 MiB of one message were taken without a close"
    );
    // A message of ever more parts: empty frames flagged MORE.
    let mut req = raw::connect(live.port, "REQ");
    let tiny = raw::frame(raw::MORE, b"").repeat(4096);
    let sent = raw::write_until_closed(&mut req, &tiny, 16 << 20);
    assert!(
        sent.is_some(),
        "8 million parts of one message were taken without a close"
    );
    // Subscriptions on the publisher: a long one, then ever more short ones.
    let mut sub = raw::connect(live.port + 1, "SUB");
    let mut topic = vec![1u8];
    topic.resize(200 << 10, b't');
    let sent = raw::write_until_closed(&mut sub, &raw::frame(0, &topic), LIMIT);
    assert!(
        sent.is_some(),
        "64 MiB of subscriptions were taken without a close"
    );
    let mut sub = raw::connect(live.port + 1, "SUB");
    let mut closed = false;
    for batch in 0..1000u32 {
        let many: Vec<u8> = (0..100u32)
            .flat_map(|k| {
                let mut t = vec![1u8];
                t.extend(format!("{batch:06}-{k:04}-{}", "s".repeat(180)).into_bytes());
                raw::frame(0, &t)
            })
            .collect();
        if sub.write_all(&many).is_err() {
            closed = true;
            break;
        }
    }
    assert!(closed, "100,000 subscriptions were taken without a close");
    let rss1 = rss_kb(pid);
    assert!(
        rss1 < rss0 + 32 * 1024,
        "the console's memory went from {rss0} kB to {rss1} kB"
    );
    still_serving(&mut live);
    let rest = read_until_event(&mut live.out, "RUN_ENDED");
    assert_eq!(rest.last().expect("end")["status"], "SUCCESS");
}

/// A lid check re-ticked for two seconds (a ReactiveSequence beside a
/// Sleep), two seconds in, then a long Sleep.
const RECHECKED: &str = r#"<root BTCPP_format="4" main_tree_to_execute="T">
  <BehaviorTree ID="T">
    <Sequence>
      <Sleep msec="2000"/>
      <ReactiveSequence>
        <Condition ID="IsBlenderLidClosed" name="lid_closed"/>
        <Sleep msec="2000"/>
      </ReactiveSequence>
      <Sleep msec="8000"/>
    </Sequence>
  </BehaviorTree>
</root>"#;
const RECHECKED_LID: u32 = 4;

/// A peer that pipelines requests without reading its replies: the operator's
/// Groot2 client is answered all along, and the replace hook it inserted
/// during the flood neither expires nor lets a tick through (every tick of
/// the lid check is replaced and counted; the checker is never asked).
#[test]
fn a_client_that_pipelines_requests_without_reading_stalls_no_other_client() {
    let mut live = launch(port(14), RECHECKED, "", &["--groot2-hooks"], true);
    let mut seen = read_until_event(&mut live.out, "RUN_STARTED");
    let t0 = std::time::Instant::now();
    let mut pipeliner = raw::connect(live.port, "REQ");
    let requests = raw::request(&[&[2, b'T', 1, 0, 0, 0]]).repeat(1000);
    let flood =
        std::thread::spawn(move || raw::write_until_closed(&mut pipeliner, &requests, 256 << 20));
    std::thread::sleep(std::time::Duration::from_millis(300));
    // Groot2 polls as usual: every request is answered (within 5 s, or the
    // client panics), the operator's hook inserted among them.
    let mut client = Client::connect(live.port);
    assert_eq!(
        client.insert_hook(RECHECKED_LID, 0, 1, "SUCCESS").len(),
        1,
        "the operator's hook is set during the flood"
    );
    // Until the flood is over and the lid's section is done (4 s in).
    while !flood.is_finished() || t0.elapsed() < std::time::Duration::from_millis(4500) {
        assert_eq!(client.ask(b'S', None).len(), 2, "STATUS answered");
        assert!(t0.elapsed().as_secs() < 60, "the flood never ended");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let dropped = flood.join().expect("flood thread");
    assert!(
        dropped.is_some(),
        "the client that did not read its replies kept its connection"
    );
    let hooks = String::from_utf8_lossy(&client.ask(b'D', None)[1]).into_owned();
    assert!(
        hooks.contains(&format!("\"uid\":{RECHECKED_LID}")),
        "the operator's hook is still there: {hooks}"
    );
    still_serving(&mut live);
    seen.extend(read_until_event(&mut live.out, "RUN_ENDED"));
    let replaced: u64 = seen
        .iter()
        .filter(|e| e["event"] == "HOOK_APPLIED" && e["uid"] == RECHECKED_LID)
        .map(|e| e["times"].as_u64().unwrap_or(1))
        .sum();
    assert!(
        replaced >= 10,
        "two seconds of lid checks were replaced and counted: {replaced}"
    );
    assert!(
        !seen
            .iter()
            .any(|e| e["event"] == "VERDICT" && e["uid"] == RECHECKED_LID),
        "no tick of the lid check got past the hook: it never expired"
    );
    assert_eq!(seen.last().expect("end")["status"], "SUCCESS");
}

/// A key the session names by environment variable, put on the blackboard by
/// a script (built from two halves, so that the tree's text does not hold it,
/// as a plugin's output would): the Groot2 client's blackboard dump shows
/// `[redacted]` where it was.
#[test]
fn a_secret_written_on_the_blackboard_never_reaches_a_groot2_client() {
    const KEY: &str = "sk-live-GROOT2KEY-3e9d1a";
    let tree = r#"<root BTCPP_format="4" main_tree_to_execute="T">
  <BehaviorTree ID="T">
    <Sequence>
      <Script code="token := 'Bearer sk-live-' .. 'GROOT2KEY-3e9d1a'"/>
      <Sleep msec="4000"/>
    </Sequence>
  </BehaviorTree>
</root>"#;
    let keyed = "[models.unused]\nprovider = \"openai\"\nbase_url = \"http://127.0.0.1:9/v1\"\nmodel = \"m\"\napi_key_env = \"MOA_TEST_GROOT2_KEY\"\n";
    let mut live = launch_env(
        port(26),
        tree,
        keyed,
        &[],
        true,
        &[("MOA_TEST_GROOT2_KEY", KEY)],
    );
    read_until_event(&mut live.out, "RUN_STARTED");
    let mut client = Client::connect(live.port);
    let has = |hay: &[u8], needle: &str| hay.windows(needle.len()).any(|w| w == needle.as_bytes());
    let t0 = std::time::Instant::now();
    let dump = loop {
        let r = client.ask(b'B', Some(b"T"));
        assert!(
            r.iter().all(|f| !has(f, KEY)),
            "the key reached a Groot2 client"
        );
        if r.get(1).is_some_and(|f| has(f, "token")) {
            break r[1].clone();
        }
        assert!(
            t0.elapsed().as_secs() < 20,
            "the script's entry never showed"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    assert!(
        has(&dump, "Bearer [redacted]"),
        "{}",
        String::from_utf8_lossy(&dump)
    );
    let rest = read_until_event(&mut live.out, "RUN_ENDED");
    assert_eq!(rest.last().expect("end")["status"], "SUCCESS");
}

/// Hooks from every leaf of a run: an error reply for each, saying how to
/// turn them on, and the run is what the robot and the checker made of it.
#[test]
fn without_groot2_hooks_a_client_can_neither_forge_a_condition_nor_hold_the_robot() {
    let mut live = launch(port(16), GUARDED, "", &[], true);
    read_until_event(&mut live.out, "RUN_STARTED");
    let mut client = Client::connect(live.port);
    for (uid, mode, status) in [
        (2, 1, "SUCCESS"),
        (LID, 1, "SUCCESS"),
        (4, 1, "SUCCESS"),
        (4, 0, "SKIPPED"),
    ] {
        let r = client.insert_hook(uid, 0, mode, status);
        let said = String::from_utf8_lossy(r.get(1).map_or(&[][..], |f| f));
        assert!(
            r[0] == b"error" && said.contains("--groot2-hooks") && said.contains("groot2_hooks"),
            "HOOK_INSERT on uid {uid} refused, saying how to enable hooks: {r:?}"
        );
    }
    assert_eq!(client.ask(b'D', None)[1], b"[]", "no hook is set");
    let rest = read_until_event(&mut live.out, "RUN_ENDED");
    assert!(
        rest.iter()
            .any(|e| e["event"] == "VERDICT" && e["uid"] == LID && e["verdict"] == "does not hold"),
        "the checker judged the lid"
    );
    assert!(
        !rest.iter().any(|e| e["event"]
            .as_str()
            .is_some_and(|n| n.starts_with("HOOK") || n.starts_with("BREAKPOINT"))),
        "no hook acted"
    );
    assert_eq!(rest.last().expect("end")["status"], "FAILURE");
}

#[test]
fn with_groot2_hooks_each_hook_and_each_result_it_replaced_is_in_the_stream() {
    let mut live = launch(port(18), GUARDED, "", &["--groot2-hooks"], true);
    let mut seen = read_until_event(&mut live.out, "RUN_STARTED");
    let mut client = Client::connect(live.port);
    assert_eq!(client.insert_hook(LID, 0, 1, "SUCCESS").len(), 1, "set");
    seen.extend(read_until_event(&mut live.out, "RUN_ENDED"));
    let on = seen
        .iter()
        .find(|e| e["event"] == "MONITOR_HOOKS")
        .expect("MONITOR_HOOKS says a monitor may change results");
    assert_eq!(on["by"], "Groot2");
    let at = |name: &str| {
        seen.iter()
            .position(|e| e["event"] == name && e["uid"] == LID)
            .unwrap_or_else(|| panic!("no {name} for the lid: {seen:?}"))
    };
    let (set, applied) = (&seen[at("HOOK_SET")], &seen[at("HOOK_APPLIED")]);
    for e in [set, applied] {
        assert_eq!(
            (&e["id"], &e["kind"], &e["status"], &e["by"]),
            (
                &"IsBlenderLidClosed".into(),
                &"replace".into(),
                &"SUCCESS".into(),
                &"Groot2".into()
            ),
            "{e}"
        );
    }
    assert!(at("HOOK_SET") < at("HOOK_APPLIED"));
    assert!(
        !seen
            .iter()
            .any(|e| e["event"] == "VERDICT" && e["uid"] == LID),
        "the checker was not asked"
    );
    assert!(seen
        .iter()
        .any(|e| e["event"] == "ACTION_STARTED" && e["uid"] == 4));
    assert_eq!(seen.last().expect("end")["status"], "SUCCESS");
}

#[test]
fn the_closing_table_says_which_results_a_groot2_hook_replaced() {
    let mut live = launch(port(20), GUARDED, "", &["--groot2-hooks"], false);
    let mut client = Client::connect(live.port);
    // The readable trace has no RUN_STARTED to wait for: the served tree says
    // the run's tree is up.
    let t0 = std::time::Instant::now();
    while !String::from_utf8_lossy(client.ask(b'T', None).get(1).map_or(&[][..], |f| f))
        .contains("_uid=\"3\"")
    {
        assert!(
            t0.elapsed().as_secs() < 30,
            "the run's tree was never served"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert_eq!(client.insert_hook(LID, 0, 1, "SUCCESS").len(), 1, "set");
    let mut text = String::new();
    live.out.read_to_string(&mut text).expect("stdout");
    assert!(
        text.contains("lid_closed: result replaced by a Groot2 hook 1 time"),
        "{text}"
    );
}

#[test]
fn a_groot2_breakpoint_holds_the_robot_no_longer_than_groot2_hold_s() {
    let mut live = launch(
        port(22),
        TREE,
        "[monitor]\ngroot2_hold_s = 2\n",
        &["--groot2-hooks"],
        true,
    );
    read_until_event(&mut live.out, "RUN_STARTED");
    let mut client = Client::connect(live.port);
    client.insert_hook(PUT, 0, 0, "SKIPPED");
    let held = read_until_event(&mut live.out, "BREAKPOINT_HELD")
        .pop()
        .expect("held");
    // The client keeps polling, as Groot2 does: only the bound lets go.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let polling = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                client.ask(b'S', None);
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
        })
    };
    let mut rest = read_until_event(&mut live.out, "BREAKPOINT_RELEASED");
    let released = rest.last().expect("released").clone();
    let why = released["why"].as_str().unwrap_or_default();
    assert!(why.contains("groot2_hold_s"), "{released}");
    let dt = released["t"].as_f64().expect("t") - held["t"].as_f64().expect("t");
    assert!(
        (1.99..2.1).contains(&dt),
        "held {dt:.2} s of the run's clock"
    );
    rest.extend(read_until_event(&mut live.out, "RUN_ENDED"));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    polling.join().expect("poller");
    assert!(rest
        .iter()
        .any(|e| e["event"] == "HOOK_REMOVED" && e["uid"] == PUT));
    assert!(rest
        .iter()
        .any(|e| e["event"] == "ACTION_STARTED" && e["uid"] == PUT));
    assert_eq!(rest.last().expect("end")["status"], "SUCCESS");
}

/// A monitor's hook that holds `uid` before its tick until the console lets go.
struct HoldUntilLetGo {
    uid: u32,
    let_go: std::sync::Mutex<Vec<String>>,
}

impl moa_console::bt::engine::TickHooks for HoldUntilLetGo {
    fn armed(&self) -> bool {
        true
    }
    fn before(&self, uid: u32) -> moa_console::bt::engine::HookVerdict {
        use moa_console::bt::engine::HookVerdict;
        if uid == self.uid && self.let_go.lock().expect("lock").is_empty() {
            HookVerdict::Hold
        } else {
            HookVerdict::Go
        }
    }
    fn after(
        &self,
        _: u32,
        _: moa_console::bt::engine::Status,
    ) -> moa_console::bt::engine::HookVerdict {
        moa_console::bt::engine::HookVerdict::Go
    }
    fn release_hold(&self, uid: u32, why: &str) {
        if uid == self.uid {
            self.let_go.lock().expect("lock").push(why.to_string());
        }
    }
}

#[test]
fn a_breakpoint_before_an_action_is_let_go_once_the_actions_budget_is_spent() {
    use moa_console::exec::{Executor, StopHandle};
    let dir = plugin_dir(&["sim-aloha"]);
    let session = sim_aloha_session(dir.path(), "");
    let text = std::fs::read_to_string(&session).expect("session").replace(
        "instruction = \"put one strawberry in the blender\"",
        "instruction = \"put one strawberry in the blender\"\nbudget_s = 4",
    );
    std::fs::write(&session, text).expect("session written");
    let config = moa_console::session::config::SessionConfig::load(&session).expect("config");
    let doc = moa_console::bt::parse_document(TREE, "tree.xml").expect("tree");
    let registry = moa_console::plugins::load_dirs(&config.plugin_dirs);
    let mut ex = Executor::prepare(
        &doc,
        &config.bindings,
        &registry,
        0,
        moa_console::exec::TimeScale::SIMULATED,
    )
    .expect("prepared");
    let hooks = std::sync::Arc::new(HoldUntilLetGo {
        uid: PUT,
        let_go: Default::default(),
    });
    ex.set_hooks(
        "a monitor",
        hooks.clone(),
        std::time::Duration::from_secs(60),
    );
    let mut events = Vec::new();
    ex.run(&registry, &StopHandle::new(), &mut |e| {
        events.push(serde_json::to_value(&e).expect("json"))
    })
    .expect("runs");
    let find = |name: &str| {
        events
            .iter()
            .position(|e| e["event"] == name)
            .unwrap_or_else(|| panic!("no {name}: {events:?}"))
    };
    assert_eq!(events[find("MONITOR_HOOKS")]["by"], "a monitor");
    let (held, released) = (
        &events[find("BREAKPOINT_HELD")],
        &events[find("BREAKPOINT_RELEASED")],
    );
    let why = released["why"].as_str().expect("why");
    assert!(why.contains("the action's budget"), "{released}");
    assert_eq!(
        *hooks.let_go.lock().expect("lock"),
        [why],
        "the hooks were told"
    );
    let dt = released["t"].as_f64().expect("t") - held["t"].as_f64().expect("t");
    assert!(
        (4.0..4.05).contains(&dt),
        "held {dt:.2} s of the run's clock"
    );
    assert!(find("ACTION_STARTED") > find("BREAKPOINT_RELEASED"));
    assert_eq!(events.last().expect("end")["status"], "SUCCESS");
}

/// A run watched by Foxglove only, its tree sleeping `sleep_ms` first.
fn launch_foxglove(fox: u16, sleep_ms: u32) -> Live {
    let dir = plugin_dir(&["sim-aloha"]);
    let session = sim_aloha_session(dir.path(), "");
    let text = std::fs::read_to_string(&session).expect("session").replace(
        "PutOneStrawberryInBlender = 0.3",
        "PutOneStrawberryInBlender = 1.0",
    );
    std::fs::write(&session, text).expect("session written");
    let tree = dir.path().join("tree.xml");
    let xml = TREE.replace("msec=\"1500\"", &format!("msec=\"{sleep_ms}\""));
    std::fs::write(&tree, xml).expect("tree written");
    let mut child = console_in(dir.path())
        .arg("exec")
        .arg(&tree)
        .arg("--config")
        .arg(&session)
        .args(["--json", "--speed", "1", "--no-record", "--foxglove"])
        .arg(format!("127.0.0.1:{fox}"))
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("console starts");
    let out = BufReader::new(child.stdout.take().expect("stdout"));
    Live {
        child,
        out,
        _dir: dir,
        port: fox,
    }
}

/// A raw WebSocket upgrade to Foxglove's subprotocol: the connection and the
/// status line of the answer.
fn upgrade(port: u16) -> (std::net::TcpStream, String) {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).expect("connects");
    s.set_read_timeout(Some(std::time::Duration::from_secs(10)))
        .expect("timeout");
    let request = format!(
        "GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n\
         Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
         Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
    );
    // A client refused at once may find the connection closed as it writes;
    // the refusal is there to read all the same.
    let _ = s.write_all(request.as_bytes());
    let mut head = Vec::new();
    let mut b = [0u8; 1];
    while !head.ends_with(b"\r\n\r\n") {
        match s.read(&mut b) {
            Ok(1) => head.push(b[0]),
            _ => break,
        }
    }
    let status = String::from_utf8_lossy(&head)
        .lines()
        .next()
        .unwrap_or_default()
        .to_string();
    (s, status)
}

/// One message that never ends: a binary frame, then continuation frames,
/// none of them final, 64 KiB each (masked, 64-bit lengths), up to `total`
/// bytes. What was sent before the connection broke.
fn unfinished_message(s: &mut std::net::TcpStream, total: usize) -> usize {
    use std::io::Write;
    const CHUNK: usize = 64 << 10;
    s.set_write_timeout(Some(std::time::Duration::from_secs(30)))
        .expect("timeout");
    let mut sent = 0;
    while sent < total {
        let opcode = if sent == 0 { 0x02 } else { 0x00 };
        let mut frame = vec![opcode, 0x80 | 127];
        frame.extend_from_slice(&(CHUNK as u64).to_be_bytes());
        frame.extend_from_slice(&[0, 0, 0, 0]);
        frame.resize(frame.len() + CHUNK, b'x');
        match s.write_all(&frame) {
            Ok(()) => sent += CHUNK,
            Err(e) => {
                assert!(
                    !matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ),
                    "stalled, not closed, after {sent} bytes"
                );
                break;
            }
        }
    }
    sent
}

/// The resident memory of process `pid`, in bytes.
fn resident(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("status");
    let kb: u64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .expect("VmRSS");
    kb * 1024
}

/// The loopback ports process `pid` listens on (its sockets in /proc/net/tcp).
fn loopback_listeners(pid: u32) -> Vec<u16> {
    let inodes: std::collections::HashSet<String> = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .expect("fds")
        .filter_map(|e| std::fs::read_link(e.ok()?.path()).ok())
        .filter_map(|l| {
            let l = l.to_string_lossy().into_owned();
            Some(l.strip_prefix("socket:[")?.strip_suffix(']')?.to_string())
        })
        .collect();
    let table = std::fs::read_to_string(format!("/proc/{pid}/net/tcp")).expect("tcp table");
    table
        .lines()
        .skip(1)
        .filter_map(|row| {
            let f: Vec<&str> = row.split_whitespace().collect();
            let (ip, port) = f.get(1)?.split_once(':')?;
            let listening = f.get(3) == Some(&"0A") && ip == "0100007F";
            (listening && inodes.contains(*f.get(9)?))
                .then(|| u16::from_str_radix(port, 16).ok())?
        })
        .collect()
}

#[test]
fn foxglove_clients_over_their_bounds_are_cut_and_the_run_goes_on() {
    let Some(py) = reference_python() else { return };
    let fox = port(24);
    let mut live = launch_foxglove(fox, 6000);
    read_until_event(&mut live.out, "RUN_STARTED");
    let pid = live.child.id();
    // A well-behaved client, connected first, watches the run to its end.
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("btcpp/foxglove_client.py");
    let mut watcher = Command::new(&py)
        .arg(script)
        .args([fox.to_string(), "30".into()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python runs");
    let mut said = String::new();
    std::io::BufRead::read_line(
        &mut BufReader::new(watcher.stderr.as_mut().expect("stderr")),
        &mut said,
    )
    .expect("the client says");
    assert_eq!(said.trim(), "connected");
    let before = resident(pid);
    // Twelve clients at once, each 32 MiB of one message that never ends:
    // each is cut after the bound (1 MiB), so its writes fail.
    const TOTAL: usize = 32 << 20;
    let floods: Vec<_> = (0..12)
        .map(|_| {
            std::thread::spawn(move || {
                let (mut s, status) = upgrade(fox);
                assert!(status.starts_with("HTTP/1.1 101"), "upgraded: {status}");
                let sent = unfinished_message(&mut s, TOTAL);
                (s, sent)
            })
        })
        .collect();
    let floods: Vec<_> = floods
        .into_iter()
        .map(|t| t.join().expect("flood"))
        .collect();
    let grown = resident(pid).saturating_sub(before);
    for (_, sent) in &floods {
        assert!(*sent < TOTAL, "cut: {sent} bytes went");
    }
    assert!(
        grown < 64 << 20,
        "12 unfinished messages grew the console by {} MiB",
        grown >> 20
    );
    drop(floods);
    // An upgrade request that does not end within 16 KiB is cut.
    {
        use std::io::{Read, Write};
        let mut s = std::net::TcpStream::connect(("127.0.0.1", fox)).expect("connects");
        s.set_read_timeout(Some(std::time::Duration::from_secs(10)))
            .expect("timeout");
        let mut request = b"GET / HTTP/1.1\r\n".to_vec();
        while request.len() <= 16 << 10 {
            request.extend_from_slice(b"X-Padding: aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa\r\n");
        }
        let _ = s.write_all(&request);
        let mut answer = Vec::new();
        if let Err(e) = s.read_to_end(&mut answer) {
            assert_eq!(e.kind(), std::io::ErrorKind::ConnectionReset, "cut: {e}");
        }
        assert!(
            answer.is_empty(),
            "no answer: {}",
            String::from_utf8_lossy(&answer)
        );
    }
    // At most 16 clients at once (the watcher is one): more are answered 503.
    let crowd: Vec<_> = (0..20).map(|_| upgrade(fox)).collect();
    let upgraded = crowd
        .iter()
        .filter(|c| c.1.starts_with("HTTP/1.1 101"))
        .count();
    let busy = crowd
        .iter()
        .filter(|c| c.1.starts_with("HTTP/1.1 503"))
        .count();
    assert!(
        upgraded <= 15 && upgraded + busy == 20,
        "{upgraded} upgraded, {busy} refused"
    );
    drop(crowd);
    // The server's own port takes no one but the guard.
    let inner: Vec<u16> = loopback_listeners(pid)
        .into_iter()
        .filter(|p| *p != fox)
        .collect();
    assert!(!inner.is_empty(), "the server listens behind its guard");
    for p in inner {
        let to = std::net::SocketAddr::from(([127, 0, 0, 1], p));
        assert!(
            std::net::TcpStream::connect_timeout(&to, std::time::Duration::from_secs(2)).is_err(),
            "{to} takes a client past the guard"
        );
    }
    // The run went on, and so did the watcher: it saw the action start, after
    // the attacks. (The end of a session may close it before the last events
    // reach it: the SDK's stop drops what is still queued.)
    let rest = read_until_event(&mut live.out, "RUN_ENDED");
    assert_eq!(rest.last().expect("end")["status"], "SUCCESS");
    let seen = watcher.wait_with_output().expect("watcher ends");
    assert!(
        seen.status.success(),
        "the watcher: {}",
        String::from_utf8_lossy(&seen.stderr)
    );
    let seen: serde_json::Value = serde_json::from_slice(&seen.stdout).expect("json");
    assert!(
        seen["messages"]
            .as_array()
            .expect("messages")
            .iter()
            .any(|m| m["json"]["event"] == "ACTION_STARTED" && m["json"]["uid"] == PUT),
        "the watcher saw the action start"
    );
}
