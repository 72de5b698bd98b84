//! The scripted policy: each skill is a sequence of tool poses for one or
//! both arms (reach above, go down, close the gripper, lift, carry, release,
//! go home), planned at the action's first observation from the simulated
//! state it carries (where the pieces, the lid, the switch, the cube or the
//! peg are), turned into joint targets for every 50 Hz period by the arms'
//! inverse kinematics (`crate::kinematics`, nalgebra), and played as chunks.
//! Whether an attempt achieves anything is up to the physics: a grasp off
//! its piece misses, a piece that slips drops, a lid set down off the rim
//! does not seat. Nothing here decides a success.
//!
//! Noise: `aim_noise_m` moves every point the policy aims at (a grasp, a
//! drop, where it sets the lid, where it pushes the switch) by N(0, σ) in x
//! and y, drawn anew each attempt from the session's seed (how far off a
//! camera-based estimate of the object's place would be). The robot adds its
//! own (`calibration_rad`, `jitter_rad`).

use crate::kinematics::{frame, pointing_down, Arm, JOINT_MAX, JOINT_MIN};
use crate::rig::{normal, DOF, START_ARM_POSE};
use crate::tabletop::{Blender, Scene};
use moa_plugin_api::abi_stable::std_types::RVec;
use moa_plugin_api::{ActionChunk, ActionRequest, Host, PluginError, Policy, Setup, StepRequest};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Deserialize;

/// The skills, by action ID.
pub const SKILLS: [&str; 8] = [
    "PutOneStrawberryInBlender",
    "PutOneBananaInBlender",
    "PutOneKiwiInBlender",
    "CloseBlenderLid",
    "SwitchBlenderOn",
    "SwitchBlenderOff",
    "TransferCube",
    "InsertPeg",
];

/// The point the policy aims with: between the fingers, 1.37 cm above their
/// tips (0.14 m past `gripper_link`; the tips are at 0.1537).
pub const TOOL_M: f64 = 0.14;
const TIP_BELOW_TOOL: f64 = 0.1537 - TOOL_M;
/// The lowest the fingertips go: 1.2 cm above the table (the platform spec's
/// edge refuses a gripper below 1 cm).
const TIP_MIN_Z: f64 = 0.012;
/// Where the arms rest between skills: gym-aloha's start pose.
const HOME: [f64; 6] = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0];
/// The grippers' normalised opening at rest (START_ARM_POSE's fingers).
fn home_gripper() -> f64 {
    crate::rig::normalize_gripper(START_ARM_POSE[6])
}
/// How far the grippers open and close: gym-aloha's 1 and 0, within what
/// the robot declares (the rig's fingers travel 0.0647 … 0.9747 of it, and
/// MuJoCo holds their controls to that).
#[derive(Debug, Clone, Copy)]
struct Grip {
    open: f64,
    closed: f64,
}
const RATE: f64 = 50.0;
/// The fastest a planned joint moves (rad/s), under the ViperX's 3.14.
const MAX_SPEED: f64 = 2.0;
/// How far an inverse solution may stay from its pose.
const REACH_TOLERANCE_M: f64 = 0.002;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    /// Rows per chunk (1 to 500; default 25, half a second).
    #[serde(default = "default_horizon")]
    horizon: u32,
    /// σ of the aim's error in x and y (m, 0 to 0.05; default 0).
    #[serde(default)]
    aim_noise_m: f64,
}

fn default_horizon() -> u32 {
    25
}

pub struct ScriptedPolicy {
    horizon: u32,
    aim_noise_m: f64,
    rng: StdRng,
    host: Host,
    running: Option<Running>,
}

struct Running {
    id: String,
    grip: Grip,
    /// The plan: its first half made at the first step, its second (when
    /// `then` says one follows) at the step where the first has played out.
    rows: Vec<[f64; DOF]>,
    then: Option<Then>,
    /// This attempt's aim errors.
    noise: StdRng,
}

