//! The robot edge and the chunk loop with the real plugins: wild targets never
//! reach sim-aloha's motors past the platform's limits (sim-aloha writes down
//! every command it gets), a tree no policy can run is refused before anything
//! moves, the watchdog holds a stalled loop, a late policy is held and counted,
//! prefetching keeps it in time.

use moa_e2e_tests::{exec_in, exec_scaled, plugin_dir};
use std::path::{Path, PathBuf};

fn platform() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/platforms/aloha.toml")
}

const ONE_ACTION: &str = r#"<root BTCPP_format="4" main_tree_to_execute="T">
  <BehaviorTree ID="T">
    <Action ID="Wave" name="wave"/>
  </BehaviorTree>
  <TreeNodesModel><Action ID="Wave"/></TreeNodesModel>
</root>"#;

/// sim-aloha drives, the fixture policy plays `policy`, sim-aloha's log goes to `log`.
fn session(log: &Path, policy: &str, exec: &str) -> String {
    format!(
        r#"
default_policy = "p"
[robot]
plugin = "sim-aloha"
config = {{ world = "edge-{}", command_log = {:?} }}
[policies.p]
plugin = "fixture"
config = {{ {policy} }}
[exec]
platform = {:?}
{exec}
"#,
        log.file_name().unwrap().to_string_lossy(),
        log.display().to_string(),
        platform().display().to_string(),
    )
}

/// The joint limits of the platform spec, in sim-aloha's joint order.
fn limits() -> Vec<(f64, f64, f64)> {
    let spec: toml::Value = toml::from_str(&std::fs::read_to_string(platform()).unwrap()).unwrap();
    spec["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| {
            (
                j["min"].as_float().unwrap(),
                j["max"].as_float().unwrap(),
                j["max_velocity"].as_float().unwrap(),
            )
        })
        .collect()
}

fn commands(log: &Path) -> (Vec<Vec<f64>>, usize) {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let rows = lines
        .iter()
        .filter_map(|l| l["command"].as_array())
        .map(|r| r.iter().map(|v| v.as_f64().unwrap()).collect())
        .collect();
    let stops = lines.iter().filter(|l| l["safe_stop"] == true).count();
    (rows, stops)
}

#[test]
fn wild_targets_reach_the_motors_only_inside_the_limits() {
    let dir = plugin_dir(&["sim-aloha", "fixture"]);
    let log = dir.path().join("wild.jsonl");
    let policy = "wild = 5.0, horizon = 4, steps = 10";
    let run = exec_in(dir.path(), ONE_ACTION, &session(&log, policy, ""), 0).unwrap();
    let ended = &run.of("ACTION_ENDED")[0];
    assert_eq!(ended["end"], "done", "{ended}");
    assert!(ended["clamps"].as_u64().unwrap() >= 40, "{ended}");
    assert!(!run.of("CLAMPED").is_empty());
    let (rows, _) = commands(&log);
    assert_eq!(rows.len(), 40, "10 chunks of 4 rows");
    let lim = limits();
    // From sim-aloha's rest pose, every row inside the limits and within one
    // period's travel of the row before.
    let mut last = moa_plugin_sim_aloha::HOME.to_vec();
    for (k, row) in rows.iter().enumerate() {
        for (j, (&q, &(min, max, v))) in row.iter().zip(&lim).enumerate() {
            assert!((min..=max).contains(&q), "row {k} joint {j}: {q}");
            assert!(
                (q - last[j]).abs() <= v / 50.0 + 1e-9,
                "row {k} joint {j} jumps"
            );
        }
        last = row.clone();
    }
}

#[test]
fn refusing_a_target_fails_the_action_and_the_robot_holds() {
    let dir = plugin_dir(&["sim-aloha", "fixture"]);
    let log = dir.path().join("refuse.jsonl");
    let run = exec_in(
        dir.path(),
        ONE_ACTION,
        &session(&log, "wild = 5.0, horizon = 4", "on_limit = \"refuse\""),
        0,
    )
    .unwrap();
    assert_eq!(run.summary.status.as_str(), "FAILURE");
    let refused = &run.of("REFUSED")[0];
    assert!(
        refused["reason"]
            .as_str()
            .unwrap()
            .contains("is outside its limits"),
        "{refused}"
    );
    assert_eq!(run.of("ACTION_ENDED")[0]["end"], "refused");
    let (rows, stops) = commands(&log);
    assert!(rows.is_empty(), "nothing wild was sent: {rows:?}");
    assert!(stops >= 1, "the robot was told to hold");
}

