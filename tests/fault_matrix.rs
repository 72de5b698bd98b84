//! The fault matrix (issue 14): every fault from outside the console, each with
//! its defined outcome and nothing the operator entered lost.
//!
//! | fault | outcome |
//! |---|---|
//! | LLM 429 once (Retry-After) | retried; the session completes |
//! | LLM 5xx, timeout, garbage, oversized reply | `plan` fails in one line naming the fault and `--resume`; resuming asks nothing again |
//! | expert plugin panics or hangs | it abstains on everything (a warning names it); the cascade goes on |
//! | robot driver error mid-action | the run ends naming the node; the tree is halted and the robot stopped |
//! | the store's disk fills (a file-size limit) during a dialogue | `plan` fails in one line naming the store; the answers stored before are kept, and resuming asks only what was not stored |

use moa_e2e_tests::{console_in, exec_in, json_lines, plugin_dir, smoothie, ScriptedServer};
use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// The smoothie session in `dir` (its store there too), its plugins from
/// `plugins`, the planner model retried once, quickly, with a short timeout;
/// `extra` appended.
fn session_file(plugins: &Path, dir: &Path, url: &str, extra: &str) -> PathBuf {
    let text = smoothie::planning_config(plugins, url).replace(
        "model = \"scripted-planner\"\ntemperature = 0.0\nretries = 0",
        "model = \"scripted-planner\"\ntemperature = 0.0\nretries = 1\nbackoff_s = 0.01\ntimeout_s = 1",
    );
    let path = dir.join("session.toml");
    std::fs::write(&path, format!("{text}\n{extra}")).unwrap();
    path
}

/// Starts `plan --json --answers - --config SESSION` with `args` (a new
/// instruction or a resume), every stream piped.
fn spawn_plan(dir: &Path, session: &Path, args: &[&str]) -> Child {
    console_in(dir)
        .arg("plan")
        .args(args)
        .args(["--json", "--answers", "-", "--config"])
        .arg(session)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// A new smoothie session, its operator on stdin (see `drive`).
fn start_plan(dir: &Path, session: &Path) -> Child {
    spawn_plan(dir, session, &["--instruction", "Make a smoothie"])
}

/// What one `plan` printed, with the session id and the labels it asked for.
struct Planned {
    events: Vec<Value>,
    stderr: String,
    ok: bool,
    session: Option<String>,
    asked: Vec<String>,
}

/// Drives the operator's side: confirms the proxies (Q1 edited), answers Q4,
/// and calls `at_ask` just before answering (the disk-full case sets its limit
/// there).
fn drive(mut child: Child, mut at_ask: impl FnMut(&Child)) -> Planned {
    let mut stdin = child.stdin.take().unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut stderr_pipe = child.stderr.take().unwrap();
    let err_thread = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut stderr_pipe, &mut s);
        s
    });
    let mut events = Vec::new();
    let mut asked = Vec::new();
    let mut session = None;
    for line in BufReader::new(stdout).lines() {
        let Ok(line) = line else { break };
        let Ok(e) = serde_json::from_str::<Value>(&line) else {
            continue;
        };
        match e["event"].as_str().unwrap_or_default() {
            "CONFIRM" => {
                let _ = writeln!(
                    stdin,
                    "{{\"decisions\": {{\"Q1\": {{\"edit\": \"three strawberries\"}}}}}}"
                );
            }
            "ASK" => {
                asked.push(e["label"].as_str().unwrap_or_default().to_string());
                at_ask(&child);
                let _ = writeln!(stdin, "{{\"label\": \"Q4\", \"text\": \"the tall glass\"}}");
            }
            "TREE" if session.is_none() => {
                session = e["path"]
                    .as_str()
                    .and_then(|p| Path::new(p).parent()?.file_name())
                    .map(|s| s.to_string_lossy().to_string());
            }
            _ => {}
        }
        events.push(e);
    }
    drop(stdin);
    let status = child.wait().unwrap();
    Planned {
        events,
        stderr: err_thread.join().unwrap(),
        ok: status.success(),
        session,
        asked,
    }
}