impl ScriptedPolicy {
    pub fn new(setup: &Setup, host: Host) -> Result<ScriptedPolicy, PluginError> {
        let c: Config = crate::parse_config(setup)?;
        let inst = setup.instance.as_str();
        if !(1..=500).contains(&c.horizon) {
            return Err(PluginError::invalid_config(format!(
                "[{inst}] of mujoco-aloha: horizon = {}: give 1 to 500 rows",
                c.horizon
            )));
        }
        if !(0.0..=0.05).contains(&c.aim_noise_m) {
            return Err(PluginError::invalid_config(format!(
                "[{inst}] of mujoco-aloha: aim_noise_m = {}: give 0 to 0.05",
                c.aim_noise_m
            )));
        }
        Ok(ScriptedPolicy {
            horizon: c.horizon,
            aim_noise_m: c.aim_noise_m,
            // Distinct from the robot's streams under the same session seed.
            rng: StdRng::seed_from_u64(setup.seed ^ 0x9011_c1e5),
            host,
            running: None,
        })
    }
}

/// The blender speeds the smoothie's vocabulary offers; the physical switch
/// has one on position, which every speed turns to.
const SPEEDS: [&str; 3] = ["low", "medium", "high"];

impl Policy for ScriptedPolicy {
    fn supports(&self, action_id: &str) -> Result<(), PluginError> {
        if SKILLS.contains(&action_id) {
            Ok(())
        } else {
            Err(PluginError::invalid_input(format!(
                "no scripted skill for '{action_id}' (mujoco-aloha has {})",
                SKILLS.join(", ")
            )))
        }
    }

    fn start(&mut self, request: &ActionRequest) -> Result<(), PluginError> {
        let id = request.action_id.as_str();
        self.supports(id)?;
        if request.robot.dof() != DOF {
            return Err(PluginError::invalid_input(format!(
                "mujoco-aloha's skills drive 14 joints; robot '{}' has {}",
                request.robot.name,
                request.robot.dof()
            )));
        }
        if let Some(speed) = request.ports.iter().find(|p| p.0.as_str() == "speed") {
            if !SPEEDS.contains(&speed.1.as_str()) {
                return Err(PluginError::invalid_input(format!(
                    "{id}: the blender has no speed '{}' (it has {})",
                    speed.1,
                    SPEEDS.join(", ")
                )));
            }
        }
        let bounds = &request.robot.joint_bounds;
        let grip = match (bounds.get(6), bounds.get(13)) {
            // A thousandth inside, so that a platform spec's rounded copy of
            // the bounds does not clamp them.
            (Some(l), Some(r)) => Grip {
                open: 1.0f64.min(l.max - 0.001).min(r.max - 0.001),
                closed: 0.0f64.max(l.min + 0.001).max(r.min + 0.001),
            },
            _ => Grip {
                open: 1.0,
                closed: 0.0,
            },
        };
        // Each attempt draws its aim errors from its own stream.
        let noise = StdRng::seed_from_u64(self.rng.gen());
        self.running = Some(Running {
            id: id.to_string(),
            grip,
            rows: Vec::new(),
            then: None,
            noise,
        });
        Ok(())
    }

    fn step(&mut self, request: &StepRequest) -> Result<ActionChunk, PluginError> {
        let horizon = self.horizon as usize;
        let sigma = self.aim_noise_m;
        let Some(r) = self.running.as_mut() else {
            return Err(PluginError::invalid_input("step() before start()"));
        };
        let k = request.rows_executed as usize;
        let first = r.rows.is_empty();
        if first || (k >= r.rows.len() && r.then.is_some()) {
            let obs = &request.observation;
            let id = r.id.clone();
            let scene = Scene::parse(&obs.sim_state_json).map_err(|e| {
                PluginError::invalid_input(format!(
                    "{id}: {e} (the policy reads mujoco-aloha's simulated state)"
                ))
            })?;
            let noise = &mut r.noise;
            let mut aim = move || {
                if sigma > 0.0 {
                    Vector3::new(sigma * normal(noise), sigma * normal(noise), 0.0)
                } else {
                    Vector3::zeros()
                }
            };
            let more = if first {
                let joints: [f64; DOF] = obs.joints.as_slice().try_into().map_err(|_| {
                    PluginError::invalid_input(format!("{} joints, not 14", obs.joints.len()))
                })?;
                plan(&id, r.grip, &scene, &joints, &mut aim).map(|(rows, then)| {
                    r.then = then;
                    rows
                })
            } else {
                // From the last targets the first half sent.
                let last = *r.rows.last().expect("the first half has rows");
                let then = r.then.take().expect("checked above");
                plan_then(then, r.grip, &scene, &last, &mut aim)
            }
            .map_err(|e| PluginError::invalid_input(format!("{id}: {e}")))?;
            self.host.log(
                moa_plugin_api::LogLevel::Debug,
                &format!("{id}: planned {} periods", more.len()),
            );
            r.rows.extend(more);
        }
        // The plan goes on from where the robot is (a prefetched request
        // comes before the last chunk has played out); a chunk ends where
        // the first half does, so that the second is planned from there.
        let rows = &r.rows;
        let k = k.min(rows.len().saturating_sub(1));
        let end = (k + horizon).min(rows.len());
        let mut targets = Vec::with_capacity((end - k) * DOF);
        for row in &rows[k..end] {
            targets.extend_from_slice(row);
        }
        Ok(ActionChunk {
            horizon: (end - k) as u32,
            dof: DOF as u32,
            targets: RVec::from(targets),
            done: end >= rows.len() && r.then.is_none(),
        })
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        self.running = None;
        Ok(())
    }
}

