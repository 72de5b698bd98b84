//! sim-aloha: a simulated bimanual tabletop (ALOHA joint order, 50 Hz, three
//! cameras) with the smoothie and cocktail scenes. It provides a robot driver, a
//! simulated-skill policy backend and a ground-truth condition checker.

mod checker;
mod render;
mod robot;
mod skills;
mod world;

pub use checker::GroundTruth;
pub use robot::SimRobot;
pub use skills::{SkillPolicy, DEFAULT_SUCCESS};

use moa_plugin_api::{PluginError, Setup};

/// The instance's config table; unknown keys are refused by name.
fn parse_config<T: serde::de::DeserializeOwned>(setup: &Setup) -> Result<T, PluginError> {
    let text = if setup.config_json.trim().is_empty() {
        "{}"
    } else {
        setup.config_json.as_str()
    };
    serde_json::from_str(text)
        .map_err(|e| PluginError::invalid_config(format!("[{}] of sim-aloha: {e}", setup.instance)))
}

moa_plugin_api::export_plugin! {
    name: "sim-aloha",
    description: "simulated bimanual tabletop: robot, skill policies (Table IV rates), ground-truth checker",
    config_example: r#"[robot]
plugin = "sim-aloha"
config = { world = "default", rate_hz = 50.0, fruit = { strawberry = 4, banana = 3, kiwi = 2 } }

[policies.sim]
plugin = "sim-aloha"
config = { horizon = 10, success = { PutOneStrawberryInBlender = 0.3 } }

[checker]
plugin = "sim-aloha"
config = { flip_probability = 0.0, uncertain_probability = 0.0 }"#,
    robot: SimRobot::new,
    policy: SkillPolicy::new,
    checker: GroundTruth::new,
}
