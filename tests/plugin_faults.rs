//! Misbehaving native code, through the real loading path: the fixture plugin
//! panics, hangs, fails or returns garbage on demand, and libraries that are not
//! moa plugins are refused. The host names the plugin and keeps running.

use moa_e2e_tests::{built, exec_in, plugin_dir, plugin_file};
use std::process::Command;
use std::time::Instant;

const TREE: &str = r#"<root BTCPP_format="4" main_tree_to_execute="T">
  <BehaviorTree ID="T">
    <Fallback>
      <Sequence>
        <Action ID="Work" name="work"/>
        <Condition ID="IsDone"/>
      </Sequence>
      <Action ID="InformStaffProblem" name="ask staff"/>
    </Fallback>
  </BehaviorTree>
  <TreeNodesModel><Action ID="Work"/><Condition ID="IsDone"/></TreeNodesModel>
</root>"#;

fn session(robot: &str, policy: &str, checker: &str, exec: &str) -> String {
    format!(
        r#"
default_policy = "p"
default_checker = "c"
[robot]
plugin = "fixture"
config = {{ {robot} }}
[policies.p]
plugin = "fixture"
config = {{ {policy} }}
[checkers.c]
plugin = "fixture"
config = {{ {checker} }}
[exec]
{exec}
"#
    )
}