/// One arm's targets, period by period, built move by move.
struct Track {
    arm: Arm,
    q: [f64; 6],
    g: f64,
    rows: Vec<([f64; 6], f64)>,
    side: &'static str,
}

fn smooth(k: usize, n: usize) -> f64 {
    0.5 - 0.5 * (std::f64::consts::PI * k as f64 / n as f64).cos()
}

fn periods(secs: f64) -> usize {
    ((secs * RATE).round() as usize).max(1)
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

impl Track {
    fn new(arm: Arm, side: &'static str, q: [f64; 6], g: f64) -> Track {
        Track {
            arm,
            q,
            g,
            rows: Vec::new(),
            side,
        }
    }

    fn pose(&self) -> Isometry3<f64> {
        self.arm.fk(&self.q)
    }

    /// The direction from this arm's base to a point, as a yaw.
    fn yaw_to(&self, p: &Vector3<f64>) -> f64 {
        let b = self.arm.base();
        (p.y - b.y).atan2(p.x - b.x)
    }

    fn solve(&self, target: &Isometry3<f64>, seed: &[f64; 6]) -> Result<[f64; 6], String> {
        let (q, r) = self.arm.ik(target, seed);
        if r.position_m > REACH_TOLERANCE_M || r.angle_rad > 0.02 {
            let p = target.translation.vector;
            return Err(format!(
                "the {} arm cannot reach ({:.3}, {:.3}, {:.3}) m as asked ({:.1} mm, {:.2} rad off)",
                self.side,
                p.x,
                p.y,
                p.z,
                r.position_m * 1000.0,
                r.angle_rad
            ));
        }
        Ok(q)
    }

    /// To joints `q1`, gripper to `g1`, in joint space, no faster than MAX_SPEED.
    fn joints_to(&mut self, q1: [f64; 6], g1: f64, secs: f64) {
        let largest = (0..6)
            .map(|i| (q1[i] - self.q[i]).abs())
            .fold(0.0, f64::max);
        // A cosine profile peaks at π/2 times the mean speed.
        let secs = secs.max(std::f64::consts::FRAC_PI_2 * largest / MAX_SPEED);
        let n = periods(secs);
        let (q0, g0) = (self.q, self.g);
        for k in 1..=n {
            let f = smooth(k, n);
            let q: [f64; 6] = std::array::from_fn(|i| q0[i] + (q1[i] - q0[i]) * f);
            self.rows.push((q, g0 + (g1 - g0) * f));
        }
        self.q = q1;
        self.g = g1;
    }

    /// To a pose through joint space, from a seed of the arm reaching out
    /// with its wrist bent down (the branch every skill works on).
    fn reach(&mut self, target: Isometry3<f64>, g1: f64, secs: f64) -> Result<(), String> {
        let p = target.translation.vector;
        let x = target.rotation * Vector3::x();
        let waist = wrap(self.yaw_to(&p) - self.arm.base_yaw());
        let rotate = if x.z < -0.9 {
            // Pointing down: the wrist turns the fingers to the pose's yaw.
            let y = target.rotation * Vector3::y();
            wrap(y.y.atan2(y.x) - std::f64::consts::FRAC_PI_2 - self.yaw_to(&p))
        } else {
            0.0
        };
        let seed = [waist, 0.0, 0.3, 0.0, 1.2, rotate];
        let q1 = self.solve(&target, &seed)?;
        self.joints_to(q1, g1, secs);
        Ok(())
    }

    /// To a pose along a straight line (the orientation turning with it),
    /// gripper to `g1`.
    fn line(&mut self, target: Isometry3<f64>, g1: f64, secs: f64) -> Result<(), String> {
        let from = self.pose();
        let n = periods(secs);
        let g0 = self.g;
        for k in 1..=n {
            let f = smooth(k, n);
            let p = from.translation.vector.lerp(&target.translation.vector, f);
            let r = from.rotation.slerp(&target.rotation, f);
            let t = Isometry3::from_parts(Translation3::from(p), r);
            let q = self.solve(&t, &self.q)?;
            self.q = q;
            self.rows.push((q, g0 + (g1 - g0) * f));
        }
        self.g = g1;
        Ok(())
    }

    /// The gripper to `g1` where the arm is.
    fn grip(&mut self, g1: f64, secs: f64) {
        let q = self.q;
        self.joints_to(q, g1, secs);
    }

    fn hold(&mut self, secs: f64) {
        for _ in 0..periods(secs) {
            self.rows.push((self.q, self.g));
        }
    }

    fn home(&mut self, secs: f64) {
        self.joints_to(HOME, home_gripper(), secs);
    }
}

fn arm_joints(joints: &[f64; DOF], arm: usize) -> ([f64; 6], f64) {
    let o = 7 * arm;
    let mut q: [f64; 6] = std::array::from_fn(|i| joints[o + i]);
    for i in 0..6 {
        q[i] = q[i].clamp(JOINT_MIN[i], JOINT_MAX[i]);
    }
    (q, joints[o + 6])
}

fn tracks(joints: &[f64; DOF]) -> [Track; 2] {
    let (ql, gl) = arm_joints(joints, 0);
    let (qr, gr) = arm_joints(joints, 1);
    [
        Track::new(Arm::left(TOOL_M), "left", ql, gl),
        Track::new(Arm::right(TOOL_M), "right", qr, gr),
    ]
}

/// Both tracks as rows of 14, the shorter one holding its last target.
fn rows(tracks: [Track; 2]) -> Vec<[f64; DOF]> {
    let n = tracks[0].rows.len().max(tracks[1].rows.len());
    (0..n)
        .map(|k| {
            let mut row = [0.0; DOF];
            for (a, t) in tracks.iter().enumerate() {
                let (q, g) = t
                    .rows
                    .get(k)
                    .or(t.rows.last())
                    .copied()
                    .unwrap_or((t.q, t.g));
                row[7 * a..7 * a + 6].copy_from_slice(&q);
                row[7 * a + 6] = g;
            }
            row
        })
        .collect()
}

fn v3(p: &[f64]) -> Vector3<f64> {
    Vector3::new(p[0], p[1], p[2])
}

/// A body's yaw from its quaternion (w x y z).
fn yaw_of(p: &[f64; 7]) -> f64 {
    let (w, x, y, z) = (p[3], p[4], p[5], p[6]);
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// The yaw among `yaw + k·period` closest to `near`.
fn closest(near: f64, yaw: f64, period: f64) -> f64 {
    yaw + ((near - yaw) / period).round() * period
}

/// What a skill's second half needs of its first: the skills that carry
/// something plan where to put it once they hold it, from where it hangs in
/// the gripper then (the observation at the end of the lift).
#[derive(Debug, Clone)]
enum Then {
    Drop {
        arm: usize,
        piece: String,
        yaw: f64,
        carry_z: f64,
    },
    SeatLid {
        yaw: f64,
        carry_z: f64,
    },
    HandOver,
    Insert {
        yaw: [f64; 2],
    },
}

/// The skill's first half (its rows), and what its second needs, from the
/// state at its start.
fn plan(
    id: &str,
    g: Grip,
    scene: &Scene,
    joints: &[f64; DOF],
    aim: &mut dyn FnMut() -> Vector3<f64>,
) -> Result<(Vec<[f64; DOF]>, Option<Then>), String> {
    let mut t = tracks(joints);
    let then = match id {
        "PutOneStrawberryInBlender" => Some(pick_piece(&mut t, g, 0, "strawberry", scene, aim)?),
        "PutOneBananaInBlender" => Some(pick_piece(&mut t, g, 1, "banana", scene, aim)?),
        "PutOneKiwiInBlender" => Some(pick_piece(&mut t, g, 1, "kiwi", scene, aim)?),
        "CloseBlenderLid" => Some(lift_lid(&mut t, g, scene, aim)?),
        "SwitchBlenderOn" => switch(&mut t, g, true, scene, aim).map(|()| None)?,
        "SwitchBlenderOff" => switch(&mut t, g, false, scene, aim).map(|()| None)?,
        "TransferCube" => Some(lift_cube(&mut t, g, scene, aim)?),
        "InsertPeg" => Some(lift_peg_and_socket(&mut t, g, scene, aim)?),
        other => return Err(format!("no scripted skill for '{other}'")),
    };
    Ok((rows(t), then))
}

/// The skill's second half, from the state where its first ended (`last`,
/// the last targets sent).
fn plan_then(
    then: Then,
    g: Grip,
    scene: &Scene,
    last: &[f64; DOF],
    aim: &mut dyn FnMut() -> Vector3<f64>,
) -> Result<Vec<[f64; DOF]>, String> {
    let mut t = tracks(last);
    match then {
        Then::Drop {
            arm,
            piece,
            yaw,
            carry_z,
        } => drop_piece(&mut t, g, arm, &piece, yaw, carry_z, scene, aim)?,
        Then::SeatLid { yaw, carry_z } => seat_lid(&mut t, g, yaw, carry_z, scene, aim)?,
        Then::HandOver => hand_over(&mut t, g, scene, aim)?,
        Then::Insert { yaw } => insert(&mut t, yaw, scene, aim)?,
    }
    Ok(rows(t))
}

/// The arm that does nothing goes home and stays there.
fn idle(t: &mut [Track; 2], arm: usize) {
    t[arm].home(1.0);
}

/// Where a piece dropped into the jar lands: of the spots over the arm's
/// half of the jar, the one farthest from the pieces already in it.
fn drop_point(scene: &Scene, b: &Blender, arm: usize) -> Vector3<f64> {
    let c = v3(&b.jar_center);
    let side = if arm == 0 { -1.0 } else { 1.0 };
    let off = 0.45 * b.jar_half[0];
    let inside: Vec<Vector3<f64>> = scene
        .objects
        .iter()
        .filter(|(n, p)| crate::tabletop::fruit_of(n).is_some() && scene.in_jar(p))
        .map(|(_, p)| v3(p))
        .collect();
    let spots = [
        c + Vector3::new(side * off, -off, 0.0),
        c + Vector3::new(side * off, off, 0.0),
        c,
    ];
    let clearance = |s: &Vector3<f64>| {
        inside
            .iter()
            .map(|p| ((p - s).xy()).norm())
            .fold(f64::INFINITY, f64::min)
    };
    spots
        .into_iter()
        .fold((f64::NEG_INFINITY, c), |best, s| {
            let d = clearance(&s);
            if d > best.0 {
                (d, s)
            } else {
                best
            }
        })
        .1
}

/// Where a held object hangs from the tool point (world x, y, z), when it
/// is within 5 cm of it; none when the gripper lost it.
fn held_offset(track: &Track, object: &[f64; 7]) -> Option<Vector3<f64>> {
    let o = v3(object) - track.pose().translation.vector;
    (o.norm() < 0.05).then_some(o)
}

/// Reach a piece of `fruit` on the counter, grasp it, lift it over the jar's rim.
fn pick_piece(
    t: &mut [Track; 2],
    g: Grip,
    arm: usize,
    fruit: &str,
    scene: &Scene,
    aim: &mut dyn FnMut() -> Vector3<f64>,
) -> Result<Then, String> {
    let b = scene.blender()?.clone();
    let base = t[arm].arm.base();
    // The piece on the counter nearest the arm's shoulder.
    let (name, piece) = scene
        .pieces(fruit)
        .filter(|(_, p)| scene.on_counter(p))
        .map(|(n, p)| (n.to_string(), *p))
        .min_by(|a, b| {
            let d = |p: &[f64; 7]| (v3(p) - base).xy().norm();
            d(&a.1).total_cmp(&d(&b.1))
        })
        .ok_or_else(|| format!("no {fruit} piece on the counter"))?;
    idle(t, 1 - arm);
    let p = v3(&piece);
    let track = &mut t[arm];
    let radial = track.yaw_to(&p);
    // A square piece is grasped across two faces; a round one from any side.
    let yaw = if fruit == "strawberry" {
        closest(radial, yaw_of(&piece), std::f64::consts::FRAC_PI_2)
    } else {
        radial
    };
    let aimed = p + aim();
    let grasp_z =
        p.z.max(scene.counter.map(|c| c.z).unwrap_or(0.0) + TIP_MIN_Z + TIP_BELOW_TOOL);
    let at = |z: f64| pointing_down(Vector3::new(aimed.x, aimed.y, z), yaw);
    track.reach(at(0.12), g.open, 1.2)?;
    track.line(at(grasp_z), g.open, 0.8)?;
    track.grip(g.closed, 0.5);
    let carry_z = b.jar_center[2] + b.jar_half[2] + 0.06;
    track.line(at(carry_z), g.closed, 0.8)?;
    // Still a moment, so that the arm has caught up with its targets when
    // the second half reads where the piece hangs.
    track.hold(0.3);
    Ok(Then::Drop {
        arm,
        piece: name,
        yaw,
        carry_z,
    })
}

/// Carry the held piece over the jar, aiming the piece (where it hangs in
/// the gripper) at the emptiest spot, let go, go home.
#[allow(clippy::too_many_arguments)]
fn drop_piece(
    t: &mut [Track; 2],
    g: Grip,
    arm: usize,
    piece: &str,
    yaw: f64,
    carry_z: f64,
    scene: &Scene,
    aim: &mut dyn FnMut() -> Vector3<f64>,
) -> Result<(), String> {
    let b = scene.blender()?.clone();
    let hang = scene
        .objects
        .get(piece)
        .and_then(|p| held_offset(&t[arm], p))
        .unwrap_or_else(Vector3::zeros);
    t[1 - arm].hold(0.1);
    let track = &mut t[arm];
    let d = drop_point(scene, &b, arm) - Vector3::new(hang.x, hang.y, 0.0) + aim();
    let over = |z: f64| pointing_down(Vector3::new(d.x, d.y, z), yaw);
    track.line(over(carry_z), g.closed, 1.0)?;
    track.grip(g.open, 0.5);
    track.line(over(carry_z + 0.04), g.open, 0.4)?;
    track.home(1.2);
    track.hold(0.4);
    Ok(())
}

/// Grasp the lid by its knob and lift it.
fn lift_lid(
    t: &mut [Track; 2],
    g: Grip,
    scene: &Scene,
    aim: &mut dyn FnMut() -> Vector3<f64>,
) -> Result<Then, String> {
    let b = scene.blender()?.clone();
    let lid = *scene.objects.get("lid").ok_or("the scene has no lid")?;
    idle(t, 1);
    let track = &mut t[0];
    let p = v3(&lid);
    let yaw = closest(track.yaw_to(&p), yaw_of(&lid), std::f64::consts::FRAC_PI_2);
    // The knob stands 3 cm above the lid's centre (its middle, scenes/smoothie.xml).
    let knob = p + Vector3::new(0.0, 0.0, 0.03) + aim();
    let at = |z: f64| pointing_down(Vector3::new(knob.x, knob.y, z), yaw);
    track.reach(at(0.15), g.open, 1.2)?;
    track.line(at(knob.z), g.open, 0.8)?;
    track.grip(g.closed, 0.5);
    let carry_z = b.lid_seat[2] + 0.03 + 0.1;
    track.line(at(carry_z), g.closed, 0.8)?;
    track.hold(0.3);
    Ok(Then::SeatLid { yaw, carry_z })
}

/// Carry the held lid over the jar, turning it square to the jar, aim its
/// centre (where it hangs in the gripper) at the seat, set it down on the
/// rim, let go, go home.
fn seat_lid(
    t: &mut [Track; 2],
    g: Grip,
    yaw: f64,
    carry_z: f64,
    scene: &Scene,
    aim: &mut dyn FnMut() -> Vector3<f64>,
) -> Result<(), String> {
    let b = scene.blender()?.clone();
    let lid = *scene.objects.get("lid").ok_or("the scene has no lid")?;
    t[1].hold(0.1);
    let track = &mut t[0];
    let hang = held_offset(track, &lid).unwrap_or_else(|| Vector3::new(0.0, 0.0, -0.03));
    // The gripper's yaw that brings the lid square to the jar (0 mod 90°),
    // and where the lid's centre goes when the gripper turns to it.
    let seat = v3(&b.lid_seat);
    let lid_yaw = yaw_of(&lid);
    let seat_yaw = closest(
        track.yaw_to(&seat),
        yaw - lid_yaw,
        std::f64::consts::FRAC_PI_2,
    );
    let turned = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), seat_yaw - yaw) * hang;
    let s = seat - turned + aim();
    let over = |z: f64| pointing_down(Vector3::new(s.x, s.y, z), seat_yaw);
    track.line(over(carry_z), g.closed, 1.2)?;
    track.line(over(s.z + 0.008), g.closed, 0.8)?;
    track.grip(g.open, 0.5);
    track.line(over(carry_z), g.open, 0.6)?;
    track.home(1.2);
    track.hold(0.4);
    Ok(())
}

