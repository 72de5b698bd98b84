//! Recovery at a failed node, on the real binary: a smoothie session on
//! sim-aloha whose world has no banana, so the banana step fails for good.
//! The scripted planner (an HTTP server on 127.0.0.1) proposes a kiwi step in
//! its place, the recovery round asks one question that the experts answer,
//! the answers file keeps the repair, and the run goes on at the repaired
//! step without redoing the strawberries; a "stop" stops the run with the
//! robot safe-stopped; an answers file without `[recovery]` keeps the
//! paper's staff fallback and says so.

use moa_console::session::{read_stream, Store};
use moa_e2e_tests::recovery::{
    server, server_planning, server_slow_to_answer, server_slow_to_repair, session,
};
use moa_e2e_tests::{console_in, plugin_dir};
use serde_json::Value;
use std::path::Path;

fn run(dir: &Path, session: &Path, recovery: &str) -> (Vec<String>, Vec<Value>, bool, String) {
    std::fs::write(
        dir.join("answers.toml"),
        format!("[answers]\ncup = \"the tall glass\"\n{recovery}"),
    )
    .unwrap();
    let out = console_in(dir)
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
        .args(["--seed", "2"])
        .output()
        .unwrap();
    let text: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(str::to_string)
        .collect();
    let values = text
        .iter()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    (text, values, out.status.success(), stderr)
}

/// `run SESSION --json` in real time with an answers file that keeps the
/// repair, its JSON lines piped.
fn accepting_in_real_time(
    dir: &Path,
    session: &str,
    stderr: std::process::Stdio,
) -> std::process::Child {
    std::fs::write(
        dir.join("answers.toml"),
        "[answers]\ncup = \"the tall glass\"\n[recovery]\ndecision = \"accept\"\n",
    )
    .unwrap();
    console_in(dir)
        .args(["run", session, "--json", "--no-record"])
        .args([
            "--instruction",
            "Make a smoothie",
            "--answers",
            "answers.toml",
        ])
        .args(["--seed", "2", "--time-scale", "1"])
        .stdout(std::process::Stdio::piped())
        .stderr(stderr)
        .spawn()
        .unwrap()
}

/// The stream's events by name, without the engine's per-node detail.
fn outline(v: &[Value]) -> Vec<String> {
    v.iter()
        .filter(|e| {
            !matches!(
                e["event"].as_str(),
                Some(
                    "TRANSITION"
                        | "COUNTER"
                        | "HALTED"
                        | "PLUGIN"
                        | "TREE"
                        | "CHECKPOINT"
                        | "STEP_DONE"
                )
            )
        })
        .map(|e| match e["event"].as_str().unwrap_or_default() {
            "WARNING" => format!("WARNING {}", e["message"]),
            "RECOVERY_DECIDED" => format!("RECOVERY_DECIDED {} {:?}", e["decision"], e["why"]),
            n => n.to_string(),
        })
        .collect()
}

fn starts_of<'a>(v: &'a [Value], id: &str) -> Vec<&'a Value> {
    v.iter()
        .filter(|e| e["event"] == "ACTION_STARTED" && e["id"] == id)
        .collect()
}