fn faults(run: &moa_e2e_tests::ExecRun) -> Vec<String> {
    run.of("PLUGIN_FAULT")
        .iter()
        .map(|e| e["error"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn a_well_behaved_fixture_runs_the_tree_without_staff() {
    let dir = plugin_dir(&["fixture"]);
    let run = exec_in(dir.path(), TREE, &session("", "", "", ""), 0).unwrap();
    assert_eq!(run.summary.status.as_str(), "SUCCESS");
    assert!(run.of("OPERATOR_ALERT").is_empty());
    assert!(faults(&run).is_empty());
    assert_eq!(run.of("ACTION_ENDED")[0]["steps"], 3);
}

/// A plugin's events carry its instance and the node it served, and reach the
/// stream in the order they were emitted among the engine's events.
#[test]
fn plugin_events_name_instance_and_node_and_keep_their_place() {
    let dir = plugin_dir(&["fixture"]);
    let run = exec_in(
        dir.path(),
        TREE,
        &session("", "emit = true", "emit = true", ""),
        0,
    )
    .unwrap();
    assert_eq!(run.summary.status.as_str(), "SUCCESS");
    let action = run.of("ACTION_STARTED")[0]["uid"].as_u64().unwrap();
    let verdict = &run.of("VERDICT")[0];
    let check_uid = verdict["uid"].as_u64().unwrap();
    // Where each event stands in the stream.
    let at = |pred: &dyn Fn(&serde_json::Value) -> bool| {
        run.events
            .iter()
            .position(pred)
            .unwrap_or_else(|| panic!("missing in {:#?}", run.events))
    };
    let plugin_call = |call: &'static str| {
        move |e: &serde_json::Value| e["event"] == "PLUGIN" && e["payload"]["call"] == call
    };
    let started = at(&|e| e["event"] == "ACTION_STARTED");
    let start = at(&plugin_call("start"));
    let first_step = at(&plugin_call("step"));
    let stop = at(&plugin_call("stop"));
    let ended = at(&|e| e["event"] == "ACTION_ENDED");
    let check = at(&plugin_call("check"));
    let judged = at(&|e| e["event"] == "VERDICT");
    assert!(
        started < start && start < first_step && first_step < stop && stop < ended,
        "start {start}, step {first_step}, stop {stop} within the action {started}..{ended}"
    );
    assert!(
        ended < check && check < judged,
        "the check's event comes with its verdict"
    );
    // The action's leaf ends RUNNING → SUCCESS after its stop call.
    let success = run
        .events
        .iter()
        .position(|e| e["event"] == "TRANSITION" && e["uid"] == action && e["to"] == "SUCCESS")
        .unwrap();
    assert!(stop < success, "{stop} {success}");
    for e in run.of("PLUGIN") {
        assert_eq!(e["plugin"], "fixture");
        let (instance, uid) = match e["payload"]["call"].as_str().unwrap() {
            "check" => ("c", check_uid),
            _ => ("p", action),
        };
        assert_eq!(e["instance"], instance, "{e}");
        assert_eq!(e["uid"], uid, "{e}");
    }
    assert_eq!(
        run.of("PLUGIN").len(),
        1 + 3 + 1 + 1,
        "start, three steps, stop, check"
    );
}

#[test]
fn a_panicking_policy_fails_its_node_with_the_plugin_named_and_the_run_goes_on() {
    let dir = plugin_dir(&["fixture"]);
    let cfg = session("", r#"on = "step", do = "panic""#, "", "");
    let run = exec_in(dir.path(), TREE, &cfg, 0).unwrap();
    let f = faults(&run);
    assert_eq!(f.len(), 1, "{f:?}");
    assert!(
        f[0].contains("policy 'p' step: panicked: fixture: step panics as configured"),
        "{f:?}"
    );
    assert!(
        f[0].contains("src/lib.rs"),
        "the panic's location is kept: {f:?}"
    );
    assert_eq!(run.of("ACTION_ENDED")[0]["status"], "FAILURE");
    assert_eq!(run.of("OPERATOR_ALERT").len(), 1, "the fallback ran");
    assert_eq!(run.summary.status.as_str(), "SUCCESS");
}

#[test]
fn a_hanging_policy_is_abandoned_at_its_budget() {
    let dir = plugin_dir(&["fixture"]);
    let cfg = session(
        "",
        r#"on = "step", do = "hang", hang_s = 30.0"#,
        "",
        "policy_call_s = 0.3",
    );
    let t0 = Instant::now();
    let run = exec_in(dir.path(), TREE, &cfg, 0).unwrap();
    assert!(
        t0.elapsed().as_secs_f64() < 10.0,
        "waited {:?}",
        t0.elapsed()
    );
    let f = faults(&run);
    assert!(f[0].contains("plugin fixture (policy 'p'): step did not answer within 300ms; the instance is abandoned"), "{f:?}");
    // Stopping the abandoned instance is not even attempted.
    assert!(
        f.iter()
            .any(|e| e.contains("abandoned after an earlier call hung; stop not attempted")),
        "{f:?}"
    );
    assert_eq!(run.of("OPERATOR_ALERT").len(), 1);
}

#[test]
fn a_garbage_chunk_is_refused_before_it_reaches_the_robot() {
    let dir = plugin_dir(&["fixture"]);
    let cfg = session("", r#"on = "step", do = "garbage""#, "", "");
    let run = exec_in(dir.path(), TREE, &cfg, 0).unwrap();
    let f = faults(&run);
    assert!(
        f[0].contains("malformed action chunk: 3 values for 4 × 2"),
        "{f:?}"
    );
    assert_eq!(run.of("ACTION_ENDED")[0]["steps"], 0);
}

#[test]
fn a_failing_checker_counts_as_uncertain_and_so_as_failure() {
    let dir = plugin_dir(&["fixture"]);
    let cfg = session("", "", r#"on = "check", do = "error""#, "");
    let run = exec_in(dir.path(), TREE, &cfg, 0).unwrap();
    let v = run.of("VERDICT");
    assert_eq!(v[0]["verdict"], "uncertain");
    assert_eq!(v[0]["status"], "FAILURE");
    assert!(faults(&run)[0]
        .contains("checker 'c' check: backend error: fixture: check fails as configured"));
    assert_eq!(run.of("OPERATOR_ALERT").len(), 1);
    assert!(
        !run.summary.outcomes[0].success,
        "the attempt is recorded as failed"
    );
}

#[test]
fn constructor_failures_and_panics_name_the_plugin_and_instance() {
    let dir = plugin_dir(&["fixture"]);
    let e = exec_in(
        dir.path(),
        TREE,
        &session("", r#"on = "new", do = "error""#, "", ""),
        0,
    )
    .err()
    .unwrap();
    assert!(
        e.contains("plugin fixture (policy 'p'): constructor failed: backend error: fixture: new fails as configured"),
        "{e}"
    );
    assert!(e.contains("tree.xml:5:9"), "the node is named: {e}");
    let e = exec_in(
        dir.path(),
        TREE,
        &session(r#"on = "new", do = "panic""#, "", "", ""),
        0,
    )
    .err()
    .unwrap();
    assert!(
        e.contains("plugin fixture (robot 'robot'): constructor failed: panicked"),
        "{e}"
    );
}

#[test]
fn a_robot_that_fails_ends_the_run_with_the_node_named() {
    let dir = plugin_dir(&["fixture"]);
    let e = exec_in(
        dir.path(),
        TREE,
        &session(r#"on = "observe", do = "panic""#, "", "", ""),
        0,
    )
    .err()
    .unwrap();
    assert!(e.contains("tree.xml:5:9: node"), "{e}");
    assert!(
        e.contains("robot observe failed: panicked: fixture: observe panics"),
        "{e}"
    );
    assert!(
        e.contains("the tree was halted and the robot stopped"),
        "{e}"
    );
    let e = exec_in(
        dir.path(),
        TREE,
        &session(r#"on = "observe", do = "garbage""#, "", "", ""),
        0,
    )
    .err()
    .unwrap();
    assert!(
        e.contains("returned 7 joint positions for a 2-joint robot"),
        "{e}"
    );
}

#[test]
fn an_unknown_plugin_name_gets_a_suggestion() {
    let dir = plugin_dir(&["fixture"]);
    let cfg = session("", "", "", "").replacen("plugin = \"fixture\"", "plugin = \"fixtur\"", 1);
    let e = exec_in(dir.path(), TREE, &cfg, 0).err().unwrap();
    assert!(
        e.contains("no plugin named 'fixtur' is loaded (did you mean fixture?)"),
        "{e}"
    );
}

fn refusals(dir: &std::path::Path) -> Vec<(String, String)> {
    moa_console::plugins::load_dirs(&[dir.to_path_buf()])
        .failures
        .into_iter()
        .map(|f| {
            (
                f.path.file_name().unwrap().to_string_lossy().to_string(),
                f.reason,
            )
        })
        .collect()
}

#[test]
fn libraries_that_are_not_moa_plugins_are_refused_in_one_line() {
    let dir = plugin_dir(&["fixture"]);
    // A real shared library without our root module: a proc-macro of the build.
    let deps = moa_e2e_tests::target_dir().join("debug/deps");
    let proc_macro = std::fs::read_dir(&deps)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| {
            let n = p.file_name().unwrap().to_string_lossy().to_string();
            n.starts_with("libserde_derive-") && n.ends_with(std::env::consts::DLL_SUFFIX)
        })
        .expect("serde_derive's proc-macro library in target/debug/deps");
    std::fs::copy(&proc_macro, dir.path().join(plugin_file("not-a-plugin"))).unwrap();
    std::fs::write(dir.path().join(plugin_file("junk")), "not a library").unwrap();
    let reg = moa_console::plugins::load_dirs(&[dir.path().to_path_buf()]);
    assert_eq!(reg.plugins.len(), 1, "the fixture still loads");
    let r = refusals(dir.path());
    assert_eq!(r.len(), 2, "{r:?}");
    let junk = &r.iter().find(|(f, _)| f.contains("junk")).unwrap().1;
    assert!(junk.starts_with("cannot be loaded as a library"), "{junk}");
    let other = &r
        .iter()
        .find(|(f, _)| f.contains("not_a_plugin"))
        .unwrap()
        .1;
    assert_eq!(
        other,
        "not a moa plugin (it exports no abi_stable root module)"
    );
    assert!(
        r.iter().all(|(_, why)| !why.contains('\n')),
        "one line each: {r:?}"
    );
}

#[cfg(unix)]
#[test]
fn a_plugin_others_can_change_is_refused_before_it_is_opened() {
    use std::os::unix::fs::PermissionsExt;
    let lib = plugin_file("moa-plugin-fixture");
    let refusal = |dir: &std::path::Path| {
        let reg = moa_console::plugins::load_dirs(&[dir.to_path_buf()]);
        assert!(reg.plugins.is_empty(), "{:?}", reg.plugins);
        reg.failures[0].reason.clone()
    };
    // A directory anyone may write to.
    let dir = plugin_dir(&["fixture"]);
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o777)).unwrap();
    let why = refusal(dir.path());
    assert!(
        why.contains("can be written by anyone") && why.contains("chmod go-w"),
        "{why}"
    );
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o700)).unwrap();
    // A library its group may write to (the old check looked at o+w only).
    std::fs::set_permissions(
        dir.path().join(&lib),
        std::fs::Permissions::from_mode(0o664),
    )
    .unwrap();
    let why = refusal(dir.path());
    assert!(
        why.starts_with("library ") && why.contains("can be written by its group"),
        "{why}"
    );
    std::fs::set_permissions(
        dir.path().join(&lib),
        std::fs::Permissions::from_mode(0o644),
    )
    .unwrap();
    // A symlink into an open (not sticky) directory: the real path is checked.
    let open = tempfile::tempdir().unwrap();
    std::fs::copy(dir.path().join(&lib), open.path().join(&lib)).unwrap();
    std::fs::set_permissions(open.path(), std::fs::Permissions::from_mode(0o777)).unwrap();
    let links = tempfile::tempdir().unwrap();
    std::os::unix::fs::symlink(open.path().join(&lib), links.path().join(&lib)).unwrap();
    let why = refusal(links.path());
    assert!(
        why.contains(&format!(
            "directory {}",
            open.path().canonicalize().unwrap().display()
        )),
        "{why}"
    );
    std::fs::set_permissions(open.path(), std::fs::Permissions::from_mode(0o700)).unwrap();
    // A library another user owns (root can give it away to test this).
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } == 0 {
        std::os::unix::fs::chown(dir.path().join(&lib), Some(65534), None).unwrap();
        let why = refusal(dir.path());
        assert!(
            why.contains("belongs to uid 65534, neither root nor you"),
            "{why}"
        );
    }
}

/// A session may pin its libraries by SHA-256: another build is refused unopened.
#[test]
fn pinned_libraries_load_only_with_their_hash() {
    let dir = plugin_dir(&["fixture"]);
    let lib = plugin_file("moa-plugin-fixture");
    let hash = moa_console::plugins::sha256_hex(&dir.path().join(&lib)).unwrap();
    let pins: std::collections::BTreeMap<String, String> = [(lib.clone(), hash.clone())].into();
    let reg = moa_console::plugins::load_dirs_pinned(&[dir.path().to_path_buf()], Some(&pins));
    assert_eq!(reg.plugins.len(), 1, "{:?}", reg.failures);
    let wrong: std::collections::BTreeMap<String, String> = [(lib.clone(), "00".repeat(32))].into();
    let reg = moa_console::plugins::load_dirs_pinned(&[dir.path().to_path_buf()], Some(&wrong));
    assert!(reg.plugins.is_empty());
    assert!(
        reg.failures[0]
            .reason
            .contains(&format!("has SHA-256 {hash}, the session pins 0000")),
        "{:?}",
        reg.failures
    );
    let none = std::collections::BTreeMap::new();
    let reg = moa_console::plugins::load_dirs_pinned(&[dir.path().to_path_buf()], Some(&none));
    assert!(
        reg.failures[0]
            .reason
            .contains("is not pinned in [plugin_sha256]"),
        "{:?}",
        reg.failures
    );
}

#[test]
fn plugins_list_shows_kinds_and_a_panicking_manifest_as_a_refusal() {
    let dir = plugin_dir(&["fixture", "sim-aloha"]);
    let out = Command::new(built("moa-console"))
        .args(["plugins", "list", "--json", "--dir"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: Vec<&str> = v["loaded"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["fixture", "sim-aloha"]);
    assert_eq!(
        v["loaded"][1]["kinds"],
        serde_json::json!(["policy", "robot", "checker"])
    );
    assert_eq!(v["loaded"][0]["api_version"], moa_plugin_api::API_VERSION);
    // The manifest panics: the console lists the refusal, the other plugin still
    // loads, and the exit status says a library was refused (unless allowed).
    let list = |extra: &[&str]| {
        Command::new(built("moa-console"))
            .env("MOA_FIXTURE_MANIFEST", "panic")
            .args(["plugins", "list", "--dir"])
            .arg(dir.path())
            .args(extra)
            .output()
            .unwrap()
    };
    let out = list(&[]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(
        text.contains("its manifest failed: panicked: fixture: manifest panics as configured"),
        "{text}"
    );
    assert!(
        text.contains("sim-aloha")
            && text.contains(&format!("api {}", moa_plugin_api::API_VERSION)),
        "the other plugin still loads, with the plugin-api it was built against: {text}"
    );
    assert!(list(&["--allow-refused"]).status.success());
    // A directory that does not exist fails too.
    let out = Command::new(built("moa-console"))
        .args(["plugins", "list", "--dir", "/nonexistent/plugins"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(
        text.contains("/nonexistent/plugins: plugin directory cannot be read"),
        "{text}"
    );
}

/// A 15 MB reason from a checker (a VLM that rambles) was printed as one line
/// and stored whole: it is cut, with its length, where the host receives it.
#[test]
fn a_checkers_endless_reason_is_cut_with_its_length() {
    let dir = plugin_dir(&["fixture"]);
    let run = exec_in(
        dir.path(),
        TREE,
        &session("", "", "reason_bytes = 15000000", ""),
        0,
    )
    .unwrap();
    let reason = run.of("VERDICT")[0]["reason"].as_str().unwrap().to_string();
    assert!(reason.len() < 5000, "{} bytes", reason.len());
    assert!(
        reason.starts_with("fixture judged IsDone"),
        "{}",
        &reason[..40]
    );
    assert!(
        reason.ends_with("… (15000000 bytes in all)"),
        "{}",
        &reason[reason.len() - 40..]
    );
}
