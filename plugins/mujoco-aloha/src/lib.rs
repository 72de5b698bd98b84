//! mujoco-aloha: gym-aloha's bimanual ViperX rig (the MJCF of PyPI's
//! gym-aloha 0.1.5: AlohaTransferCube-v0, AlohaInsertion-v0) on MuJoCo 3.8.0,
//! stepped as gym-aloha steps it, as a robot driver: 14 joints in ALOHA's
//! order (grippers normalised 0 closed … 1 open), 50 Hz, the joint bounds of
//! the model, rendered cameras, gym-aloha's reward in the scene.

pub mod cameras;
pub mod checker;
pub mod kinematics;
mod numpy_rng;
pub mod policy;
pub mod rig;
mod robot;
pub mod tabletop;

pub use cameras::RIG_CAMERAS;
pub use checker::StateChecker;
pub use policy::ScriptedPolicy;
pub use robot::{default_assets, joint_bounds, MujocoRobot, GYM_ALOHA};

use moa_plugin_api::{PluginError, Setup};

/// The instance's config table; unknown keys are refused by name.
fn parse_config<T: serde::de::DeserializeOwned>(setup: &Setup) -> Result<T, PluginError> {
    let text = if setup.config_json.trim().is_empty() {
        "{}"
    } else {
        setup.config_json.as_str()
    };
    serde_json::from_str(text).map_err(|e| {
        PluginError::invalid_config(format!("[{}] of mujoco-aloha: {e}", setup.instance))
    })
}

moa_plugin_api::export_plugin! {
    name: "mujoco-aloha",
    description: "gym-aloha's bimanual ViperX rig on MuJoCo 3.8.0: robot (50 Hz joint positions, rendered cameras, gym-aloha's two tasks and the smoothie tabletop), scripted policy (inverse kinematics), state checker",
    config_example: r#"[robot]
plugin = "mujoco-aloha"
config = { task = "smoothie", cameras = ["top"], resolution = [640, 480], command_log = "motors.jsonl", calibration_rad = 0.01, jitter_rad = 0.002 }

[policies.scripted]
plugin = "mujoco-aloha"
config = { horizon = 25, aim_noise_m = 0.005 }

[checkers.state]
plugin = "mujoco-aloha""#,
    robot: MujocoRobot::new,
    policy: ScriptedPolicy::new,
    checker: StateChecker::new,
}