#[test]
fn a_failed_step_is_repaired_with_the_operator_and_the_run_finishes_without_redoing_work() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = server();
    let session = session(dir.path(), &server.url, 1.0);
    let text = std::fs::read_to_string(&session).unwrap();
    std::fs::write(
        &session,
        format!("{text}\n[monitor]\nbtlog = \"run.btlog\"\n\n[recovery]\nimages = true\n"),
    )
    .unwrap();
    let (text, v, ok, stderr) = run(dir.path(), &session, "[recovery]\ndecision = \"accept\"\n");
    assert!(ok, "{:?}\n{stderr}", outline(&v));
    let at = |name: &str| {
        v.iter()
            .position(|e| e["event"] == name)
            .unwrap_or_else(|| panic!("no {name} in {:?}\n{stderr}", outline(&v)))
    };
    let (started, decided, resumed) = (
        at("RECOVERY_STARTED"),
        at("RECOVERY_DECIDED"),
        at("RUN_RESUMED"),
    );
    assert!(started < decided && decided < resumed);
    // The failure context: the banana step, its precondition's verdict, what
    // was done before, the blackboard.
    let failure = &v[started]["failure"];
    assert!(
        failure["path"]
            .as_str()
            .unwrap()
            .contains("banana_or_staff"),
        "{failure}"
    );
    assert_eq!(failure["checks"][0]["condition"], "IsBananaAvailable");
    assert_eq!(failure["checks"][0]["verdict"], "does not hold");
    assert_eq!(failure["succeeded"][0], "PutOneStrawberryInBlender");
    // The round: the planner's repair prompt saw the failure, its question went
    // down the cascade (the task expert answered it: ρ = 1), the repaired tree
    // is a new version recorded as a TREE of the round's turns.
    let prompts = server.prompts();
    let repair = prompts
        .iter()
        .find(|p| p.contains("one step failed for good"))
        .expect("a repair prompt");
    assert!(
        repair.contains("IsBananaAvailable does not hold"),
        "{repair}"
    );
    assert!(repair.contains("Already done, not to be redone: PutOneStrawberryInBlender"));
    // `[recovery] images`: the frames the checker judged, as JPEG after the
    // text, the prompt says so; no other request carries images.
    let with_images: Vec<Vec<String>> = server
        .bodies()
        .iter()
        .map(|b| moa_e2e_tests::message_images(&b["messages"][0]["content"]))
        .filter(|i| !i.is_empty())
        .collect();
    assert_eq!(with_images.len(), 1, "only the repair prompt");
    let frames = &with_images[0];
    assert!(!frames.is_empty() && frames.len() <= 6, "{}", frames.len());
    for f in frames {
        use base64::Engine as _;
        let b64 = f
            .strip_prefix("data:image/jpeg;base64,")
            .expect("a JPEG data URL");
        let jpeg = base64::engine::general_purpose::STANDARD
            .decode(b64)
            .unwrap();
        assert_eq!(&jpeg[..2], [0xFF, 0xD8], "a JPEG");
    }
    assert!(
        repair.contains(&format!(
            "The {} camera frames after this text",
            frames.len()
        )),
        "{repair}"
    );
    let round: Vec<&Value> = v[started..decided]
        .iter()
        .filter(|e| e["turn"].as_u64().is_some_and(|t| t >= 1000))
        .collect();
    assert!(
        round
            .iter()
            .any(|e| e["event"] == "TURN" && e["rho"] == 1.0),
        "{round:?}"
    );
    let tree = round
        .iter()
        .rev()
        .find(|e| e["event"] == "TREE")
        .expect("the repaired tree");
    assert!(tree["xml"].as_str().unwrap().contains("kiwi_for_banana"));
    assert!(tree["xml"].as_str().unwrap().contains("add_strawberries"));
    assert_eq!(v[decided]["decision"], "accept");
    assert_eq!(
        v[decided]["round"], 1,
        "the session's first round, counted from 1 as the screens do"
    );
    assert_eq!(v[decided]["by"], "operator");
    assert_eq!(v[decided]["version"], tree["version"]);
    // The swap: the run resumes at the repaired step, in the new node table.
    let r = &v[resumed];
    assert_eq!(r["version"], tree["version"], "{r}");
    assert_eq!(r["at"]["id"], "Fallback");
    let rows = r["nodes"].as_array().unwrap();
    assert!(rows.iter().any(|n| n["name"] == "kiwi_for_banana"));
    // Nothing done before is redone; the repaired step runs twice (its Repeat's
    // two cycles) and the original kiwi step once; no staff was called.
    let after = &v[resumed..];
    assert_eq!(
        starts_of(&v[..started], "PutOneStrawberryInBlender").len(),
        2
    );
    assert!(starts_of(after, "PutOneStrawberryInBlender").is_empty());
    assert_eq!(starts_of(after, "PutOneKiwiInBlender").len(), 3);
    assert!(!v.iter().any(|e| e["event"] == "OPERATOR_ALERT"));
    let end = v.iter().rev().find(|e| e["event"] == "RUN_ENDED").unwrap();
    assert_eq!(end["status"], "SUCCESS", "{:?}", outline(&v));
    // The stream reads back, and the store holds it all (the TUI's replay
    // reads the same events).
    // BT.CPP's log holds one tree a file: the run goes on in a second one
    // with the repaired tree, which the stream names.
    let logged = v[resumed..]
        .iter()
        .find(|e| e["event"] == "RECORDING" && e["kind"] == "btlog")
        .expect("the repaired tree's log");
    assert!(
        logged["path"]
            .as_str()
            .unwrap()
            .ends_with("run.repair1.btlog"),
        "{logged}"
    );
    let xml_of = |p: &Path| {
        let d = std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let n = i32::from_le_bytes(d[19..23].try_into().unwrap()) as usize;
        String::from_utf8_lossy(&d[23..23 + n]).to_string()
    };
    assert!(!xml_of(&dir.path().join("run.btlog")).contains("kiwi_for_banana"));
    assert!(xml_of(Path::new(logged["path"].as_str().unwrap())).contains("kiwi_for_banana"));
    let events = read_stream(&text.join("\n"), "stdout").unwrap();
    let id = v[0]["session"].as_str().unwrap();
    let store = Store::open(&dir.path().join("sessions.sqlite")).unwrap();
    assert_eq!(store.events(id).unwrap(), events);
}

