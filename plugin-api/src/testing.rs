//! The test kit for plugin authors (feature `testing`): a fake host that records
//! what the plugin logs and emits (its LLM answers `NotConfigured` unless a reply
//! is scripted), builders with sane defaults for what the console sends, a fake
//! robot, and a harness that drives the plugin through its exported root module,
//! the console's entry points and panic guard.

use crate::abi::{HostBox, HostServices, HostServices_TO, PluginModRef};
use crate::error::{ErrorKind, PluginError};
use crate::types::{
    ActionChunk, ActionRequest, CameraInfo, CheckReply, CheckRequest, ExpertReply, ExpertRequest,
    Image, ImageEncoding, LogLevel, Manifest, Observation, Pair, Question, RobotInfo, StepRequest,
};
use crate::{CheckerBox, ExpertBox, PolicyBox, RobotBox, Setup};
use abi_stable::sabi_trait::TD_Opaque;
use abi_stable::std_types::{RArc, RErr, ROk, RResult, RStr, RString, RVec, Tuple2};
use std::sync::{Arc, Mutex};

#[derive(Debug, Default)]
pub struct Recorded {
    pub logs: Vec<(LogLevel, String)>,
    pub events: Vec<(String, String)>,
    pub llm_requests: Vec<(String, String)>,
}

#[derive(Clone, Default)]
pub struct FakeHost {
    pub recorded: Arc<Mutex<Recorded>>,
    /// When set, every `llm` call gets this reply.
    pub llm_reply: Option<String>,
}

impl FakeHost {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn boxed(&self) -> HostBox {
        HostServices_TO::from_ptr(RArc::new(self.clone()), TD_Opaque)
    }

    pub fn host(&self) -> crate::Host {
        crate::Host::new(self.boxed())
    }
}

impl HostServices for FakeHost {
    fn log(&self, level: LogLevel, message: RStr<'_>) {
        if let Ok(mut r) = self.recorded.lock() {
            r.logs.push((level, message.to_string()));
        }
    }

    fn emit(&self, kind: RStr<'_>, payload_json: RStr<'_>) {
        if let Ok(mut r) = self.recorded.lock() {
            r.events.push((kind.to_string(), payload_json.to_string()));
        }
    }

    fn llm(&self, model: RStr<'_>, request_json: RStr<'_>) -> RResult<RString, PluginError> {
        if let Ok(mut r) = self.recorded.lock() {
            r.llm_requests
                .push((model.to_string(), request_json.to_string()));
        }
        match &self.llm_reply {
            Some(reply) => ROk(RString::from(reply.as_str())),
            None => RErr(PluginError::new(
                ErrorKind::NotConfigured,
                "the fake host has no LLM reply scripted",
            )),
        }
    }
}

// ---- Builders with sane defaults -------------------------------------------------

/// A `Setup` for instance `instance` with `config_json` (`{}` when empty), seed
/// 0, relative paths against the current directory.
pub fn setup(instance: &str, config_json: &str) -> Setup {
    Setup {
        run: "test".into(),
        instance: instance.into(),
        config_json: if config_json.trim().is_empty() {
            "{}".into()
        } else {
            config_json.into()
        },
        seed: 0,
        base_dir: ".".into(),
    }
}

/// A bimanual ALOHA: 14 joints at 50 Hz, `cam_high` and the two wrist cameras
/// at 640 × 480.
pub fn aloha() -> RobotInfo {
    let joint_names = crate::types::aloha_joint_names()
        .into_iter()
        .map(Into::into)
        .collect();
    let cameras = ["cam_high", "cam_left_wrist", "cam_right_wrist"]
        .iter()
        .map(|c| CameraInfo {
            name: (*c).into(),
            width: 640,
            height: 480,
        })
        .collect();
    RobotInfo {
        name: "aloha (test kit)".into(),
        joint_names,
        rate_hz: 50.0,
        cameras,
        joint_bounds: crate::types::aloha_joint_bounds().into(),
    }
}

