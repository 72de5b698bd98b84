//! plugins/mujoco-aloha against gym-aloha itself (tests/mujoco/driver.py, the
//! test venv's gym-aloha 0.1.5 on dm_control 1.0.40 and MuJoCo 3.8.0): the
//! same joint actions from the same seed give the same joints, object poses
//! and reward at every step, and camera `top` the same picture.
//!
//! The actions are a scripted demonstration made as ACT records its own
//! (the driver's doc): 400 periods that reach down, grasp, lift and hand
//! over, with the contacts, friction and grasps that make physics diverge
//! first when anything differs. The plugin is loaded through the console's
//! loader from its built library and called on the console's worker thread.
//!
//! Tolerance: 1e-9 on every joint (rad, or the normalised gripper) and every
//! object coordinate at every one of the 400 steps, and the reward exactly.
//! Both sides run the same libmujoco file (its SHA-256 is compared), the same
//! MJCF, the same sequence of MuJoCo calls (the reset's two forward passes
//! without actuation, then per period mj_step2, nine mj_step, mj_step1) on
//! the same f64 inputs, so the states should agree to the bit (they do: the
//! largest difference measured is 0). The grasp makes the state chaotic in
//! its inputs: 1e-12 rad added to every arm control passes 1e-9 by step 187
//! of the handover, and a gripper map 1e-7 m off shows at step 0, so 1e-9
//! leaves room for nothing but the last bits of a sum taken in another order.

use moa_e2e_tests::{plugin_dir, reference_python, run_driver};
use moa_plugin_api::abi_stable::std_types::RVec;
use moa_plugin_api::{Observation, Setup};
use serde::Deserialize;
use std::time::Duration;

const STEPS: usize = 400;
const TOLERANCE: f64 = 1e-9;

#[derive(Deserialize)]
struct Reference {
    mujoco: String,
    library: String,
    actions: Vec<Vec<f64>>,
    trace: Vec<Step>,
    frames: std::collections::BTreeMap<String, Frame>,
}

#[derive(Deserialize)]
struct Step {
    joints: Vec<f64>,
    objects: Vec<f64>,
    reward: f64,
}