#[test]
fn a_repair_the_operator_does_not_keep_stops_the_run_and_the_robot() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = server();
    let session = session(dir.path(), &server.url, 1.0);
    let (_, v, _, stderr) = run(dir.path(), &session, "[recovery]\ndecision = \"stop\"\n");
    let decided = v
        .iter()
        .find(|e| e["event"] == "RECOVERY_DECIDED")
        .unwrap_or_else(|| panic!("{:?}\n{stderr}", outline(&v)));
    assert_eq!(decided["decision"], "stop");
    assert!(v.iter().any(|e| e["event"] == "STOPPED"));
    let end = v.iter().rev().find(|e| e["event"] == "RUN_ENDED").unwrap();
    assert_eq!(end["stopped"], true);
    assert!(!v.iter().any(|e| e["event"] == "RUN_RESUMED"));
    assert!(starts_of(&v, "PutOneKiwiInBlender").is_empty());
}

#[test]
fn without_a_word_on_repairs_the_staff_fallback_runs_and_the_console_says_so() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = server();
    let session = session(dir.path(), &server.url, 1.0);
    let (_, v, ok, stderr) = run(dir.path(), &session, "");
    assert!(ok, "{:?}\n{stderr}", outline(&v));
    assert!(!v.iter().any(|e| e["event"] == "RECOVERY_STARTED"));
    let warned = v.iter().any(|e| {
        e["event"] == "WARNING"
            && e["message"]
                .as_str()
                .is_some_and(|m| m.contains("no repair is asked for"))
    });
    assert!(warned, "{:?}", outline(&v));
    assert!(v.iter().any(|e| e["event"] == "OPERATOR_ALERT"));
    assert!(!server
        .prompts()
        .iter()
        .any(|p| p.contains("one step failed for good")));
}

/// After a kept repair the console's tree view (fed the stream as it came)
/// and a Groot2 client agree: the resume point's ancestors RUNNING, the
/// strawberry steps done before the swap still done, with their counter, in
/// the new tree's uids.
#[cfg(unix)]
#[test]
fn after_a_swap_the_tree_view_and_groot2_keep_the_state_outside_the_repair() {
    use moa_console::bt::engine::Status;
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = server();
    let session = session(dir.path(), &server.url, 1.0);
    let port = 24_000 + (std::process::id() % 2000) as u16 * 2;
    let text = std::fs::read_to_string(&session).unwrap();
    std::fs::write(
        &session,
        format!("{text}\n[monitor]\ngroot2 = \"127.0.0.1:{port}\"\n"),
    )
    .unwrap();
    let session = session.display().to_string();
    let mut child = accepting_in_real_time(dir.path(), &session, std::process::Stdio::null());
    let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut seen = moa_e2e_tests::read_until_event(&mut out, "RUN_RESUMED");
    let resumed = seen.last().unwrap().clone();
    // What the new tree took over comes before its first action.
    seen.extend(moa_e2e_tests::read_until_event(&mut out, "ACTION_STARTED"));
    let reply = moa_e2e_tests::groot2::Client::connect(port).ask(b'S', None);
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(reply.len(), 2, "STATUS answered");
    let groot2: std::collections::BTreeMap<u32, u8> = reply[1]
        .chunks_exact(3)
        .map(|c| (u32::from(u16::from_le_bytes([c[0], c[1]])), c[2]))
        .collect();
    let rows = resumed["nodes"].as_array().unwrap();
    let uid = |name: &str| {
        rows.iter()
            .find(|n| n["name"] == name)
            .and_then(|n| n["uid"].as_u64())
            .unwrap_or_else(|| panic!("no {name} in {resumed}")) as u32
    };
    let parent = |u: u32| {
        rows.iter()
            .find(|n| n["uid"] == u)
            .and_then(|n| n["parent"].as_u64())
            .map(|p| p as u32)
    };
    let at = resumed["at"]["uid"].as_u64().unwrap() as u32;
    assert_eq!(at, uid("kiwi_for_banana"), "{resumed}");
    let mut ancestors = Vec::new();
    let mut a = parent(at);
    while let Some(p) = a {
        ancestors.push(p);
        a = parent(p);
    }
    assert_eq!(ancestors, [uid("add_bananas"), uid("make_smoothie")]);
    // The console, fed the same events.
    let lines: Vec<String> = seen.iter().map(|v| v.to_string()).collect();
    let events = read_stream(&lines.join("\n"), "stdout").unwrap();
    let mut app = moa_console::ui::tui::state::App::new("Make a smoothie", false, false);
    for e in &events {
        moa_console::ui::tui::update::apply(&mut app, e);
    }
    let marks = app.tree.marks.clone().expect("the running tree's marks");
    for &u in &ancestors {
        assert_eq!(groot2.get(&u), Some(&1), "Groot2: uid {u} RUNNING");
        assert_eq!(marks.get(u).status, Status::Running, "the console: uid {u}");
    }
    // The strawberries' Repeat finished (SUCCESS, 2 of 2); its step was reset
    // after each cycle, so Groot2 says "was SUCCESS" (12) and the console
    // shows its last result.
    let strawberries = uid("add_strawberries");
    assert_eq!(groot2.get(&strawberries), Some(&2));
    assert_eq!(marks.get(strawberries).status, Status::Success);
    let reached = marks.get(strawberries).reached.expect("its counter");
    assert_eq!((reached.done, reached.total), (2, 2));
    let put = uid("put one strawberry in the blender");
    assert_eq!(groot2.get(&put), Some(&12));
    assert_eq!(marks.get(put).last, Some(Status::Success));
    // The step that failed is gone; the repair's own steps start afresh.
    let kiwi = uid("ask staff: kiwi for banana");
    assert_eq!(groot2.get(&kiwi), Some(&0));
    assert_eq!(marks.get(kiwi).last, None);
}