/// An observation of `robot` at rest: joints 0, every camera a mid-grey RGB image.
pub fn observation(robot: &RobotInfo) -> Observation {
    Observation {
        timestamp_s: 0.0,
        joints: RVec::from(vec![0.0; robot.dof()]),
        images: robot
            .cameras
            .iter()
            .map(|c| Image {
                camera: c.name.clone(),
                width: c.width,
                height: c.height,
                encoding: ImageEncoding::Rgb8,
                data: RVec::from(vec![128u8; c.width as usize * c.height as usize * 3]),
            })
            .collect(),
        sim_state_json: "".into(),
    }
}

/// Ports as the host resolves them, from (key, value) pairs.
pub fn ports(pairs: &[(&str, &str)]) -> RVec<Pair> {
    pairs
        .iter()
        .map(|(k, v)| Tuple2((*k).into(), (*v).into()))
        .collect()
}

/// The request `start` gets for action `action_id` on `robot`: named and
/// instructed by its ID, no ports, no params.
pub fn action_request(action_id: &str, robot: &RobotInfo) -> ActionRequest {
    ActionRequest {
        action_id: action_id.into(),
        node_name: action_id.into(),
        instruction: action_id.into(),
        ports: RVec::new(),
        params_json: "{}".into(),
        robot: robot.clone(),
    }
}

/// The request `check` gets for `predicate_id` after an action from `before` to `after`.
/// The request for a chunk from `observation`, `rows_executed` rows into the
/// action, as the console asks when the last chunk is used up.
pub fn step_request(observation: Observation, rows_executed: u64) -> StepRequest {
    StepRequest {
        observation,
        rows_executed,
        prefetch: false,
    }
}

pub fn check_request(predicate_id: &str, before: Observation, after: Observation) -> CheckRequest {
    CheckRequest {
        predicate_id: predicate_id.into(),
        node_name: predicate_id.into(),
        ports: RVec::new(),
        before,
        after,
        action_between: true,
    }
}

/// The questions an expert gets, labelled Q1.. in order.
pub fn expert_request(questions: &[&str], context: &str) -> ExpertRequest {
    ExpertRequest {
        questions: questions
            .iter()
            .enumerate()
            .map(|(i, q)| Question {
                label: format!("Q{}", i + 1).into(),
                text: (*q).into(),
            })
            .collect(),
        context: context.into(),
    }
}

// ---- A fake robot and the harness ------------------------------------------------

/// A robot that goes where it is told: each row sent becomes its joint positions
/// (and is kept), its clock advances one control period per row.
#[derive(Debug, Clone)]
pub struct FakeRobot {
    pub info: RobotInfo,
    pub joints: Vec<f64>,
    pub commands: Vec<Vec<f64>>,
    pub time_s: f64,
}

impl FakeRobot {
    pub fn new(info: RobotInfo) -> FakeRobot {
        FakeRobot {
            joints: vec![0.0; info.dof()],
            info,
            commands: Vec::new(),
            time_s: 0.0,
        }
    }

    pub fn observe(&self) -> Observation {
        let mut o = observation(&self.info);
        o.timestamp_s = self.time_s;
        o.joints = RVec::from(self.joints.clone());
        o
    }

    pub fn command(&mut self, row: &[f64]) {
        self.joints = row.to_vec();
        self.commands.push(row.to_vec());
        self.time_s += 1.0 / self.info.rate_hz;
    }
}

/// What one action did under the harness.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionRun {
    /// `step` calls made.
    pub steps: u32,
    /// Rows sent to the robot (one per control period).
    pub rows: usize,
    /// The policy said done (else the row budget ran out).
    pub done: bool,
}

fn ok<T>(r: RResult<T, PluginError>) -> Result<T, PluginError> {
    r.into_result()
}

/// Drives a plugin through its exported root module, the way the console does:
/// the same entry points, the same panic guard, the host's chunk rule, a fake
/// host (`host()`) and, for policies, a fake robot.
///
/// ```ignore
/// let h = Harness::new(crate::root_module());
/// let mut p = h.policy(testing::setup("p", "{}"))?;
/// let mut robot = FakeRobot::new(testing::aloha());
/// let run = h.run_action(&mut p, testing::action_request("Wave", &robot.info), &mut robot, 500)?;
/// ```
pub struct Harness {
    root: PluginModRef,
    host: FakeHost,
}