#[test]
fn a_tree_naming_a_skill_no_policy_has_is_refused_before_the_robot_moves() {
    let dir = plugin_dir(&["sim-aloha"]);
    let log = dir.path().join("preflight.jsonl");
    let tree = r#"<root BTCPP_format="4" main_tree_to_execute="T">
  <BehaviorTree ID="T">
    <Sequence>
      <Action ID="PutOneStrawberryInBlender"/>
      <Action ID="AddCrushedIce"/>
      <Condition ID="IsIceInBlender"/>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="PutOneStrawberryInBlender"/><Action ID="AddCrushedIce"/>
    <Condition ID="IsIceInBlender"/>
  </TreeNodesModel>
</root>"#;
    let config = format!(
        r#"
default_policy = "sim"
default_checker = "truth"
[robot]
plugin = "sim-aloha"
config = {{ world = "preflight", command_log = {:?} }}
[policies.sim]
plugin = "sim-aloha"
[checkers.truth]
plugin = "sim-aloha"
"#,
        log.display().to_string()
    );
    let e = exec_in(dir.path(), tree, &config, 0).err().unwrap();
    assert_eq!(
        e,
        "refused before the robot moved: \
         tree.xml:5:7: AddCrushedIce: policy 'sim' (sim-aloha) cannot run it: no skill for 'AddCrushedIce'; \
         tree.xml:6:7: IsIceInBlender: checker 'truth' (sim-aloha) cannot judge it: no ground truth for 'IsIceInBlender'"
    );
    assert!(!e.contains('\n'));
    assert_eq!(commands(&log).0.len(), 0, "no command was sent");
}

/// In real time, a policy thinking 100 ms per chunk with nothing asked ahead
/// stalls the loop: the watchdog holds the robot.
#[test]
fn the_watchdog_holds_the_robot_when_the_loop_stalls() {
    let dir = plugin_dir(&["sim-aloha", "fixture"]);
    let log = dir.path().join("watchdog.jsonl");
    let run = exec_scaled(
        dir.path(),
        ONE_ACTION,
        &session(&log, "think_ms = 100, horizon = 5, steps = 4", ""),
        0,
        1.0,
    )
    .unwrap();
    let holds = run.summary.loop_stats.watchdog_holds;
    assert!(holds >= 3, "held {holds} times");
    let (rows, stops) = commands(&log);
    assert_eq!(rows.len(), 20);
    assert!(stops as u64 >= holds, "every hold reached the driver");
}

/// The same slow policy, asked well ahead: after its first chunk the robot
/// never waits. Asked too late, the robot holds and the wait is counted.
#[test]
fn prefetch_keeps_a_slow_policy_in_time_and_lateness_is_counted() {
    let dir = plugin_dir(&["sim-aloha", "fixture"]);
    let log = dir.path().join("prefetch.jsonl");
    let on_time = exec_scaled(
        dir.path(),
        ONE_ACTION,
        &session(
            &log,
            "think_ms = 40, horizon = 25, steps = 8",
            "prefetch_rows = 15",
        ),
        0,
        1.0,
    )
    .unwrap();
    let ended = &on_time.of("ACTION_ENDED")[0];
    assert_eq!(ended["held"], 0, "{ended}");
    assert!(on_time.of("POLICY_LATE").is_empty());
    let late = exec_scaled(
        dir.path(),
        ONE_ACTION,
        &session(
            &log,
            "think_ms = 150, horizon = 25, steps = 4",
            "prefetch_rows = 2",
        ),
        0,
        1.0,
    )
    .unwrap();
    let ended = &late.of("ACTION_ENDED")[0];
    let held = ended["held"].as_u64().unwrap();
    assert!(held >= 3, "{ended}");
    let reported: u64 = late
        .of("POLICY_LATE")
        .iter()
        .map(|e| e["held"].as_u64().unwrap())
        .sum();
    assert!(reported > 0 && reported <= held, "{reported} of {held}");
}

/// The smoothie's simulated skills played by ACT's ensembling (a chunk asked
/// every period) and by open loop asking 5 rows ahead: on the simulated clock
/// both finish the tree as plain open loop does, the skills going on from the
/// rows the host says were executed.
#[test]
fn the_smoothie_runs_with_ensembling_and_with_prefetch() {
    let dir = plugin_dir(&["sim-aloha"]);
    let tree = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/trees/smoothie.xml"),
    )
    .unwrap();
    let base = moa_e2e_tests::example("sessions/sim-aloha.toml");
    let plain = exec_in(dir.path(), &tree, &base, 3).unwrap();
    for exec in ["execution = \"ensemble\"", "prefetch_rows = 5"] {
        let config = base.replace("[exec]\n", &format!("[exec]\n{exec}\n"));
        assert!(config.contains(exec));
        let run = exec_in(dir.path(), &tree, &config, 3).unwrap();
        assert_eq!(run.summary.status.as_str(), "SUCCESS", "{exec}");
        assert!(run.of("PLUGIN_FAULT").is_empty(), "{exec}");
        assert!(
            run.of("CLAMPED").is_empty(),
            "{exec}: {:?}",
            run.of("CLAMPED")
        );
        // The same attempts succeed and fail: only how rows are played changed.
        let outcomes = |r: &moa_e2e_tests::ExecRun| -> Vec<(String, bool)> {
            r.summary
                .outcomes
                .iter()
                .map(|o| (o.action_id.clone(), o.success))
                .collect()
        };
        assert_eq!(outcomes(&run), outcomes(&plain), "{exec}");
    }
}