/// Killed after the operator kept a repair: resumed with an answers file that
/// says restart, the run starts again from its first step in the repaired
/// tree (the operator's word on the repair stands), so the failed step is not
/// met again, nothing is planned or asked again, and the run finishes.
#[cfg(unix)]
#[test]
fn a_session_killed_after_a_kept_repair_restarts_in_the_repaired_tree() {
    use std::io::BufRead;
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = server();
    let session = session(dir.path(), &server.url, 1.0);
    let session = session.display().to_string();
    let mut child = accepting_in_real_time(dir.path(), &session, std::process::Stdio::null());
    let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
    let first = moa_e2e_tests::read_until_event(&mut out, "RUN_RESUMED");
    let id = first[0]["session"].as_str().unwrap().to_string();
    let kept = first
        .iter()
        .find(|e| e["event"] == "RECOVERY_DECIDED")
        .unwrap()
        .clone();
    assert_eq!(kept["decision"], "accept");
    // Killed once the swap is in the store (its checkpoint is waited for
    // before the run goes on): printed is not yet recorded.
    let store = moa_console::session::Store::open(&dir.path().join("sessions.sqlite")).unwrap();
    let t0 = std::time::Instant::now();
    while !store.events(&id).unwrap().iter().any(|e| {
        matches!(e, moa_console::session::Event::Exec(s)
            if matches!(s.event, moa_console::exec::ExecEvent::RunResumed { replaced: Some(_), .. }))
    }) {
        assert!(t0.elapsed() < std::time::Duration::from_secs(30), "the swap never reached the store");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let _ = out.lines().count();
    std::fs::write(
        dir.path().join("again.toml"),
        "[answers]\ncup = \"the tall glass\"\n[run]\nrestart = true\n",
    )
    .unwrap();
    let again = console_in(dir.path())
        .args(["run", &session, "--json", "--no-record"])
        .args(["--resume", &id, "--answers", "again.toml", "--seed", "2"])
        .output()
        .unwrap();
    let v: Vec<Value> = String::from_utf8_lossy(&again.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{:?}\n{stderr}", outline(&v));
    let decided = v.iter().find(|e| e["event"] == "RESUME_DECIDED").unwrap();
    assert_eq!(decided["choice"], "restart");
    let started = v.iter().find(|e| e["event"] == "RUN_STARTED").unwrap();
    assert_eq!(started["version"], kept["version"], "the repaired tree");
    assert!(started.get("continues").is_none());
    for none in [
        "LLM_CALL",
        "RECOVERY_STARTED",
        "OPERATOR_ALERT",
        "ACCEPT_TREE",
        "ASK",
    ] {
        assert!(
            !v.iter().any(|e| e["event"] == none),
            "{none}: {:?}",
            outline(&v)
        );
    }
    let end = v.iter().rev().find(|e| e["event"] == "RUN_ENDED").unwrap();
    assert_eq!(end["status"], "SUCCESS", "{:?}", outline(&v));
}

/// Killed while a repair round's planner call was out: the run did not end;
/// resumed with `continue = true`, it goes on at the failed step (the
/// strawberries are not put again), the repair is made again and kept, and the
/// run finishes.
#[cfg(unix)]
#[test]
fn a_session_killed_during_a_repair_round_goes_on_at_the_failed_step() {
    use std::io::BufRead;
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = server_slow_to_repair(std::time::Duration::from_secs(2));
    let session = session(dir.path(), &server.url, 1.0);
    let session = session.display().to_string();
    let mut child = accepting_in_real_time(dir.path(), &session, std::process::Stdio::null());
    let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
    let first = moa_e2e_tests::read_until_event(&mut out, "RECOVERY_STARTED");
    let id = first[0]["session"].as_str().unwrap().to_string();
    child.kill().unwrap();
    child.wait().unwrap();
    let _ = out.lines().count();
    std::fs::write(
        dir.path().join("go-on.toml"),
        "[answers]\ncup = \"the tall glass\"\n[run]\ncontinue = true\n[recovery]\ndecision = \"accept\"\n",
    )
    .unwrap();
    let on = console_in(dir.path())
        .args([
            "run",
            &session,
            "--json",
            "--no-record",
            "--time-scale",
            "0",
        ])
        .args(["--resume", &id, "--answers", "go-on.toml"])
        .output()
        .unwrap();
    let v: Vec<Value> = String::from_utf8_lossy(&on.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    let stderr = String::from_utf8_lossy(&on.stderr);
    assert!(on.status.success(), "{:?}\n{stderr}", outline(&v));
    let started = v.iter().find(|e| e["event"] == "RUN_STARTED").unwrap();
    assert!(started.get("continues").is_some(), "{started}");
    assert!(
        !v.iter()
            .any(|e| e["event"] == "ACTION_STARTED" && e["id"] == "PutOneStrawberryInBlender"),
        "{:?}",
        outline(&v)
    );
    assert!(v.iter().any(|e| e["event"] == "RECOVERY_STARTED"));
    let decided = v.iter().find(|e| e["event"] == "RECOVERY_DECIDED").unwrap();
    assert_eq!(decided["decision"], "accept");
    let end = v.iter().rev().find(|e| e["event"] == "RUN_ENDED").unwrap();
    assert_eq!(end["status"], "SUCCESS", "{:?}", outline(&v));
}

/// `[recovery] budget_s` bounds the whole round, its questions and the
/// experts' answers too: a round whose expert takes 2 s under `budget_s = 1`
/// is not offered (the repair call itself came at once), and the staff
/// fallback runs.
#[test]
fn the_round_budget_bounds_the_whole_round_not_only_the_repair_call() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = server_slow_to_answer(std::time::Duration::from_secs(2));
    let session = session(dir.path(), &server.url, 1.0);
    let text = std::fs::read_to_string(&session).unwrap();
    std::fs::write(&session, format!("{text}\n[recovery]\nbudget_s = 1\n")).unwrap();
    let (_, v, _, stderr) = run(dir.path(), &session, "[recovery]\ndecision = \"accept\"\n");
    let decided = v
        .iter()
        .find(|e| e["event"] == "RECOVERY_DECIDED")
        .unwrap_or_else(|| panic!("{:?}\n{stderr}", outline(&v)));
    assert_eq!(decided["decision"], "declined", "{decided}");
    assert!(
        decided["why"]
            .as_str()
            .is_some_and(|w| w.contains("took longer than [recovery] budget_s = 1")),
        "{decided}"
    );
    assert!(v.iter().any(|e| e["event"] == "OPERATOR_ALERT"));
    assert!(
        !v.iter()
            .any(|e| e["event"] == "RUN_RESUMED" && e.get("replaced").is_some()),
        "no repair went in"
    );
}

/// `mode = "auto"` does not keep a repair that drops the failed step's action
/// (the kiwi for the banana) without the operator: with a word on repairs the
/// operator is asked (and says so), without one it is not offered.
#[test]
fn auto_mode_asks_the_operator_for_a_repair_that_drops_the_failed_action() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = server();
    let session = auto_session(dir.path(), &server.url);
    let (_, v, ok, stderr) = run(dir.path(), &session, "[recovery]\ndecision = \"accept\"\n");
    assert!(ok, "{:?}\n{stderr}", outline(&v));
    assert!(
        v.iter().any(|e| e["event"] == "WARNING"
            && e["message"].as_str().is_some_and(|m| m
                .contains("recovery.mode = auto does not keep the repair")
                && m.contains("it drops")
                && m.contains("PutOneBananaInBlender"))),
        "{:?}",
        outline(&v)
    );
    let decided = v.iter().find(|e| e["event"] == "RECOVERY_DECIDED").unwrap();
    assert_eq!(
        (decided["decision"].as_str(), decided["by"].as_str()),
        (Some("accept"), Some("operator"))
    );
    // No word on repairs: not offered, the staff fallback runs.
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let session = auto_session(dir.path(), &server.url);
    let (_, v, _, _) = run(dir.path(), &session, "");
    let decided = v.iter().find(|e| e["event"] == "RECOVERY_DECIDED").unwrap();
    assert_eq!(decided["decision"], "declined", "{decided}");
    assert!(v.iter().any(|e| e["event"] == "OPERATOR_ALERT"));
}

/// The banana-less session with `mode = "auto"`.
fn auto_session(dir: &Path, url: &str) -> std::path::PathBuf {
    let session = session(dir, url, 1.0);
    let text = std::fs::read_to_string(&session).unwrap();
    std::fs::write(&session, format!("{text}\n[recovery]\nmode = \"auto\"\n")).unwrap();
    session
}

/// A tree without staff fallbacks: the banana step's precondition fails and
/// nothing catches it, so the root would fail.
const NO_STAFF: &str = r#"<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="make_smoothie">
      <RetryUntilSuccessful name="add_strawberry" num_attempts="3">
        <Sequence>
          <Action ID="PutOneStrawberryInBlender" name="put one strawberry in the blender"/>
          <Condition ID="IsStrawberryInBlender"/>
        </Sequence>
      </RetryUntilSuccessful>
      <Sequence name="add_banana">
        <Condition ID="IsBananaAvailable"/>
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="PutOneBananaInBlender" name="put one banana in the blender"/>
            <Condition ID="IsBananaInBlender"/>
          </Sequence>
        </RetryUntilSuccessful>
      </Sequence>
      <RetryUntilSuccessful name="close_lid" num_attempts="3">
        <Sequence>
          <Action ID="CloseBlenderLid" name="close the lid"/>
          <Condition ID="IsBlenderLidClosed"/>
        </Sequence>
      </RetryUntilSuccessful>
    </Sequence>
  </BehaviorTree>
</root>"#;

/// Where no staff fallback catches a failure, the failed step is held with its
/// FAILURE and repaired itself; kept, the run goes on after the strawberry and
/// finishes; with no word on repairs, the FAILURE goes up and the run fails as
/// it did before recovery.
#[test]
fn a_step_whose_failure_would_end_the_run_is_repaired_itself() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = server_planning(NO_STAFF);
    let session = session(dir.path(), &server.url, 1.0);
    let (_, v, ok, stderr) = run(dir.path(), &session, "[recovery]\ndecision = \"accept\"\n");
    assert!(ok, "{:?}\n{stderr}", outline(&v));
    let at = |name: &str| {
        v.iter()
            .position(|e| e["event"] == name)
            .unwrap_or_else(|| panic!("no {name}: {:?}\n{stderr}", outline(&v)))
    };
    let failure = &v[at("RECOVERY_STARTED")]["failure"];
    assert_eq!(failure["path"], "add_banana", "{failure}");
    assert_eq!(failure["checks"][0]["condition"], "IsBananaAvailable");
    assert_eq!(
        failure["uid"], failure["staff_uid"],
        "held at the step itself"
    );
    let resumed = &v[at("RUN_RESUMED")];
    assert_eq!(resumed["replaced"], failure["uid"]);
    let after = &v[at("RUN_RESUMED")..];
    assert!(
        starts_of(after, "PutOneStrawberryInBlender").is_empty(),
        "not redone"
    );
    assert!(!starts_of(after, "PutOneKiwiInBlender").is_empty());
    assert!(
        !starts_of(after, "CloseBlenderLid").is_empty(),
        "the run went on"
    );
    let end = v.iter().rev().find(|e| e["event"] == "RUN_ENDED").unwrap();
    assert_eq!(end["status"], "SUCCESS", "{:?}", outline(&v));

    // No word on repairs: the paper's behaviour, the root fails.
    let (_, v, _, stderr) = run(dir.path(), &session, "");
    assert!(
        !v.iter().any(|e| e["event"] == "RECOVERY_STARTED"),
        "{:?}\n{stderr}",
        outline(&v)
    );
    let end = v.iter().rev().find(|e| e["event"] == "RUN_ENDED").unwrap();
    assert_eq!(end["status"], "FAILURE", "{:?}", outline(&v));
    assert!(v
        .iter()
        .all(|e| e["event"] != "ACTION_STARTED" || e["id"] != "CloseBlenderLid"));
}

