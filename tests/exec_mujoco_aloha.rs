//! The console's robot edge, unchanged, on plugins/mujoco-aloha (gym-aloha's
//! rig in MuJoCo): the example tree runs through `exec`; wild targets reach
//! the motors only inside the rig's own declared limits, or are refused and
//! the robot holds; the platform spec's kinematics are the rig's (the edge's
//! forward kinematics against MuJoCo's fingertips).

use moa_console::exec::safety::{Edge, OnLimit};
use moa_e2e_tests::{example, exec_in, plugin_dir};
use moa_plugin_api::abi_stable::std_types::RVec;
use moa_plugin_api::Setup;
use std::path::{Path, PathBuf};
use std::time::Duration;

fn platform() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/platforms/aloha-mujoco.toml")
}

const ONE_ACTION: &str = r#"<root BTCPP_format="4" main_tree_to_execute="T">
  <BehaviorTree ID="T">
    <Action ID="Wave" name="wave"/>
  </BehaviorTree>
  <TreeNodesModel><Action ID="Wave"/></TreeNodesModel>
</root>"#;

fn session(log: &Path, policy: &str, exec: &str) -> String {
    format!(
        r#"
default_policy = "p"
[robot]
plugin = "mujoco-aloha"
config = {{ cameras = [], command_log = {:?} }}
[policies.p]
plugin = "fixture"
config = {{ {policy} }}
[exec]
{exec}
"#,
        log.display().to_string(),
    )
}

fn log_lines(log: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn commands(log: &Path) -> Vec<Vec<f64>> {
    log_lines(log)
        .iter()
        .filter_map(|l| l["command"].as_array())
        .map(|r| r.iter().map(|v| v.as_f64().unwrap()).collect())
        .collect()
}

/// examples/sessions/mujoco-aloha.toml: hold the start pose, then the top
/// camera sees the scene change; the robot edge with the rig's platform spec
/// passes every hold.
#[test]
fn the_example_tree_runs_on_the_rig() {
    let dir = plugin_dir(&["mujoco-aloha", "template"]);
    let run = exec_in(
        dir.path(),
        &std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/trees/hold.xml"),
        )
        .unwrap(),
        &example("sessions/mujoco-aloha.toml"),
        0,
    )
    .unwrap();
    assert_eq!(run.summary.status.as_str(), "SUCCESS");
    let ended = &run.of("ACTION_ENDED")[0];
    assert_eq!(ended["end"], "done", "{ended}");
    assert_eq!(
        ended["clamps"], 0,
        "the start pose is inside the rig's limits"
    );
    assert!(run.of("REFUSED").is_empty());
    let verdict = &run.of("VERDICT")[0];
    assert_eq!(verdict["verdict"], "holds", "{verdict}");
}

/// No platform spec: the rig's declared bounds (its MJCF's joint ranges and
/// the ViperX speeds) hold every target that reaches the motors.
#[test]
fn wild_targets_reach_the_motors_only_inside_the_rigs_declared_limits() {
    let dir = plugin_dir(&["mujoco-aloha", "fixture"]);
    let log = dir.path().join("wild.jsonl");
    let run = exec_in(
        dir.path(),
        ONE_ACTION,
        &session(&log, "wild = 5.0, horizon = 4, steps = 10", ""),
        0,
    )
    .unwrap();
    let ended = &run.of("ACTION_ENDED")[0];
    assert_eq!(ended["end"], "done", "{ended}");
    assert!(ended["clamps"].as_u64().unwrap() >= 40, "{ended}");
    let rows = commands(&log);
    assert_eq!(rows.len(), 40, "10 chunks of 4 rows");
    // The bounds as the plugin declares them.
    let registry = moa_console::plugins::load_dirs(&[dir.path().to_path_buf()]);
    let mut robot = registry
        .new_robot(
            "mujoco-aloha",
            Setup {
                instance: "probe".into(),
                config_json: r#"{"cameras": []}"#.into(),
                seed: 0,
                base_dir: ".".into(),
                run: "probe".into(),
            },
            Duration::from_secs(60),
        )
        .unwrap();
    let info = robot
        .call("info", Duration::from_secs(10), |r| r.info())
        .unwrap()
        .into_result()
        .unwrap();
    let start = robot
        .call("observe", Duration::from_secs(10), |r| r.observe())
        .unwrap()
        .into_result()
        .unwrap()
        .joints
        .to_vec();
    let mut last = start;
    for (k, row) in rows.iter().enumerate() {
        for (j, (&q, b)) in row.iter().zip(info.joint_bounds.iter()).enumerate() {
            assert!((b.min..=b.max).contains(&q), "row {k} joint {j}: {q}");
            assert!(
                (q - last[j]).abs() <= b.max_velocity / 50.0 + 1e-9,
                "row {k} joint {j} jumps"
            );
        }
        last = row.clone();
    }
}