/// Push the switch's knob along its travel with the closed fingers' side:
/// toward its end for on, back toward its start for off.
fn switch(
    t: &mut [Track; 2],
    g: Grip,
    on: bool,
    scene: &Scene,
    aim: &mut dyn FnMut() -> Vector3<f64>,
) -> Result<(), String> {
    let b = scene.blender()?.clone();
    idle(t, 0);
    let track = &mut t[1];
    let axis = v3(&b.switch_axis).normalize();
    let knob = v3(&b.switch_knob);
    // The fingers' tips are 1.6 cm thick together; push with their face,
    // the closing axis along the travel.
    let tip_half = 0.008;
    let half = b.switch_knob_half[1];
    let [lo, hi] = b.switch_range;
    let dir = if on { 1.0 } else { -1.0 };
    // From where the knob is to the end of the travel, and 1 cm past (the
    // end stop takes it).
    let to_go = if on { hi - b.switch } else { b.switch - lo };
    let e = aim();
    let start = knob - axis * dir * (half + tip_half + 0.015) + e;
    let end = knob + axis * dir * (to_go - half - tip_half + 0.01) + e;
    let yaw = closest(
        track.yaw_to(&knob),
        axis.y.atan2(axis.x) - std::f64::consts::FRAC_PI_2,
        std::f64::consts::PI,
    );
    // The tips at the knob's middle height.
    let z = knob.z + TIP_BELOW_TOOL;
    let at = |p: Vector3<f64>, z: f64| pointing_down(Vector3::new(p.x, p.y, z), yaw);
    track.reach(at(start, 0.15), g.closed, 1.2)?;
    track.line(at(start, z), g.closed, 0.8)?;
    track.line(at(end, z), g.closed, 1.0)?;
    track.line(at(end, 0.15), g.closed, 0.6)?;
    track.home(1.2);
    track.hold(0.2);
    Ok(())
}