/// A stop while the planner works on a repair (its reply would take 30 s): the
/// call is given up, the robot is safe-stopped, and nothing moves after the
/// failure.
#[cfg(unix)]
#[test]
fn a_stop_during_a_repair_round_safe_stops_the_robot_at_once() {
    use std::io::BufRead;
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = server_slow_to_repair(std::time::Duration::from_secs(30));
    let session = session(dir.path(), &server.url, 1.0).display().to_string();
    let mut child = accepting_in_real_time(dir.path(), &session, std::process::Stdio::piped());
    let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
    moa_e2e_tests::read_until_event(&mut out, "RECOVERY_STARTED");
    // The round's repair call is on its way.
    std::thread::sleep(std::time::Duration::from_millis(500));
    let asked = std::time::Instant::now();
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let rest: Vec<Value> = out
        .lines()
        .map_while(Result::ok)
        .filter_map(|l| serde_json::from_str(&l).ok())
        .collect();
    let status = child.wait().unwrap();
    let took = asked.elapsed();
    assert!(
        took < std::time::Duration::from_secs(10),
        "{took:?}: {:?}",
        outline(&rest)
    );
    assert!(!status.success());
    assert!(
        rest.iter().any(|e| e["event"] == "STOPPED"),
        "{:?}",
        outline(&rest)
    );
    assert!(
        !rest.iter().any(|e| e["event"] == "ACTION_STARTED"),
        "nothing moves after the failure: {:?}",
        outline(&rest)
    );
    let end = rest
        .iter()
        .find(|e| e["event"] == "RUN_ENDED")
        .expect("the run ends");
    assert_ne!(end["status"], "SUCCESS");
}

