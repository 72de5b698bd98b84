//! `moa-console run`: one session from instruction to executed tree on the real
//! binary — a scripted LLM server on 127.0.0.1 for the planner and the three
//! experts, sim-aloha for the robot. The stream is golden, reads back into the
//! same types, and the store holds the same events in the same order; a session
//! killed while planning or executing resumes without asking again or moving the
//! robot without the operator's word; a stop during a hung checker call reaches
//! the robot within one control period.

use moa_console::session::{read_stream, Event, Store};
use moa_e2e_tests::{console_in, example, plugin_dir, smoothie, ScriptedServer};
use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The planning session of the dialogue tests, with sim-aloha's robot,
/// skills and ground-truth checker, and the paper's rates for the estimate.
fn session_file(dir: &Path, url: &str, exec_extra: &str) -> PathBuf {
    smoothie::run_config(dir, url, exec_extra)
}

fn run_args(session: &Path) -> Vec<String> {
    vec![
        "run".into(),
        session.display().to_string(),
        "--json".into(),
        "--no-record".into(),
    ]
}

fn lines(stdout: &[u8]) -> Vec<String> {
    String::from_utf8_lossy(stdout)
        .lines()
        .map(str::to_string)
        .collect()
}

fn values(lines: &[String]) -> Vec<Value> {
    lines
        .iter()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect()
}

fn names(v: &[Value]) -> Vec<&str> {
    v.iter().map(|e| e["event"].as_str().unwrap()).collect()
}

fn answers_file(dir: &Path, extra: &str) {
    std::fs::write(
        dir.join("answers.toml"),
        format!("[answers]\ncup = \"the tall glass\"\n{extra}"),
    )
    .unwrap();
}

/// The stream without the engine's per-node detail: what an operator reads.
fn outline(v: &[Value]) -> Vec<String> {
    v.iter()
        .filter(|e| {
            !matches!(
                e["event"].as_str().unwrap(),
                "TRANSITION" | "COUNTER" | "HALTED" | "PLUGIN" | "CHECKPOINT" | "STEP_DONE"
            )
        })
        .map(|e| {
            let n = e["event"].as_str().unwrap();
            match n {
                "QUESTION" | "ANSWER" => format!("{n} {}", e["label"].as_str().unwrap()),
                "EXPERT_REPLIED" => format!("{n} {}", e["expert"].as_str().unwrap()),
                "ACTION_STARTED" | "ACTION_ENDED" | "VERDICT" => {
                    format!("{n} {}", e["id"].as_str().unwrap())
                }
                "SESSION_STATUS" => format!("{n} {}", e["status"].as_str().unwrap()),
                "LLM_CALL" => format!("{n} {}", e["purpose"].as_str().unwrap()),
                _ => n.to_string(),
            }
        })
        .collect()
}

#[test]
fn a_smoothie_session_runs_from_instruction_to_executed_tree() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = ScriptedServer::start(smoothie::respond(Arc::new(AtomicBool::new(false))));
    let session = session_file(dir.path(), &server.url, "");
    answers_file(dir.path(), "");
    let out = console_in(dir.path())
        .args(run_args(&session))
        .args([
            "--instruction",
            "Make a smoothie",
            "--answers",
            "answers.toml",
        ])
        .args(["--seed", "2"])
        .output()
        .unwrap();
    let text = lines(&out.stdout);
    assert!(
        out.status.success(),
        "{}\n{}",
        text.join("\n"),
        String::from_utf8_lossy(&out.stderr)
    );
    let v = values(&text);
    // The golden sequence (seed 2: every skill succeeds).
    let golden_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("golden/run_smoothie.txt");
    let got = outline(&v).join("\n") + "\n";
    if std::env::var_os("MOA_UPDATE_GOLDEN").is_some() {
        std::fs::write(&golden_path, &got).unwrap();
    }
    let golden = std::fs::read_to_string(&golden_path).unwrap();
    assert_eq!(
        got,
        golden,
        "the run's outline differs from {}",
        golden_path.display()
    );
    assert_eq!(v[0]["event"], "STREAM");
    assert_eq!(v[0]["version"], moa_console::session::STREAM_VERSION);
    assert_eq!(v[0]["command"], "run");
    let session_id = v[0]["session"].as_str().unwrap().to_string();
    let end = v.iter().rev().find(|e| e["event"] == "RUN_ENDED").unwrap();
    assert_eq!(end["status"], "SUCCESS");
    // The estimate gate saw the paper's 0.344.
    let est = v.iter().find(|e| e["event"] == "ESTIMATE").unwrap();
    assert!((est["p"].as_f64().unwrap() - 0.344).abs() < 1e-3, "{est}");
    // Every line reads back into the same types and writes out the same.
    let events = read_stream(&text.join("\n"), "stdout").unwrap();
    let again: Vec<String> = events.iter().map(Event::to_json_line).collect();
    assert_eq!(again, text);
    // The store holds the same events in the same order.
    let store = Store::open(&dir.path().join("sessions.sqlite")).unwrap();
    assert_eq!(store.events(&session_id).unwrap(), events);
    assert_eq!(store.session(&session_id).unwrap().status, "executed");
    assert!(store
        .outcomes(&session_id)
        .unwrap()
        .iter()
        .all(|o| o.outcome.success));
    // `replay` prints the stored stream's file as it was.
    std::fs::write(dir.path().join("run.jsonl"), text.join("\n")).unwrap();
    let replayed = console_in(dir.path())
        .args(["replay", "run.jsonl", "--json"])
        .output()
        .unwrap();
    assert!(replayed.status.success());
    assert_eq!(lines(&replayed.stdout), text);
    let readable = console_in(dir.path())
        .args([
            "sessions",
            "replay",
            &session_id,
            "--store",
            "sessions.sqlite",
        ])
        .output()
        .unwrap();
    let readable = String::from_utf8_lossy(&readable.stdout);
    assert!(
        readable.contains("turn 1: 4 questions, 3 answered by experts (3 calls), ρ = 0.75"),
        "{readable}"
    );
    assert!(
        readable.contains("estimated end-to-end success: 0.344"),
        "{readable}"
    );
}

