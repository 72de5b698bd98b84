//! The `exec`, `stats` and `bt estimate --from-runs` commands of the real binary,
//! with the real plugins; an operator stop by SIGINT halts within one period.

use moa_e2e_tests::{built, plugin_dir};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};

fn session_file(dir: &Path, extra: &str) -> std::path::PathBuf {
    moa_e2e_tests::sim_aloha_session(dir, extra)
}

fn tree() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/trees/smoothie.xml")
}

fn console() -> Command {
    let mut c = Command::new(built("moa-console"));
    c.env("XDG_STATE_HOME", std::env::temp_dir().join("moa-e2e-state"));
    c
}

/// The events of a successful `exec --json` run (`last_arg`: a path after `args`).
fn exec_json(
    tree: &Path,
    session: &Path,
    args: &[&str],
    last_arg: Option<&Path>,
) -> Vec<serde_json::Value> {
    let mut c = console();
    c.arg("exec")
        .arg(tree)
        .arg("--config")
        .arg(session)
        .arg("--json")
        .args(args);
    if let Some(p) = last_arg {
        c.arg(p);
    }
    let out = c.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect::<Vec<serde_json::Value>>()
        .split_last()
        .map(|(end, run)| {
            // Every stream ends by saying how the session ended, with the
            // exit code the process gave; the run's events come before it.
            assert_eq!(end["event"], "SESSION_ENDED", "{end}");
            assert_eq!(end["exit"], 0, "{end}");
            run.to_vec()
        })
        .unwrap_or_default()
}

#[test]
fn exec_records_outcomes_that_stats_and_estimate_read_back() {
    let dir = plugin_dir(&["sim-aloha"]);
    let session = session_file(dir.path(), "");
    let record = dir.path().join("outcomes.jsonl");
    let events = exec_json(
        &tree(),
        &session,
        &["--seed", "1", "--record"],
        Some(&record),
    );
    // The stream's first line says its version.
    assert_eq!(events[0]["event"], "STREAM");
    assert_eq!(events[0]["version"], moa_console::session::STREAM_VERSION);
    // Then what the plugin directories held, then the run.
    assert_eq!(events[1]["event"], "PLUGINS");
    assert_eq!(events[2]["event"], "RUN_STARTED");
    let last = events.last().unwrap();
    assert_eq!(last["event"], "RUN_ENDED");
    assert_eq!(last["status"], "SUCCESS");
    assert!(events
        .iter()
        .any(|e| e["event"] == "OPERATOR_ALERT" && e["name"] == "ask staff: strawberry"));

    let out = console()
        .args(["stats", "--record"])
        .arg(&record)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    // Seed 1: four strawberry attempts, one verified.
    assert!(
        text.contains("| PutOneStrawberryInBlender | 1/4 (0.25) |"),
        "{text}"
    );
    let out = console()
        .args(["stats", "--json", "--record"])
        .arg(&record)
        .output()
        .unwrap();
    let rows: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(rows
        .as_array()
        .unwrap()
        .iter()
        .all(|r| r["policy"] == "skills"));

    let out = console()
        .args(["bt", "estimate"])
        .arg(tree())
        .args(["--json", "--from-runs"])
        .arg(&record)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let est: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let p = est["estimate"].as_f64().unwrap();
    assert!(p > 0.0 && p < 1.0, "{est}");
}

