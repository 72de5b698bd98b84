//! `moa-console replay` of BT.CPP's own log files: a tree run by BT.CPP
//! (behaviortreepy) with its FileLogger2 replays as the (uid, status) sequence
//! the logger recorded, at its times, and so does the same run in SqliteLogger's
//! tables; our own `exec --btlog/--btdb` files replay as the run's stream gave
//! them; hostile files are one-line errors naming the file and where. MCAP
//! recordings the `mcap` package packed with zstd or lz4 replay as unpacked.

use moa_e2e_tests::{
    console_in, json_lines, plugin_dir, reference_python, run_driver, sim_aloha_session, ACTIONS,
    CONDITIONS,
};
use std::path::Path;

const TREE: &str = r#"<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="seq">
      <Script code="count := 2"/>
      <SubTree ID="Go"/>
      <Fallback>
        <C0/>
        <A1 name="grab"/>
      </Fallback>
      <Inverter><AlwaysFailure/></Inverter>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="Go">
    <RetryUntilSuccessful num_attempts="3"><A0/></RetryUntilSuccessful>
  </BehaviorTree>
</root>"#;

const CODES: [&str; 5] = ["IDLE", "RUNNING", "SUCCESS", "FAILURE", "SKIPPED"];

#[derive(serde::Deserialize)]
struct Recorded {
    transitions: Vec<(u32, u8)>,
    offsets_us: Vec<u64>,
}