#[test]
fn a_tree_below_the_minimum_estimate_runs_only_on_explicit_word() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = ScriptedServer::start(smoothie::respond(Arc::new(AtomicBool::new(false))));
    let session = session_file(dir.path(), &server.url, "min_estimate = 0.5");
    answers_file(dir.path(), "");
    let out = console_in(dir.path())
        .args(run_args(&session))
        .args([
            "--instruction",
            "Make a smoothie",
            "--answers",
            "answers.toml",
        ])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(5),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = values(&lines(&out.stdout));
    let decision = v.iter().find(|e| e["event"] == "TREE_DECISION").unwrap();
    assert_eq!(decision["accepted"], false);
    assert_eq!(decision["below_estimate"], true);
    assert!(!names(&v).contains(&"RUN_STARTED"), "nothing ran");
    // The stream ends by saying so, with the exit status the process gave.
    let end = v.last().unwrap();
    assert_eq!(end["event"], "SESSION_ENDED");
    assert_eq!(
        (end["result"].as_str(), end["exit"].as_i64()),
        (Some("declined"), Some(5))
    );
    assert_eq!(end["staff"], 0);
    let id = v[0]["session"].as_str().unwrap();
    // Resumed with the operator's explicit word: no question again, and it runs.
    answers_file(dir.path(), "[run]\nrun_below_estimate = true\n");
    let out = console_in(dir.path())
        .args(run_args(&session))
        .args(["--resume", id, "--answers", "answers.toml", "--seed", "2"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = values(&lines(&out.stdout));
    assert!(names(&v).contains(&"RUN_ENDED"));
    let live: Vec<&Value> = v
        .iter()
        .filter(|e| e["event"] == "LLM_CALL" && e["memoized"] == false)
        .collect();
    assert!(
        live.is_empty(),
        "the resumed dialogue called no model: {live:?}"
    );
}

#[test]
fn the_stream_ends_with_session_ended_naming_the_step_handed_to_staff() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = ScriptedServer::start(smoothie::respond(Arc::new(AtomicBool::new(false))));
    let session = session_file(dir.path(), &server.url, "");
    answers_file(dir.path(), "");
    // Seed 1: the first strawberry misses three times and the staff is asked.
    let out = console_in(dir.path())
        .args(run_args(&session))
        .args(["--instruction", "Make a smoothie"])
        .args(["--answers", "answers.toml", "--seed", "1"])
        .output()
        .unwrap();
    let text = lines(&out.stdout);
    let v = values(&text);
    let end = v.last().unwrap();
    assert_eq!(end["event"], "SESSION_ENDED", "{}", text.join("\n"));
    // The exit code is the process's own.
    assert_eq!(end["exit"].as_i64(), out.status.code().map(i64::from));
    assert_eq!(
        (end["result"].as_str(), end["exit"].as_i64()),
        (Some("SUCCESS"), Some(0))
    );
    // One count of staff hand-offs, the stream's alerts.
    let alerts = v.iter().filter(|e| e["event"] == "OPERATOR_ALERT").count();
    assert_eq!(alerts, 1);
    assert_eq!(end["staff"], 1);
    let handed = &end["handed_to_staff"][0];
    assert_eq!(handed["step"], "PutOneStrawberryInBlender");
    assert_eq!(handed["alert"], "ask staff: strawberry");
    assert_eq!(end["repairs_kept"], 0);
    let step = |id: &str| {
        end["steps"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["step"] == id)
            .unwrap_or_else(|| panic!("no row for {id}: {end}"))
            .clone()
    };
    let s = step("PutOneStrawberryInBlender");
    assert_eq!(
        (&s["planned"], &s["verified"], &s["attempts"], &s["staff"]),
        (
            &Value::from(2),
            &Value::from(1),
            &Value::from(4),
            &Value::from(1)
        )
    );
    let b = step("PutOneBananaInBlender");
    assert_eq!(
        (&b["planned"], &b["verified"]),
        (&Value::from(2), &Value::from(2))
    );
    assert!(
        !end["steps"]
            .as_array()
            .unwrap()
            .iter()
            .any(|r| r["step"] == "InformStaffProblem"),
        "the staff alert is no step"
    );
    // The session's tree versions are named.
    let trees = end["files"]["trees"].as_array().unwrap();
    assert!(
        trees
            .iter()
            .any(|t| t.as_str().unwrap().ends_with("final.xml")),
        "{end}"
    );
    // The store holds it as the stream's last event, and resume still reads
    // the run as ended: the session is not resumed into its run again.
    let id = v[0]["session"].as_str().unwrap();
    let store = Store::open(&dir.path().join("sessions.sqlite")).unwrap();
    let stored = store.events(id).unwrap();
    assert!(matches!(
        stored.last(),
        Some(Event::Session(
            moa_console::session::SessionEvent::SessionEnded(_)
        ))
    ));
    assert!(moa_console::session::resume::interrupted(&stored).is_none());
    // Readable, the end line names the staff hand-off and the step not met.
    std::fs::write(dir.path().join("run.jsonl"), text.join("\n")).unwrap();
    let shown = console_in(dir.path())
        .args(["replay", "run.jsonl"])
        .output()
        .unwrap();
    let shown = String::from_utf8_lossy(&shown.stdout);
    assert!(
        shown.contains("session ended: SUCCESS (exit 0)")
            && shown.contains(
                "PutOneStrawberryInBlender: 1 of 2 verified (4 attempts), 1 handed to staff"
            ),
        "{shown}"
    );
}