/// The right gripper pointing toward −x, pitched down by `deg`, its fingers
/// closing along y.
fn pitched_right(p: Vector3<f64>, deg: f64) -> Isometry3<f64> {
    let (s, c) = deg.to_radians().sin_cos();
    frame(p, Vector3::new(-c, 0.0, -s), Vector3::new(0.0, -1.0, 0.0))
}

fn level_left(p: Vector3<f64>) -> Isometry3<f64> {
    frame(p, Vector3::x(), Vector3::y())
}

/// Where the arms hand the cube over.
const MEET: [f64; 3] = [0.0, 0.5, 0.25];

/// gym-aloha's transfer, first half: the right arm grasps the cube from
/// above, pitched 60° toward the middle, and lifts it to the meeting point;
/// the left arm, level, waits beside it.
fn lift_cube(
    t: &mut [Track; 2],
    g: Grip,
    scene: &Scene,
    aim: &mut dyn FnMut() -> Vector3<f64>,
) -> Result<Then, String> {
    if scene.task != "transfer_cube" {
        return Err(format!(
            "the scene is the {} task, not transfer_cube",
            scene.task
        ));
    }
    let cube = scene.objects.get("box").ok_or("the scene has no cube")?;
    // The 4 cm cube rests on the table (it is dropped from 5 cm at the start).
    let c = Vector3::new(cube[0], cube[1], 0.02) + aim();
    let meet = v3(&MEET);
    let grasp = c + Vector3::new(0.0, 0.0, 0.012);
    let [left, right] = t;
    right.reach(
        pitched_right(grasp + Vector3::new(0.0, 0.0, 0.08), 60.0),
        g.open,
        1.6,
    )?;
    right.line(pitched_right(grasp, 60.0), g.open, 0.8)?;
    right.grip(g.closed, 0.6);
    right.line(pitched_right(meet, 60.0), g.closed, 1.2)?;
    left.reach(
        level_left(meet + Vector3::new(-0.15, 0.0, 0.0)),
        g.open,
        2.6,
    )?;
    Ok(Then::HandOver)
}

