//! Every way a run stops is a way it resumes, and a resumed run never does a
//! finished step again without the operator's word: on the real binary, a
//! smoothie session (scripted LLM server on 127.0.0.1, sim-aloha with a
//! command log, every skill sure to succeed) is stopped in its second
//! strawberry by SIGINT, SIGTERM and `kill -9`, and in a repair prompt; then
//! resumed headless with an answers file that says nothing (exit 5, one line
//! saying what was done), with `continue = true` (it goes on from the stop:
//! the motors' log shows two strawberries in all), and on stdin with a
//! restart (from the first step, on the operator's word). The first run's
//! monitors are kept: the resumed run records beside the first's files, never
//! over them, and a resume that moves nothing records nothing.

#![cfg(unix)]

use moa_console::exec::ExecEvent;
use moa_console::session::{Event, Store};
use moa_e2e_tests::{
    console_in, plugin_dir, read_until_event, recovery, smoothie, strawberries_put, ScriptedServer,
};
use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// The smoothie run session, every skill sure to succeed, the motors' log on.
fn session(dir: &Path, url: &str) -> PathBuf {
    let path = recovery::session(dir, url, 0.999);
    let text = std::fs::read_to_string(&path).unwrap();
    let text = text
        .replace(
            "PutOneBananaInBlender = 0.999",
            "PutOneBananaInBlender = 1.0",
        )
        .replacen(
            "rate_hz = 50.0,",
            "rate_hz = 50.0, command_log = \"motors.jsonl\", world_file = \"table.json\",",
            1,
        );
    assert!(text.contains("command_log"), "the example's robot changed");
    std::fs::write(&path, text).unwrap();
    path
}

fn answers(dir: &Path, name: &str, run: &str) -> String {
    std::fs::write(
        dir.join(name),
        format!("[answers]\ncup = \"the tall glass\"\n{run}"),
    )
    .unwrap();
    name.to_string()
}

fn events(stdout: &[u8]) -> Vec<Value> {
    String::from_utf8_lossy(stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect()
}

/// `SESSION_ENDED`'s row of step `id`.
fn step_row<'a>(ended: &'a Value, id: &str) -> &'a Value {
    ended["steps"]
        .as_array()
        .and_then(|s| s.iter().find(|r| r["step"] == id))
        .unwrap_or_else(|| panic!("no row {id}: {ended}"))
}

fn named<'a>(v: &'a [Value], name: &'a str) -> impl Iterator<Item = &'a Value> + 'a {
    v.iter().filter(move |e| e["event"] == name)
}

/// The first run, in twice real time so that the stop comes mid-motion.
fn first_run(dir: &Path, session: &Path) -> Child {
    first_run_with(dir, session, &["--seed", "3"])
}