fn spawn_run(dir: &Path, args: &[String]) -> Child {
    console_in(dir)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// `run --resume ID --answers -`: the child, its stdin and its event lines.
fn resume_on_stdin(
    dir: &Path,
    session: &Path,
    id: &str,
) -> (Child, ChildStdin, BufReader<ChildStdout>) {
    let mut args = run_args(session);
    args.extend(["--resume", id, "--answers", "-", "--seed", "2"].map(String::from));
    let mut child = spawn_run(dir, &args);
    let stdin = child.stdin.take().unwrap();
    let out = BufReader::new(child.stdout.take().unwrap());
    (child, stdin, out)
}

/// Reads events until `until` holds for one; returns them all.
fn read_until(
    out: &mut impl BufRead,
    until: impl Fn(&Value) -> bool,
    limit: Duration,
) -> Vec<Value> {
    let t0 = Instant::now();
    let mut got = Vec::new();
    let mut line = String::new();
    while t0.elapsed() < limit {
        line.clear();
        if out.read_line(&mut line).unwrap() == 0 {
            break;
        }
        let v: Value = serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}"));
        let done = until(&v);
        got.push(v);
        if done {
            return got;
        }
    }
    panic!("the awaited event never came: {:?}", names(&got));
}

#[cfg(unix)]
#[test]
fn killed_while_planning_then_resumed_asks_nothing_again_and_runs() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let slow_update = Arc::new(AtomicBool::new(true));
    let server = ScriptedServer::start(smoothie::respond(slow_update.clone()));
    let session = session_file(dir.path(), &server.url, "");
    let mut args = run_args(&session);
    args.extend([
        "--instruction".into(),
        "Make a smoothie".into(),
        "--answers".into(),
        "-".into(),
    ]);
    let mut child = spawn_run(dir.path(), &args);
    let mut stdin = child.stdin.take().unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let first = read_until(
        &mut out,
        |e| e["event"] == "CONFIRM",
        Duration::from_secs(60),
    );
    let id = first[0]["session"].as_str().unwrap().to_string();
    writeln!(stdin, "{}", serde_json::json!({"accept": "all"})).unwrap();
    read_until(&mut out, |e| e["event"] == "ASK", Duration::from_secs(60));
    writeln!(
        stdin,
        "{}",
        serde_json::json!({"label": "Q4", "text": "the tall glass"})
    )
    .unwrap();
    // The update call hangs on the server: kill -9 during it.
    read_until(&mut out, |e| e["event"] == "TURN", Duration::from_secs(60));
    child.kill().unwrap();
    child.wait().unwrap();
    slow_update.store(false, std::sync::atomic::Ordering::SeqCst);
    // Resumed on stdin: any ASK or CONFIRM would be a question asked twice.
    let (mut resumed, mut stdin, mut rout) = resume_on_stdin(dir.path(), &session, &id);
    let before = read_until(
        &mut rout,
        |e| e["event"] == "ACCEPT_TREE",
        Duration::from_secs(60),
    );
    assert!(
        !names(&before)
            .iter()
            .any(|n| *n == "ASK" || *n == "CONFIRM"),
        "{:?}",
        names(&before)
    );
    let resumed_at = before.iter().find(|e| e["event"] == "RESUMED").unwrap();
    assert_eq!(resumed_at["step"], "dialogue");
    writeln!(stdin, "{}", serde_json::json!({"accept": true})).unwrap();
    let rest = read_until(
        &mut rout,
        |e| e["event"] == "RUN_ENDED",
        Duration::from_secs(60),
    );
    assert_eq!(rest.last().unwrap()["status"], "SUCCESS");
    assert!(resumed.wait().unwrap().success());
}