/// The transfer's second half: the left gripper takes the cube by its other
/// half where it is; the right lets go and backs off.
fn hand_over(
    t: &mut [Track; 2],
    g: Grip,
    scene: &Scene,
    aim: &mut dyn FnMut() -> Vector3<f64>,
) -> Result<(), String> {
    let cube = v3(scene.objects.get("box").ok_or("the scene has no cube")?);
    let meet = v3(&MEET);
    let [left, right] = t;
    let take = cube + Vector3::new(-0.012, 0.0, 0.0) + aim();
    left.line(level_left(take), g.open, 1.2)?;
    left.grip(g.closed, 0.6);
    left.hold(0.6);
    left.line(
        level_left(meet + Vector3::new(-0.1, 0.0, 0.02)),
        g.closed,
        0.8,
    )?;
    right.hold(1.4);
    right.grip(g.open, 0.6);
    right.line(
        pitched_right(meet + Vector3::new(0.1, 0.0, 0.05), 60.0),
        g.open,
        0.8,
    )?;
    Ok(())
}

/// gym-aloha's insertion, first half: each arm grasps its object from above
/// by its outer half (the right the peg, the left the socket) and lifts it.
fn lift_peg_and_socket(
    t: &mut [Track; 2],
    g: Grip,
    scene: &Scene,
    aim: &mut dyn FnMut() -> Vector3<f64>,
) -> Result<Then, String> {
    if scene.task != "insertion" {
        return Err(format!(
            "the scene is the {} task, not insertion",
            scene.task
        ));
    }
    let peg = scene.objects.get("peg").ok_or("the scene has no peg")?;
    let socket = scene
        .objects
        .get("socket")
        .ok_or("the scene has no socket")?;
    // Resting on the table: the peg 2 cm tall, the socket 4.4 cm.
    let p = Vector3::new(peg[0], peg[1], 0.01) + aim();
    let s = Vector3::new(socket[0], socket[1], 0.022) + aim();
    let low = TIP_MIN_Z + TIP_BELOW_TOOL + 0.0005;
    let pg = Vector3::new(p.x + 0.03, p.y, p.z.max(low));
    let sg = Vector3::new(s.x - 0.03, s.y, s.z.max(low));
    let [left, right] = t;
    // Fingers closing across the objects (along y), whichever way round
    // suits each arm's wrist.
    let yaw = [
        closest(left.yaw_to(&sg), 0.0, std::f64::consts::PI),
        closest(right.yaw_to(&pg), 0.0, std::f64::consts::PI),
    ];
    let up = Vector3::new(0.0, 0.0, 0.08);
    for (track, at, yaw) in [(right, pg, yaw[1]), (left, sg, yaw[0])] {
        track.reach(pointing_down(at + up, yaw), g.open, 1.6)?;
        track.line(pointing_down(at, yaw), g.open, 0.8)?;
        track.grip(g.closed, 0.6);
        track.line(
            pointing_down(at + Vector3::new(0.0, 0.0, 0.1), yaw),
            g.closed,
            0.8,
        )?;
    }
    Ok(Then::Insert { yaw })
}