/// A repair the horizon estimate puts below `exec.min_estimate` is not offered:
/// the console says why, once, and the staff fallback runs.
#[test]
fn a_repair_below_the_minimum_estimate_is_not_offered() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = server();
    let session = session(dir.path(), &server.url, 1.0);
    let text = std::fs::read_to_string(&session).unwrap();
    assert!(text.contains("\nrates = "), "{text}");
    std::fs::write(
        &session,
        text.replace("\nrates = ", "\nmin_estimate = 0.99\nrates = "),
    )
    .unwrap();
    let (_, v, ok, stderr) = run(
        dir.path(),
        &session,
        "[recovery]\ndecision = \"accept\"\n[run]\nrun_below_estimate = true\n",
    );
    assert!(ok, "{:?}\n{stderr}", outline(&v));
    let decided = v
        .iter()
        .find(|e| e["event"] == "RECOVERY_DECIDED")
        .unwrap_or_else(|| panic!("{:?}\n{stderr}", outline(&v)));
    assert_eq!(decided["decision"], "declined", "{decided}");
    assert!(
        decided["why"]
            .as_str()
            .unwrap()
            .contains("is below exec.min_estimate 0.99: not offered"),
        "{decided}"
    );
    assert!(!v
        .iter()
        .any(|e| e["event"] == "RUN_RESUMED" && !e["replaced"].is_null()));
    assert!(
        v.iter().any(|e| e["event"] == "OPERATOR_ALERT"),
        "the staff fallback ran"
    );
}

