//! The robot driver: gym-aloha's rig under the console's 50 Hz joint-position
//! loop. One `command` is one control period (DT / timestep physics steps);
//! `observe` reads the joints and the objects and renders the configured
//! cameras; `safe_stop` holds the arms where they are.

use crate::cameras::{Cameras, Quality};
use crate::rig::{Options, Rig, Task, DOF, DT};
use crate::tabletop::{self, Fingertips, Scene};
use moa_plugin_api::abi_stable::std_types::{RString, RVec};
use moa_plugin_api::controller::{Controller, TIMEOUTS_MS};
use moa_plugin_api::{
    CameraInfo, Host, Image, ImageEncoding, JointBound, Observation, PluginError, Robot, RobotInfo,
    Setup,
};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The most periods `frame_lag_periods` may say (100 ms at 50 Hz).
const MAX_FRAME_LAG: u64 = 5;

/// gym-aloha's version whose rig this plugin loads (`make mujoco` fetches it).
pub const GYM_ALOHA: &str = "0.1.5";

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    /// `transfer_cube` (AlohaTransferCube-v0), `insertion` (AlohaInsertion-v0)
    /// or `smoothie` (the paper's tabletop on the same rig).
    #[serde(default = "default_task")]
    task: String,
    /// smoothie: pieces per fruit on the counter at the start (default 4
    /// strawberries, 3 bananas, 2 kiwis; at most as many as it has slots).
    fruit: Option<std::collections::BTreeMap<String, u32>>,
    /// smoothie: each piece starts within ± this of its slot (m, 0 to 0.03;
    /// default 0.01), turned at random.
    placement_jitter_m: Option<f64>,
    /// smoothie: the blender's switch starts on.
    #[serde(default)]
    blender_on: bool,
    /// Noise in how the arms follow their targets (rad, 0 to 0.1; default 0):
    /// each arm joint's calibration offset is drawn once from N(0, σ), and
    /// every period's target is off by N(0, jitter) more.
    #[serde(default)]
    calibration_rad: f64,
    #[serde(default)]
    jitter_rad: f64,
    /// Seeds the objects' initial poses as gym-aloha's `env.reset(seed)`
    /// does (0 to 2³² − 1); default: the session's seed.
    seed: Option<u64>,
    /// gym-aloha's assets folder (relative to the session config's folder);
    /// default: where `make mujoco` unpacks them, in the user's cache.
    assets: Option<PathBuf>,
    /// The cameras `observe` renders, by the MJCF's names (default: gym-aloha's
    /// observation, `top`); `[]` renders none.
    #[serde(default = "default_cameras")]
    cameras: Vec<String>,
    /// Every camera's [width, height] (gym-aloha's 640×480 by default).
    #[serde(default = "default_resolution")]
    resolution: (u32, u32),
    /// What the frames are drawn with (cameras::Quality): `shadows`,
    /// `reflections`, `skybox` (each default true, as gym-aloha draws them),
    /// `samples` a pixel (default the MJCF's 4) and `shadow_size` (default
    /// the MJCF's 4096); off, they cost less on software GL and change the
    /// picture (not the camera's pose or size).
    #[serde(default)]
    render: Quality,
    /// How many periods the frames may lag the joints (0 to 5; default 0,
    /// every frame of the observed state). With observes at a steady cadence
    /// (a policy's chunks), the frames an observe takes are drawn this many
    /// periods before it, off the control loop, as a real camera's lag: on
    /// software GL a frame that takes longer than a period then holds no
    /// period up.
    #[serde(default)]
    frame_lag_periods: u64,
    /// Every command and safe stop the robot receives, appended here as JSON
    /// lines (relative to the session config's folder), and the scene (the
    /// objects' poses, the reward) when the reward changes and every
    /// `scene_every` periods.
    command_log: Option<PathBuf>,
    #[serde(default = "default_scene_every")]
    scene_every: u64,
    /// The arm's controller stops it when no command came for this long, or
    /// when the console's process is gone (moa_plugin_api::controller).
    command_timeout_ms: Option<u64>,
}

fn default_task() -> String {
    "transfer_cube".into()
}

fn default_cameras() -> Vec<String> {
    vec!["top".into()]
}