impl Harness {
    pub fn new(root: PluginModRef) -> Harness {
        Harness {
            root,
            host: FakeHost::new(),
        }
    }

    /// The fake host every instance made by this harness gets.
    pub fn host(&self) -> &FakeHost {
        &self.host
    }

    pub fn host_mut(&mut self) -> &mut FakeHost {
        &mut self.host
    }

    pub fn manifest(&self) -> Result<Manifest, PluginError> {
        ok((self.root.manifest())())
    }

    pub fn robot(&self, setup: Setup) -> Result<RobotBox, PluginError> {
        ok((self.root.new_robot())(setup, self.host.boxed()))
    }

    pub fn policy(&self, setup: Setup) -> Result<PolicyBox, PluginError> {
        ok((self.root.new_policy())(setup, self.host.boxed()))
    }

    pub fn checker(&self, setup: Setup) -> Result<CheckerBox, PluginError> {
        ok((self.root.new_checker())(setup, self.host.boxed()))
    }

    pub fn expert(&self, setup: Setup) -> Result<ExpertBox, PluginError> {
        ok((self.root.new_expert())(setup, self.host.boxed()))
    }

    /// start → step … → stop as the console runs an action: `step` with the
    /// robot's observation whenever the last chunk is used up, one row per
    /// control period, each chunk checked by `rules::validate_chunk`, until the
    /// policy says done or `max_rows` rows were sent. `stop` is called whatever
    /// happened after a successful start. An error names the call.
    pub fn run_action(
        &self,
        policy: &mut PolicyBox,
        request: ActionRequest,
        robot: &mut FakeRobot,
        max_rows: usize,
    ) -> Result<ActionRun, String> {
        let dof = robot.info.dof();
        ok(policy.start(request)).map_err(|e| format!("start: {e}"))?;
        let mut run = ActionRun {
            steps: 0,
            rows: 0,
            done: false,
        };
        let result = (|| {
            while run.rows < max_rows {
                let request = StepRequest {
                    observation: robot.observe(),
                    rows_executed: run.rows as u64,
                    prefetch: false,
                };
                let chunk: ActionChunk =
                    ok(policy.step(&request)).map_err(|e| format!("step: {e}"))?;
                run.steps += 1;
                crate::rules::validate_chunk(&chunk, dof).map_err(|e| format!("step: {e}"))?;
                for row in chunk.targets.chunks(dof) {
                    if run.rows == max_rows {
                        break;
                    }
                    robot.command(row);
                    run.rows += 1;
                }
                if chunk.done {
                    run.done = true;
                    break;
                }
            }
            Ok(())
        })();
        let stopped = ok(policy.stop()).map_err(|e| format!("stop: {e}"));
        result.and(stopped).map(|_| run)
    }

    /// The preflight question the console asks before a run: can this policy
    /// run `action_id`?
    pub fn policy_supports(&self, policy: &PolicyBox, action_id: &str) -> Result<(), PluginError> {
        ok(policy.supports(action_id.into()))
    }

    /// Can this checker judge `predicate_id`?
    pub fn checker_supports(
        &self,
        checker: &CheckerBox,
        predicate_id: &str,
    ) -> Result<(), PluginError> {
        ok(checker.supports(predicate_id.into()))
    }

    /// One `check`, as the console asks it.
    pub fn check(
        &self,
        checker: &mut CheckerBox,
        request: CheckRequest,
    ) -> Result<CheckReply, PluginError> {
        ok(checker.check(request))
    }

    /// One `answer`, as the console asks it.
    pub fn answer(
        &self,
        expert: &mut ExpertBox,
        request: ExpertRequest,
    ) -> Result<ExpertReply, PluginError> {
        ok(expert.answer(request))
    }
}
