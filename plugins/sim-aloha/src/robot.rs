//! The bimanual robot: 14 joints in ALOHA order, position-controlled with a
//! velocity limit, stepped one control period per command.

use crate::render;
use crate::world::{self, Scene, SharedScene};
use moa_plugin_api::abi_stable::std_types::{RString, RVec};
use moa_plugin_api::controller::TIMEOUTS_MS;
use moa_plugin_api::{
    CameraInfo, Host, Image, ImageEncoding, Observation, PluginError, Robot, RobotInfo, Setup,
};
use serde::Deserialize;
use std::collections::BTreeMap;

pub const DOF: usize = 14;

/// Both arms at rest, grippers open (gripper 1 = open, 0 = closed).
pub const HOME: [f64; DOF] = [
    0.0, -0.96, 1.16, 0.0, -0.3, 0.0, 1.0, 0.0, -0.96, 1.16, 0.0, -0.3, 0.0, 1.0,
];

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    #[serde(default = "default_world")]
    world: String,
    #[serde(default = "default_rate")]
    rate_hz: f64,
    /// Fruit on the table at the start (`{ strawberry = 4 }`); others keep defaults.
    #[serde(default)]
    fruit: BTreeMap<String, u32>,
    /// Joint speed limit, rad/s (the gripper's range 0..1 per second times this).
    #[serde(default = "default_speed")]
    max_speed: f64,
    /// Every command and safe stop the robot receives, appended here as JSON
    /// lines (relative to the session config's folder): what reached the motors.
    command_log: Option<std::path::PathBuf>,
    /// Every camera's [width, height] (ALOHA's 640×480 by default).
    #[serde(default = "default_resolution")]
    resolution: (u32, u32),
    /// Where the table is kept (relative to the session config's folder): a
    /// robot starts from the scene the last one left there, as a real table
    /// stays as the robot left it when the console stops and comes back.
    world_file: Option<std::path::PathBuf>,
    /// The arm's controller stops it when no command came for this long, or
    /// when the console's process is gone, and says so in `command_log`
    /// (`moa_plugin_api::controller`); none without it.
    command_timeout_ms: Option<u64>,
}

fn default_resolution() -> (u32, u32) {
    render::DEFAULT_RESOLUTION
}

pub fn default_world() -> String {
    "default".into()
}

fn default_rate() -> f64 {
    50.0
}

fn default_speed() -> f64 {
    3.0
}

pub struct SimRobot {
    run: String,
    world: String,
    scene: SharedScene,
    joints: [f64; DOF],
    rate_hz: f64,
    max_step: f64,
    steps: u64,
    log: Option<std::io::LineWriter<std::fs::File>>,
    /// The scene as the log last said it: a change is logged with the
    /// command after it (what the skills did to the world, step by step).
    logged_scene: Option<Scene>,
    resolution: (u32, u32),
    /// Held while this instance drives through its command log.
    _claim: Option<moa_plugin_api::claim::Claim>,
    /// The arm's own controller, when a command timeout is set.
    controller: Option<moa_plugin_api::controller::Controller>,
    /// Where the scene is kept between robots, and the last scene kept.
    world_file: Option<std::path::PathBuf>,
    kept_scene: Option<Scene>,
    /// Told once when the table cannot be kept.
    host: Host,
    keep_failed: bool,
}