/// With the rig's platform spec and `on_limit = "refuse"`, a wild target
/// fails the action before it reaches the motors, and the robot holds.
#[test]
fn a_refused_target_never_reaches_the_rig_and_the_robot_holds() {
    let dir = plugin_dir(&["mujoco-aloha", "fixture"]);
    let log = dir.path().join("refuse.jsonl");
    let exec = format!(
        "platform = {:?}\non_limit = \"refuse\"",
        platform().display().to_string()
    );
    let run = exec_in(
        dir.path(),
        ONE_ACTION,
        &session(&log, "wild = 5.0, horizon = 4", &exec),
        0,
    )
    .unwrap();
    assert_eq!(run.summary.status.as_str(), "FAILURE");
    assert_eq!(run.of("ACTION_ENDED")[0]["end"], "refused");
    assert!(commands(&log).is_empty(), "nothing wild was sent");
    assert!(
        log_lines(&log).iter().any(|l| l["safe_stop"] == true),
        "the robot was told to hold"
    );
}

/// The platform spec's forward kinematics (screws, bases, tool point) are the
/// rig's: over poses the arms pass through, the edge's gripper points and
/// MuJoCo's fingertips (mujoco-aloha's scene) agree within 0.5 mm.
#[test]
fn the_platform_specs_kinematics_are_the_rigs() {
    let dir = plugin_dir(&["mujoco-aloha"]);
    let registry = moa_console::plugins::load_dirs(&[dir.path().to_path_buf()]);
    let budget = Duration::from_secs(60);
    let mut robot = registry
        .new_robot(
            "mujoco-aloha",
            Setup {
                instance: "fk".into(),
                config_json: r#"{"cameras": []}"#.into(),
                seed: 0,
                base_dir: ".".into(),
                run: "fk".into(),
            },
            budget,
        )
        .unwrap();
    let names = moa_plugin_api::aloha_joint_names();
    let edge = Edge::load(&platform(), &names, 50.0, OnLimit::Clamp).unwrap();
    let start = robot
        .call("observe", budget, |r| r.observe())
        .unwrap()
        .into_result()
        .unwrap()
        .joints
        .to_vec();
    // Each arm sweeps through its joints' ranges (waist, shoulder, elbow, the
    // wrist's three), one period at a time.
    let mut worst = 0.0f64;
    let mut lowest = f64::MAX;
    for k in 0..150 {
        let s = k as f64 / 150.0 * std::f64::consts::TAU;
        let mut row = start.clone();
        for a in [0, 7] {
            row[a] = 0.6 * s.sin();
            row[a + 1] = -0.4 + 0.8 * (1.3 * s).sin();
            row[a + 2] = 0.3 + 0.6 * (0.7 * s).cos();
            row[a + 3] = 1.2 * (2.1 * s).sin();
            row[a + 4] = 0.8 * (1.7 * s).sin();
            row[a + 5] = 1.5 * (0.9 * s).cos();
        }
        let targets = RVec::from(row);
        robot
            .call("command", budget, move |r| r.command(targets))
            .unwrap()
            .into_result()
            .unwrap();
        let obs = robot
            .call("observe", budget, |r| r.observe())
            .unwrap()
            .into_result()
            .unwrap();
        let scene: serde_json::Value = serde_json::from_str(&obs.sim_state_json).unwrap();
        for (arm, p, _) in edge.tool_points(&obs.joints) {
            let side = if arm.starts_with("left") {
                "left"
            } else {
                "right"
            };
            let tip: Vec<f64> = scene["fingertips"][side]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let d =
                ((p.x - tip[0]).powi(2) + (p.y - tip[1]).powi(2) + (p.z - tip[2]).powi(2)).sqrt();
            worst = worst.max(d);
            lowest = lowest.min(tip[2]);
        }
    }
    assert!(
        worst < 5e-4,
        "the edge's gripper points are {worst} m off MuJoCo's"
    );
    assert!(lowest < 0.3, "the sweep reached down: {lowest}");
    eprintln!(
        "platform FK vs MuJoCo fingertips: max {:.2e} m over 300 poses",
        worst
    );
}
