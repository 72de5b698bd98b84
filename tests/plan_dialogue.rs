//! Whole planning sessions of the real binary against a scripted OpenAI-compatible
//! server: three experts and an operator; every question answered exactly once;
//! kill -9 mid-dialogue and --resume asks nothing again.

use moa_e2e_tests::{built, completion, plugin_dir, ScriptedServer};
use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

fn smoothie_tree() -> String {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/trees/smoothie.xml"),
    )
    .unwrap();
    format!("Here is the tree:\n```xml\n{text}\n```")
}

/// The planner and the three experts, told apart by their prompts.
fn respond(update_delay: Arc<AtomicBool>) -> Box<moa_e2e_tests::Respond> {
    Box::new(move |_, body: &Value| {
        let prompt = body["messages"][0]["content"]
            .as_str()
            .unwrap_or_default()
            .to_string();
        let reply = if prompt.contains("Reply with the XML of the tree only") {
            smoothie_tree()
        } else if prompt.contains("List the information the tree needs") {
            if prompt.contains("What is known so far") {
                "NONE".to_string()
            } else {
                "Q1: How many strawberries go into the smoothie?\nQ2: Can the robot close the blender lid?\nQ3: Should the blender be switched off after blending?\nQ4: Which cup does the customer want?".to_string()
            }
        } else if prompt.contains("You are the Robot Expert") {
            "a) Analysis of answerability\nQ2 is about the robot's skills.\nb) Answer\nQ2: Yes, it has the CloseBlenderLid skill.\nc) Output of questions not answered\nQ1: How many strawberries go into the smoothie?\nQ3: Should the blender be switched off after blending?\nQ4: Which cup does the customer want?".to_string()
        } else if prompt.contains("You are the Task Domain Expert") {
            // Also answers Q2, which is no longer in its residual: dropped by the host.
            "a) Analysis\nThe manual gives the recipe.\nb) Answer\nQ1: Two strawberries.\nQ2: Of course.\nc) Output of questions not answered\nQ3, Q4".to_string()
        } else if prompt.contains("You are the Commonsense Expert") {
            "a) Analysis\nMachines are switched off after use.\nb) Answer\nQ3: Yes, switch it off.\nc) Output of questions not answered\nQ4: Which cup does the customer want?".to_string()
        } else if prompt.contains("Update the behavior tree") {
            if update_delay.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_secs(30));
            }
            smoothie_tree()
        } else {
            return (400, format!("unexpected prompt: {prompt}"), Duration::ZERO);
        };
        (200, completion(&reply), Duration::ZERO)
    })
}

fn session_file(dir: &Path, url: &str) -> std::path::PathBuf {
    let platform = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/platforms/aloha.toml");
    let prompts = Path::new(env!("CARGO_MANIFEST_DIR")).join("../prompts/prerequisites");
    let text = format!(
        r#"
plugin_dirs = [{dir:?}]
store = "sessions.sqlite"

[models.planner]
provider = "openai"
base_url = "{url}/v1"
model = "scripted-planner"
temperature = 0.0
retries = 0

[models.experts]
provider = "openai"
base_url = "{url}/v1"
model = "scripted-expert"
retries = 0

[planner]
model = "planner"
max_turns = 4

[[experts]]
name = "robot"
plugin = "expert-llm"
config = {{ title = "Robot Expert", model = "experts", platform = {platform:?} }}

[[experts]]
name = "smoothie"
plugin = "expert-llm"
config = {{ title = "Task Domain Expert", model = "experts", prerequisites = {smoothie:?} }}

[[experts]]
name = "commonsense"
plugin = "expert-llm"
config = {{ title = "Commonsense Expert", model = "experts", prerequisites = {commonsense:?} }}

[vocabulary.actions]
PutOneStrawberryInBlender = "put one strawberry in the blender"
PutOneBananaInBlender = "put one banana in the blender"
PutOneKiwiInBlender = "put one kiwi in the blender"
CloseBlenderLid = "close the lid"
SwitchBlenderOn = "switch the blender on"
SwitchBlenderOff = "switch the blender off"
InformStaffProblem = "ask the staff for help"

[vocabulary.conditions]
IsStrawberryAvailable = "a strawberry is on the counter"
IsStrawberryInBlender = "the strawberry is in the jar"
IsBananaAvailable = "a banana is on the counter"
IsBananaInBlender = "the banana is in the jar"
IsKiwiAvailable = "a kiwi is on the counter"
IsKiwiInBlender = "the kiwi is in the jar"
IsBlenderLidClosed = "the lid is on"
IsBlenderOn = "the blender runs"
IsBlenderOff = "the blender is off"
"#,
        dir = dir.display().to_string(),
        platform = platform.display().to_string(),
        smoothie = prompts.join("smoothie.md").display().to_string(),
        commonsense = prompts.join("commonsense.md").display().to_string(),
    );
    let path = dir.join("session.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn console(dir: &Path) -> Command {
    let mut c = Command::new(built("moa-console"));
    c.current_dir(dir).env("XDG_STATE_HOME", dir.join("state"));
    c
}

fn events(stdout: &[u8]) -> Vec<Value> {
    String::from_utf8_lossy(stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect()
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
    let out = console(dir.path())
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
    let ev = events(&out.stdout);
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
    let export = console(dir.path())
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
    let out = console(dir.path())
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
    let replayed = events(&out.stdout);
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
    let out = console(dir.path())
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
    let ev = events(&out.stdout);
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
    let list = console(dir.path())
        .args(["sessions", "list", "--json", "--store", "sessions.sqlite"])
        .output()
        .unwrap();
    let rows: Value = serde_json::from_slice(&list.stdout).unwrap();
    assert_eq!(rows[0]["instruction"], "Make a smoothie");
    assert_eq!(rows[0]["status"], "planned");
    let show = console(dir.path())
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
    let out = console(dir.path())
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
    let ev = events(&out.stdout);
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
    let mut child = console(dir.path())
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
    let out = console(dir.path())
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
    let ev = events(&out.stdout);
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
