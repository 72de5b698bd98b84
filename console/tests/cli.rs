//! The `bt` command-line contracts other tools rely on, run on the real binary.

use std::path::PathBuf;
use std::process::{Command, Output};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_moa-console"));
    c.current_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".."));
    c.env(
        "XDG_STATE_HOME",
        std::env::temp_dir().join("moa-console-test-state"),
    );
    c
}

fn run(args: &[&str]) -> (i32, String, String) {
    let Output {
        status,
        stdout,
        stderr,
    } = bin().args(args).output().expect("binary runs");
    (
        status.code().unwrap_or(-1),
        String::from_utf8_lossy(&stdout).into(),
        String::from_utf8_lossy(&stderr).into(),
    )
}

#[test]
fn check_summarises_a_valid_tree_and_lists_every_error_of_a_bad_one() {
    let (code, out, _) = run(&["bt", "check", "examples/trees/smoothie.xml"]);
    assert_eq!(code, 0);
    assert!(
        out.trim_end().ends_with(
            "ok: 1 tree, 48 nodes, 21 leaves, main tree MakeSmoothie (48 nodes expanded)"
        ),
        "{out}"
    );

    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.xml");
    std::fs::write(&bad, "<root BTCPP_format=\"4\">\n<BehaviorTree ID=\"M\">\n<Sequence>\n  <RetryUntilSuccesful num_attempts=\"3\"><A/></RetryUntilSuccesful>\n  <Repeat num_cycles=\"x\"><B/></Repeat>\n</Sequence>\n</BehaviorTree>\n</root>\n").unwrap();
    let (code, out, _) = run(&["bt", "check", bad.to_str().unwrap()]);
    assert_eq!(code, 1);
    let lines: Vec<&str> = out.lines().collect();
    let f = bad.display().to_string();
    assert_eq!(
        lines,
        [
            format!("{f}:4:3: Node not recognized: RetryUntilSuccesful (did you mean RetryUntilSuccessful?)"),
            format!("{f}:5:11: the port with name \"num_cycles\" and value \"x\" can not be converted to int"),
        ]
    );

    std::fs::write(&bad, "<root><BehaviorTree ID=\"M\"><Sequence>").unwrap();
    let (code, out, _) = run(&["bt", "check", bad.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(out.starts_with(&format!("{f}:1:")), "{out}");
}

#[test]
fn check_with_a_leaves_list_rejects_unknown_ids() {
    let dir = tempfile::tempdir().unwrap();
    let leaves = dir.path().join("leaves.toml");
    std::fs::write(
        &leaves,
        "actions = [\"PutOneStrawberryInBlender\"]\nconditions = [\"IsStrawberryInBlender\"]\n",
    )
    .unwrap();
    let tree = dir.path().join("t.xml");
    std::fs::write(&tree, r#"<root BTCPP_format="4"><BehaviorTree ID="M"><Sequence><PutOneStrawberryInBlender/><IsStrawberyInBlender/></Sequence></BehaviorTree></root>"#).unwrap();
    let (code, out, _) = run(&["bt", "check", tree.to_str().unwrap()]);
    assert_eq!(code, 0, "unknown leaves are bound later by default: {out}");
    let (code, out, _) = run(&[
        "bt",
        "check",
        tree.to_str().unwrap(),
        "--leaves",
        leaves.to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(out.contains(":1:83: Node not recognized: IsStrawberyInBlender (did you mean IsStrawberryInBlender?)"), "{out}");
}

#[test]
fn run_json_reports_leaf_ticks_halts_counters_and_root() {
    let (code, out, err) = run(&[
        "bt",
        "run",
        "examples/trees/smoothie.xml",
        "--behave",
        "PutOneStrawberryInBlender=F",
        "--json",
        "--ticks",
        "30",
    ]);
    assert_eq!(code, 0, "{err}");
    let events: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(events[0]["event"], "STREAM");
    assert_eq!(events[0]["command"], "bt run");
    // The lines read back into the session's event type, and write out the same.
    let back = moa_console::session::read_stream(&out, "stdout").unwrap();
    let again: Vec<String> = back.iter().map(|e| e.to_json_line()).collect();
    assert_eq!(again, out.lines().collect::<Vec<_>>());
    let puts: Vec<&serde_json::Value> = events
        .iter()
        .filter(|e| e["event"] == "LEAF_TICK" && e["id"] == "PutOneStrawberryInBlender")
        .collect();
    assert_eq!(
        puts.len(),
        6,
        "three attempts, the staff fallback, and again for the second strawberry"
    );
    assert!(puts
        .iter()
        .all(|e| e["returns"] == "FAILURE" && e["tick"].is_u64() && e["uid"] == 8));
    let staff = events
        .iter()
        .find(|e| e["event"] == "LEAF_TICK" && e["id"] == "InformStaffProblem")
        .unwrap();
    assert_eq!(staff["returns"], "SUCCESS");
    let retries: Vec<i64> = events
        .iter()
        .filter(|e| e["event"] == "COUNTER" && e["uid"] == 6)
        .map(|e| e["done"].as_i64().unwrap())
        .collect();
    assert_eq!(&retries[..3], [1, 2, 3]);
    let roots: Vec<&serde_json::Value> = events.iter().filter(|e| e["event"] == "ROOT").collect();
    assert!(roots[..roots.len() - 1]
        .iter()
        .all(|r| r["status"] == "RUNNING"));
    // The staff fallback succeeds, so the task goes on; the blender wait is 10 s of
    // simulated time at 100 ms a tick, more than 30 ticks.
    assert_eq!(roots.len(), 30);
}

#[test]
fn run_halts_a_running_leaf_and_rejects_unknown_keys() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("r.xml");
    std::fs::write(&t, r#"<root BTCPP_format="4"><BehaviorTree ID="M"><ReactiveSequence><Condition ID="IsSafe"/><Move name="go"/></ReactiveSequence></BehaviorTree></root>"#).unwrap();
    let (code, out, _) = run(&[
        "bt",
        "run",
        t.to_str().unwrap(),
        "--behave",
        "IsSafe=S,F",
        "--behave",
        "go=R",
        "--json",
    ]);
    assert_eq!(code, 0);
    let last: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .filter(|e: &serde_json::Value| e["tick"] == 2)
        .collect();
    let kinds: Vec<String> = last
        .iter()
        .map(|e| format!("{}:{}", e["event"].as_str().unwrap(), e["uid"]))
        .collect();
    assert!(kinds.contains(&"HALTED:3".to_string()), "{kinds:?}");
    assert_eq!(last.last().unwrap()["status"], "FAILURE");

    let (code, _, err) = run(&["bt", "run", t.to_str().unwrap(), "--behave", "IsSafee=F"]);
    assert_eq!(code, 1);
    assert!(
        err.contains("--behave IsSafee: no leaf has this name or ID (did you mean IsSafe?)"),
        "{err}"
    );
    let (code, _, err) = run(&["bt", "run", t.to_str().unwrap(), "--behave", "IsSafe=X"]);
    assert_eq!(code, 1);
    assert!(err.contains("`X` is not a status"), "{err}");
}

fn estimate(tree: &str, rates: &str) -> serde_json::Value {
    let (code, out, err) = run(&["bt", "estimate", tree, "--rates", rates, "--json"]);
    assert_eq!(code, 0, "{err}");
    serde_json::from_str(&out).unwrap()
}

#[test]
fn estimate_reproduces_the_papers_horizon_numbers() {
    let rates = "examples/rates/table_iv_best.toml";
    let two = estimate("examples/trees/smoothie.xml", rates);
    assert!(
        (two["estimate"].as_f64().unwrap() - 0.344).abs() < 0.001,
        "{two}"
    );
    assert_eq!(two["weak"][0]["id"], "PutOneStrawberryInBlender");
    let six = estimate("examples/trees/smoothie_six_strawberries.xml", rates);
    assert!(
        (six["estimate"].as_f64().unwrap() - 0.064).abs() < 0.001,
        "{six}"
    );

    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("six_attempts.xml");
    std::fs::write(&t, r#"<root BTCPP_format="4"><BehaviorTree ID="M"><RetryUntilSuccessful num_attempts="6"><Sequence><PutOneStrawberryInBlender/><Condition ID="IsStrawberryInBlender"/></Sequence></RetryUntilSuccessful></BehaviorTree></root>"#).unwrap();
    let e = estimate(t.to_str().unwrap(), rates);
    assert!(
        (e["estimate"].as_f64().unwrap() - 0.882).abs() < 0.001,
        "{e}"
    );

    let r = dir.path().join("r.toml");
    std::fs::write(&r, "PutOneBananaInBlender = 0.5\n").unwrap();
    let (code, _, err) = run(&[
        "bt",
        "estimate",
        "examples/trees/smoothie.xml",
        "--rates",
        r.to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(
        err.contains("no success rate for action PutOneStrawberryInBlender"),
        "{err}"
    );
}

#[test]
fn render_shows_glyphs_counters_and_trace_statuses() {
    let (code, out, _) = run(&["bt", "render", "examples/trees/smoothie.xml"]);
    assert_eq!(code, 0);
    assert!(
        out.lines().next().unwrap().starts_with("→ make_smoothie"),
        "{out}"
    );
    assert!(out.contains("├─ ↻ add_strawberries (Repeat) ×2"), "{out}");
    assert!(out.contains("⟲ RetryUntilSuccessful 3 attempts"), "{out}");

    let dir = tempfile::tempdir().unwrap();
    let trace = dir.path().join("t.jsonl");
    let (_, json, _) = run(&[
        "bt",
        "run",
        "examples/trees/smoothie.xml",
        "--behave",
        "PutOneStrawberryInBlender=F",
        "--json",
        "--ticks",
        "2",
    ]);
    std::fs::write(&trace, json).unwrap();
    let (code, out, err) = run(&[
        "bt",
        "render",
        "examples/trees/smoothie.xml",
        "--trace",
        trace.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("⟲ RetryUntilSuccessful 3 attempts  [attempt 3/3]  ● RUNNING"),
        "{out}"
    );
}

#[test]
fn fmt_btcpp_writes_a_tree_without_extensions_that_checks_clean() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("strict.xml");
    let (code, _, _) = run(&[
        "bt",
        "fmt",
        "examples/trees/cocktail.xml",
        "--btcpp",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0);
    let (code, stdout, stderr) = run(&["bt", "check", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{stdout}");
    assert!(!stderr.contains("Selector"), "{stderr}");
}

#[test]
fn check_json_reports_malformed_xml_as_a_diagnostic() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.xml");
    std::fs::write(
        &bad,
        "<root>\n  <BehaviorTree ID=\"M\"><Sequence></BehaviorTree>\n</root>\n",
    )
    .unwrap();
    let (code, out, _) = run(&["bt", "check", bad.to_str().unwrap(), "--json"]);
    assert_eq!(code, 1);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["ok"], false);
    assert_eq!(v["diagnostics"][0]["span"]["line"], 2);
    assert!(
        v["diagnostics"][0]["message"]
            .as_str()
            .unwrap()
            .contains("malformed XML"),
        "{v}"
    );
    let (code, _, err) = run(&["bt", "check", "no/such/file.xml"]);
    assert_eq!(code, 1);
    assert!(err.contains("cannot read no/such/file.xml"), "{err}");
}