/// `replay FILE --json`: each TRANSITION's (uid, status code) and time.
fn replayed_json(dir: &Path, file: &Path) -> (Vec<(u32, u8)>, Vec<f64>, Vec<serde_json::Value>) {
    let out = console_in(dir)
        .arg("replay")
        .arg(file)
        .arg("--json")
        .output()
        .expect("replay runs");
    assert!(
        out.status.success(),
        "{}: {}",
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let events = json_lines(&out.stdout);
    assert_eq!(events[0]["event"], "STREAM", "a stream's header first");
    let transitions: Vec<&serde_json::Value> = events
        .iter()
        .filter(|e| e["event"] == "TRANSITION")
        .collect();
    let pairs = transitions
        .iter()
        .map(|e| {
            let to = CODES.iter().position(|c| e["to"] == *c).expect("a status");
            (e["uid"].as_u64().expect("uid") as u32, to as u8)
        })
        .collect();
    let times = transitions
        .iter()
        .map(|e| e["t"].as_f64().expect("t"))
        .collect();
    (pairs, times, events)
}

/// `replay FILE` printed (stdout is not a terminal): each transition line's
/// (uid, status code).
fn replayed_readable(dir: &Path, file: &Path) -> (Vec<(u32, u8)>, String) {
    let out = console_in(dir)
        .arg("replay")
        .arg(file)
        .output()
        .expect("replay runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let pairs = text
        .lines()
        .filter_map(|l| {
            let rest = l.split_once("s  uid ")?.1.trim_start();
            let uid = rest.split_whitespace().next()?.parse().ok()?;
            let to = l.rsplit(' ').next()?;
            Some((uid, CODES.iter().position(|c| *c == to)? as u8))
        })
        .collect();
    (pairs, text)
}

/// The replay's one error line, its exit status not success.
fn replay_error(dir: &Path, file: &Path) -> String {
    let out = console_in(dir)
        .arg("replay")
        .arg(file)
        .output()
        .expect("replay runs");
    assert!(!out.status.success(), "{}: replayed", file.display());
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(
        err.starts_with(&format!("error: {}", file.display())),
        "names the file: {err}"
    );
    assert!(out.stdout.is_empty(), "nothing printed before the error");
    err
}

#[test]
fn btcpp_file_logger_and_sqlite_tables_replay_as_recorded() {
    let Some(py) = reference_python() else { return };
    let dir = tempfile::tempdir().expect("temp dir");
    let (btlog, db3) = (dir.path().join("ref.btlog"), dir.path().join("ref.db3"));
    let request = serde_json::json!({
        "actions": ACTIONS, "conditions": CONDITIONS, "xml": TREE, "ticks": 30,
        "scripts": {"5": ["R", "F", "R", "S"], "7": ["F"], "8": ["R", "R", "S"]},
        "btlog": btlog, "db3": db3,
    });
    let theirs: Recorded = run_driver(&py, "btcpp/log_driver.py", &request);
    assert!(
        theirs.transitions.len() > 20,
        "a run with retries and RUNNING leaves"
    );
    assert!(theirs.transitions.contains(&(5, 1)), "A0 ran");

    let (pairs, times, events) = replayed_json(dir.path(), &btlog);
    assert_eq!(pairs, theirs.transitions, "the .btlog's transitions");
    for (t, us) in times.iter().zip(&theirs.offsets_us) {
        assert!((t - *us as f64 / 1e6).abs() < 1e-9, "{t} s for {us} µs");
    }
    let nodes = &events[1]["nodes"];
    assert_eq!(events[1]["event"], "RUN_STARTED");
    let ids: Vec<(u64, &str, &str)> = nodes
        .as_array()
        .expect("nodes")
        .iter()
        .map(|n| {
            (
                n["uid"].as_u64().unwrap(),
                n["id"].as_str().unwrap(),
                n["kind"].as_str().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        ids,
        [
            (1, "Sequence", "control"),
            (2, "Script", "action"),
            (3, "Go", "subtree"),
            (4, "RetryUntilSuccessful", "decorator"),
            (5, "A0", "action"),
            (6, "Fallback", "control"),
            (7, "C0", "condition"),
            (8, "A1", "action"),
            (9, "Inverter", "decorator"),
            (10, "AlwaysFailure", "action"),
        ]
    );
    assert_eq!(nodes[4]["parent"], 4, "A0 under the SubTree's retry");
    assert_eq!(
        nodes[3]["parent"], 3,
        "the SubTree's root under the SubTree"
    );
    let end = events.last().expect("an end");
    assert_eq!(
        (&end["event"], &end["status"]),
        (&"RUN_ENDED".into(), &"SUCCESS".into())
    );

    let (readable, text) = replayed_readable(dir.path(), &btlog);
    assert_eq!(
        readable, theirs.transitions,
        "the printed transitions:\n{text}"
    );
    assert!(
        text.starts_with(&format!(
            "replaying {}, as BT.CPP's FileLogger2 recorded it",
            btlog.display()
        )),
        "{text}"
    );
    assert!(text.contains("uid   8 ■ grab  RUNNING → SUCCESS"), "{text}");

    let (pairs, times, _) = replayed_json(dir.path(), &db3);
    assert_eq!(pairs, theirs.transitions, "the .db3's transitions");
    assert_eq!(times[0], 0.0, "times from the session's first transition");
    let (readable, _) = replayed_readable(dir.path(), &db3);
    assert_eq!(readable, theirs.transitions);

    // The same files made hostile.
    let good = std::fs::read(&btlog).expect("the log");
    let n = u32::from_le_bytes(good[19..23].try_into().unwrap()) as usize;
    let first = 31 + n;
    let hostile = |name: &str, bytes: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        replay_error(dir.path(), &p)
    };
    let e = hostile("cut.btlog", &good[..good.len() - 3]);
    assert!(
        e.contains("truncated: a transition of 6 bytes, not 9"),
        "{e}"
    );
    let e = hostile("header.btlog", &good[..12]);
    assert!(e.contains("shorter than a FileLogger2 header"), "{e}");
    let mut huge = good.clone();
    huge[19..23].copy_from_slice(&0x7fff_ffffu32.to_le_bytes());
    let e = hostile("huge.btlog", &huge);
    assert!(
        e.contains("byte 19: the tree XML declares 2147483647 bytes; at most 16777216"),
        "{e}"
    );
    let mut past = good.clone();
    past[19..23].copy_from_slice(&(good.len() as u32).to_le_bytes());
    let e = hostile("past.btlog", &past);
    assert!(e.contains("the file ends before it"), "{e}");
    let mut stranger = good.clone();
    stranger[first + 9 + 6..first + 9 + 8].copy_from_slice(&999u16.to_le_bytes());
    let e = hostile("uid.btlog", &stranger);
    assert!(
        e.contains(&format!(
            "byte {}: transition 2: uid 999 is not in the tree",
            first + 9
        )),
        "{e}"
    );

    let db = rusqlite::Connection::open(&db3).expect("database");
    db.execute(
        "INSERT INTO Transitions VALUES (9223372036854775000, 1, 4242, 0, 2, '')",
        [],
    )
    .expect("a stranger's row");
    drop(db);
    let e = replay_error(dir.path(), &db3);
    assert!(
        e.contains("Transitions row timestamp 9223372036854775000 (session_id 1): uid 4242 is not in the tree"),
        "{e}"
    );
    let e = hostile(
        "notes.db3",
        b"these are notes, not a database, whatever the name says",
    );
    assert!(e.contains("not a SqliteLogger database"), "{e}");
    let e = hostile("run.txt", b"");
    assert!(e.contains("replay reads .jsonl"), "{e}");
}

/// A quick tree for sim-aloha: one action between two built-ins.
const SIM_TREE: &str = r#"<root BTCPP_format="4" main_tree_to_execute="T">
  <BehaviorTree ID="T">
    <Sequence name="one_strawberry">
      <AlwaysSuccess/>
      <PutOneStrawberryInBlender name="put"/>
      <Inverter><AlwaysFailure/></Inverter>
    </Sequence>
  </BehaviorTree>
</root>"#;

#[test]
fn our_own_btlog_and_btdb_replay_as_the_run_streamed_them() {
    let dir = plugin_dir(&["sim-aloha"]);
    let session = sim_aloha_session(dir.path(), "");
    let tree = dir.path().join("tree.xml");
    std::fs::write(&tree, SIM_TREE).expect("tree written");
    let out = console_in(dir.path())
        .arg("exec")
        .arg(&tree)
        .arg("--config")
        .arg(&session)
        .args([
            "--json",
            "--no-record",
            "--btlog",
            "run.btlog",
            "--btdb",
            "runs.db3",
        ])
        .output()
        .expect("console runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stream = json_lines(&out.stdout);
    let streamed: Vec<(u32, u8)> = stream
        .iter()
        .filter(|e| e["event"] == "TRANSITION")
        .map(|e| {
            let to = CODES.iter().position(|c| e["to"] == *c).expect("a status");
            (e["uid"].as_u64().unwrap() as u32, to as u8)
        })
        .collect();
    assert!(streamed.contains(&(3, 2)), "the action succeeded");
    let table = |e: &serde_json::Value| -> Vec<serde_json::Value> {
        e["nodes"]
            .as_array()
            .expect("nodes")
            .iter()
            .map(|n| serde_json::json!([n["uid"], n["parent"], n["kind"], n["id"], n["name"]]))
            .collect()
    };
    let started = stream
        .iter()
        .find(|e| e["event"] == "RUN_STARTED")
        .expect("a run");
    for file in ["run.btlog", "runs.db3"] {
        let (pairs, _, events) = replayed_json(dir.path(), &dir.path().join(file));
        assert_eq!(pairs, streamed, "{file}: the run's transitions");
        assert_eq!(
            table(&events[1]),
            table(started),
            "{file}: the run's node table"
        );
        let (readable, text) = replayed_readable(dir.path(), &dir.path().join(file));
        assert_eq!(readable, streamed, "{file}:\n{text}");
    }
}

#[test]
fn recordings_other_tools_packed_with_zstd_or_lz4_replay() {
    let Some(py) = reference_python() else { return };
    let dir = tempfile::tempdir().expect("temp dir");
    // Lines of a stream of ours, many, so the chunks are several.
    let lines: Vec<String> = [
        r#"{"event":"STREAM","version":1,"command":"exec"}"#,
        r#"{"t":0.0,"event":"TRANSITION","uid":1,"id":"Sequence","from":"IDLE","to":"RUNNING"}"#,
        r#"{"t":0.25,"event":"TRANSITION","uid":1,"id":"Sequence","from":"RUNNING","to":"SUCCESS"}"#,
    ]
    .iter()
    .cycle()
    .take(60)
    .map(|s| s.to_string())
    .collect();
    let files = serde_json::json!({
        "zstd": dir.path().join("zstd.mcap"), "lz4": dir.path().join("lz4.mcap"),
    });
    let _: serde_json::Value = run_driver(
        &py,
        "btcpp/mcap_compressed.py",
        &serde_json::json!({"lines": lines, "files": files}),
    );
    for kind in ["zstd", "lz4"] {
        let file = dir.path().join(format!("{kind}.mcap"));
        let bytes = std::fs::read(&file).expect("written");
        assert!(
            bytes.windows(kind.len()).any(|w| w == kind.as_bytes()),
            "{kind} chunks"
        );
        let out = console_in(dir.path())
            .arg("replay")
            .arg(&file)
            .arg("--json")
            .output()
            .expect("replay runs");
        assert!(
            out.status.success(),
            "{kind}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let got: Vec<String> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(str::to_string)
            .collect();
        assert_eq!(got, lines, "{kind}: the stream as it was packed");
    }
}