#[test]
fn exec_under_a_planning_session_records_its_outcomes_in_the_store() {
    let dir = plugin_dir(&["sim-aloha"]);
    let session = session_file(dir.path(), "");
    // A top-level key: before the first table.
    let text = std::fs::read_to_string(&session).unwrap();
    std::fs::write(&session, format!("store = \"sessions.sqlite\"\n{text}")).unwrap();
    let store = moa_console::session::Store::open(&dir.path().join("sessions.sqlite")).unwrap();
    let id = store.create_session("Make a smoothie", "").unwrap();
    let out = console()
        .arg("exec")
        .arg(tree())
        .arg("--config")
        .arg(&session)
        .args(["--seed", "1", "--no-record", "--session", &id])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let outcomes = store.outcomes(&id).unwrap();
    let strawberries: Vec<bool> = outcomes
        .iter()
        .filter(|o| o.outcome.action_id == "PutOneStrawberryInBlender")
        .map(|o| o.outcome.success)
        .collect();
    assert_eq!(strawberries, [false, false, false, true], "seed 1");
    assert_eq!(
        store.export(&id).unwrap()["outcomes"]
            .as_array()
            .unwrap()
            .len(),
        outcomes.len()
    );
    // An unknown session is refused before anything runs.
    let out = console()
        .arg("exec")
        .arg(tree())
        .arg("--config")
        .arg(&session)
        .args(["--no-record", "--session", "nope"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no session nope in the store"));
}

#[test]
fn the_readable_trace_ends_with_a_per_node_table() {
    let dir = plugin_dir(&["sim-aloha"]);
    let session = session_file(dir.path(), "");
    let out = console()
        .arg("exec")
        .arg(tree())
        .arg("--config")
        .arg(&session)
        .args(["--seed", "2", "--no-record"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("▶ put one strawberry in the blender [PutOneStrawberryInBlender via skills] attempt 1/3"), "{text}");
    assert!(
        text.contains("? IsBlenderOff: holds (the blender is off) → SUCCESS"),
        "{text}"
    );
    let table = text
        .lines()
        .skip_while(|l| !l.starts_with("node"))
        .collect::<Vec<_>>();
    assert!(
        table
            .iter()
            .any(|l| l.starts_with("■ put one strawberry in the blender")
                && l.split_whitespace().rev().take(4).collect::<Vec<_>>()
                    == ["5.96s", "0", "2", "2"]),
        "{text}"
    );
    assert!(
        text.trim_end()
            .ends_with("SUCCESS after 30.64 s (1533 ticks) — every step verified"),
        "{text}"
    );
}

#[test]
fn an_action_without_a_policy_is_named_with_its_place_in_the_tree() {
    let dir = plugin_dir(&["sim-aloha"]);
    let session = session_file(dir.path(), "");
    let text = std::fs::read_to_string(&session)
        .unwrap()
        .replace("default_policy = \"skills\"\n", "");
    std::fs::write(&session, text).unwrap();
    let out = console()
        .arg("exec")
        .arg(tree())
        .arg("--config")
        .arg(&session)
        .arg("--no-record")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("smoothie.xml:15:17: cannot create leaf PutOneStrawberryInBlender: no policy for action PutOneStrawberryInBlender: add [actions.PutOneStrawberryInBlender] policy = \"...\" (or default_policy)"), "{err}");
}

#[cfg(unix)]
#[test]
fn sigint_halts_the_tree_and_stops_the_robot_within_one_control_period() {
    let dir = plugin_dir(&["sim-aloha"]);
    let session = session_file(dir.path(), "");
    let mut child = console()
        .arg("exec")
        .arg(tree())
        .arg("--config")
        .arg(&session)
        .args(["--seed", "2", "--json", "--no-record", "--time-scale", "1"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut events = Vec::new();
    // Wait until an action runs in real time, then interrupt.
    for line in lines.by_ref() {
        let e: serde_json::Value = serde_json::from_str(&line.unwrap()).unwrap();
        let started = e["event"] == "ACTION_STARTED";
        events.push(e);
        if started {
            break;
        }
    }
    // Some real-time periods first, so that the loop's rate is measured.
    std::thread::sleep(std::time::Duration::from_millis(300));
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    for line in lines {
        events.push(serde_json::from_str(&line.unwrap()).unwrap());
    }
    let code = child.wait().unwrap().code();
    assert_eq!(code, Some(130), "{events:?}");
    let halted = events
        .iter()
        .position(|e| e["event"] == "ACTION_ENDED" && e["end"] == "halted")
        .expect("the running action was halted");
    let stopped = events.iter().position(|e| e["event"] == "STOPPED").unwrap();
    assert!(halted < stopped);
    let latency = events[stopped]["latency_ms"].as_f64().unwrap();
    assert!(
        latency <= 20.0,
        "stopped {latency} ms after the request; the period is 20 ms"
    );
    let (said, events) = events.split_last().unwrap();
    assert_eq!(said["event"], "SESSION_ENDED");
    assert_eq!(
        (&said["result"], &said["exit"]),
        (&"stopped".into(), &130.into())
    );
    // Stopped in the first strawberry, before any banana or kiwi: under `exec`
    // (no planning, no tree version) the steps not reached are planned as
    // their Repeats' `num_cycles` say, as under `run`.
    let planned = |step: &str| {
        let row = said["steps"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["step"] == step)
            .unwrap_or_else(|| panic!("{step} is not in {said}"));
        (row["planned"].as_u64(), row["verified"].as_u64())
    };
    assert_eq!(
        planned("PutOneBananaInBlender"),
        (Some(2), Some(0)),
        "{said}"
    );
    assert_eq!(planned("PutOneKiwiInBlender"), (Some(1), Some(0)), "{said}");
    assert_eq!(planned("PutOneStrawberryInBlender").0, Some(2), "{said}");
    let started = &events[events
        .iter()
        .position(|e| e["event"] == "RUN_STARTED")
        .unwrap()];
    assert!(
        started["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .any(|n| n["id"] == "Repeat" && n["num_cycles"] == 2),
        "{started}"
    );
    let end = events.last().unwrap();
    assert_eq!(end["event"], "RUN_ENDED");
    assert_eq!(end["stopped"], true);
    assert!(
        end["loop"]["periods"].as_u64().unwrap() > 0,
        "real-time periods are measured"
    );
}

/// A stopped exec closes by saying so (not "RUNNING after …"), and that the
/// robot was safe-stopped.
#[cfg(unix)]
#[test]
fn a_stopped_exec_says_it_stopped_and_safe_stopped_the_robot() {
    let dir = plugin_dir(&["sim-aloha"]);
    let session = session_file(dir.path(), "");
    let mut child = console()
        .arg("exec")
        .arg(tree())
        .arg("--config")
        .arg(&session)
        .args(["--seed", "2", "--no-record", "--time-scale", "1"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut text = String::new();
    for line in lines.by_ref() {
        let line = line.unwrap();
        let started = line.contains("▶ ");
        text += &line;
        text += "\n";
        if started {
            break;
        }
    }
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    for line in lines {
        text += &line.unwrap();
        text += "\n";
    }
    assert_eq!(child.wait().unwrap().code(), Some(130), "{text}");
    let last = text.lines().last().unwrap_or_default();
    assert!(
        last.starts_with("stopped by the operator (tree halted, robot safe-stopped) after "),
        "{text}"
    );
    assert!(!text.contains("RUNNING after"), "{text}");
}

/// A condition judged by checker-vlm: the console's OpenAI client sends the
/// model the images before and after the action, and the verdict drives the tree.
#[test]
fn a_vlm_checker_judges_a_condition_from_the_images_before_and_after() {
    use moa_e2e_tests::{completion, ScriptedServer};
    let server = ScriptedServer::start(Box::new(|_, body| {
        // Holds after an action (two images), does not hold before any (one).
        let images = body["messages"][0]["content"]
            .as_array()
            .map_or(0, |p| p.iter().filter(|x| x["type"] == "image_url").count());
        let verdict = if images == 2 {
            "holds"
        } else {
            "does_not_hold"
        };
        let reply = format!(r#"{{"verdict": "{verdict}", "reason": "{images} images"}}"#);
        (200, completion(&reply), std::time::Duration::ZERO)
    }));
    let dir = plugin_dir(&["sim-aloha", "checker-vlm"]);
    let session = session_file(
        dir.path(),
        &format!(
            r#"
[models.vlm]
provider = "openai"
base_url = "{}/v1"
model = "scripted-vlm"

[checkers.vlm]
plugin = "checker-vlm"
config = {{ model = "vlm", cameras = ["cam_high"] }}

[conditions.IsStrawberryInBlender]
checker = "vlm"
"#,
            server.url
        ),
    );
    let tree = dir.path().join("tree.xml");
    std::fs::write(
        &tree,
        r#"<root BTCPP_format="4"><BehaviorTree ID="Main"><Fallback>
  <Condition ID="IsStrawberryInBlender"/>
  <Sequence>
    <Action ID="PutOneStrawberryInBlender"/>
    <Condition ID="IsStrawberryInBlender"/>
  </Sequence>
</Fallback></BehaviorTree></root>"#,
    )
    .unwrap();
    let events = exec_json(&tree, &session, &["--seed", "2", "--no-record"], None);
    let verdicts: Vec<&serde_json::Value> =
        events.iter().filter(|e| e["event"] == "VERDICT").collect();
    assert_eq!(verdicts.len(), 2, "{events:?}");
    assert_eq!(verdicts[0]["verdict"], "does not hold", "{:?}", verdicts[0]);
    assert_eq!(verdicts[1]["verdict"], "holds", "{:?}", verdicts[1]);
    assert_eq!(events.last().unwrap()["status"], "SUCCESS", "{events:?}");
    let requests = server.requests.lock().unwrap();
    assert_eq!(requests.len(), 2);
    let (path, body) = &requests[1];
    assert_eq!(path, "/v1/chat/completions");
    assert_eq!(body["model"], "scripted-vlm");
    let parts = body["messages"][0]["content"].as_array().unwrap();
    assert!(parts[0]["text"]
        .as_str()
        .unwrap()
        .contains("Condition: IsStrawberryInBlender"));
    for image in &parts[1..] {
        let url = image["image_url"]["url"].as_str().unwrap();
        assert!(
            url.starts_with("data:image/png;base64,iVBORw0KGgo"),
            "a PNG: {}",
            &url[..40]
        );
    }
    assert!(body["response_format"]["json_schema"].is_object(), "{body}");
}

/// A tree's scripts run on the robot: a value from the session's `[blackboard]`,
/// a Script, an `_onSuccess` count and a `_skipIf` that skips a step; the stream
/// carries each write and the skip.
#[test]
fn scripts_count_on_the_robot_and_skip_a_step_by_a_configured_value() {
    let dir = plugin_dir(&["sim-aloha"]);
    let session = session_file(dir.path(), "[blackboard]\nfruit_goal = 2\n");
    let xml = std::fs::read_to_string(tree())
        .unwrap()
        .replacen(
            "<Sequence name=\"make_smoothie\">",
            "<Sequence name=\"make_smoothie\">\n<Script name=\"count fruit\" code=\"fruit := 0\"/>",
            1,
        )
        .replace(
            "name=\"put one strawberry in the blender\"/>",
            "name=\"put one strawberry in the blender\" _onSuccess=\"fruit += 1\"/>",
        )
        .replace(
            "<Repeat name=\"add_bananas\" num_cycles=\"2\">",
            "<Repeat name=\"add_bananas\" num_cycles=\"2\" _skipIf=\"fruit &gt;= fruit_goal\">",
        );
    let scripted = dir.path().join("scripted.xml");
    std::fs::write(&scripted, xml).unwrap();
    let events = exec_json(&scripted, &session, &["--seed", "2", "--no-record"], None);
    let writes: Vec<String> = events
        .iter()
        .filter(|e| e["event"] == "BLACKBOARD_WRITE")
        .map(|e| {
            format!(
                "{}={}",
                e["key"].as_str().unwrap(),
                e["value"].as_str().unwrap()
            )
        })
        .collect();
    assert_eq!(writes, ["fruit=0", "fruit=1", "fruit=2"], "{events:?}");
    let skipped: Vec<&str> = events
        .iter()
        .filter(|e| e["event"] == "SKIPPED")
        .filter_map(|e| e["id"].as_str())
        .collect();
    assert_eq!(skipped, ["Repeat"], "the bananas are skipped");
    assert!(
        !events
            .iter()
            .any(|e| e["event"] == "ACTION_STARTED" && e["id"] == "PutOneBananaInBlender"),
        "no banana is put"
    );
    assert_eq!(events.last().unwrap()["status"], "SUCCESS");
    let out = console()
        .arg("exec")
        .arg(&scripted)
        .arg("--config")
        .arg(&session)
        .args(["--seed", "2", "--no-record"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("✎ ■ count fruit: fruit := 0"), "{text}");
    assert!(text.contains("- ↻ add_bananas skipped"), "{text}");
    assert!(
        text.lines()
            .any(|l| l.starts_with("↻ add_bananas") && l.ends_with("skipped 1")),
        "the closing table counts the skip: {text}"
    );
}

/// `exec SESSION.toml TREE.xml`, the session file first as for `run` and
/// `plan`, runs as `exec TREE.xml --config SESSION.toml` does; the PLUGINS
/// event lists the libraries the session uses, not every one in its folder.
#[test]
fn exec_takes_the_session_file_first_and_lists_only_the_plugins_it_uses() {
    let dir = plugin_dir(&["sim-aloha", "template"]);
    let session = session_file(dir.path(), "");
    let out = console()
        .arg("exec")
        .arg(&session)
        .arg(tree())
        .args(["--json", "--no-record", "--seed", "1"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let events: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let plugins = events.iter().find(|e| e["event"] == "PLUGINS").unwrap();
    let names: Vec<&str> = plugins["plugins"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["sim-aloha"], "{plugins}");
    assert_eq!(events.last().unwrap()["event"], "SESSION_ENDED");
    // Both ways at once is one error line, before anything runs.
    let both = console()
        .arg("exec")
        .arg(&session)
        .arg(tree())
        .arg("--config")
        .arg(&session)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&both.stderr);
    assert_eq!(both.status.code(), Some(1), "{err}");
    assert!(err.starts_with("error: exec: two session files"), "{err}");
    assert!(both.stdout.is_empty());
}

/// A misspelt action in a rates file is named beside the action it misses.
#[test]
fn a_rates_file_with_a_misspelt_action_says_which_key_it_likely_meant() {
    let dir = tempfile::tempdir().unwrap();
    let rates = dir.path().join("rates.toml");
    let table = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/rates/table_iv_best.toml"),
    )
    .unwrap()
    .replace("PutOneKiwiInBlender", "PutOneKiwiInBlnder");
    std::fs::write(&rates, table).unwrap();
    let out = console()
        .args(["bt", "estimate"])
        .arg(tree())
        .arg("--rates")
        .arg(&rates)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains(
            "no success rate for action PutOneKiwiInBlender (did you mean PutOneKiwiInBlnder?)"
        ),
        "{err}"
    );
}