fn first_run_with(dir: &Path, session: &Path, extra: &[&str]) -> Child {
    answers(dir, "answers.toml", "");
    console_in(dir)
        .args([
            "run",
            &session.display().to_string(),
            "--json",
            "--no-record",
        ])
        .args([
            "--instruction",
            "Make a smoothie",
            "--answers",
            "answers.toml",
        ])
        .args(["--time-scale", "2"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// Reads the first run's stream until its second strawberry starts; its session.
fn until_second_strawberry(child: &mut Child) -> (String, BufReader<std::process::ChildStdout>) {
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut id = None;
    loop {
        let got = read_until_event(&mut out, "ACTION_STARTED");
        id = id.or_else(|| {
            got.iter()
                .find_map(|e| e["session"].as_str().map(String::from))
        });
        let last = got.last().unwrap();
        if last["id"] == "PutOneStrawberryInBlender" && last["cycle"][0] == 2 {
            return (id.expect("the stream names its session"), out);
        }
    }
}

/// Waits until the session's store has an event `what` is true of.
fn stored(dir: &Path, id: &str, what: impl Fn(&Event) -> bool) {
    let store = Store::open(&dir.join("sessions.sqlite")).unwrap();
    let t0 = std::time::Instant::now();
    while !store.events(id).unwrap().iter().any(&what) {
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(30),
            "never in the store"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

fn signal(child: &Child, sig: &str) {
    let ok = std::process::Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
}

fn resume(dir: &Path, session: &Path, id: &str, answers: &str) -> std::process::Output {
    console_in(dir)
        .args([
            "run",
            &session.display().to_string(),
            "--json",
            "--no-record",
        ])
        .args(["--resume", id, "--answers", answers, "--time-scale", "0"])
        .output()
        .unwrap()
}

/// Stopped in the second strawberry by `sig`: resumed with answers that say
/// nothing, it exits 5 and says what was done; with `continue = true` it goes
/// on from the stop and does no strawberry twice.
fn stop_and_go_on(sig: &str) {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = ScriptedServer::start(smoothie::respond(Arc::new(AtomicBool::new(false))));
    let session = session(dir.path(), &server.url);
    let mut child = first_run(dir.path(), &session);
    let (id, out) = until_second_strawberry(&mut child);
    // What is printed is not yet recorded: the signal comes once the store
    // has the second strawberry's start (its tick's checkpoint is waited for).
    stored(dir.path(), &id, |e| {
        matches!(e, Event::Exec(s) if matches!(&s.event,
            ExecEvent::ActionStarted { cycle: Some((2, 2)), .. }))
    });
    signal(&child, sig);
    child.wait().unwrap();
    let _ = out.lines().count();

    let left = resume(dir.path(), &session, &id, "answers.toml");
    let err = String::from_utf8_lossy(&left.stderr);
    assert_eq!(left.status.code(), Some(5), "{sig}: {err}");
    assert_eq!(err.lines().count(), 1, "{sig}: one line: {err}");
    let how = if sig == "-KILL" {
        "interrupted"
    } else {
        "stopped"
    };
    assert!(
        err.contains(&format!("{how} at "))
            && err.contains("in PutOneStrawberryInBlender, cycle 2 of 2")
            && err.contains("verified so far: IsStrawberryInBlender ×1")
            && err.contains("continue = true under [run]"),
        "{sig}: {err}"
    );
    let v = events(&left.stdout);
    assert_eq!(named(&v, "RESUMED").next().unwrap()["step"], "execution");
    assert_eq!(named(&v, "RUN_STARTED").count(), 0, "{sig}: nothing moved");
    assert_eq!(strawberries_put(dir.path()), 1, "{sig}");

    answers(dir.path(), "go-on.toml", "[run]\ncontinue = true\n");
    let on = resume(dir.path(), &session, &id, "go-on.toml");
    let v = events(&on.stdout);
    let err = String::from_utf8_lossy(&on.stderr);
    assert!(on.status.success(), "{sig}: {err}");
    // Nothing planned, accepted or asked again; one run, going on.
    for none in ["LLM_CALL", "TREE_DECISION", "ACCEPT_TREE", "ASK", "CONFIRM"] {
        assert_eq!(
            named(&v, none).count(),
            0,
            "{sig}: {none} in the resumed stream"
        );
    }
    assert_eq!(
        named(&v, "RESUME_DECIDED").next().unwrap()["choice"],
        "continue"
    );
    let started: Vec<&Value> = named(&v, "RUN_STARTED").collect();
    assert_eq!(started.len(), 1);
    assert!(started[0]["continues"]["stopped_at"].as_f64().unwrap() > 0.0);
    let first = named(&v, "ACTION_STARTED").next().unwrap();
    assert_eq!(first["id"], "PutOneStrawberryInBlender", "{sig}");
    assert_eq!(first["cycle"], serde_json::json!([2, 2]), "{sig}");
    let end = named(&v, "RUN_ENDED").last().unwrap();
    assert_eq!(end["status"], "SUCCESS", "{sig}");
    // Two strawberries in all: the first process's and the second's.
    assert_eq!(strawberries_put(dir.path()), 2, "{sig}");
    // The end counts the whole session: the strawberry verified before the
    // stop with the one after it, the run going on as the same run (its
    // steps not planned twice).
    let ended = named(&v, "SESSION_ENDED").last().unwrap();
    let strawberry = step_row(ended, "PutOneStrawberryInBlender");
    assert_eq!(
        (&strawberry["planned"], &strawberry["verified"]),
        (&serde_json::json!(2), &serde_json::json!(2)),
        "{sig}: {ended}"
    );
    assert_eq!(ended["runs"], 1, "{sig}: {ended}");
    assert_eq!(ended["result"], "SUCCESS");
    // The store holds both streams: two RUN_STARTED, the second going on.
    let store = Store::open(&dir.path().join("sessions.sqlite")).unwrap();
    assert_eq!(store.session(&id).unwrap().status, "executed");
    assert!(!store.execution_interrupted(&id).unwrap());
    // Resumed once more, it has already run to its end.
    let again = resume(dir.path(), &session, &id, "go-on.toml");
    assert_eq!(again.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&again.stderr).contains("has already executed its tree"));
}

#[test]
fn a_run_stopped_by_ctrl_c_goes_on_from_its_stop() {
    stop_and_go_on("-INT");
}

#[test]
fn a_run_stopped_by_sigterm_goes_on_from_its_stop() {
    stop_and_go_on("-TERM");
}

#[test]
fn a_killed_run_goes_on_from_its_stop() {
    stop_and_go_on("-KILL");
}

/// On stdin the operator is told what was done and restarts: the tree runs
/// from its first step, on their word; the tree is not accepted again.
#[test]
fn a_stopped_run_restarts_from_its_first_step_on_the_operators_word() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = ScriptedServer::start(smoothie::respond(Arc::new(AtomicBool::new(false))));
    let session = session(dir.path(), &server.url);
    let mut child = first_run(dir.path(), &session);
    let (id, out) = until_second_strawberry(&mut child);
    signal(&child, "-INT");
    child.wait().unwrap();
    let _ = out.lines().count();
    let mut resumed = console_in(dir.path())
        .args([
            "run",
            &session.display().to_string(),
            "--json",
            "--no-record",
        ])
        .args(["--resume", &id, "--answers", "-", "--time-scale", "0"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = resumed.stdin.take().unwrap();
    let mut rout = BufReader::new(resumed.stdout.take().unwrap());
    let asked = read_until_event(&mut rout, "ASK_RESTART");
    let ask = asked.last().unwrap();
    assert!(
        ask["done"]
            .as_str()
            .unwrap()
            .contains("in PutOneStrawberryInBlender, cycle 2 of 2"),
        "{ask}"
    );
    assert_eq!(ask["can_continue"], true);
    assert!(!asked.iter().any(|e| e["event"] == "RUN_STARTED"));
    writeln!(stdin, "{}", serde_json::json!({"resume": "restart"})).unwrap();
    let rest = read_until_event(&mut rout, "RUN_ENDED");
    assert!(!rest.iter().any(|e| e["event"] == "ACCEPT_TREE"));
    let started = rest.iter().find(|e| e["event"] == "RUN_STARTED").unwrap();
    assert!(started.get("continues").is_none(), "{started}");
    let first = rest
        .iter()
        .find(|e| e["event"] == "ACTION_STARTED")
        .unwrap();
    assert_eq!(first["cycle"], serde_json::json!([1, 2]));
    assert_eq!(rest.last().unwrap()["status"], "SUCCESS");
    drop(stdin);
    assert!(resumed.wait().unwrap().success());
    // One strawberry before the stop, two more in the restarted run.
    assert_eq!(strawberries_put(dir.path()), 3);
}

/// `s` in a repair prompt (an answers file whose `[recovery]` says stop):
/// the run stops at the failed banana step. Resumed with `continue = true`,
/// the strawberries are not put again, the repair is offered again and kept,
/// and the run ends.
#[test]
fn a_run_stopped_in_a_repair_prompt_goes_on_at_the_failed_step() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = recovery::server();
    let session = recovery::session(dir.path(), &server.url, 1.0);
    let text = std::fs::read_to_string(&session).unwrap().replacen(
        "rate_hz = 50.0,",
        "rate_hz = 50.0, command_log = \"motors.jsonl\", world_file = \"table.json\",",
        1,
    );
    std::fs::write(&session, text).unwrap();
    let cfg = session.display().to_string();
    let stop = answers(dir.path(), "stop.toml", "[recovery]\ndecision = \"stop\"\n");
    let first = console_in(dir.path())
        .args(["run", &cfg, "--json", "--no-record", "--seed", "2"])
        .args(["--instruction", "Make a smoothie", "--answers", &stop])
        .output()
        .unwrap();
    let v = events(&first.stdout);
    assert_eq!(
        first.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let decided = named(&v, "RECOVERY_DECIDED").next().unwrap();
    assert_eq!(decided["decision"], "stop");
    let id = v[0]["session"].as_str().unwrap().to_string();
    assert_eq!(strawberries_put(dir.path()), 2);

    // Resumed with answers that say neither continue nor restart: exit 5,
    // one line saying where it stopped (after the last action that ended: the
    // banana's step failed at its precondition), and nothing moves.
    let nothing = answers(dir.path(), "nothing.toml", "");
    let left = console_in(dir.path())
        .args(["run", &cfg, "--json", "--no-record"])
        .args(["--resume", &id, "--answers", &nothing])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&left.stderr);
    assert_eq!(left.status.code(), Some(5), "{err}");
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    assert!(
        err.contains("its run did not end (stopped at ")
            && err.contains(" after PutOneStrawberryInBlender;")
            && err.contains("verified so far: IsStrawberryInBlender ×2")
            && err.contains("continue = true under [run]"),
        "{err}"
    );
    let v = events(&left.stdout);
    assert_eq!(named(&v, "RESUMED").next().unwrap()["step"], "execution");
    assert_eq!(named(&v, "RUN_STARTED").count(), 0, "nothing moved");
    assert_eq!(named(&v, "RECOVERY_DECIDED").count(), 0);
    assert_eq!(strawberries_put(dir.path()), 2);

    let go_on = answers(
        dir.path(),
        "go-on.toml",
        "[run]\ncontinue = true\n[recovery]\ndecision = \"accept\"\n",
    );
    let on = console_in(dir.path())
        .args(["run", &cfg, "--json", "--no-record"])
        .args(["--resume", &id, "--answers", &go_on])
        .output()
        .unwrap();
    let v = events(&on.stdout);
    assert!(
        on.status.success(),
        "{}",
        String::from_utf8_lossy(&on.stderr)
    );
    let kinds: Vec<&str> = named(&v, "ACTION_STARTED")
        .map(|e| e["id"].as_str().unwrap())
        .collect();
    assert!(!kinds.contains(&"PutOneStrawberryInBlender"), "{kinds:?}");
    assert!(kinds.contains(&"PutOneKiwiInBlender"), "{kinds:?}");
    let decided: Vec<&Value> = named(&v, "RECOVERY_DECIDED").collect();
    assert_eq!(decided.last().unwrap()["decision"], "accept");
    assert_eq!(named(&v, "RUN_ENDED").last().unwrap()["status"], "SUCCESS");
    assert_eq!(strawberries_put(dir.path()), 2, "no strawberry twice");
    // The end counts the strawberries of the first process, and the kiwi
    // that the kept repair put in for the bananas.
    let ended = named(&v, "SESSION_ENDED").last().unwrap();
    let strawberry = step_row(ended, "PutOneStrawberryInBlender");
    assert_eq!(strawberry["verified"], strawberry["planned"], "{ended}");
    assert_eq!(strawberry["verified"], 2, "{ended}");
    // The world has no banana: the kiwi took over both banana cycles, and
    // the tree's own kiwi step is planned beside them.
    let banana = step_row(ended, "PutOneBananaInBlender");
    assert_eq!(banana["planned"], 2, "{ended}");
    assert_eq!(
        banana["replaced_by"],
        serde_json::json!(["PutOneKiwiInBlender"]),
        "{ended}"
    );
    assert_eq!(
        banana["replacements"],
        serde_json::json!([{"step": "PutOneKiwiInBlender", "verified": 2, "planned": 2}]),
        "{ended}"
    );
    let kiwi = step_row(ended, "PutOneKiwiInBlender");
    assert_eq!(
        (&kiwi["planned"], &kiwi["verified"]),
        (&serde_json::json!(3), &serde_json::json!(3)),
        "{ended}"
    );
}

/// A resumed session runs as its first run did: its --out is kept (the tree
/// it goes on with is the first run's file), without typing it again.
#[test]
fn a_resumed_run_keeps_the_first_runs_out_folder() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = ScriptedServer::start(smoothie::respond(Arc::new(AtomicBool::new(false))));
    let session = session(dir.path(), &server.url);
    let mut child = first_run_with(dir.path(), &session, &["--out", "kept-plans"]);
    let (id, out) = until_second_strawberry(&mut child);
    signal(&child, "-KILL");
    child.wait().unwrap();
    drop(out);
    answers(dir.path(), "go-on.toml", "[run]\ncontinue = true\n");
    let on = resume(dir.path(), &session, &id, "go-on.toml");
    assert!(
        on.status.success(),
        "{}",
        String::from_utf8_lossy(&on.stderr)
    );
    let v = events(&on.stdout);
    let started = named(&v, "RUN_STARTED").next().unwrap();
    let tree = started["tree"].as_str().unwrap();
    assert!(
        Path::new(tree).starts_with(dir.path().canonicalize().unwrap().join("kept-plans"))
            || tree.contains("/kept-plans/"),
        "{tree}"
    );
    assert!(!dir.path().join("plans").exists(), "no second out folder");
}

/// The recordings in `dir` whose names start with `F.`, with their bytes.
fn recordings(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap())
        .filter(|e| e.file_name().to_string_lossy().starts_with("F."))
        .map(|e| {
            let bytes = std::fs::read(e.path()).unwrap();
            (e.file_name().to_string_lossy().into_owned(), bytes)
        })
        .collect()
}

/// The first run's `--mcap` and `--btlog` are kept, with no flag typed again:
/// a resume left as it was (exit 5) opens no recording; one that goes on
/// records in `F.resume1.mcap` / `F.resume1.btlog`, and the first run's files
/// are as it left them, byte for byte.
#[test]
fn a_resumed_run_keeps_the_first_runs_monitors_and_writes_beside_their_files() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = ScriptedServer::start(smoothie::respond(Arc::new(AtomicBool::new(false))));
    let session = session(dir.path(), &server.url);
    let flags = ["--seed", "3", "--mcap", "F.mcap", "--btlog", "F.btlog"];
    let mut child = first_run_with(dir.path(), &session, &flags);
    let (id, out) = until_second_strawberry(&mut child);
    stored(dir.path(), &id, |e| {
        matches!(e, Event::Exec(s) if matches!(&s.event,
            ExecEvent::ActionStarted { cycle: Some((2, 2)), .. }))
    });
    signal(&child, "-INT");
    assert_eq!(child.wait().unwrap().code(), Some(130));
    let _ = out.lines().count();
    let first = recordings(dir.path());
    let names: Vec<&str> = first.keys().map(String::as_str).collect();
    assert_eq!(names, ["F.btlog", "F.mcap"], "the first run's recordings");
    assert!(first.values().all(|b| !b.is_empty()));

    // Left as it was: nothing moved, and nothing was recorded.
    let left = resume(dir.path(), &session, &id, "answers.toml");
    assert_eq!(
        left.status.code(),
        Some(5),
        "{}",
        String::from_utf8_lossy(&left.stderr)
    );
    assert_eq!(named(&events(&left.stdout), "RECORDING").count(), 0);
    assert_eq!(recordings(dir.path()), first, "a resume that moved nothing");

    answers(dir.path(), "go-on.toml", "[run]\ncontinue = true\n");
    let on = resume(dir.path(), &session, &id, "go-on.toml");
    assert!(
        on.status.success(),
        "{}",
        String::from_utf8_lossy(&on.stderr)
    );
    let v = events(&on.stdout);
    let mut said: Vec<(String, String)> = named(&v, "RECORDING")
        .map(|e| {
            let path = e["path"].as_str().unwrap();
            let name = Path::new(path).file_name().unwrap().to_string_lossy();
            (e["kind"].as_str().unwrap().to_string(), name.into_owned())
        })
        .collect();
    said.sort();
    assert_eq!(
        said,
        [
            ("btlog".to_string(), "F.resume1.btlog".to_string()),
            ("mcap".to_string(), "F.resume1.mcap".to_string())
        ]
    );
    let now = recordings(dir.path());
    let names: Vec<&str> = now.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        ["F.btlog", "F.mcap", "F.resume1.btlog", "F.resume1.mcap"]
    );
    for (name, bytes) in &first {
        assert!(now[name] == *bytes, "{name} was written over");
    }
    assert!(!now["F.resume1.btlog"].is_empty());
    // The resumed recording holds the operator's word and the run going on.
    let replayed = console_in(dir.path())
        .args(["replay", "F.resume1.mcap", "--json"])
        .output()
        .unwrap();
    assert!(
        replayed.status.success(),
        "{}",
        String::from_utf8_lossy(&replayed.stderr)
    );
    let rec = events(&replayed.stdout);
    assert_eq!(
        named(&rec, "RESUME_DECIDED").next().unwrap()["choice"],
        "continue"
    );
    let started: Vec<&Value> = named(&rec, "RUN_STARTED").collect();
    assert_eq!(started.len(), 1);
    assert!(started[0].get("continues").is_some(), "{}", started[0]);
    assert_eq!(strawberries_put(dir.path()), 2);
}
