//! The console's robot edge, unchanged, on plugins/mujoco-aloha (gym-aloha's
//! rig in MuJoCo): the example tree runs through `exec`; wild targets reach
//! the motors only inside the rig's own declared limits, or are refused and
//! the robot holds; the platform spec's kinematics are the rig's (the edge's
//! forward kinematics against MuJoCo's fingertips); a SIGTERM mid-grasp
//! ends the command log on a safe stop.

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

/// examples/sessions/physical.toml with its robot's commands logged to `log`.
fn physical_config(log: &Path) -> String {
    let config = example("sessions/physical.toml").replace(
        "config = { task = \"smoothie\", cameras = [],",
        &format!(
            "config = {{ task = \"smoothie\", cameras = [], command_log = {:?},",
            log.display().to_string()
        ),
    );
    assert!(
        config.contains("command_log"),
        "the example's robot config changed"
    );
    config
}

/// The last scene a command log holds (the robot logs the table each time
/// the console observes it: the last is what the last checker saw).
fn last_scene(log: &Path) -> serde_json::Value {
    log_lines(log)
        .into_iter()
        .rev()
        .find_map(|l| l.get("scene").cloned())
        .expect("the log holds a scene")
}

/// examples/sessions/physical.toml: the smoothie tree on the physical
/// tabletop (mujoco-aloha's smoothie scene, the scripted policy, the state
/// checker, the config's noise), one seeded run. Seed 5's run needs no
/// staff; at its end the jar holds what the tree put in (two strawberries,
/// two banana pieces, a kiwi piece: each verified by its condition when it
/// landed), the lid sits on the rim, the switch is off, and every target
/// stayed inside the platform spec's limits (nothing refused).
#[test]
fn the_smoothie_runs_on_the_physical_tabletop() {
    let dir = plugin_dir(&["mujoco-aloha"]);
    let log = dir.path().join("motors.jsonl");
    let config = physical_config(&log);
    let tree = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/trees/smoothie.xml"),
    )
    .unwrap();
    let run = exec_in(dir.path(), &tree, &config, 5).unwrap();
    assert_eq!(run.summary.status.as_str(), "SUCCESS");
    assert!(run.of("OPERATOR_ALERT").is_empty(), "no staff was needed");
    assert!(run.of("REFUSED").is_empty() && run.of("PLUGIN_FAULT").is_empty());
    let held: Vec<&str> = run
        .of("VERDICT")
        .iter()
        .filter(|v| v["verdict"] == "holds")
        .filter_map(|v| v["reason"].as_str())
        .filter(|r| r.contains("in the jar:"))
        .collect();
    assert_eq!(
        held.len(),
        5,
        "five pieces verified as they landed: {held:?}"
    );
    // The table as the run left it, read as the checker reads it.
    let scene = last_scene(&log);
    let b = &scene["blender"];
    let f = |v: &serde_json::Value, i: usize| v[i].as_f64().unwrap();
    let in_jar = |p: &serde_json::Value| {
        (0..3).all(|i| (f(p, i) - f(&b["jar_center"], i)).abs() <= f(&b["jar_half"], i))
    };
    let count = |fruit: &str| {
        scene["objects"]
            .as_object()
            .unwrap()
            .iter()
            .filter(|(n, p)| n.starts_with(&format!("{fruit}_")) && in_jar(p))
            .count()
    };
    assert_eq!(
        (count("strawberry"), count("banana"), count("kiwi")),
        (2, 2, 1),
        "{}",
        scene["objects"]
    );
    let lid = &scene["objects"]["lid"];
    let (dx, dy, dz) = (
        f(lid, 0) - f(&b["lid_seat"], 0),
        f(lid, 1) - f(&b["lid_seat"], 1),
        f(lid, 2) - f(&b["lid_seat"], 2),
    );
    assert!(
        dx.abs() < 0.011 && dy.abs() < 0.011 && dz.abs() < 0.004,
        "the lid sits on the rim: {lid}"
    );
    assert!(
        b["switch"].as_f64().unwrap() < 0.01,
        "the blender is off: {b}"
    );
}

