//! Data that crosses the plugin boundary. All `StableAbi`; strings are `RString`,
//! lists `RVec`. Structured parameters travel as JSON text so that adding a
//! parameter never changes the layout.

use abi_stable::std_types::{RString, RVec, Tuple2};
use abi_stable::StableAbi;

/// The four things a plugin can provide.
#[repr(u8)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum PluginKind {
    ExpertAgent,
    PolicyBackend,
    RobotDriver,
    ConditionChecker,
}

impl PluginKind {
    pub const ALL: [PluginKind; 4] = [
        PluginKind::ExpertAgent,
        PluginKind::PolicyBackend,
        PluginKind::RobotDriver,
        PluginKind::ConditionChecker,
    ];

    /// The name used in session configs and listings.
    pub fn as_str(self) -> &'static str {
        match self {
            PluginKind::ExpertAgent => "expert",
            PluginKind::PolicyBackend => "policy",
            PluginKind::RobotDriver => "robot",
            PluginKind::ConditionChecker => "checker",
        }
    }
}

/// What a library says about itself.
#[repr(C)]
#[derive(StableAbi, Debug, Clone)]
pub struct Manifest {
    pub name: RString,
    pub version: RString,
    /// The plugin-api version the library was built against.
    pub api_version: RString,
    pub description: RString,
    pub kinds: RVec<PluginKind>,
    /// An example of the TOML table a session config gives this plugin's constructors.
    pub config_example: RString,
}

/// Given to every constructor.
#[repr(C)]
#[derive(StableAbi, Debug, Clone)]
pub struct Setup {
    /// The instance name from the session config (`[policies.NAME]`).
    pub instance: RString,
    /// The instance's config table as JSON (`{}` when empty).
    pub config_json: RString,
    /// Seed for anything random, so a run can be reproduced.
    pub seed: u64,
    /// The folder of the session config: relative paths in `config_json` are
    /// relative to it.
    pub base_dir: RString,
    /// Names the run the instance is built for (one execution of a tree, one
    /// planning session): the instances of one run share it, no other run in
    /// the process has it. A simulator keys its world by it.
    pub run: RString,
}

#[repr(u8)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageEncoding {
    /// Row-major, 3 bytes per pixel.
    Rgb8,
    /// Row-major, 1 byte per pixel.
    Mono8,
}

impl ImageEncoding {
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            ImageEncoding::Rgb8 => 3,
            ImageEncoding::Mono8 => 1,
        }
    }
}

#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq)]
pub struct Image {
    pub camera: RString,
    pub width: u32,
    pub height: u32,
    pub encoding: ImageEncoding,
    pub data: RVec<u8>,
}

impl Image {
    /// Whether `data` has exactly width × height × bytes-per-pixel bytes.
    pub fn is_consistent(&self) -> bool {
        self.width as usize * self.height as usize * self.encoding.bytes_per_pixel()
            == self.data.len()
    }
}

#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq)]
pub struct Observation {
    /// Seconds on the robot's clock.
    pub timestamp_s: f64,
    /// Joint positions in the order of [`RobotInfo::joint_names`].
    pub joints: RVec<f64>,
    pub images: RVec<Image>,
    /// Privileged state a simulator can expose (JSON); empty on real robots.
    pub sim_state_json: RString,
}

impl Observation {
    pub fn image(&self, camera: &str) -> Option<&Image> {
        self.images.iter().find(|i| i.camera.as_str() == camera)
    }
}

#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq)]
pub struct CameraInfo {
    pub name: RString,
    pub width: u32,
    pub height: u32,
}

/// The joints of each arm of an ALOHA (Interbotix vx300s and gripper), in the
/// order its drivers report them; the left arm's come first, as `left_waist`.
pub const ALOHA_JOINTS_PER_ARM: [&str; 7] = [
    "waist",
    "shoulder",
    "elbow",
    "forearm_roll",
    "wrist_angle",
    "wrist_rotate",
    "gripper",
];

#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq)]
pub struct RobotInfo {
    pub name: RString,
    pub joint_names: RVec<RString>,
    /// The control rate the host runs the loop at.
    pub rate_hz: f64,
    pub cameras: RVec<CameraInfo>,
    /// The limits the driver's joints must stay within, by name. The console
    /// enforces them on every target when the session gives no platform spec;
    /// a robot that declares none runs policies only with `exec.unbounded = true`.
    pub joint_bounds: RVec<JointBound>,
}

/// One joint's limits as its robot declares them: position in [min, max],
/// speed at most `max_velocity` per second (radians, or the gripper's unit).
#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq)]
pub struct JointBound {
    pub name: RString,
    pub min: f64,
    pub max: f64,
    pub max_velocity: f64,
}

/// The ALOHA's limits (Interbotix vx300s arms, normalised grippers), as
/// `examples/platforms/aloha.toml` has them, in [`aloha_joint_names`] order.
// The spec's numbers as Interbotix writes them, not π.
#[allow(clippy::approx_constant)]
pub fn aloha_joint_bounds() -> Vec<JointBound> {
    const PI: f64 = 3.14158;
    const SPEED: f64 = 3.14159;
    // (min, max, max_velocity) per joint of one arm.
    const ARM: [(f64, f64, f64); 7] = [
        (-PI, PI, SPEED),
        (-1.85005, 1.25664, SPEED),
        (-1.76278, 1.6057, SPEED),
        (-PI, PI, SPEED),
        (-1.8675, 2.23402, SPEED),
        (-PI, PI, SPEED),
        (0.0, 1.0, 4.0),
    ];
    aloha_joint_names()
        .into_iter()
        .zip(ARM.iter().chain(ARM.iter()))
        .map(|(name, &(min, max, max_velocity))| JointBound {
            name: name.into(),
            min,
            max,
            max_velocity,
        })
        .collect()
}

