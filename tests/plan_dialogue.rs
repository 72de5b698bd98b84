//! Whole planning sessions of the real binary against a scripted OpenAI-compatible
//! server: three experts and an operator; every question answered exactly once;
//! kill -9 mid-dialogue and --resume asks nothing again.

use moa_e2e_tests::{built, console_in, json_lines, plugin_dir, smoothie, ScriptedServer};
use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

fn session_file(dir: &Path, url: &str) -> std::path::PathBuf {
    let path = dir.join("session.toml");
    std::fs::write(&path, smoothie::planning_config(dir, url)).unwrap();
    path
}

fn respond(update_delay: Arc<AtomicBool>) -> Box<moa_e2e_tests::Respond> {
    smoothie::respond(update_delay)
}

#[test]
fn a_smoothie_session_with_three_experts_answers_every_question_once() {
    let dir = plugin_dir(&["expert-llm"]);
    let server = ScriptedServer::start(respond(Arc::new(AtomicBool::new(false))));
    let session = session_file(dir.path(), &server.url);
    std::fs::write(
        dir.path().join("answers.toml"),
        "[answers]\ncup = \"the tall glass\"\n",
    )
    .unwrap();
    let out = console_in(dir.path())
        .args([
            "plan",
            "--json",
            "--instruction",
            "Make a smoothie",
            "--answers",
            "answers.toml",
            "--config",
        ])
        .arg(&session)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let ev = json_lines(&out.stdout);
    let of = |k: &str| ev.iter().filter(|e| e["event"] == k).collect::<Vec<_>>();
    assert_eq!(of("QUESTION").len(), 4);
    let answers = of("ANSWER");
    let by: Vec<(String, String)> = answers
        .iter()
        .map(|a| {
            (
                a["label"].as_str().unwrap().to_string(),
                a["by"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    assert_eq!(
        by,
        [
            ("Q2".to_string(), "robot".to_string()),
            ("Q1".into(), "smoothie".into()),
            ("Q3".into(), "commonsense".into()),
            ("Q4".into(), "operator".into())
        ]
    );
    assert_eq!(answers[3]["text"], "the tall glass");
    let turn = of("TURN");
    assert_eq!(turn[0]["questions"], 4);
    assert_eq!(turn[0]["proxy"], 3);
    assert_eq!(turn[0]["rho"], 0.75);
    assert_eq!(turn[0]["expert_calls"], 3);
    assert!(of("WARNING").iter().any(|w| w["message"]
        .as_str()
        .unwrap()
        .contains("expert smoothie: dropped answers to questions not in its residual: Q2")));
    let done = of("DONE")[0].clone();
    assert_eq!(done["rho"], 0.75);
    // The final tree loads in BT.CPP terms: our checker accepts it.
    let tree = done["tree"].as_str().unwrap();
    let check = Command::new(built("moa-console"))
        .args(["bt", "check"])
        .arg(dir.path().join(tree))
        .output()
        .unwrap();
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stdout)
    );
    assert!(
        std::fs::read_to_string(dir.path().join(tree))
            .unwrap()
            .contains("<Fallback"),
        "written for BT.CPP"
    );
    // The smoothie expert saw only the residual.
    let prompts = server.prompts();
    let domain = prompts
        .iter()
        .find(|p| p.contains("You are the Task Domain Expert"))
        .unwrap();
    assert!(!domain.contains("Q2: Can the robot"), "{domain}");
    // The store has it all.
    let export = console_in(dir.path())
        .args([
            "sessions",
            "export",
            done["session"].as_str().unwrap(),
            "--store",
            "sessions.sqlite",
        ])
        .output()
        .unwrap();
    let v: Value = serde_json::from_slice(&export.stdout).unwrap();
    assert_eq!(v["session"]["status"], "planned");
    assert_eq!(v["exchanges"].as_array().unwrap().len(), prompts.len());
    assert!(!String::from_utf8_lossy(&export.stdout).contains("api_key"));

    // A replay re-runs the recording as a new session without calling any model.
    let calls = server.requests.lock().unwrap().len();
    let out = console_in(dir.path())
        .args([
            "plan",
            "--json",
            "--replay",
            done["session"].as_str().unwrap(),
            "--config",
        ])
        .arg(&session)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        server.requests.lock().unwrap().len(),
        calls,
        "no model was called"
    );
    let replayed = json_lines(&out.stdout);
    let redone = replayed.iter().find(|e| e["event"] == "DONE").unwrap();
    assert_ne!(redone["session"], done["session"]);
    assert_eq!(redone["rho"], 0.75);
    assert_eq!(
        std::fs::read_to_string(dir.path().join(redone["tree"].as_str().unwrap())).unwrap(),
        std::fs::read_to_string(dir.path().join(tree)).unwrap()
    );
}

#[test]
fn a_rejected_proxy_answer_goes_to_the_operator_and_the_question_cap_warns() {
    let dir = plugin_dir(&["expert-llm"]);
    let server = ScriptedServer::start(respond(Arc::new(AtomicBool::new(false))));
    let session = session_file(dir.path(), &server.url);
    let text = std::fs::read_to_string(&session)
        .unwrap()
        .replace("max_turns = 4", "max_turns = 4\nmax_questions = 3");
    std::fs::write(&session, text).unwrap();
    std::fs::write(
        dir.path().join("answers.toml"),
        "[answers]\n\"*\" = \"the operator says so\"\n[proxy]\nQ2 = \"reject\"\nQ1 = \"edit: three\"\n",
    )
    .unwrap();
    let out = console_in(dir.path())
        .args([
            "plan",
            "--json",
            "--instruction",
            "Make a smoothie",
            "--answers",
            "answers.toml",
            "--config",
        ])
        .arg(&session)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ev = json_lines(&out.stdout);
    let answers: Vec<(String, String, String)> = ev
        .iter()
        .filter(|e| e["event"] == "ANSWER")
        .map(|e| {
            (
                e["label"].as_str().unwrap().to_string(),
                e["by"].as_str().unwrap().to_string(),
                e["status"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let s = |a: &str, b: &str, c: &str| (a.to_string(), b.to_string(), c.to_string());
    assert_eq!(
        answers,
        [
            s("Q2", "robot", "rejected"),
            s("Q1", "smoothie", "edited"),
            s("Q3", "commonsense", "confirmed"),
            s("Q2", "operator", "given"),
        ]
    );
    let turn = ev.iter().find(|e| e["event"] == "TURN").unwrap();
    assert_eq!(
        (turn["questions"].as_u64(), turn["proxy"].as_u64()),
        (Some(3), Some(2))
    );
    assert!(ev.iter().any(|e| e["event"] == "WARNING"
        && e["message"]
            .as_str()
            .unwrap()
            .contains("the question cap (planner.max_questions) keeps the first 3")));
    // sessions list / show read the same store.
    let list = console_in(dir.path())
        .args(["sessions", "list", "--json", "--store", "sessions.sqlite"])
        .output()
        .unwrap();
    let rows: Value = serde_json::from_slice(&list.stdout).unwrap();
    assert_eq!(rows[0]["instruction"], "Make a smoothie");
    assert_eq!(rows[0]["status"], "planned");
    let show = console_in(dir.path())
        .args([
            "sessions",
            "show",
            rows[0]["id"].as_str().unwrap(),
            "--store",
            "sessions.sqlite",
        ])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&show.stdout);
    assert!(
        text.contains("Q1 How many strawberries go into the smoothie? → three [smoothie, edited]"),
        "{text}"
    );
}

#[test]
fn an_unanswerable_operator_question_ends_with_exit_3() {
    let dir = plugin_dir(&["expert-llm"]);
    let server = ScriptedServer::start(respond(Arc::new(AtomicBool::new(false))));
    let session = session_file(dir.path(), &server.url);
    let out = console_in(dir.path())
        .args([
            "plan",
            "--json",
            "--instruction",
            "Make a smoothie",
            "--config",
        ])
        .arg(&session)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    let ev = json_lines(&out.stdout);
    let need = ev.iter().find(|e| e["event"] == "NEED_OPERATOR").unwrap();
    assert_eq!(need["questions"][0]["label"], "Q4");
}

#[cfg(unix)]
#[test]
fn kill_9_mid_dialogue_then_resume_asks_nothing_twice() {
    let dir = plugin_dir(&["expert-llm"]);
    let slow_update = Arc::new(AtomicBool::new(true));
    let server = ScriptedServer::start(respond(slow_update.clone()));
    let session = session_file(dir.path(), &server.url);
    let mut child = console_in(dir.path())
        .args([
            "plan",
            "--json",
            "--instruction",
            "Make a smoothie",
            "--answers",
            "-",
            "--config",
        ])
        .arg(&session)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut session_id = None;
    let mut asked = Vec::new();
    while let Some(Ok(line)) = lines.next() {
        let e: Value = serde_json::from_str(&line).unwrap();
        match e["event"].as_str().unwrap() {
            "CONFIRM" => writeln!(
                stdin,
                "{{\"decisions\": {{\"Q1\": {{\"edit\": \"three strawberries\"}}}}}}"
            )
            .unwrap(),
            "ASK" => {
                asked.push(e["label"].as_str().unwrap().to_string());
                writeln!(stdin, "{{\"label\": \"Q4\", \"text\": \"the tall glass\"}}").unwrap();
            }
            "TURN" => break, // the update call is now under way (and slow)
            _ => {}
        }
        if e["event"] == "TREE" {
            let path = e["path"].as_str().unwrap();
            session_id = Path::new(path)
                .parent()
                .and_then(|p| p.file_name())
                .map(|s| s.to_string_lossy().to_string());
        }
    }
    assert_eq!(asked, ["Q4"]);
    // Wait for the update request to reach the server, then kill the console hard.
    for _ in 0..200 {
        if server
            .prompts()
            .iter()
            .any(|p| p.contains("Update the behavior tree"))
        {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let before = server.prompts().len();
    slow_update.store(false, Ordering::SeqCst);

    let id = session_id.expect("the session id from the first TREE path");
    let out = console_in(dir.path())
        .args([
            "plan",
            "--json",
            "--answers",
            "-",
            "--resume",
            &id,
            "--config",
        ])
        .arg(&session)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let ev = json_lines(&out.stdout);
    assert!(
        !ev.iter()
            .any(|e| e["event"] == "ASK" || e["event"] == "CONFIRM"),
        "asked again: {ev:?}"
    );
    let edited = ev
        .iter()
        .find(|e| e["event"] == "ANSWER" && e["label"] == "Q1")
        .unwrap();
    assert_eq!(edited["status"], "edited");
    assert_eq!(edited["text"], "three strawberries");
    assert!(ev.iter().any(|e| e["event"] == "DONE"));
    // Only the calls that had not answered before the kill were made again:
    // the update and the second analysis.
    let after: Vec<String> = server.prompts()[before..].to_vec();
    assert_eq!(after.len(), 2, "{after:#?}");
    assert!(
        after[0].contains("Update the behavior tree") && after[0].contains("three strawberries")
    );
    assert!(after[1].contains("What is known so far"));
}