/// The banana-less session with rates under which the kiwi for the banana
/// lowers the estimate: keeping that repair takes the second word.
fn risky_session(dir: &Path, url: &str) -> std::path::PathBuf {
    let session = session(dir, url, 1.0);
    let rates = dir.join("risky-rates.toml");
    std::fs::write(
        &rates,
        "PutOneStrawberryInBlender = 0.9\nPutOneBananaInBlender = 0.9\nPutOneKiwiInBlender = 0.2\nCloseBlenderLid = 0.9\nSwitchBlenderOn = 1.0\nSwitchBlenderOff = 1.0\n",
    )
    .unwrap();
    let text = std::fs::read_to_string(&session).unwrap();
    let line = text
        .lines()
        .find(|l| l.starts_with("rates = "))
        .expect("the session has rates")
        .to_string();
    std::fs::write(
        &session,
        text.replace(&line, &format!("rates = {:?}", rates.display().to_string())),
    )
    .unwrap();
    session
}

/// A kept repair swapped in; the staff not called.
fn swapped(v: &[Value]) -> bool {
    v.iter()
        .any(|e| e["event"] == "RUN_RESUMED" && !e["replaced"].is_null())
}

/// An answers file's plain `accept` does not keep a repair that lowers the
/// estimate: the decision says why and which word keeps it, and the staff
/// fallback runs; `accept_risky` keeps it. The stream counts the round from 1.
#[test]
fn a_risky_repair_from_an_answers_file_takes_accept_risky() {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = server();
    let session = risky_session(dir.path(), &server.url);
    let (_, v, ok, stderr) = run(dir.path(), &session, "[recovery]\ndecision = \"accept\"\n");
    assert!(ok, "{:?}\n{stderr}", outline(&v));
    let decided = v
        .iter()
        .find(|e| e["event"] == "RECOVERY_DECIDED")
        .unwrap_or_else(|| panic!("{:?}\n{stderr}", outline(&v)));
    assert_eq!(decided["decision"], "declined", "{decided}");
    assert_eq!(decided["by"], "operator", "{decided}");
    assert_eq!(decided["round"], 1, "the first round is round 1");
    assert!(decided["version"].as_u64().unwrap() > 0, "{decided}");
    let why = decided["why"].as_str().unwrap();
    assert!(
        why.contains("it lowers the estimate ") && why.contains("decision = \"accept_risky\""),
        "{why}"
    );
    assert!(!swapped(&v), "{:?}", outline(&v));
    assert!(
        v.iter().any(|e| e["event"] == "OPERATOR_ALERT"),
        "the staff fallback ran: {:?}",
        outline(&v)
    );

    let (_, v, ok, stderr) = run(
        dir.path(),
        &session,
        "[recovery]\ndecision = \"accept_risky\"\n",
    );
    assert!(ok, "{:?}\n{stderr}", outline(&v));
    let decided = v
        .iter()
        .find(|e| e["event"] == "RECOVERY_DECIDED")
        .unwrap_or_else(|| panic!("{:?}\n{stderr}", outline(&v)));
    assert_eq!(
        (decided["decision"].as_str(), decided["round"].as_u64()),
        (Some("accept"), Some(1)),
        "{decided}"
    );
    // The record says it was kept against the warning, and what it was.
    let why = decided["why"].as_str().unwrap_or_default();
    assert!(
        why.starts_with("kept despite the warning that it lowers the estimate "),
        "{decided}"
    );
    assert!(swapped(&v), "{:?}", outline(&v));
    let end = v.iter().rev().find(|e| e["event"] == "RUN_ENDED").unwrap();
    assert_eq!(end["status"], "SUCCESS", "{:?}", outline(&v));
}