impl SimRobot {
    pub fn new(setup: &Setup, host: Host) -> Result<SimRobot, PluginError> {
        let c: Config = crate::parse_config(setup)?;
        if !(1.0..=1000.0).contains(&c.rate_hz) {
            return Err(PluginError::invalid_config(format!(
                "rate_hz = {}: give 1 to 1000",
                moa_plugin_api::diagnostics::number(c.rate_hz)
            )));
        }
        let (w, h) = c.resolution;
        if !((16..=4096).contains(&w) && (16..=4096).contains(&h)) {
            return Err(PluginError::invalid_config(format!(
                "resolution = [{w}, {h}]: give 16 to 4096 pixels each way"
            )));
        }
        for k in c.fruit.keys() {
            if !world::FRUITS.contains(&k.as_str()) {
                return Err(PluginError::invalid_config(format!(
                    "fruit.{k}: unknown fruit (the scene has {})",
                    world::FRUITS.join(", ")
                )));
            }
        }
        let world_file = c
            .world_file
            .as_ref()
            .map(|p| std::path::Path::new(setup.base_dir.as_str()).join(p));
        let kept = match &world_file {
            Some(p) if p.exists() => {
                Some(world::read_kept(p).map_err(PluginError::invalid_config)?)
            }
            _ => None,
        };
        let from_file = kept.is_some();
        let scene = world::create(
            &setup.run,
            &c.world,
            kept.unwrap_or_else(|| Scene::kitchen(&c.fruit)),
        );
        host.info(&format!(
            "sim-aloha world '{}' ready at {} Hz{}",
            c.world,
            c.rate_hz,
            match (&world_file, from_file) {
                (Some(p), true) => format!(", the table as {} keeps it", p.display()),
                _ => String::new(),
            }
        ));
        // The log stands for the motors: one robot instance at a time drives
        // through it, in this process or any other.
        let claim = match &c.command_log {
            Some(p) => {
                let path = std::path::Path::new(setup.base_dir.as_str()).join(p);
                let mut lock = path.clone().into_os_string();
                lock.push(".lock");
                Some(
                    moa_plugin_api::claim::claim(std::path::Path::new(&lock)).map_err(|e| {
                        PluginError::invalid_config(format!(
                            "command_log {}: the robot is {e}; one robot instance drives it at a time",
                            path.display()
                        ))
                    })?,
                )
            }
            None => None,
        };
        let controller = match (c.command_timeout_ms, &c.command_log) {
            (None, _) => None,
            (Some(ms), _) if !TIMEOUTS_MS.contains(&ms) => {
                return Err(PluginError::invalid_config(format!(
                    "command_timeout_ms = {ms}: give {} to {}",
                    TIMEOUTS_MS.start(),
                    TIMEOUTS_MS.end()
                )))
            }
            (Some(_), None) => {
                return Err(PluginError::invalid_config(
                    "command_timeout_ms needs a command_log (where the controller says it stopped the arm)",
                ))
            }
            (Some(ms), Some(p)) => {
                let path = std::path::Path::new(setup.base_dir.as_str()).join(p);
                Some(moa_plugin_api::controller::Controller::start(&path, ms).map_err(|e| {
                    PluginError::invalid_config(format!(
                        "command_timeout_ms: the arm's controller (bash) cannot start: {e}"
                    ))
                })?)
            }
        };
        let log = match &c.command_log {
            Some(p) => {
                let path = std::path::Path::new(setup.base_dir.as_str()).join(p);
                let file = std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(&path)
                    .map_err(|e| {
                        PluginError::invalid_config(format!("command_log {}: {e}", path.display()))
                    })?;
                Some(std::io::LineWriter::new(file))
            }
            None => None,
        };
        Ok(SimRobot {
            run: setup.run.to_string(),
            world: c.world.clone(),
            scene,
            joints: HOME,
            rate_hz: c.rate_hz,
            max_step: c.max_speed / c.rate_hz,
            steps: 0,
            log,
            logged_scene: None,
            resolution: c.resolution,
            _claim: claim,
            controller,
            world_file,
            kept_scene: None,
            host,
            keep_failed: false,
        })
    }
}

impl Drop for SimRobot {
    fn drop(&mut self) {
        world::remove(&self.run, &self.world, &self.scene);
    }
}

impl SimRobot {
    fn record(&mut self, line: &serde_json::Value) {
        use std::io::Write;
        if let Some(w) = self.log.as_mut() {
            // A log that cannot be written must not stop the robot.
            let _ = writeln!(w, "{line}");
        }
    }
}