/// Resumes `id` with no operator at all: anything asked again fails it.
fn resume(dir: &Path, session: &Path, id: &str, answers: Option<&str>) -> Planned {
    let mut child = spawn_plan(dir, session, &["--resume", id]);
    let mut stdin = child.stdin.take().unwrap();
    if let Some(a) = answers {
        writeln!(stdin, "{a}").unwrap();
    }
    drop(stdin);
    let out = child.wait_with_output().unwrap();
    let ev = json_lines(&out.stdout);
    Planned {
        asked: ev
            .iter()
            .filter(|e| e["event"] == "ASK")
            .map(|e| e["label"].as_str().unwrap_or_default().to_string())
            .collect(),
        events: ev,
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        ok: out.status.success(),
        session: Some(id.to_string()),
    }
}

fn answer<'a>(p: &'a Planned, label: &str) -> Option<&'a Value> {
    p.events
        .iter()
        .find(|e| e["event"] == "ANSWER" && e["label"] == label)
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum LlmFault {
    RateLimitedOnce,
    ServerError,
    Timeout,
    Garbage,
    Oversized,
}

/// The smoothie's server, with `fault` on every planner call that updates the
/// tree while `on` is set (`RateLimitedOnce`: the first only).
fn faulty_server(fault: LlmFault, on: Arc<AtomicBool>) -> (ScriptedServer, Arc<AtomicU32>) {
    let updates = Arc::new(AtomicU32::new(0));
    let count = updates.clone();
    let normal = smoothie::respond(Arc::new(AtomicBool::new(false)));
    let server = ScriptedServer::start_with_headers(Box::new(move |path, body: &Value| {
        let prompt = body["messages"][0]["content"].as_str().unwrap_or_default();
        if prompt.contains("Update the behavior tree") {
            let n = count.fetch_add(1, Ordering::SeqCst);
            if on.load(Ordering::SeqCst) && (fault != LlmFault::RateLimitedOnce || n == 0) {
                let none = Vec::new();
                return match fault {
                    LlmFault::RateLimitedOnce => (
                        429,
                        "{\"error\": \"slow down\"}".into(),
                        Duration::ZERO,
                        vec![("Retry-After".into(), "0".into())],
                    ),
                    LlmFault::ServerError => (503, "upstream died".into(), Duration::ZERO, none),
                    LlmFault::Timeout => (200, "{}".into(), Duration::from_secs(3), none),
                    LlmFault::Garbage => (200, "<html>oops</html>".into(), Duration::ZERO, none),
                    LlmFault::Oversized => (200, "x".repeat(17 << 20), Duration::ZERO, none),
                };
            }
        }
        let (status, text, delay) = normal(path, body);
        (status, text, delay, Vec::new())
    }));
    (server, updates)
}

#[test]
fn llm_faults_on_the_tree_update_fail_in_one_line_and_resume_asks_nothing_again() {
    let dir = plugin_dir(&["expert-llm"]);
    // Server errors and timeouts are retried (once, as configured); a reply that
    // is not what the API promises is not.
    for (fault, said, attempts) in [
        (LlmFault::ServerError, "HTTP 503", 2),
        (LlmFault::Timeout, "no answer within 1s", 2),
        (LlmFault::Garbage, "not what the API promises", 1),
        (LlmFault::Oversized, "over 16 MiB", 1),
    ] {
        let on = Arc::new(AtomicBool::new(true));
        let (server, updates) = faulty_server(fault, on.clone());
        let case = dir.path().join(format!("{fault:?}"));
        std::fs::create_dir_all(&case).unwrap();
        let session = session_file(dir.path(), &case, &server.url, "");
        let p = drive(start_plan(&case, &session), |_| {});
        assert!(!p.ok, "{fault:?}: plan succeeded");
        assert_eq!(p.asked, ["Q4"], "{fault:?}");
        // Then one line naming the fault and the way back.
        assert_eq!(updates.load(Ordering::SeqCst), attempts, "{fault:?}");
        let err: Vec<&str> = p.stderr.lines().filter(|l| !l.trim().is_empty()).collect();
        assert_eq!(err.len(), 1, "{fault:?}: {}", p.stderr);
        let id = p.session.clone().expect("the first TREE names the session");
        assert!(err[0].contains(said), "{fault:?}: {}", err[0]);
        assert!(
            err[0].contains(&format!("--resume {id}")),
            "{fault:?}: {}",
            err[0]
        );

        on.store(false, Ordering::SeqCst);
        let r = resume(&case, &session, &id, None);
        assert!(r.ok, "{fault:?}: {}\n{:?}", r.stderr, r.events);
        assert!(r.asked.is_empty(), "{fault:?}: asked again {:?}", r.asked);
        assert!(
            !r.events.iter().any(|e| e["event"] == "CONFIRM"),
            "{fault:?}"
        );
        assert_eq!(answer(&r, "Q1").unwrap()["text"], "three strawberries");
        assert_eq!(answer(&r, "Q4").unwrap()["text"], "the tall glass");
        assert!(r.events.iter().any(|e| e["event"] == "DONE"), "{fault:?}");
    }
}

