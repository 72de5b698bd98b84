//! mujoco-aloha on the real rig (gym-aloha 0.1.5's MJCF, `make mujoco`):
//! its start state, joint bounds against the platform spec, a hold under
//! gravity after a safe stop, the command log, the cameras with and without
//! OpenGL, and config errors, through the exported root module where the
//! console's path matters.

use moa_plugin_api::testing::{FakeHost, Harness};
use moa_plugin_api::{ErrorKind, Robot, Setup};
use moa_plugin_mujoco_aloha::cameras::{Cameras, Phases, Quality};
use moa_plugin_mujoco_aloha::rig::{self, normalize_gripper, Task, START_ARM_POSE};
use moa_plugin_mujoco_aloha::MujocoRobot;
use moa_plugin_mujoco_aloha::RIG_CAMERAS;
use std::time::Instant;

fn setup(config: &str) -> Setup {
    Setup {
        instance: "robot".into(),
        config_json: config.into(),
        seed: 0,
        base_dir: ".".into(),
        run: "unit".into(),
    }
}

fn robot(config: &str) -> MujocoRobot {
    MujocoRobot::new(&setup(config), FakeHost::new().host()).unwrap_or_else(|e| panic!("{e}"))
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn it_starts_where_gym_aloha_starts() {
    let mut r = robot(r#"{"cameras": [], "seed": 0}"#);
    let info = r.info().unwrap();
    assert_eq!(info.dof(), 14);
    assert_eq!(info.rate_hz, 50.0);
    let names: Vec<&str> = info.joint_names.iter().map(|n| n.as_str()).collect();
    assert_eq!(names, moa_plugin_api::aloha_joint_names());
    assert_eq!(
        r.rig().substeps(),
        10,
        "DT 0.02 s over the MJCF's 0.002 s timestep"
    );
    let obs = r.observe().unwrap();
    let g = normalize_gripper(START_ARM_POSE[6]);
    let start = [
        0.0, -0.96, 1.16, 0.0, -0.3, 0.0, g, 0.0, -0.96, 1.16, 0.0, -0.3, 0.0, g,
    ];
    assert_eq!(obs.joints.as_slice(), start.as_slice());
    assert!((g - 0.09984833).abs() < 1e-8, "{g}");
    assert!(obs.images.is_empty());
    let scene: serde_json::Value = serde_json::from_str(&obs.sim_state_json).unwrap();
    // sample_box_pose(0), as NumPy draws it.
    assert_eq!(
        scene["objects"]["box"],
        serde_json::json!([
            0.10976270078546496,
            0.5430378732744838,
            0.05,
            1.0,
            0.0,
            0.0,
            0.0
        ])
    );
    assert_eq!(scene["reward"], 0);
    // The cube falls onto the table (its top is z = 0) and rests there.
    r.idle(50).unwrap();
    let scene = r.scene();
    let z = scene["objects"]["box"][2].as_f64().unwrap();
    assert!(
        (z - 0.02).abs() < 1e-3,
        "the 4 cm cube rests on the table: z = {z}"
    );
    let obs = r.observe().unwrap();
    assert!((obs.timestamp_s - 1.0).abs() < 1e-12, "{}", obs.timestamp_s);

    let ins = robot(r#"{"cameras": [], "task": "insertion", "seed": 7}"#);
    let objects = ins.scene()["objects"].clone();
    assert_eq!(objects["peg"][0], 0.10763082893739573);
    assert_eq!(objects["socket"][0], -0.12765348221690587);
    assert_eq!(ins.rig().task(), Task::Insertion);
}

/// The bounds come from the MJCF; the arms' are the ViperX 300 s limits that
/// examples/platforms/aloha.toml has. The grippers differ: the spec's 0..1
/// is the real follower's travel (0.01844..0.058 m, gym-aloha's normalisation),
/// the rig's fingers are limited to 0.021..0.057 m, 0.0647..0.9747 of it.
/// For this robot the rig's are right (a target outside them moves nothing:
/// MuJoCo clamps the control to the same range); for the real ALOHA the
/// spec's are.
#[test]
fn its_joint_bounds_are_the_models_and_the_arms_agree_with_the_platform_spec() {
    let r = robot(r#"{"cameras": []}"#);
    let info = r.info().unwrap();
    let spec: toml::Value = toml::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../examples/platforms/aloha.toml"
        ))
        .unwrap(),
    )
    .unwrap();
    let joints = spec["joints"].as_array().unwrap();
    assert_eq!(joints.len(), 14);
    for (b, j) in info.joint_bounds.iter().zip(joints) {
        assert_eq!(b.name.as_str(), j["name"].as_str().unwrap());
        let (min, max) = (j["min"].as_float().unwrap(), j["max"].as_float().unwrap());
        assert_eq!(b.max_velocity, j["max_velocity"].as_float().unwrap());
        if b.name.ends_with("gripper") {
            assert_eq!((min, max), (0.0, 1.0));
            assert_eq!(b.min, normalize_gripper(0.021), "{}", b.name);
            assert_eq!(b.max, normalize_gripper(0.057), "{}", b.name);
            assert!((b.min - 0.0647).abs() < 1e-4 && (b.max - 0.9747).abs() < 1e-4);
        } else {
            assert_eq!((b.min, b.max), (min, max), "{}", b.name);
        }
    }
}

/// A safe stop mid-motion holds the arms where they are: 2 s later, under
/// gravity, every arm joint is within 0.01 rad of where it stopped (the
/// position actuators' steady-state sag), the grippers kept their targets,
/// and the cube still rests on the table.
#[test]
fn a_safe_stop_mid_motion_holds_the_pose_under_gravity() {
    let mut r = robot(r#"{"cameras": []}"#);
    let start = r.observe().unwrap().joints.to_vec();
    // Both arms reach forward and down fast: shoulder and elbow 1 rad in 0.4 s.
    let mut target = start.clone();
    for a in [0, 7] {
        target[a + 1] += 1.0;
        target[a + 2] -= 0.6;
        target[a] += 0.3;
    }
    for k in 1..=20 {
        let f = k as f64 / 20.0;
        let row: Vec<f64> = start
            .iter()
            .zip(&target)
            .map(|(s, t)| s + (t - s) * f)
            .collect();
        r.command(&row).unwrap();
    }
    let before = r.observe().unwrap().joints.to_vec();
    let moving = max_abs_diff(&before, &target);
    assert!(moving > 0.05, "the arms were still on their way: {moving}");
    r.safe_stop().unwrap();
    let stopped = r.observe().unwrap().joints.to_vec();
    r.idle(100).unwrap();
    let after = r.observe().unwrap().joints.to_vec();
    for i in (0..14).filter(|i| i % 7 != 6) {
        let d = (after[i] - stopped[i]).abs();
        assert!(
            d < 0.01,
            "joint {i} moved {d} rad in the 2 s after the stop"
        );
    }
    let targets = r.rig().targets();
    assert!((targets[6] - target[6]).abs() < 1e-12 && (targets[13] - target[13]).abs() < 1e-12);
    let z = r.scene()["objects"]["box"][2].as_f64().unwrap();
    assert!(z > 0.019, "nothing falls through the table: z = {z}");
}

/// What reached the motors, as sim-aloha writes it, and the scene at the
/// start, when the reward changes and every `scene_every` periods; one robot
/// at a time drives through a log.
#[test]
fn the_command_log_has_every_command_the_stop_and_the_scene() {
    let dir = tempfile_dir("log");
    let log = dir.join("motors.jsonl");
    let config = format!(
        r#"{{"cameras": [], "command_log": {:?}, "scene_every": 10}}"#,
        log.display().to_string()
    );
    let mut r = robot(&config);
    let e = MujocoRobot::new(&setup(&config), FakeHost::new().host())
        .err()
        .unwrap();
    assert!(
        e.message.contains("one robot instance drives it at a time"),
        "{e}"
    );
    let row = r.observe().unwrap().joints.to_vec();
    for _ in 0..25 {
        r.command(&row).unwrap();
    }
    r.safe_stop().unwrap();
    drop(r);
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&log)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let commands: Vec<u64> = lines
        .iter()
        .filter(|l| l.get("command").is_some())
        .map(|l| l["step"].as_u64().unwrap())
        .collect();
    assert_eq!(commands, (0..25).collect::<Vec<_>>());
    let scenes: Vec<u64> = lines
        .iter()
        .filter(|l| l.get("scene").is_some())
        .map(|l| l["step"].as_u64().unwrap())
        .collect();
    // Every 10 periods, and the table as the stop found it.
    assert_eq!(scenes, [0, 10, 20, 25]);
    assert_eq!(lines[0]["scene"]["task"], "transfer_cube");
    assert_eq!(lines.last().unwrap()["safe_stop"], true);
    assert_eq!(lines.last().unwrap()["step"], 25);
    assert!(MujocoRobot::new(&setup(&config), FakeHost::new().host()).is_ok());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The arm's controller (a process of its own) stops the arm when commands
/// stop, and says so in the command log.
#[test]
fn the_controller_stops_the_arm_when_commands_stop() {
    let dir = tempfile_dir("controller");
    let log = dir.join("motors.jsonl");
    let config = format!(
        r#"{{"cameras": [], "command_log": {:?}, "command_timeout_ms": 50}}"#,
        log.display().to_string()
    );
    let mut r = robot(&config);
    let row = r.observe().unwrap().joints.to_vec();
    r.command(&row).unwrap();
    let by = "controller: no command for 0.050 s";
    let t0 = Instant::now();
    while !std::fs::read_to_string(&log).unwrap().contains(by) {
        assert!(
            t0.elapsed().as_secs() < 10,
            "the controller never stopped the arm"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    drop(r);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_config_is_refused_naming_the_key() {
    let refused = |config: &str| -> String {
        let e = MujocoRobot::new(&setup(config), FakeHost::new().host())
            .err()
            .unwrap_or_else(|| panic!("{config} was accepted"));
        assert_eq!(e.kind, ErrorKind::InvalidConfig, "{e}");
        assert!(!e.message.contains('\n'), "one line: {e}");
        e.message.to_string()
    };
    let e = refused(r#"{"task": "stack_cups"}"#);
    assert!(
        e.contains("task = \"stack_cups\": give transfer_cube, insertion, smoothie"),
        "{e}"
    );
    let e = refused(r#"{"seed": 4294967296}"#);
    assert!(e.contains("seed 4294967296: gym-aloha's sampler"), "{e}");
    let e = refused(r#"{"cameras": ["cam_high"]}"#);
    assert!(
        e.contains("the rig has no camera 'cam_high' (it has left_pillar, right_pillar, top, angle, front_close, left_wrist, right_wrist)"),
        "{e}"
    );
    let e = refused(r#"{"cameras": ["top", "top"]}"#);
    assert!(e.contains("'top' is listed twice"), "{e}");
    let e = refused(r#"{"resolution": [8, 480]}"#);
    assert!(e.contains("resolution = [8, 480]: give 16 to 4096"), "{e}");
    let e = refused(r#"{"scene_every": 0}"#);
    assert!(e.contains("scene_every = 0"), "{e}");
    let e = refused(r#"{"command_timeout_ms": 300}"#);
    assert!(e.contains("command_timeout_ms needs a command_log"), "{e}");
    let e = refused(r#"{"camras": []}"#);
    assert!(e.contains("unknown field `camras`"), "{e}");
    let e = refused(r#"{"assets": "/nonexistent/assets"}"#);
    assert!(
        e.contains("/nonexistent/assets/bimanual_viperx_transfer_cube.xml: not found")
            && e.contains("make mujoco"),
        "{e}"
    );
    let mut r = robot(r#"{"cameras": []}"#);
    assert_eq!(
        r.command(&[0.0; 3]).unwrap_err().message.as_str(),
        "3 joint targets for a 14-joint robot"
    );
    let mut row = [0.0; 14];
    row[4] = f64::NAN;
    assert_eq!(
        r.command(&row).unwrap_err().message.as_str(),
        "joint target 4 is NaN"
    );
}

/// Camera `top` at gym-aloha's 480×640, through the exported module as the
/// console calls it (another thread than the constructor's): a picture that
/// changes when the arms move, and the frame time per camera.
#[test]
fn the_top_camera_renders_on_demand_and_sees_the_arms_move() {
    if std::env::var_os("MOA_NO_GL_CHILD").is_some() {
        return;
    }
    let h = Harness::new(moa_plugin_mujoco_aloha::root_module());
    let mut r = h
        .robot(setup(r#"{"cameras": ["top", "left_wrist"]}"#))
        .unwrap();
    let log = h.host().recorded.lock().unwrap().logs.clone();
    assert!(
        log.iter()
            .any(|(_, l)| l.contains("cameras: top, left_wrist at 640×480")),
        "{log:?}"
    );
    let info = r.info().into_result().unwrap();
    assert_eq!(info.cameras.len(), 2);
    let t0 = Instant::now();
    // The console calls a robot from its own worker thread, not the constructor's.
    let first = std::thread::scope(|s| s.spawn(|| r.observe()).join().unwrap())
        .into_result()
        .unwrap();
    let first_ms = t0.elapsed().as_secs_f64() * 1e3;
    let top = first.image("top").unwrap();
    assert!(top.is_consistent() && (top.width, top.height) == (640, 480));
    let distinct: std::collections::BTreeSet<&[u8]> = top.data.chunks(3).collect();
    assert!(
        distinct.len() > 100,
        "a picture, not a blank: {} colours",
        distinct.len()
    );
    let mut row = first.joints.to_vec();
    row[7] += 0.4;
    for _ in 0..25 {
        r.command(row.clone().into()).into_result().unwrap();
    }
    let t0 = Instant::now();
    let n = 3;
    let mut last = None;
    for _ in 0..n {
        last = Some(r.observe().into_result().unwrap());
    }
    let per_observe = t0.elapsed().as_secs_f64() * 1e3 / n as f64;
    let moved = last.unwrap();
    assert_ne!(
        moved.image("top").unwrap().data,
        top.data,
        "the top camera saw the right arm turn"
    );
    eprintln!(
        "frame time: {first_ms:.0} ms for the first observe (2 cameras), then {per_observe:.0} ms per observe of 2 cameras at 640x480 ({:.0} ms per camera)",
        per_observe / 2.0
    );
}

/// Without OpenGL (no EGL vendor library) the robot runs without cameras and
/// says so in one line, in the log and as a PLUGIN event. The GL loader is
/// chosen once per process, so this runs in a child of this test binary.
#[test]
fn without_opengl_it_runs_without_cameras_and_says_so_once() {
    if std::env::var_os("MOA_NO_GL_CHILD").is_some() {
        let h = Harness::new(moa_plugin_mujoco_aloha::root_module());
        let mut r = h.robot(setup(r#"{"cameras": ["top"]}"#)).unwrap();
        assert!(r.info().into_result().unwrap().cameras.is_empty());
        let obs = r.observe().into_result().unwrap();
        assert!(obs.images.is_empty() && obs.joints.len() == 14);
        let rec = h.host().recorded.lock().unwrap();
        let lines: Vec<&String> = rec
            .logs
            .iter()
            .map(|(_, l)| l)
            .filter(|l| l.contains("no cameras"))
            .collect();
        assert_eq!(lines.len(), 1, "{:?}", rec.logs);
        assert!(!lines[0].contains('\n'));
        println!("NO-GL-LINE {}", lines[0]);
        assert_eq!(rec.events.len(), 1, "{:?}", rec.events);
        assert_eq!(rec.events[0].0, "no_cameras");
        return;
    }
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "without_opengl_it_runs_without_cameras_and_says_so_once",
            "--nocapture",
        ])
        .env("MOA_NO_GL_CHILD", "1")
        // libglvnd finds no EGL vendor: what a machine without Mesa's EGL sees.
        .env("__EGL_VENDOR_LIBRARY_FILENAMES", "/nonexistent.json")
        .env("__EGL_VENDOR_LIBRARY_DIRS", "/nonexistent")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.contains("NO-GL-LINE mujoco-aloha: no cameras ("),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!(
        "{}",
        stdout
            .lines()
            .find(|l| l.starts_with("NO-GL-LINE"))
            .unwrap()
    );
}

fn tempfile_dir(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("mujoco-aloha-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn the_grippers_map_as_gym_aloha_maps_them() {
    assert_eq!(rig::unnormalize_gripper(0.0), rig::GRIPPER_CLOSE);
    // Python's 1 * (0.058 - 0.01844) + 0.01844, to the last bit.
    assert_eq!(rig::unnormalize_gripper(1.0), 0.057999999999999996);
    assert_eq!(normalize_gripper(rig::GRIPPER_OPEN), 1.0);
    assert_eq!(normalize_gripper(rig::GRIPPER_CLOSE), 0.0);
    let g = 0.37;
    assert!((normalize_gripper(rig::unnormalize_gripper(g)) - g).abs() < 1e-15);
}

/// `cargo test -p moa-plugin-mujoco-aloha --test robot -- --ignored --nocapture`:
/// the time of an observe with camera `top` and of a command (one period).
/// The plugin's own offscreen renderer (a buffer of the frame's size, its
/// phases timed) draws at gym-aloha's quality what mujoco-rs's renderer drew
/// before (a buffer of the MJCF's 640×480 or more), to the byte, at a size
/// smaller than the MJCF's buffer; a state seen again is not drawn again.
#[test]
fn its_frames_are_mujoco_rs_renderers_frames_to_the_byte() {
    if std::env::var_os("MOA_NO_GL_CHILD").is_some() {
        return;
    }
    use mujoco_rs::prelude::{MjData, MjvCamera};
    use mujoco_rs::renderer::MjRenderer;
    let assets = moa_plugin_mujoco_aloha::default_assets();
    let mut rig = rig::Rig::load(&assets, Task::TransferCube, 0).unwrap();
    for _ in 0..5 {
        rig.step().unwrap();
    }
    let size = (224, 160);
    let names = ["top".to_string(), "left_wrist".to_string()];
    let Ok(mut cams) = Cameras::start(rig.model(), &names, size) else {
        eprintln!("no OpenGL here: nothing to compare");
        return;
    };
    let ours = cams.render(rig.snapshot()).unwrap();
    assert!(!ours.reused);
    let again = cams.render(rig.snapshot()).unwrap();
    assert!(again.reused);
    assert_eq!(again.rgb, ours.rgb);
    let model = rig.model().clone();
    let mut data = MjData::new(&model);
    let s = rig.snapshot();
    data.qpos_mut().copy_from_slice(&s.qpos);
    data.qvel_mut().copy_from_slice(&s.qvel);
    data.forward();
    let mut r = MjRenderer::builder()
        .width(size.0)
        .height(size.1)
        .build(&model)
        .unwrap();
    for (name, rgb) in names.iter().zip(&ours.rgb) {
        let id = model
            .name_to_id(mujoco_rs::mujoco_c::mjtObj::mjOBJ_CAMERA, name)
            .unwrap();
        r.set_camera(MjvCamera::new_fixed(id));
        r.sync_data(&mut data).unwrap();
        r.render().unwrap();
        let theirs = r.rgb_flat().unwrap();
        let differing = theirs.iter().zip(rgb).filter(|(a, b)| a != b).count();
        assert_eq!(differing, 0, "camera {name}: {differing} bytes differ");
    }
    rig.step().unwrap();
    let next = cams.render(rig.snapshot()).unwrap();
    assert!(!next.reused && !next.prefetched);
    // Drawn ahead: the same frames as drawn on demand; a prefetch of a state
    // that is not the one observed is not what the observe gets.
    let mut other = Cameras::start(rig.model(), &names, size).unwrap();
    rig.step().unwrap();
    cams.prefetch(rig.snapshot()).unwrap();
    let ahead = cams.render(rig.snapshot()).unwrap();
    let now = other.render(rig.snapshot()).unwrap();
    assert!(ahead.prefetched && !now.prefetched);
    assert_eq!(ahead.rgb, now.rgb);
    cams.prefetch(rig.snapshot()).unwrap();
    rig.step().unwrap();
    let late = cams.render(rig.snapshot()).unwrap();
    assert!(!late.prefetched && !late.reused);
    assert_eq!(late.rgb, other.render(rig.snapshot()).unwrap().rgb);
}

/// With `frame_lag_periods = 1` and observes at a steady cadence, an observe's
/// frames are those of the state one period before (drawn off the loop); an
/// observe off the cadence, or later than the lag allows, gets the frames of
/// now. Against a robot without the lag, driven alike.
#[test]
fn lagging_frames_are_of_the_state_the_lag_before_and_never_older() {
    let config = |lag: u32| {
        format!(r#"{{"cameras": ["top"], "resolution": [160, 120], "frame_lag_periods": {lag}}}"#)
    };
    let (mut lagging, mut exact) = (robot(&config(1)), robot(&config(0)));
    let mut row = lagging.observe().unwrap().joints.to_vec();
    let _ = exact.observe().unwrap();
    let frame = |r: &mut MujocoRobot| r.observe().unwrap().images[0].data.to_vec();
    // Observed (by both) at periods 0, 5, 10, 15 and 22; `exact` also at 14 and 21.
    let mut seen = std::collections::BTreeMap::new();
    for period in 1..=22u64 {
        row[7] = 0.6 * (period as f64 * 0.1).sin();
        lagging.command(&row).unwrap();
        exact.command(&row).unwrap();
        if period % 5 == 0 || period == 22 {
            seen.insert(period, frame(&mut lagging));
        }
        if period % 5 == 0 || [14, 21, 22].contains(&period) {
            seen.insert(100 + period, frame(&mut exact));
        }
    }
    // Frames compared whole (not printed: 57,600 bytes each).
    let same = |a: u64, b: u64| seen[&a] == seen[&b];
    assert!(!same(114, 115), "the arm moved between periods 14 and 15");
    // Steady from the third observe (10): the one at 15 is of period 14.
    assert!(same(15, 114), "the lagging frame at 15 is not period 14's");
    assert!(same(10, 110), "not yet steady: the frames of now");
    // Late (22, not 20): what was drawn at 19 is older than the lag allows.
    assert!(!same(121, 122), "the arm moved between periods 21 and 22");
    assert!(
        same(22, 122),
        "a late observe got frames older than the lag"
    );
    let e = MujocoRobot::new(&setup(&config(6)), FakeHost::new().host())
        .err()
        .map(|e| e.message.to_string())
        .unwrap();
    assert!(e.contains("frame_lag_periods = 6: give 0 to 5"), "{e}");
}

/// The machine's load, to print beside every timing.
fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|l| l.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "?".into())
}

fn ms(d: std::time::Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Frames of `names` at `size` drawn the way the plugin drew them before
/// (mujoco-rs's MjRenderer: mjv_updateScene, then mjr_render, mjr_readPixels
/// and the flip in one call, then a copy out), `n` states: the mean ms of
/// (update, render + read + flip, copy) per camera.
fn mjrenderer_frames(
    rig: &mut rig::Rig,
    name: &str,
    size: (u32, u32),
    n: usize,
) -> (f64, f64, f64) {
    use mujoco_rs::prelude::{MjData, MjvCamera};
    use mujoco_rs::renderer::MjRenderer;
    let mut model = rig.model().clone();
    {
        let g = &mut model.vis_mut().global;
        g.offwidth = g.offwidth.max(size.0 as i32);
        g.offheight = g.offheight.max(size.1 as i32);
    }
    let id = model
        .name_to_id(mujoco_rs::mujoco_c::mjtObj::mjOBJ_CAMERA, name)
        .unwrap();
    let mut data = MjData::new(&model);
    let mut r = MjRenderer::builder()
        .width(size.0)
        .height(size.1)
        .build(&model)
        .unwrap();
    let mut sums = (0.0, 0.0, 0.0);
    for i in 0..n + 1 {
        rig.step().unwrap();
        let s = rig.snapshot();
        data.qpos_mut().copy_from_slice(&s.qpos);
        data.qvel_mut().copy_from_slice(&s.qvel);
        data.forward();
        let t0 = Instant::now();
        r.set_camera(MjvCamera::new_fixed(id));
        r.sync_data(&mut data).unwrap();
        let t1 = Instant::now();
        r.render().unwrap();
        let t2 = Instant::now();
        let rgb = r.rgb_flat().unwrap().to_vec();
        let t3 = Instant::now();
        std::hint::black_box(rgb);
        if i > 0 {
            sums.0 += ms(t1 - t0);
            sums.1 += ms(t2 - t1);
            sums.2 += ms(t3 - t2);
        }
    }
    let n = n as f64;
    (sums.0 / n, sums.1 / n, sums.2 / n)
}

/// The plugin's cameras (`quality`), one camera at a time, `n` states: the
/// mean phases per frame.
fn plugin_frames(
    rig: &mut rig::Rig,
    name: &str,
    size: (u32, u32),
    quality: Quality,
    n: usize,
) -> (Phases, String) {
    let mut cams = Cameras::start_with(rig.model(), &[name.to_string()], size, quality).unwrap();
    let mut sum = Phases::default();
    for i in 0..n + 1 {
        rig.step().unwrap();
        let f = cams.render(rig.snapshot()).unwrap();
        assert!(!f.reused);
        if i > 0 {
            let p = f.phases[0];
            sum.update += p.update;
            sum.render += p.render;
            sum.read += p.read;
            sum.flip += p.flip;
        }
    }
    let n = n as u32;
    (
        Phases {
            update: sum.update / n,
            render: sum.render / n,
            read: sum.read / n,
            flip: sum.flip / n,
        },
        cams.gl().to_string(),
    )
}

/// Where a frame's time goes, per camera and size: mujoco-rs's renderer as
/// the plugin used it before, then the plugin's own at gym-aloha's quality
/// and with each cost turned off. `MOA_FRAMES` frames a row (default 5).
#[test]
#[ignore]
fn frame_phases() {
    let n: usize = std::env::var("MOA_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(5);
    let assets = moa_plugin_mujoco_aloha::default_assets();
    let mut rig = rig::Rig::load(&assets, Task::TransferCube, 0).unwrap();
    // The right arm turning, so that no two frames draw the same state.
    let mut t = rig.joints();
    t[7] += 0.4;
    rig.set_targets(&t);
    let cams = std::env::var("MOA_CAMERAS").unwrap_or_else(|_| RIG_CAMERAS.join(","));
    let cams: Vec<&str> = cams.split(',').collect();
    let mut gl = String::new();
    for size in [(640, 480), (224, 224)] {
        for &cam in &cams {
            let (u, rr, c) = mjrenderer_frames(&mut rig, cam, size, n);
            eprintln!(
                "{cam} {}x{} MjRenderer (before): update {u:.2} + render,read,flip {rr:.1} + copy {c:.2} = {:.1} ms (load {})",
                size.0,
                size.1,
                u + rr + c,
                load()
            );
            let mut rows = vec![("gym-aloha's", Quality::default())];
            if cam == cams[0] {
                rows.extend([
                    (
                        "no shadow",
                        Quality {
                            shadows: false,
                            ..Quality::default()
                        },
                    ),
                    (
                        "shadow map 1024",
                        Quality {
                            shadow_size: Some(1024),
                            ..Quality::default()
                        },
                    ),
                    (
                        "1 sample",
                        Quality {
                            samples: Some(0),
                            ..Quality::default()
                        },
                    ),
                    (
                        "no reflection, no skybox",
                        Quality {
                            reflections: false,
                            skybox: false,
                            ..Quality::default()
                        },
                    ),
                ]);
            }
            rows.push(("fast", Quality::fast()));
            for (what, q) in rows {
                let (p, g) = plugin_frames(&mut rig, cam, size, q, n);
                gl = g;
                eprintln!(
                    "{cam} {}x{} plugin {what}: update {:.2} + render {:.1} + read {:.2} + flip {:.2} = {:.1} ms (load {})",
                    size.0,
                    size.1,
                    ms(p.update),
                    ms(p.render),
                    ms(p.read),
                    ms(p.flip),
                    ms(p.total()),
                    load()
                );
            }
        }
    }
    eprintln!("GL: {gl}");
}

/// Real time with cameras: `MOA_SECONDS` (default 10) simulated seconds of
/// the 50 Hz loop, a command every period and an observe of the cameras
/// every 5th (a policy at 10 Hz), as fast as it goes: the real-time factor
/// (simulated over wall time) and the longest period. `MOA_CAMERAS`
/// (default top,left_wrist,right_wrist), `MOA_SIZE` (640x480), `MOA_RENDER`
/// (the `render` table as JSON, default gym-aloha's).
#[test]
#[ignore]
fn real_time_factor() {
    let secs: f64 = std::env::var("MOA_SECONDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10.0);
    let cams = std::env::var("MOA_CAMERAS").unwrap_or_else(|_| "top,left_wrist,right_wrist".into());
    let size = std::env::var("MOA_SIZE").unwrap_or_else(|_| "640x480".into());
    let (w, h) = size.split_once('x').unwrap();
    let render = std::env::var("MOA_RENDER").unwrap_or_else(|_| "{}".into());
    let lag = std::env::var("MOA_LAG").unwrap_or_else(|_| "0".into());
    let cams_json: Vec<String> = cams
        .split(',')
        .filter(|c| !c.is_empty())
        .map(|c| format!("{c:?}"))
        .collect();
    let mut r = robot(&format!(
        r#"{{"cameras": [{}], "resolution": [{w}, {h}], "render": {render}, "frame_lag_periods": {lag}}}"#,
        cams_json.join(", ")
    ));
    let mut row = r.observe().unwrap().joints.to_vec();
    let periods = (secs * 50.0).round() as u64;
    // MOA_PACE=1: each period starts on its 20 ms tick, as the console's
    // real-time clock starts it; a period that ends past the next tick is late.
    let pace = std::env::var_os("MOA_PACE").is_some_and(|v| v == "1");
    let (mut worst, mut frames, mut late, mut latest) = (0.0f64, 0.0f64, 0u64, 0.0f64);
    let t0 = Instant::now();
    for i in 0..periods {
        let tick = t0 + std::time::Duration::from_millis(20 * i);
        if pace {
            std::thread::sleep(tick.saturating_duration_since(Instant::now()));
        }
        let p0 = Instant::now();
        if i % 5 == 0 {
            let f0 = Instant::now();
            let obs = r.observe().unwrap();
            frames += ms(f0.elapsed());
            assert_eq!(obs.images.len(), cams_json.len());
        }
        // The right arm sweeping, so every frame is of a new state.
        row[7] = 0.4 * (i as f64 * 0.02).sin();
        r.command(&row).unwrap();
        worst = worst.max(ms(p0.elapsed()));
        let over = ms(Instant::now().saturating_duration_since(tick)) - 20.0;
        if over > 0.0 {
            late += 1;
            latest = latest.max(over);
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    let sim = periods as f64 * 0.02;
    eprintln!(
        "cameras [{cams}] at {size}, render {render}, frame lag {lag}, an observe every 5th period{}: {sim:.1} s simulated in {wall:.2} s wall, real-time factor {:.2}; observe {:.1} ms mean, longest period {worst:.1} ms, {late} of {periods} periods ended past their 20 ms (by {latest:.1} ms at most) (load {})",
        if pace { ", paced at 50 Hz" } else { "" },
        sim / wall,
        frames / (periods as f64 / 5.0).ceil(),
        load()
    );
}

#[test]
#[ignore]
fn frame_times() {
    let mut r = robot(r#"{"cameras": ["top"]}"#);
    let _ = r.observe().unwrap();
    let t0 = Instant::now();
    for _ in 0..10 {
        let _ = r.observe().unwrap();
    }
    eprintln!(
        "observe with top: {:.1} ms",
        t0.elapsed().as_secs_f64() * 100.0
    );
    let row = r.observe().unwrap().joints.to_vec();
    let t0 = Instant::now();
    for _ in 0..500 {
        r.command(&row).unwrap();
    }
    eprintln!(
        "command (10 physics steps): {:.3} ms",
        t0.elapsed().as_secs_f64() * 2.0
    );
}