#[derive(Deserialize)]
struct Frame {
    width: u32,
    height: u32,
    rgb: String,
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// The plugin's step: joints, the objects' qpos (in the MJCF's order) and the reward.
fn ours(obs: &Observation, task: &str) -> (Vec<f64>, Vec<f64>, f64) {
    let scene: serde_json::Value = serde_json::from_str(&obs.sim_state_json).unwrap();
    let names: &[&str] = if task == "transfer_cube" {
        &["box"]
    } else {
        &["peg", "socket"]
    };
    let objects = names
        .iter()
        .flat_map(|n| {
            scene["objects"][n]
                .as_array()
                .unwrap_or_else(|| panic!("no {n} in {scene}"))
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect::<Vec<_>>()
        })
        .collect();
    (
        obs.joints.to_vec(),
        objects,
        scene["reward"].as_f64().unwrap(),
    )
}

fn compare(task: &str, seed: u64, frames_at: &[usize]) -> Vec<(usize, u64)> {
    let Some(py) = reference_python() else {
        return vec![];
    };
    let reference: Reference = run_driver(
        &py,
        "mujoco/driver.py",
        &serde_json::json!({ "task": task, "seed": seed, "steps": STEPS, "frames": frames_at }),
    );
    assert_eq!(reference.mujoco, "3.8.0");
    let ours_lib = moa_e2e_tests::target_dir().join("mujoco/lib/libmujoco.so.3.8.0");
    assert_eq!(
        moa_console::plugins::sha256_hex(std::path::Path::new(&reference.library)).unwrap(),
        moa_console::plugins::sha256_hex(&ours_lib).unwrap(),
        "gym-aloha's MuJoCo ({}) and the plugin's ({}) are the same file",
        reference.library,
        ours_lib.display()
    );
    assert_eq!(reference.actions.len(), STEPS);
    assert_eq!(reference.trace.len(), STEPS + 1);

    let dir = plugin_dir(&["mujoco-aloha"]);
    let registry = moa_console::plugins::load_dirs(&[dir.path().to_path_buf()]);
    assert!(registry.failures.is_empty(), "{:?}", registry.failures);
    let budget = Duration::from_secs(60);
    // Every observe renders the configured cameras: one instance without
    // cameras is observed at every step, a second one with camera `top`,
    // given the same commands, at the frames' steps only.
    let new = |cameras: &str, run: &str| {
        let setup = Setup {
            instance: "robot".into(),
            config_json: format!(r#"{{"task": "{task}", "cameras": {cameras}}}"#).into(),
            seed,
            base_dir: ".".into(),
            run: format!("differential-{task}-{seed}-{run}").into(),
        };
        registry
            .new_robot("mujoco-aloha", setup, budget)
            .unwrap_or_else(|e| panic!("{e}"))
    };
    let mut robot = new("[]", "joints");
    let mut camera = new("[\"top\"]", "camera");
    let observe = |robot: &mut moa_console::plugins::Worker<moa_plugin_api::RobotBox>| {
        robot
            .call("observe", budget, |r| r.observe())
            .unwrap()
            .into_result()
            .unwrap()
    };
    let mut worst = (0.0f64, 0.0f64);
    let mut rewards = vec![];
    let mut frame_diffs = vec![];
    for (t, theirs) in reference.trace.iter().enumerate() {
        if t > 0 {
            for r in [&mut robot, &mut camera] {
                let row = RVec::from(reference.actions[t - 1].clone());
                r.call("command", budget, move |r| r.command(row))
                    .unwrap()
                    .into_result()
                    .unwrap();
            }
        }
        let obs = observe(&mut robot);
        let (joints, objects, reward) = ours(&obs, task);
        let dj = max_diff(&joints, &theirs.joints);
        let dobj = max_diff(&objects, &theirs.objects);
        assert!(
            dj <= TOLERANCE && dobj <= TOLERANCE,
            "{task} seed {seed}, step {t}: joints differ by {dj:e}, objects by {dobj:e}\nours   {joints:?} {objects:?}\ntheirs {:?} {:?}",
            theirs.joints,
            theirs.objects
        );
        assert_eq!(
            reward, theirs.reward,
            "{task} seed {seed}, step {t}: the reward"
        );
        worst = (worst.0.max(dj), worst.1.max(dobj));
        rewards.push(reward as u64);
        if let Some(f) = reference.frames.get(&t.to_string()) {
            use base64::Engine;
            let theirs = base64::engine::general_purpose::STANDARD
                .decode(&f.rgb)
                .unwrap();
            let seen = observe(&mut camera);
            assert_eq!(seen.joints, obs.joints);
            let img = seen.image("top").expect("a top image");
            assert_eq!((img.width, img.height), (f.width, f.height));
            let differing = img.data.iter().zip(&theirs).filter(|(a, b)| a != b).count();
            let mean = img
                .data
                .iter()
                .zip(&theirs)
                .map(|(a, b)| (*a as f64 - *b as f64).abs())
                .sum::<f64>()
                / theirs.len() as f64;
            frame_diffs.push((t, differing, mean));
        }
    }
    let first: Vec<(u64, usize)> = (0..=4)
        .filter_map(|r| rewards.iter().position(|&x| x == r).map(|t| (r, t)))
        .collect();
    eprintln!(
        "{task} seed {seed}: {STEPS} steps, max |Δ| joints {:e}, objects {:e}; (reward, first step) {first:?}; top frames (step, bytes differing, mean |Δ|) {frame_diffs:?}",
        worst.0, worst.1
    );
    for (t, differing, mean) in &frame_diffs {
        assert!(
            *mean < 1.0,
            "{task} step {t}: camera top differs from gym-aloha's in {differing} bytes, mean {mean}"
        );
    }
    let mut seen: Vec<(usize, u64)> = rewards.iter().enumerate().map(|(t, r)| (t, *r)).collect();
    seen.dedup_by_key(|(_, r)| *r);
    seen
}

/// AlohaTransferCube-v0, seed 0: the right arm grasps and lifts the cube,
/// the left takes it over: the reward goes 0, 1, 2 … and reaches 4, success.
#[test]
fn transfer_cube_follows_gym_aloha_step_by_step() {
    let rewards = compare("transfer_cube", 0, &[0, 200]);
    if rewards.is_empty() {
        return;
    }
    let max = rewards.iter().map(|(_, r)| *r).max().unwrap();
    assert_eq!(
        max, 4,
        "the scripted handover succeeds on both: {rewards:?}"
    );
}

/// AlohaInsertion-v0, seed 0: both arms grasp, the peg meets the socket
/// (reward 3).
#[test]
fn insertion_follows_gym_aloha_step_by_step() {
    let rewards = compare("insertion", 0, &[]);
    if rewards.is_empty() {
        return;
    }
    let max = rewards.iter().map(|(_, r)| *r).max().unwrap();
    assert!(
        max >= 2,
        "the grasps and the meeting show in the reward: {rewards:?}"
    );
}