impl RobotInfo {
    pub fn dof(&self) -> usize {
        self.joint_names.len()
    }

    /// Where each named joint is in this robot's joint vector; an error names
    /// the first joint it lacks.
    pub fn joint_indices(&self, names: &[String]) -> Result<Vec<usize>, String> {
        names
            .iter()
            .map(|j| {
                self.joint_names
                    .iter()
                    .position(|n| n.as_str() == j)
                    .ok_or_else(|| format!("robot '{}' has no joint {j}", self.name))
            })
            .collect()
    }
}

/// ALOHA's 14 joint names in its drivers' order: `left_waist` … `right_gripper`.
pub fn aloha_joint_names() -> Vec<String> {
    ["left", "right"]
        .iter()
        .flat_map(|arm| {
            ALOHA_JOINTS_PER_ARM
                .iter()
                .map(move |j| format!("{arm}_{j}"))
        })
        .collect()
}

/// H rows of D joint targets, row-major, to be sent one row per control period.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq)]
pub struct ActionChunk {
    pub horizon: u32,
    pub dof: u32,
    pub targets: RVec<f64>,
    /// The skill ends after this chunk has been executed.
    pub done: bool,
}

impl ActionChunk {
    pub fn row(&self, i: usize) -> &[f64] {
        let d = self.dof as usize;
        &self.targets[i * d..(i + 1) * d]
    }
}

/// What the host asks a policy for: the next chunk, from this observation.
///
/// Row 0 of the reply is the target for the first command after the
/// observation. The host may ask ahead of time (`prefetch`), while the last
/// chunk still plays; it then starts the new chunk at the row that lines up
/// with the time it is adopted, so the rows that went stale while the policy
/// thought are skipped.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq)]
pub struct StepRequest {
    pub observation: Observation,
    /// Rows the host had sent to the robot since `start` when the observation
    /// was taken: a scripted policy continues from there.
    pub rows_executed: u64,
    /// Whether the current chunk was still playing when this was asked.
    pub prefetch: bool,
}

/// A key/value pair (input ports, resolved by the host).
pub type Pair = Tuple2<RString, RString>;

/// What an action node asks of a policy backend.
#[repr(C)]
#[derive(StableAbi, Debug, Clone)]
pub struct ActionRequest {
    /// The node's ID (`PutOneStrawberryInBlender`).
    pub action_id: RString,
    /// The node's `name` attribute, else its ID.
    pub node_name: RString,
    /// The instruction text bound to the action (language-conditioned policies).
    pub instruction: RString,
    /// The node's input ports, `{key}` references resolved.
    pub ports: RVec<Pair>,
    /// The binding's `params` table as JSON (`{}` when empty).
    pub params_json: RString,
    pub robot: RobotInfo,
}

#[repr(u8)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    Holds,
    DoesNotHold,
    /// The checker cannot tell; the host maps this to FAILURE.
    Uncertain,
}

impl Verdict {
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Holds => "holds",
            Verdict::DoesNotHold => "does not hold",
            Verdict::Uncertain => "uncertain",
        }
    }
}

#[repr(C)]
#[derive(StableAbi, Debug, Clone)]
pub struct CheckRequest {
    /// The condition node's ID (`IsStrawberryInBlender`).
    pub predicate_id: RString,
    pub node_name: RString,
    pub ports: RVec<Pair>,
    /// Just before the last action started (equal to `after` when no action ran yet).
    pub before: Observation,
    /// Just after the last action ended, or now when no action ran yet.
    pub after: Observation,
    /// Whether an action ran between `before` and `after`.
    pub action_between: bool,
}

#[repr(C)]
#[derive(StableAbi, Debug, Clone)]
pub struct CheckReply {
    pub verdict: Verdict,
    pub reason: RString,
}

#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq, Eq)]
pub struct Question {
    /// `Q1`, `Q2`, … as the planner labelled them.
    pub label: RString,
    pub text: RString,
}

#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq, Eq)]
pub struct Answer {
    pub label: RString,
    pub text: RString,
}

/// The residual questions and the dialogue so far.
#[repr(C)]
#[derive(StableAbi, Debug, Clone)]
pub struct ExpertRequest {
    pub questions: RVec<Question>,
    /// The instruction, the current tree and earlier answers, as text.
    pub context: RString,
}

/// The reply in the paper's #Process form: `a)` analysis of answerability, `b)`
/// answers each prefixed by its question label (`Q2: …`), `c)` the questions not
/// answered, as given. The host parses it and enforces the partition itself: it
/// keeps only answers whose labels are in the request and forwards every other
/// question with its original text, whatever section c says.
#[repr(C)]
#[derive(StableAbi, Debug, Clone)]
pub struct ExpertReply {
    pub process: RString,
}

impl ExpertReply {
    /// Writes the three sections from structured parts (for rule-based experts).
    pub fn from_parts(analysis: &str, answers: &[Answer], not_answered: &[&str]) -> ExpertReply {
        let mut s = format!("a) Analysis of answerability\n{analysis}\n\nb) Answer\n");
        for a in answers {
            s += &format!("{}: {}\n", a.label, a.text);
        }
        s += "\nc) Output of questions not answered\n";
        for q in not_answered {
            s += &format!("{q}\n");
        }
        ExpertReply {
            process: RString::from(s),
        }
    }
}

#[repr(u8)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogLevel {
    Error,
    Warn,
    Info,
    Debug,
}