#[cfg(unix)]
#[test]
fn killed_while_executing_is_not_run_again_without_the_operators_word() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = ScriptedServer::start(smoothie::respond(Arc::new(AtomicBool::new(false))));
    let session = session_file(dir.path(), &server.url, "");
    answers_file(dir.path(), "");
    let mut args = run_args(&session);
    args.extend(
        [
            "--instruction",
            "Make a smoothie",
            "--answers",
            "answers.toml",
            "--time-scale",
            "1",
        ]
        .map(String::from),
    );
    let mut child = spawn_run(dir.path(), &args);
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let got = read_until(
        &mut out,
        |e| e["event"] == "ACTION_STARTED",
        Duration::from_secs(60),
    );
    let id = got[0]["session"].as_str().unwrap().to_string();
    child.kill().unwrap();
    child.wait().unwrap();
    // The answers file does not say to restart: nothing runs.
    let out = console_in(dir.path())
        .args(run_args(&session))
        .args(["--resume", &id, "--answers", "answers.toml"])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(5),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The console declined the restart for the operator: it says so, once.
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with(&format!(
            "session {id}: its run did not end (interrupted at "
        )) && err.contains("continue = true under [run]")
            && err.contains("restart = true runs it from the first step"),
        "{err}"
    );
    let v = values(&lines(&out.stdout));
    assert_eq!(
        v.iter().find(|e| e["event"] == "RESUMED").unwrap()["step"],
        "execution"
    );
    assert!(!names(&v).contains(&"RUN_STARTED"), "{:?}", names(&v));
    // On stdin the operator is asked, says restart (the reply of before there
    // was a choice), and the tree runs again; its acceptance stands.
    let (mut resumed, mut stdin, mut rout) = resume_on_stdin(dir.path(), &session, &id);
    let asked = read_until(
        &mut rout,
        |e| e["event"] == "ASK_RESTART",
        Duration::from_secs(60),
    );
    assert!(!names(&asked).contains(&"RUN_STARTED"));
    writeln!(stdin, "{}", serde_json::json!({"restart": true})).unwrap();
    let rest = read_until(
        &mut rout,
        |e| e["event"] == "RUN_ENDED",
        Duration::from_secs(60),
    );
    assert_eq!(rest.last().unwrap()["status"], "SUCCESS");
    assert!(!names(&rest).contains(&"ACCEPT_TREE"), "{:?}", names(&rest));
    assert!(resumed.wait().unwrap().success());
}