fn default_resolution() -> (u32, u32) {
    (640, 480)
}

fn default_scene_every() -> u64 {
    50
}

/// Where `make mujoco` unpacks gym-aloha's assets.
pub fn default_assets() -> PathBuf {
    let cache = std::env::var_os("XDG_CACHE_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .unwrap_or_else(|| PathBuf::from(".cache"));
    cache
        .join("moa-console")
        .join(format!("gym-aloha-{GYM_ALOHA}"))
        .join("assets")
}

pub struct MujocoRobot {
    rig: Rig,
    cameras: Option<Cameras>,
    steps: u64,
    scene_every: u64,
    logged_reward: Option<u32>,
    /// The period whose scene the log has last.
    logged_step: Option<u64>,
    log: Option<std::io::LineWriter<std::fs::File>>,
    /// Held while this instance drives through its command log.
    _claim: Option<moa_plugin_api::claim::Claim>,
    controller: Option<Controller>,
    bounds: Vec<JointBound>,
    /// The period of the last observe with cameras, the periods between the
    /// last two, and whether the two before agreed: a steady cadence, after
    /// whose next-to-last period's command the frames are drawn ahead.
    observed_at: Option<u64>,
    cadence: Option<u64>,
    steady: bool,
    /// `frame_lag_periods`: how many periods before an observe its frames
    /// are drawn.
    frame_lag: u64,
}

fn invalid(instance: &str, what: impl std::fmt::Display) -> PluginError {
    PluginError::invalid_config(format!("[{instance}] of mujoco-aloha: {what}"))
}

impl MujocoRobot {
    pub fn new(setup: &Setup, host: Host) -> Result<MujocoRobot, PluginError> {
        let c: Config = crate::parse_config(setup)?;
        let inst = setup.instance.as_str();
        let task = Task::parse(&c.task).ok_or_else(|| {
            invalid(
                inst,
                format!("task = {:?}: give {}", c.task, Task::NAMES.join(", ")),
            )
        })?;
        let seed = c.seed.unwrap_or(setup.seed);
        let seed = u32::try_from(seed).map_err(|_| {
            invalid(
                inst,
                format!(
                    "seed {seed}: gym-aloha's sampler (NumPy's RandomState) takes 0 to 4294967295"
                ),
            )
        })?;
        let (w, h) = c.resolution;
        if !((16..=4096).contains(&w) && (16..=4096).contains(&h)) {
            return Err(invalid(
                inst,
                format!("resolution = [{w}, {h}]: give 16 to 4096 pixels each way"),
            ));
        }
        if let Some(n) = c.render.samples.filter(|n| *n > 16) {
            return Err(invalid(inst, format!("render.samples = {n}: give 0 to 16")));
        }
        if let Some(n) = c.render.shadow_size.filter(|n| !(64..=8192).contains(n)) {
            return Err(invalid(
                inst,
                format!("render.shadow_size = {n}: give 64 to 8192 pixels"),
            ));
        }
        if c.frame_lag_periods > MAX_FRAME_LAG {
            return Err(invalid(
                inst,
                format!(
                    "frame_lag_periods = {}: give 0 to {MAX_FRAME_LAG}",
                    c.frame_lag_periods
                ),
            ));
        }
        if !(1..=1_000_000).contains(&c.scene_every) {
            return Err(invalid(
                inst,
                format!("scene_every = {}: give 1 to 1000000 periods", c.scene_every),
            ));
        }
        let mut seen = std::collections::BTreeSet::new();
        if let Some(dup) = c.cameras.iter().find(|n| !seen.insert(n.as_str())) {
            return Err(invalid(inst, format!("cameras: '{dup}' is listed twice")));
        }
        let base = Path::new(setup.base_dir.as_str());
        let assets = c
            .assets
            .as_ref()
            .map(|p| base.join(p))
            .unwrap_or_else(default_assets);
        let mut options = Options::default();
        if task == Task::Smoothie {
            options.placement_jitter_m = 0.01;
        }
        if let Some(fruit) = &c.fruit {
            if task != Task::Smoothie {
                return Err(invalid(inst, "fruit: only the smoothie task has fruit"));
            }
            for (name, &n) in fruit {
                let slots = tabletop::slots(name).len();
                if slots == 0 {
                    return Err(invalid(
                        inst,
                        format!(
                            "fruit.{name}: no such fruit (the counter has {})",
                            tabletop::FRUITS.join(", ")
                        ),
                    ));
                }
                if n as usize > slots {
                    return Err(invalid(
                        inst,
                        format!("fruit.{name} = {n}: the counter has room for {slots}"),
                    ));
                }
                options.fruit.insert(name.clone(), n);
            }
        }
        if let Some(j) = c.placement_jitter_m {
            if task != Task::Smoothie {
                return Err(invalid(inst, "placement_jitter_m: only the smoothie task places pieces (gym-aloha's tasks sample their own)"));
            }
            if !(0.0..=0.03).contains(&j) {
                return Err(invalid(
                    inst,
                    format!("placement_jitter_m = {j}: give 0 to 0.03"),
                ));
            }
            options.placement_jitter_m = j;
        }
        if c.blender_on && task != Task::Smoothie {
            return Err(invalid(
                inst,
                "blender_on: only the smoothie task has a blender",
            ));
        }
        options.blender_on = c.blender_on;
        for (key, v) in [
            ("calibration_rad", c.calibration_rad),
            ("jitter_rad", c.jitter_rad),
        ] {
            if !(0.0..=0.1).contains(&v) {
                return Err(invalid(inst, format!("{key} = {v}: give 0 to 0.1")));
            }
        }
        options.calibration_rad = c.calibration_rad;
        options.jitter_rad = c.jitter_rad;
        let rig = Rig::load_with(&assets, task, seed, &options).map_err(|e| invalid(inst, e))?;
        Cameras::ids(rig.model(), &c.cameras)
            .map_err(|e| invalid(inst, format!("cameras: {e}")))?;
        let claim = match &c.command_log {
            Some(p) => {
                let path = base.join(p);
                let mut lock = path.clone().into_os_string();
                lock.push(".lock");
                Some(moa_plugin_api::claim::claim(Path::new(&lock)).map_err(|e| {
                    invalid(
                        inst,
                        format!(
                            "command_log {}: the robot is {e}; one robot instance drives it at a time",
                            path.display()
                        ),
                    )
                })?)
            }
            None => None,
        };
        let controller = match (c.command_timeout_ms, &c.command_log) {
            (None, _) => None,
            (Some(ms), _) if !TIMEOUTS_MS.contains(&ms) => {
                return Err(invalid(
                    inst,
                    format!(
                        "command_timeout_ms = {ms}: give {} to {}",
                        TIMEOUTS_MS.start(),
                        TIMEOUTS_MS.end()
                    ),
                ))
            }
            (Some(_), None) => {
                return Err(invalid(
                    inst,
                    "command_timeout_ms needs a command_log (where the controller says it stopped the arm)",
                ))
            }
            (Some(ms), Some(p)) => Some(Controller::start(&base.join(p), ms).map_err(|e| {
                invalid(
                    inst,
                    format!("command_timeout_ms: the arm's controller (bash) cannot start: {e}"),
                )
            })?),
        };
        let log = match &c.command_log {
            Some(p) => {
                let path = base.join(p);
                let file = std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(&path)
                    .map_err(|e| invalid(inst, format!("command_log {}: {e}", path.display())))?;
                Some(std::io::LineWriter::new(file))
            }
            None => None,
        };
        let cameras = if c.cameras.is_empty() {
            None
        } else {
            match Cameras::start_with(rig.model(), &c.cameras, c.resolution, c.render) {
                Ok(cams) => Some(cams),
                Err(why) => {
                    let line = format!(
                        "mujoco-aloha: no cameras ({why}); observations carry joints and the scene only"
                    );
                    host.warn(&line);
                    host.emit(
                        "no_cameras",
                        &serde_json::json!({ "cameras": c.cameras, "reason": why }).to_string(),
                    );
                    None
                }
            }
        };
        let bounds = joint_bounds(&rig);
        host.info(&format!(
            "mujoco-aloha {} ready: MuJoCo {}, seed {seed}, {} physics steps of {} s per period, cameras: {}{}{}",
            task.name(),
            mujoco_rs::mujoco_version(),
            rig.substeps(),
            rig.timestep(),
            match &cameras {
                Some(c) => format!("{} at {}×{}", c.names().join(", "), w, h),
                None => "none".into(),
            },
            match &cameras {
                Some(c) => format!(" ({})", c.gl()),
                None => String::new(),
            },
            match (&cameras, c.frame_lag_periods) {
                (Some(_), lag @ 1..) => format!(
                    "; frames lag the joints by {lag} period{} ({} ms) once observes come at a steady cadence",
                    if lag == 1 { "" } else { "s" },
                    lag * 20
                ),
                _ => String::new(),
            }
        ));
        let mut robot = MujocoRobot {
            rig,
            cameras,
            steps: 0,
            scene_every: c.scene_every,
            logged_reward: None,
            logged_step: None,
            log,
            _claim: claim,
            controller,
            bounds,
            observed_at: None,
            cadence: None,
            steady: false,
            frame_lag: c.frame_lag_periods,
        };
        robot.log_scene();
        Ok(robot)
    }

    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// The rig, to set a scene up (tests).
    pub fn rig_mut(&mut self) -> &mut Rig {
        &mut self.rig
    }

    /// Periods run since the start.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The world's time passing with no command: `periods` control periods
    /// with the actuators' targets as they are (after a safe stop, holding).
    pub fn idle(&mut self, periods: u64) -> Result<(), PluginError> {
        for _ in 0..periods {
            self.period()?;
        }
        Ok(())
    }

    fn period(&mut self) -> Result<(), PluginError> {
        let stepped = self.rig.step();
        self.steps += 1;
        if stepped.is_err()
            || self.steps.is_multiple_of(self.scene_every)
            || self.logged_reward != Some(self.rig.reward())
        {
            self.log_scene();
        }
        stepped.map_err(PluginError::backend)
    }

    /// The scene as JSON: task, time, each object's pose, each gripper's
    /// fingertip point; gym-aloha's reward and success on its tasks; the
    /// blender and the counter on the smoothie's.
    pub fn scene(&self) -> serde_json::Value {
        serde_json::to_value(self.state()).expect("a scene serializes")
    }

    /// The scene as its type ([`Scene`]).
    pub fn state(&self) -> Scene {
        let tips = self.rig.fingertips();
        let task = self.rig.task();
        let (blender, counter) = match self.rig.blender() {
            Some((b, c)) => (Some(b), Some(c)),
            None => (None, None),
        };
        Scene {
            task: task.name().into(),
            t: self.steps as f64 * DT,
            reward: task.has_reward().then(|| self.rig.reward()),
            max_reward: task.has_reward().then(|| self.rig.max_reward()),
            success: task
                .has_reward()
                .then(|| self.rig.reward() >= Task::MAX_REWARD),
            objects: self
                .rig
                .objects()
                .into_iter()
                .map(|(name, pose)| (name.to_string(), pose))
                .collect(),
            fingertips: Fingertips {
                left: tips[0],
                right: tips[1],
            },
            blender,
            counter,
        }
    }

    /// With a steady cadence of observes (a policy's chunks), the frames of
    /// the period an observe is due at are drawn while the console waits for
    /// that period's start: the state an observe sees is the last command's.
    fn draw_ahead(&mut self) {
        if !self.steady {
            return;
        }
        if let (Some(at), Some(gap), Some(c)) =
            (self.observed_at, self.cadence, self.cameras.as_mut())
        {
            // Drawn `frame_lag` periods before the observe is due (never
            // before the last observe).
            if gap > self.frame_lag && at + gap == self.steps + self.frame_lag {
                // An error here comes again from the observe's render.
                let _ = c.prefetch(self.rig.snapshot());
            }
        }
    }

    fn log_scene(&mut self) {
        if self.log.is_some() {
            let line = serde_json::json!({ "step": self.steps, "scene": self.scene() });
            self.record(&line);
            self.logged_reward = Some(self.rig.reward());
            self.logged_step = Some(self.steps);
        }
    }

    fn record(&mut self, line: &serde_json::Value) {
        use std::io::Write;
        if let Some(w) = self.log.as_mut() {
            // A log that cannot be written must not stop the robot.
            let _ = writeln!(w, "{line}");
        }
    }
}

/// The joints' bounds: positions from the model's joint ranges (the arms in
/// radians, each gripper its finger's range, normalised), speeds from the
/// ViperX 300 s specification (the MJCF sets none): ALOHA's declared ones.
pub fn joint_bounds(rig: &Rig) -> Vec<JointBound> {
    let spec = moa_plugin_api::aloha_joint_bounds();
    rig.joint_ranges()
        .iter()
        .zip(spec)
        .map(|(&(min, max), s)| JointBound { min, max, ..s })
        .collect()
}

impl Robot for MujocoRobot {
    fn info(&self) -> Result<RobotInfo, PluginError> {
        let joint_names = moa_plugin_api::aloha_joint_names()
            .into_iter()
            .map(RString::from)
            .collect();
        let cameras = match &self.cameras {
            Some(c) => c
                .names()
                .iter()
                .map(|n| CameraInfo {
                    name: n.as_str().into(),
                    width: c.size().0,
                    height: c.size().1,
                })
                .collect(),
            None => RVec::new(),
        };
        Ok(RobotInfo {
            name: "mujoco-aloha".into(),
            joint_names,
            rate_hz: 1.0 / DT,
            cameras,
            joint_bounds: self.bounds.clone().into(),
        })
    }

    fn observe(&mut self) -> Result<Observation, PluginError> {
        // What the console saw (a policy's chunk, a checker's before and
        // after), once a period.
        if self.logged_step != Some(self.steps) {
            self.log_scene();
        }
        if self.cameras.is_some() {
            if let Some(at) = self.observed_at {
                let gap = self.steps - at;
                if gap > 0 {
                    self.steady = self.cadence == Some(gap);
                    self.cadence = Some(gap);
                }
            }
            self.observed_at = Some(self.steps);
        }
        let snapshot = self.rig.snapshot();
        let lag = self.frame_lag;
        let images = match &mut self.cameras {
            Some(c) => {
                // Frames of a lagging robot: those drawn ahead, of the state
                // `lag` periods back; else (no steady cadence yet) of now.
                let ahead = match lag {
                    0 => None,
                    _ => c.take_ahead(&snapshot, lag as f64 * DT),
                };
                let frames = ahead
                    .unwrap_or_else(|| c.render(snapshot))
                    .map_err(|e| PluginError::backend(format!("cameras: {e}")))?;
                let (width, height) = c.size();
                c.names()
                    .iter()
                    .zip(frames.rgb)
                    .map(|(name, data)| Image {
                        camera: name.as_str().into(),
                        width,
                        height,
                        encoding: ImageEncoding::Rgb8,
                        data: data.into(),
                    })
                    .collect()
            }
            None => RVec::new(),
        };
        Ok(Observation {
            timestamp_s: self.steps as f64 * DT,
            joints: RVec::from(self.rig.joints().to_vec()),
            images,
            sim_state_json: self.scene().to_string().into(),
        })
    }

    fn command(&mut self, targets: &[f64]) -> Result<(), PluginError> {
        let targets: &[f64; DOF] = targets.try_into().map_err(|_| {
            PluginError::invalid_input(format!(
                "{} joint targets for a {DOF}-joint robot",
                targets.len()
            ))
        })?;
        if let Some(i) = targets.iter().position(|t| !t.is_finite()) {
            return Err(PluginError::invalid_input(format!(
                "joint target {i} is {}",
                targets[i]
            )));
        }
        self.record(&serde_json::json!({ "step": self.steps, "command": targets }));
        self.rig.set_targets(targets);
        if let Some(c) = self.controller.as_mut() {
            c.commanded();
        }
        let stepped = self.period();
        self.draw_ahead();
        stepped
    }

    fn safe_stop(&mut self) -> Result<(), PluginError> {
        self.rig.hold_arms();
        // The table as the stop found it, then the stop (the log ends on it).
        if self.logged_step != Some(self.steps) {
            self.log_scene();
        }
        self.record(&serde_json::json!({ "step": self.steps, "safe_stop": true }));
        if let Some(c) = self.controller.as_mut() {
            c.stopped();
        }
        Ok(())
    }
}