impl Robot for SimRobot {
    fn info(&self) -> Result<RobotInfo, PluginError> {
        let joint_names = moa_plugin_api::aloha_joint_names()
            .into_iter()
            .map(RString::from)
            .collect();
        let cam = |name: &str, (width, height): (u32, u32)| CameraInfo {
            name: name.into(),
            width,
            height,
        };
        Ok(RobotInfo {
            name: "sim-aloha".into(),
            joint_names,
            rate_hz: self.rate_hz,
            cameras: RVec::from(vec![
                cam("cam_high", self.resolution),
                cam("cam_left_wrist", self.resolution),
                cam("cam_right_wrist", self.resolution),
            ]),
            joint_bounds: moa_plugin_api::aloha_joint_bounds().into(),
        })
    }

    fn observe(&mut self) -> Result<Observation, PluginError> {
        let scene = world::lock(&self.scene).clone();
        let to = self.resolution;
        let image = |camera: &str, canvas: (u32, u32), data: Vec<u8>| Image {
            camera: camera.into(),
            width: to.0,
            height: to.1,
            encoding: ImageEncoding::Rgb8,
            data: RVec::from(render::scale(&data, canvas, to)),
        };
        let state = serde_json::to_string(&scene)
            .map_err(|e| PluginError::backend(format!("cannot encode the scene: {e}")))?;
        Ok(Observation {
            timestamp_s: self.steps as f64 / self.rate_hz,
            joints: RVec::from(self.joints.to_vec()),
            images: RVec::from(vec![
                image("cam_high", render::HIGH, render::high(&scene, &self.joints)),
                image(
                    "cam_left_wrist",
                    render::WRIST,
                    render::wrist(&scene, &self.joints, 0),
                ),
                image(
                    "cam_right_wrist",
                    render::WRIST,
                    render::wrist(&scene, &self.joints, 1),
                ),
            ]),
            sim_state_json: state.into(),
        })
    }

    fn command(&mut self, targets: &[f64]) -> Result<(), PluginError> {
        if targets.len() != DOF {
            return Err(PluginError::invalid_input(format!(
                "{} joint targets for a {DOF}-joint robot",
                targets.len()
            )));
        }
        if let Some(i) = targets.iter().position(|t| !t.is_finite()) {
            return Err(PluginError::invalid_input(format!(
                "joint target {i} is {}",
                targets[i]
            )));
        }
        self.record(&serde_json::json!({ "step": self.steps, "command": targets }));
        if let Some(p) = &self.world_file {
            let scene = world::lock(&self.scene).clone();
            if self.kept_scene.as_ref() != Some(&scene) {
                // A table that cannot be kept must not stop the robot: said once.
                if let Err(e) = world::keep(p, &scene) {
                    if !std::mem::replace(&mut self.keep_failed, true) {
                        self.host.warn(&format!("the table is not kept: {e}"));
                    }
                }
                self.kept_scene = Some(scene);
            }
        }
        if self.log.is_some() {
            let scene = world::lock(&self.scene).clone();
            if self.logged_scene.as_ref() != Some(&scene) {
                self.record(&serde_json::json!({ "step": self.steps, "scene": scene }));
                self.logged_scene = Some(scene);
            }
        }
        for (q, &t) in self.joints.iter_mut().zip(targets) {
            *q += (t - *q).clamp(-self.max_step, self.max_step);
        }
        self.steps += 1;
        if let Some(c) = self.controller.as_mut() {
            c.commanded();
        }
        Ok(())
    }

    fn safe_stop(&mut self) -> Result<(), PluginError> {
        // The sim holds position; a real arm would brake here.
        self.record(&serde_json::json!({ "step": self.steps, "safe_stop": true }));
        if let Some(c) = self.controller.as_mut() {
            c.stopped();
        }
        Ok(())
    }
}