#[cfg(unix)]
#[test]
fn a_stop_during_a_hung_checker_call_safe_stops_the_robot_within_one_period() {
    let dir = plugin_dir(&["sim-aloha", "fixture"]);
    let sim = example("sessions/sim-aloha.toml");
    let tables = &sim[sim.find("[robot]").unwrap()..];
    let config = format!(
        "plugin_dirs = [{:?}]\ndefault_policy = \"skills\"\ndefault_checker = \"hung\"\n{tables}\n\n[checkers.hung]\nplugin = \"fixture\"\nconfig = {{ on = \"check\", do = \"hang\", hang_s = 30 }}\n",
        dir.path().display().to_string()
    );
    std::fs::write(dir.path().join("session.toml"), config).unwrap();
    std::fs::write(
        dir.path().join("tree.xml"),
        r#"<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M"><Sequence><Condition ID="IsBlenderOff"/><Action ID="SwitchBlenderOn"/></Sequence></BehaviorTree></root>"#,
    )
    .unwrap();
    let mut child = console_in(dir.path())
        .args([
            "exec",
            "tree.xml",
            "--config",
            "session.toml",
            "--json",
            "--no-record",
        ])
        .args(["--time-scale", "1"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    read_until(
        &mut out,
        |e| e["event"] == "RUN_STARTED",
        Duration::from_secs(60),
    );
    // The first tick is inside the checker's 30 s hang now.
    std::thread::sleep(Duration::from_millis(300));
    let t0 = Instant::now();
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let rest = read_until(
        &mut out,
        |e| e["event"] == "RUN_ENDED",
        Duration::from_secs(20),
    );
    let code = child.wait().unwrap().code();
    let waited = t0.elapsed();
    assert_eq!(code, Some(130), "{:?}", names(&rest));
    assert!(
        waited < Duration::from_secs(5),
        "the stop waited for the hung call: {waited:?}"
    );
    let stopped = rest.iter().find(|e| e["event"] == "STOPPED").unwrap();
    let latency = stopped["latency_ms"].as_f64().unwrap();
    // One control period is 20 ms; slack for a loaded 2-core machine.
    assert!(
        latency <= 20.0 + 30.0,
        "the robot was stopped {latency} ms after the request"
    );
    let lost = rest.iter().find(|e| e["event"] == "PLUGIN_STATUS").unwrap();
    assert_eq!(lost["state"], "abandoned");
    assert_eq!(lost["plugin"], "fixture");
    assert!(
        !names(&rest).contains(&"ACTION_STARTED"),
        "nothing started after the stop"
    );
    assert!(!names(&rest).contains(&"OPERATOR_ALERT"));
}

#[cfg(unix)]
#[test]
fn ctrl_c_during_a_slow_llm_call_stops_at_once_and_the_session_resumes() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let slow_update = Arc::new(AtomicBool::new(true));
    let server = ScriptedServer::start(smoothie::respond(slow_update.clone()));
    let session = session_file(dir.path(), &server.url, "");
    answers_file(dir.path(), "");
    let mut args = run_args(&session);
    args.extend(
        [
            "--instruction",
            "Make a smoothie",
            "--answers",
            "answers.toml",
        ]
        .map(String::from),
    );
    let mut child = spawn_run(dir.path(), &args);
    let mut out = BufReader::new(child.stdout.take().unwrap());
    // The update call that follows TURN takes 30 s on the server.
    let got = read_until(&mut out, |e| e["event"] == "TURN", Duration::from_secs(60));
    let id = got[0]["session"].as_str().unwrap().to_string();
    std::thread::sleep(Duration::from_millis(200));
    let t0 = Instant::now();
    Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    let code = child.wait().unwrap().code();
    assert!(
        t0.elapsed() < Duration::from_secs(5),
        "waited {:?} for the call",
        t0.elapsed()
    );
    assert_eq!(code, Some(130));
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut out, &mut rest).unwrap();
    assert!(
        rest.contains(r#""status":"stopped""#),
        "the session is left stopped: {rest}"
    );
    let store = Store::open(&dir.path().join("sessions.sqlite")).unwrap();
    assert_eq!(store.session(&id).unwrap().status, "stopped");
    drop(store);
    // Resumed: everything before the cancelled call comes from the recording.
    slow_update.store(false, std::sync::atomic::Ordering::SeqCst);
    let out = console_in(dir.path())
        .args(run_args(&session))
        .args(["--resume", &id, "--answers", "answers.toml", "--seed", "2"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = values(&lines(&out.stdout));
    let calls: Vec<(&str, bool)> = v
        .iter()
        .filter(|e| e["event"] == "LLM_CALL")
        .map(|e| {
            (
                e["purpose"].as_str().unwrap(),
                e["memoized"].as_bool().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        calls,
        [
            ("generate", true),
            ("analyze", true),
            ("plugin expert-llm", true),
            ("plugin expert-llm", true),
            ("plugin expert-llm", true),
            ("update", false),
            ("analyze", false)
        ]
    );
    assert!(names(&v).contains(&"RUN_ENDED"));
}