/// gym-aloha's two tasks as trees (examples/trees/transfer_cube.xml,
/// insertion.xml) with the scripted policy: seed 0 of each succeeds by the
/// task's own definition (the state checker reads the reward: 4 reached).
#[test]
fn the_gym_aloha_tasks_run_as_trees_with_their_own_success() {
    let dir = plugin_dir(&["mujoco-aloha"]);
    for (task, session) in [
        ("transfer_cube", "transfer-cube"),
        ("insertion", "insertion"),
    ] {
        let tree = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../examples/trees/{task}.xml")),
        )
        .unwrap();
        let run = exec_in(
            dir.path(),
            &tree,
            &example(&format!("sessions/{session}.toml")),
            0,
        )
        .unwrap();
        assert_eq!(run.summary.status.as_str(), "SUCCESS", "{task}");
        let verdict = &run.of("VERDICT")[0];
        assert!(
            verdict["reason"]
                .as_str()
                .unwrap()
                .contains("4 at best since the start"),
            "{task}: {verdict}"
        );
    }
}

/// SIGTERM while a gripper holds a piece (its target closed), in real time on
/// the physical tabletop: the process ends as for Ctrl-C (143), and the last
/// thing the motors got is the safe stop, after the grasp's commands.
#[cfg(unix)]
#[test]
fn a_sigterm_mid_grasp_ends_the_command_log_on_a_safe_stop() {
    use std::process::Stdio;
    let dir = plugin_dir(&["mujoco-aloha"]);
    let log = dir.path().join("motors.jsonl");
    let config = physical_config(&log);
    // The example's paths (models, facts, plugins) from the test's folder.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let config = config
        .replace(
            "plugin_dirs = [\"../../target/debug\"]",
            &format!("plugin_dirs = [{:?}]", dir.path().display().to_string()),
        )
        .replace("\"../../", &format!("\"{}/", root.display()))
        .replace("\"../", &format!("\"{}/examples/", root.display()));
    let session = dir.path().join("physical.toml");
    std::fs::write(&session, config).unwrap();
    let tree = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/trees/smoothie.xml");
    let mut child = moa_e2e_tests::console_in(dir.path())
        .arg("exec")
        .arg(&session)
        .arg(&tree)
        .args(["--json", "--no-record", "--time-scale", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // A grasp: a gripper opened (normalised: 0 closed … 1 open; 0.1 at
    // rest), then closed on the piece (the policy's target: 0.07).
    let grasping = |rows: &[Vec<f64>]| {
        [6, 13].iter().any(|&g| {
            rows.iter()
                .position(|r| r[g] >= 0.9)
                .is_some_and(|open| rows[open..].iter().any(|r| r[g] <= 0.08))
        })
    };
    // Read while the robot writes: only whole lines (the last may be half written).
    let written = || -> Vec<Vec<f64>> {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        let whole = text.rfind('\n').map_or("", |end| &text[..end]);
        whole
            .lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .filter_map(|l| {
                l["command"]
                    .as_array()
                    .map(|r| r.iter().filter_map(|v| v.as_f64()).collect())
            })
            .collect()
    };
    let t0 = std::time::Instant::now();
    while !grasping(&written()) {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
            panic!("exec ended before a grasp ({status}): {err}");
        }
        assert!(
            t0.elapsed() < Duration::from_secs(90),
            "no grasp within 90 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let ok = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok);
    let status = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(143), "{err}");
    let lines = log_lines(&log);
    assert_eq!(
        lines.last().unwrap()["safe_stop"],
        true,
        "{:?}",
        lines.last()
    );
    let last_command = lines
        .iter()
        .rev()
        .find_map(|l| l["command"].as_array())
        .unwrap();
    let g = |i: usize| last_command[i].as_f64().unwrap();
    assert!(
        g(6) <= 0.08 || g(13) <= 0.08,
        "stopped while a gripper held: {last_command:?}"
    );
}