/// The insertion's second half: the socket to the middle, the peg lined up
/// with it (both where they hang in their grippers), 13 cm apart end to end,
/// then pushed in until its tip is 4 cm inside (where the pin is).
fn insert(
    t: &mut [Track; 2],
    yaw: [f64; 2],
    scene: &Scene,
    aim: &mut dyn FnMut() -> Vector3<f64>,
) -> Result<(), String> {
    let peg = *scene.objects.get("peg").ok_or("the scene has no peg")?;
    let socket = *scene
        .objects
        .get("socket")
        .ok_or("the scene has no socket")?;
    let [left, right] = t;
    let hang_s = held_offset(left, &socket).unwrap_or_else(|| Vector3::new(0.03, 0.0, 0.0));
    let hang_p = held_offset(right, &peg).unwrap_or_else(|| Vector3::new(-0.03, 0.0, -0.014));
    let l = Vector3::new(-0.1, 0.5, 0.15);
    let s = l + hang_s;
    let e = aim();
    let peg_at = |dx: f64| s + Vector3::new(dx, 0.0, 0.0) - hang_p + e;
    left.line(pointing_down(l, yaw[0]), left.g, 1.2)?;
    left.hold(2.6);
    right.line(pointing_down(peg_at(0.21), yaw[1]), right.g, 1.2)?;
    right.hold(0.4);
    right.line(pointing_down(peg_at(0.08), yaw[1]), right.g, 1.6)?;
    right.hold(0.6);
    Ok(())
}