#[test]
fn a_rate_limit_is_waited_out_and_the_session_completes() {
    let dir = plugin_dir(&["expert-llm"]);
    let (server, updates) =
        faulty_server(LlmFault::RateLimitedOnce, Arc::new(AtomicBool::new(true)));
    let session = session_file(dir.path(), dir.path(), &server.url, "");
    let p = drive(start_plan(dir.path(), &session), |_| {});
    assert!(p.ok, "{}", p.stderr);
    assert!(p.events.iter().any(|e| e["event"] == "DONE"));
    // The 429, then the retry that answered; the next turn's update is the third.
    assert!(updates.load(Ordering::SeqCst) >= 2);
    assert_eq!(answer(&p, "Q4").unwrap()["text"], "the tall glass");
}

#[test]
fn an_expert_that_panics_or_hangs_abstains_and_the_cascade_goes_on() {
    let dir = plugin_dir(&["expert-llm", "fixture"]);
    let (server, _) = faulty_server(LlmFault::ServerError, Arc::new(AtomicBool::new(false)));
    for (name, config) in [
        ("panics", r#"{ on = "answer", do = "panic" }"#),
        ("hangs", r#"{ on = "answer", do = "hang", hang_s = 30 }"#),
    ] {
        let case = dir.path().join(name);
        std::fs::create_dir_all(&case).unwrap();
        let session = session_file(
            dir.path(),
            &case,
            &server.url,
            "[exec]\nexpert_call_s = 1\n",
        );
        // The misbehaving expert goes first in the cascade.
        let text = std::fs::read_to_string(&session).unwrap().replacen(
            "[[experts]]",
            &format!("[[experts]]\nname = \"flaky\"\nplugin = \"fixture\"\nconfig = {config}\n\n[[experts]]"),
            1,
        );
        std::fs::write(&session, text).unwrap();
        let started = std::time::Instant::now();
        let p = drive(start_plan(&case, &session), |_| {});
        assert!(p.ok, "{name}: {}", p.stderr);
        let warned = p.events.iter().any(|e| {
            e["event"] == "WARNING"
                && e["message"]
                    .as_str()
                    .is_some_and(|m| m.contains("expert flaky failed and abstains on everything"))
        });
        assert!(warned, "{name}: {:?}", p.events);
        // The others answered as without it; the operator was asked Q4 only.
        assert_eq!(p.asked, ["Q4"], "{name}");
        assert!(
            answer(&p, "Q2").is_some() && answer(&p, "Q3").is_some(),
            "{name}"
        );
        assert!(p.events.iter().any(|e| e["event"] == "DONE"), "{name}");
        // A hang costs its budget per call, not the fixture's 30 s.
        assert!(started.elapsed() < Duration::from_secs(25), "{name}");
    }
}

#[test]
fn a_robot_driver_error_mid_action_halts_the_tree_and_stops_the_robot() {
    let dir = plugin_dir(&["fixture"]);
    let tree = r#"<root BTCPP_format="4" main_tree_to_execute="T">
  <BehaviorTree ID="T">
    <Sequence>
      <Action ID="Work" name="work"/>
      <Condition ID="IsDone"/>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel><Action ID="Work"/><Condition ID="IsDone"/></TreeNodesModel>
</root>"#;
    // The policy plays 3 chunks of 4 rows; the robot takes 5 commands, then fails.
    let config = r#"
default_policy = "p"
default_checker = "c"
[robot]
plugin = "fixture"
config = { on = "command", do = "error", after = 5 }
[policies.p]
plugin = "fixture"
config = { horizon = 4 }
[checkers.c]
plugin = "fixture"
"#;
    let e = exec_in(dir.path(), tree, config, 0).err().unwrap();
    assert!(!e.contains('\n'), "{e}");
    assert!(e.contains("tree.xml:4:7: node"), "{e}");
    assert!(
        e.contains("robot command failed: backend error: fixture: command fails as configured"),
        "{e}"
    );
    assert!(
        e.contains("the tree was halted and the robot stopped"),
        "{e}"
    );
    // And the same robot with its first five commands only runs the tree.
    let fine = config.replace("do = \"error\", after = 5", "do = \"ok\"");
    let run = exec_in(dir.path(), tree, &fine, 0).unwrap();
    assert_eq!(run.summary.status, moa_console::bt::engine::Status::Success);
}

/// Sets the file-size limit of a running process (RLIMIT_FSIZE): any write
/// that would grow a file past `bytes` fails with EFBIG.
#[cfg(target_os = "linux")]
fn limit_file_size(pid: u32, bytes: u64) {
    let lim = libc::rlimit {
        rlim_cur: bytes,
        rlim_max: bytes,
    };
    // SAFETY: a plain syscall on a child of this process; the struct outlives it.
    let rc = unsafe {
        libc::prlimit(
            pid as libc::pid_t,
            libc::RLIMIT_FSIZE,
            &lim,
            std::ptr::null_mut(),
        )
    };
    assert_eq!(rc, 0, "prlimit: {}", std::io::Error::last_os_error());
}

#[cfg(target_os = "linux")]
#[test]
fn a_full_disk_during_the_dialogue_keeps_the_answers_given_and_says_so() {
    let dir = plugin_dir(&["expert-llm"]);
    let (server, _) = faulty_server(LlmFault::ServerError, Arc::new(AtomicBool::new(false)));
    let session = session_file(dir.path(), dir.path(), &server.url, "");
    let store = dir.path().join("sessions.sqlite");
    let wal = dir.path().join("sessions.sqlite-wal");
    // When Q4 is asked, the proxy decisions are stored: from now on no file may
    // grow, so the next commit (Q4's answer) cannot be written.
    let p = drive(start_plan(dir.path(), &session), |child| {
        let size = |p: &Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
        limit_file_size(child.id(), size(&store).max(size(&wal)));
    });
    assert!(!p.ok, "plan went on with a full disk");
    assert_eq!(p.asked, ["Q4"]);
    let err: Vec<&str> = p.stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(err.len(), 1, "{}", p.stderr);
    let id = p.session.clone().unwrap();
    assert!(err[0].contains("sessions.sqlite"), "{}", err[0]);
    assert!(
        err[0].contains("the answers recorded before are kept")
            && err[0].contains(&format!("--resume {id}")),
        "{}",
        err[0]
    );

    // With room again: the edit of Q1 survived, only Q4 is asked again.
    let r = resume(
        dir.path(),
        &session,
        &id,
        Some("{\"label\": \"Q4\", \"text\": \"the tall glass\"}"),
    );
    assert!(r.ok, "{}\n{:?}", r.stderr, r.events);
    assert!(!r.events.iter().any(|e| e["event"] == "CONFIRM"));
    assert_eq!(r.asked, ["Q4"]);
    assert_eq!(answer(&r, "Q1").unwrap()["text"], "three strawberries");
    assert!(r.events.iter().any(|e| e["event"] == "DONE"));
}