/// On stdin a plain `{"recovery": "accept"}` of a risky repair is refused
/// with the reason and the word that keeps it, and asked again;
/// `{"recovery": "accept_risky"}` keeps it.
#[test]
fn a_risky_repair_on_stdin_is_asked_again_until_accept_risky() {
    use std::io::{BufRead, Write};
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = server();
    let session = risky_session(dir.path(), &server.url);
    let mut child = console_in(dir.path())
        .args([
            "run",
            &session.display().to_string(),
            "--json",
            "--no-record",
        ])
        .args(["--instruction", "Make a smoothie", "--answers", "-"])
        .args(["--seed", "2"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let out = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut v: Vec<Value> = Vec::new();
    let mut repairs_asked = 0;
    for line in out.lines() {
        let Ok(line) = line else { break };
        let e: Value = serde_json::from_str(&line).unwrap_or_else(|err| panic!("{err}: {line}"));
        let reply = match e["event"].as_str().unwrap_or_default() {
            "ASK" => Some(format!(
                "{{\"label\": {}, \"text\": \"the tall glass\"}}",
                e["label"]
            )),
            "CONFIRM" => Some("{\"accept\": \"all\"}".to_string()),
            "ACCEPT_TREE" => Some("{\"accept\": true}".to_string()),
            "ACCEPT_REPAIR" => {
                repairs_asked += 1;
                assert_eq!(e["round"], 1, "the first round is round 1: {e}");
                Some(if repairs_asked == 1 {
                    "{\"recovery\": \"accept\"}".to_string()
                } else {
                    "{\"recovery\": \"accept_risky\"}".to_string()
                })
            }
            _ => None,
        };
        if let Some(r) = reply {
            let _ = writeln!(stdin, "{r}");
        }
        v.push(e);
    }
    drop(stdin);
    assert!(child.wait().unwrap().success(), "{:?}", outline(&v));
    assert_eq!(repairs_asked, 2, "{:?}", outline(&v));
    let warning = |part: &str| {
        v.iter().position(|e| {
            e["event"] == "WARNING" && e["message"].as_str().is_some_and(|m| m.contains(part))
        })
    };
    let asks: Vec<usize> = (0..v.len())
        .filter(|&k| v[k]["event"] == "ACCEPT_REPAIR")
        .collect();
    // Said before it is asked, and why the plain accept did not keep it.
    let before = warning("takes {\"recovery\": \"accept_risky\"}: it lowers the estimate")
        .unwrap_or_else(|| panic!("{:?}", outline(&v)));
    assert!(before < asks[0]);
    let refused = warning("is not kept with {\"recovery\": \"accept\"}: it lowers the estimate")
        .unwrap_or_else(|| panic!("{:?}", outline(&v)));
    assert!(asks[0] < refused && refused < asks[1], "{:?}", outline(&v));
    assert!(
        v[refused]["message"]
            .as_str()
            .unwrap()
            .contains("{\"recovery\": \"accept_risky\"} keeps it; asked again"),
        "{}",
        v[refused]
    );
    let decided: Vec<&Value> = v
        .iter()
        .filter(|e| e["event"] == "RECOVERY_DECIDED")
        .collect();
    assert_eq!(decided.len(), 1, "{decided:?}");
    assert_eq!(
        (
            decided[0]["decision"].as_str(),
            decided[0]["round"].as_u64()
        ),
        (Some("accept"), Some(1))
    );
    assert!(swapped(&v), "{:?}", outline(&v));
}
