//! gym-aloha's bimanual ViperX rig on MuJoCo, stepped as gym-aloha's env steps
//! it (`gym_aloha/env.py`, `tasks/sim.py`, dm_control's `control.Environment`
//! and `Physics`): a task is an initial state and a reward read from the
//! contacts; one control period is DT / timestep physics steps.
//!
//! Every call mirrors dm_control's, in its order, so that the same joint
//! actions from the same seed give the same state as gym-aloha's
//! (`tests/mujoco_differential.rs`):
//! - reset: `mj_resetData`, then `mj_forward` with actuation disabled
//!   (`Physics.reset`), the arms' start pose into qpos and ctrl and the
//!   objects' sampled poses into their free joints
//!   (`initialize_episode`), `mj_forward` with actuation disabled again
//!   (`after_reset`);
//! - a period: the 14 targets into the 16 actuators (`before_step`: a
//!   gripper's normalised target becomes its two fingers' positions, one
//!   mirrored), then `mj_step2`, `mj_step` × (n − 1), `mj_step1`
//!   (`Physics.step` with `legacy_step`), then the reward from the contacts.
//!
//! State is read by name, as dm_control's `named.data` reads it: joints,
//! actuators (by the joint they drive), geoms and free joints of the objects.
//!
//! A third task, `smoothie`, is this project's: the paper's tabletop on the
//! same rig (`scenes/smoothie.xml`, `crate::tabletop`), with no reward of
//! gym-aloha's; its conditions are judged from its state.

use crate::numpy_rng::RandomState;
use crate::tabletop::{self, Blender, Counter};
use mujoco_rs::mujoco_c::{mjtDisableBit, mjtObj};
use mujoco_rs::prelude::{MjData, MjModel};
use mujoco_rs::wrappers::mj_auxiliary::MjVfs;
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;

/// gym-aloha's control period (`constants.DT`): 50 Hz.
pub const DT: f64 = 0.02;
/// Joints in ALOHA's order (moa_plugin_api::aloha_joint_names).
pub const DOF: usize = 14;

/// gym-aloha's `START_ARM_POSE`: each arm's six joints, then its left and
/// right finger (m), left arm first; also the first control.
pub const START_ARM_POSE: [f64; 16] = [
    0.0, -0.96, 1.16, 0.0, -0.3, 0.0, 0.02239, -0.02239, 0.0, -0.96, 1.16, 0.0, -0.3, 0.0, 0.02239,
    -0.02239,
];

/// The follower's finger positions (m) that normalise to 0 (closed) and 1
/// (open): gym-aloha's `PUPPET_GRIPPER_POSITION_CLOSE` / `_OPEN`.
pub const GRIPPER_CLOSE: f64 = 0.01844;
pub const GRIPPER_OPEN: f64 = 0.05800;

/// `normalize_puppet_gripper_position`: a finger's position (m) → 0 closed … 1 open.
pub fn normalize_gripper(x: f64) -> f64 {
    (x - GRIPPER_CLOSE) / (GRIPPER_OPEN - GRIPPER_CLOSE)
}

/// `unnormalize_puppet_gripper_position`: 0 closed … 1 open → the left
/// finger's position (m); the right finger's is its negative.
pub fn unnormalize_gripper(g: f64) -> f64 {
    g * (GRIPPER_OPEN - GRIPPER_CLOSE) + GRIPPER_CLOSE
}

/// How far past `gripper_link`'s origin, along its x axis, the fingers'
/// meshes reach (their farthest vertex, measured on the rig's meshes: 0.1537
/// m): the gripper's tip, which examples/platforms/aloha-mujoco.toml's tool
/// point is.
pub const FINGERTIP: f64 = 0.1537;

const ARMS: [&str; 2] = ["vx300s_left", "vx300s_right"];
const ARM_JOINTS: [&str; 6] = [
    "waist",
    "shoulder",
    "elbow",
    "forearm_roll",
    "wrist_angle",
    "wrist_rotate",
];
const FINGERS: [&str; 2] = ["left_finger", "right_finger"];

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Task {
    TransferCube,
    Insertion,
    /// The smoothie tabletop (not gym-aloha's).
    Smoothie,
}

impl Task {
    pub const NAMES: [&'static str; 3] = ["transfer_cube", "insertion", "smoothie"];

    pub fn parse(name: &str) -> Option<Task> {
        match name {
            "transfer_cube" => Some(Task::TransferCube),
            "insertion" => Some(Task::Insertion),
            "smoothie" => Some(Task::Smoothie),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Task::TransferCube => "transfer_cube",
            Task::Insertion => "insertion",
            Task::Smoothie => "smoothie",
        }
    }

    /// The MJCF the task loads from gym-aloha's assets folder (the smoothie's
    /// is this plugin's, put there in memory).
    pub fn xml(self) -> &'static str {
        match self {
            Task::TransferCube => "bimanual_viperx_transfer_cube.xml",
            Task::Insertion => "bimanual_viperx_insertion.xml",
            Task::Smoothie => "moa_smoothie_tabletop.xml",
        }
    }

    /// gym-aloha's tasks have its reward; the smoothie has none.
    pub fn has_reward(self) -> bool {
        self != Task::Smoothie
    }

    /// The objects' free joints, in qpos order, and their bodies' names
    /// (the smoothie's lid; its pieces are added from the config).
    fn objects(self) -> &'static [(&'static str, &'static str)] {
        match self {
            Task::TransferCube => &[("red_box_joint", "box")],
            Task::Insertion => &[("red_peg_joint", "peg"), ("blue_socket_joint", "socket")],
            Task::Smoothie => &[("lid", "lid")],
        }
    }

    /// The objects' initial poses (position, quaternion w x y z) for a seed:
    /// gym-aloha's `sample_box_pose(seed)` / `sample_insertion_pose(seed)`.
    pub fn sample_poses(self, seed: u32) -> Vec<[f64; 7]> {
        let mut rng = RandomState::new(seed);
        let mut pose = |low: [f64; 3], high: [f64; 3]| {
            let p = rng.uniform(low, high);
            [p[0], p[1], p[2], 1.0, 0.0, 0.0, 0.0]
        };
        match self {
            Task::TransferCube => vec![pose([0.0, 0.4, 0.05], [0.2, 0.6, 0.05])],
            Task::Insertion => vec![
                pose([0.1, 0.4, 0.05], [0.2, 0.6, 0.05]),
                pose([-0.2, 0.4, 0.05], [-0.1, 0.6, 0.05]),
            ],
            // The smoothie's objects start where its model puts them (the
            // pieces' places are drawn when it is built).
            Task::Smoothie => vec![],
        }
    }

    /// The success threshold of both tasks (`max_reward`).
    pub const MAX_REWARD: u32 = 4;
}

/// What a rig is built with beyond its task and seed: the smoothie's
/// counter, and noise in how the arms follow their targets.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// smoothie: pieces per fruit on the counter at the start.
    pub fruit: BTreeMap<String, u32>,
    /// smoothie: each piece's start within ± this of its slot, x and y (m).
    pub placement_jitter_m: f64,
    /// smoothie: the switch starts at the end of its travel (on).
    pub blender_on: bool,
    /// Each arm joint's zero is off by an offset drawn once from N(0, σ)
    /// (rad), as an encoder mounted a little off: the joint goes to target
    /// plus offset and reads position minus offset.
    pub calibration_rad: f64,
    /// Each arm joint's target is off by N(0, σ) anew every period (rad).
    pub jitter_rad: f64,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            fruit: [("strawberry", 4), ("banana", 3), ("kiwi", 2)]
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
            placement_jitter_m: 0.0,
            blender_on: false,
            calibration_rad: 0.0,
            jitter_rad: 0.0,
        }
    }
}

/// A standard normal draw (Box–Muller).
pub fn normal(rng: &mut impl Rng) -> f64 {
    let u: f64 = rng.gen_range(f64::EPSILON..1.0);
    let v: f64 = rng.gen();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// The smoothie's fixed parts, by id.
struct Fixtures {
    blender: Blender,
    counter: Counter,
    /// qpos address of the switch's joint, its knob's geom.
    switch_qpos: usize,
    knob: usize,
}

/// Geom ids the rewards read (gym-aloha compares contact pairs by name, in
/// the order MuJoCo lists a contact's two geoms).
struct RewardGeoms {
    table: i32,
    left_finger: i32,
    right_finger: i32,
    /// transfer_cube: the cube; insertion: the peg.
    item: i32,
    /// insertion: the socket's four walls and its pin.
    socket: [i32; 4],
    pin: i32,
}

pub struct Rig {
    data: MjData<Box<MjModel>>,
    task: Task,
    /// qpos address of each arm joint, in ALOHA order (left arm, then right).
    arm_qpos: [usize; 12],
    /// qpos address of each arm's left and right finger (the gripper value
    /// reads the left one).
    finger_qpos: [[usize; 2]; 2],
    /// Actuator index of each of gym-aloha's 16 controls (START_ARM_POSE's order).
    ctrl: [usize; 16],
    /// qpos address of each object's free joint (7 values).
    objects: Vec<(String, usize)>,
    geoms: RewardGeoms,
    fixtures: Option<Fixtures>,
    /// Each arm joint's calibration offset (ALOHA order, arms only).
    offsets: [f64; 12],
    jitter_rad: f64,
    noise: rand::rngs::StdRng,
    /// Body id of each arm's gripper_link.
    grippers: [usize; 2],
    substeps: usize,
    reward: u32,
    /// The highest reward since the reset (an episode's success in ACT's and
    /// LeRobot's evaluations: gym-aloha ends the episode at the first 4).
    max_reward: u32,
}

fn id(model: &MjModel, kind: mjtObj, name: &str) -> Result<usize, String> {
    model
        .name_to_id(kind, name)
        .ok_or_else(|| format!("the model has no {} '{name}'", kind_name(kind)))
}

fn kind_name(kind: mjtObj) -> &'static str {
    match kind {
        mjtObj::mjOBJ_JOINT => "joint",
        mjtObj::mjOBJ_GEOM => "geom",
        mjtObj::mjOBJ_CAMERA => "camera",
        mjtObj::mjOBJ_BODY => "body",
        mjtObj::mjOBJ_SITE => "site",
        _ => "object",
    }
}

impl Rig {
    /// Loads the task's MJCF from gym-aloha's `assets` folder and resets it
    /// to the seed's initial state.
    pub fn load(assets: &std::path::Path, task: Task, seed: u32) -> Result<Rig, String> {
        Rig::load_with(assets, task, seed, &Options::default())
    }

    /// As `load`, with the smoothie's counter and the arms' noise.
    pub fn load_with(
        assets: &std::path::Path,
        task: Task,
        seed: u32,
        options: &Options,
    ) -> Result<Rig, String> {
        let linked = unsafe { mujoco_rs::mujoco_c::mj_version() } as u32;
        if linked != mujoco_rs::mujoco_c::mjVERSION_HEADER {
            return Err(format!(
                "libmujoco is version {linked}, this plugin is built for {} (mujoco-rs {})",
                mujoco_rs::mujoco_c::mjVERSION_HEADER,
                "4.0.1+mj-3.8.0"
            ));
        }
        let path = assets.join(task.xml());
        let needed = if task == Task::Smoothie {
            assets.join("scene.xml")
        } else {
            path.clone()
        };
        if !needed.is_file() {
            return Err(format!(
                "{}: not found (gym-aloha's assets: `make mujoco` unpacks them from PyPI's gym-aloha 0.1.5)",
                needed.display()
            ));
        }
        // Distinct streams for the counter and the arms under one seed.
        let mut placing = rand::rngs::StdRng::seed_from_u64(u64::from(seed) ^ 0x5eed_f001);
        let mut noise = rand::rngs::StdRng::seed_from_u64(u64::from(seed) ^ 0xa110_ff5e);
        let loaded = if task == Task::Smoothie {
            // The scene is ours, in memory, as if it lay beside the rig's
            // files it includes (MuJoCo reads the rest from the folder).
            let pieces = tabletop::place(&options.fruit, options.placement_jitter_m, &mut placing);
            let xml = tabletop::scene_xml(&pieces);
            let mut vfs = MjVfs::new();
            vfs.add_from_buffer(&path, xml.as_bytes())
                .map_err(|e| format!("{}: {e:?}", path.display()))?;
            MjModel::from_xml_vfs(&path, &vfs)
        } else {
            MjModel::from_xml(&path)
        };
        let model = loaded.map_err(|e| {
            let why = match e {
                mujoco_rs::prelude::MjModelError::LoadFailed(m) => m.trim().replace('\n', " "),
                other => format!("{other:?}"),
            };
            format!("{}: MuJoCo cannot load it: {why}", path.display())
        })?;
        let m = &model;
        let mut arm_qpos = [0; 12];
        let mut finger_qpos = [[0; 2]; 2];
        let mut ctrl = [0; 16];
        let qposadr = |joint: usize| unsafe { *m.ffi().jnt_qposadr.add(joint) } as usize;
        // The actuator that drives each joint (the rig's actuators have no names).
        let actuator_of = |joint: usize| -> Result<usize, String> {
            (0..m.ffi().nu as usize)
                .find(|&a| unsafe { *m.ffi().actuator_trnid.add(2 * a) } as usize == joint)
                .ok_or_else(|| format!("no actuator drives joint {joint}"))
        };
        for (a, arm) in ARMS.iter().enumerate() {
            for (j, joint) in ARM_JOINTS.iter().enumerate() {
                let jid = id(m, mjtObj::mjOBJ_JOINT, &format!("{arm}/{joint}"))?;
                arm_qpos[6 * a + j] = qposadr(jid);
                ctrl[8 * a + j] = actuator_of(jid)?;
            }
            for (f, finger) in FINGERS.iter().enumerate() {
                let jid = id(m, mjtObj::mjOBJ_JOINT, &format!("{arm}/{finger}"))?;
                finger_qpos[a][f] = qposadr(jid);
                ctrl[8 * a + 6 + f] = actuator_of(jid)?;
            }
        }
        let mut objects = task
            .objects()
            .iter()
            .map(|&(joint, body)| {
                Ok((
                    body.to_string(),
                    qposadr(id(m, mjtObj::mjOBJ_JOINT, joint)?),
                ))
            })
            .collect::<Result<Vec<_>, String>>()?;
        if task == Task::Smoothie {
            // The pieces: every free joint named after a fruit.
            for j in 0..m.ffi().njnt as usize {
                let name = m.id_to_name(mjtObj::mjOBJ_JOINT, j).unwrap_or_default();
                if tabletop::fruit_of(name).is_some() {
                    objects.push((name.to_string(), qposadr(j)));
                }
            }
        }
        let grippers = [
            id(m, mjtObj::mjOBJ_BODY, "vx300s_left/gripper_link")?,
            id(m, mjtObj::mjOBJ_BODY, "vx300s_right/gripper_link")?,
        ];
        let geom = |name: &str| id(m, mjtObj::mjOBJ_GEOM, name).map(|g| g as i32);
        let none = || -> Result<RewardGeoms, String> {
            Ok(RewardGeoms {
                table: geom("table")?,
                left_finger: geom("vx300s_left/10_left_gripper_finger")?,
                right_finger: geom("vx300s_right/10_right_gripper_finger")?,
                item: -1,
                socket: [-1; 4],
                pin: -1,
            })
        };
        let geoms = match task {
            Task::Smoothie => none()?,
            Task::TransferCube => RewardGeoms {
                table: geom("table")?,
                left_finger: geom("vx300s_left/10_left_gripper_finger")?,
                right_finger: geom("vx300s_right/10_right_gripper_finger")?,
                item: geom("red_box")?,
                socket: [-1; 4],
                pin: -1,
            },
            Task::Insertion => RewardGeoms {
                table: geom("table")?,
                left_finger: geom("vx300s_left/10_left_gripper_finger")?,
                right_finger: geom("vx300s_right/10_right_gripper_finger")?,
                item: geom("red_peg")?,
                socket: [
                    geom("socket-1")?,
                    geom("socket-2")?,
                    geom("socket-3")?,
                    geom("socket-4")?,
                ],
                pin: geom("pin")?,
            },
        };
        let timestep = m.ffi().opt.timestep;
        // dm_control's compute_n_steps: DT must be a whole number of steps.
        let n = (DT / timestep).round();
        if !(timestep > 0.0 && (n * timestep - DT).abs() < 1e-9 && (1.0..=1000.0).contains(&n)) {
            return Err(format!(
                "{}: timestep {timestep} s does not divide the control period {DT} s",
                path.display()
            ));
        }
        let switch = if task == Task::Smoothie {
            let joint = id(m, mjtObj::mjOBJ_JOINT, "switch")?;
            Some((qposadr(joint), unsafe {
                [
                    *m.ffi().jnt_range.add(2 * joint),
                    *m.ffi().jnt_range.add(2 * joint + 1),
                ]
            }))
        } else {
            None
        };
        let mut offsets = [0.0; 12];
        if options.calibration_rad > 0.0 {
            for o in offsets.iter_mut() {
                *o = options.calibration_rad * normal(&mut noise);
            }
        }
        let data = MjData::new(Box::new(model));
        let mut rig = Rig {
            data,
            task,
            arm_qpos,
            finger_qpos,
            ctrl,
            objects,
            geoms,
            fixtures: None,
            offsets,
            jitter_rad: options.jitter_rad,
            noise,
            grippers,
            substeps: n as usize,
            reward: 0,
            max_reward: 0,
        };
        // Physics.__init__ → after_reset.
        rig.forward_without_actuation();
        if let Some(switch) = switch {
            rig.fixtures = Some(rig.fixtures(switch)?);
        }
        rig.reset(seed);
        if options.blender_on {
            if let Some(f) = &rig.fixtures {
                let (adr, on) = (f.switch_qpos, f.blender.switch_range[1]);
                rig.data.qpos_mut()[adr] = on;
                rig.forward_without_actuation();
            }
        }
        Ok(rig)
    }

    /// The smoothie's fixed parts from the compiled model (after a forward pass).
    fn fixtures(&self, (switch_qpos, switch_range): (usize, [f64; 2])) -> Result<Fixtures, String> {
        let m = self.model();
        let f = m.ffi();
        let site = |name: &str| -> Result<([f64; 3], [f64; 3]), String> {
            let s = id(m, mjtObj::mjOBJ_SITE, name)?;
            let size = unsafe {
                [
                    *f.site_size.add(3 * s),
                    *f.site_size.add(3 * s + 1),
                    *f.site_size.add(3 * s + 2),
                ]
            };
            Ok((self.data.site_xpos()[s], size))
        };
        let geom_size = |name: &str| -> Result<[f64; 3], String> {
            let g = id(m, mjtObj::mjOBJ_GEOM, name)?;
            Ok(unsafe {
                [
                    *f.geom_size.add(3 * g),
                    *f.geom_size.add(3 * g + 1),
                    *f.geom_size.add(3 * g + 2),
                ]
            })
        };
        let (jar_center, jar_half) = site("jar_inside")?;
        let (lid_seat, _) = site("lid_seat")?;
        let switch_body = id(m, mjtObj::mjOBJ_BODY, "switch")?;
        let knob = id(m, mjtObj::mjOBJ_GEOM, "switch_knob")?;
        let axis = {
            let j = (0..f.njnt as usize)
                .find(|&j| unsafe { *f.jnt_qposadr.add(j) } as usize == switch_qpos)
                .expect("the switch's address came from its joint");
            let a = unsafe {
                [
                    *f.jnt_axis.add(3 * j),
                    *f.jnt_axis.add(3 * j + 1),
                    *f.jnt_axis.add(3 * j + 2),
                ]
            };
            // The joint's axis in its body's frame, turned into the world's.
            let r = self.data.xmat()[switch_body];
            [
                r[0] * a[0] + r[1] * a[1] + r[2] * a[2],
                r[3] * a[0] + r[4] * a[1] + r[5] * a[2],
                r[6] * a[0] + r[7] * a[1] + r[8] * a[2],
            ]
        };
        // The table top: its mesh's bounding box (in the geom's frame, which
        // MuJoCo centres and turns onto the mesh's inertia) in the world.
        let table = self.geoms.table as usize;
        let aabb = unsafe { std::slice::from_raw_parts(f.geom_aabb.add(6 * table), 6).to_vec() };
        let (pos, r) = (self.data.geom_xpos()[table], self.data.geom_xmat()[table]);
        let (mut lo, mut hi) = ([f64::MAX; 3], [f64::MIN; 3]);
        for corner in 0..8 {
            let local: [f64; 3] = std::array::from_fn(|i| {
                aabb[i]
                    + if corner >> i & 1 == 1 {
                        aabb[3 + i]
                    } else {
                        -aabb[3 + i]
                    }
            });
            for i in 0..3 {
                let w = pos[i] + (0..3).map(|k| r[3 * i + k] * local[k]).sum::<f64>();
                lo[i] = lo[i].min(w);
                hi[i] = hi[i].max(w);
            }
        }
        let counter = Counter {
            min: [lo[0], lo[1]],
            max: [hi[0], hi[1]],
            z: hi[2],
        };
        Ok(Fixtures {
            blender: Blender {
                jar_center,
                jar_half,
                lid_seat,
                lid_half: geom_size("lid_plate")?,
                switch: self.data.qpos()[switch_qpos],
                switch_range,
                switch_knob: self.data.geom_xpos()[knob],
                switch_knob_half: geom_size("switch_knob")?,
                switch_axis: axis,
            },
            counter,
            switch_qpos,
            knob,
        })
    }

    pub fn task(&self) -> Task {
        self.task
    }

    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    pub fn substeps(&self) -> usize {
        self.substeps
    }

    pub fn timestep(&self) -> f64 {
        self.model().ffi().opt.timestep
    }

    /// `with model.disable('actuation'): forward()`.
    fn forward_without_actuation(&mut self) {
        let bit = mjtDisableBit::mjDSBL_ACTUATION as i32;
        let before = self.data.model_opt().disableflags;
        self.data.model_opt_mut().disableflags = before | bit;
        self.data.forward();
        self.data.model_opt_mut().disableflags = before;
    }

    /// `env.reset(seed)`: the arms at START_ARM_POSE holding it, the
    /// objects where gym-aloha's sampler puts them for this seed (the
    /// smoothie's where its model was built with them).
    pub fn reset(&mut self, seed: u32) {
        self.data.reset();
        self.forward_without_actuation();
        let poses = self.task.sample_poses(seed);
        {
            let qpos = self.data.qpos_mut();
            for a in 0..2 {
                for j in 0..6 {
                    qpos[self.arm_qpos[6 * a + j]] = START_ARM_POSE[8 * a + j];
                }
                for f in 0..2 {
                    qpos[self.finger_qpos[a][f]] = START_ARM_POSE[8 * a + 6 + f];
                }
            }
            for ((_, adr), pose) in self.objects.iter().zip(&poses) {
                qpos[*adr..*adr + 7].copy_from_slice(pose);
            }
        }
        let ctrl_index = self.ctrl;
        let ctrl = self.data.ctrl_mut();
        for (i, &a) in ctrl_index.iter().enumerate() {
            ctrl[a] = START_ARM_POSE[i];
        }
        self.forward_without_actuation();
        self.reward = self.compute_reward();
        self.max_reward = self.reward;
    }

    /// The 14 joints in ALOHA order, grippers normalised (gym-aloha's `qpos`
    /// observation: each gripper reads its left finger), as the encoders read
    /// them (each arm joint's calibration offset taken off).
    pub fn joints(&self) -> [f64; DOF] {
        let qpos = self.data.qpos();
        let mut out = [0.0; DOF];
        for a in 0..2 {
            for j in 0..6 {
                out[7 * a + j] = qpos[self.arm_qpos[6 * a + j]] - self.offsets[6 * a + j];
            }
            out[7 * a + 6] = normalize_gripper(qpos[self.finger_qpos[a][0]]);
        }
        out
    }

    /// The position actuators' targets, as joints in ALOHA order (grippers
    /// normalised from the left finger's target).
    pub fn targets(&self) -> [f64; DOF] {
        let ctrl = self.data.ctrl();
        let mut out = [0.0; DOF];
        for a in 0..2 {
            for j in 0..6 {
                out[7 * a + j] = ctrl[self.ctrl[8 * a + j]];
            }
            out[7 * a + 6] = normalize_gripper(ctrl[self.ctrl[8 * a + 6]]);
        }
        out
    }

    /// Sets the 16 controls from 14 targets (`BimanualViperXTask.before_step`),
    /// each arm joint's off by its calibration offset and this period's jitter.
    pub fn set_targets(&mut self, targets: &[f64; DOF]) {
        let index = self.ctrl;
        let mut off = self.offsets;
        if self.jitter_rad > 0.0 {
            for o in off.iter_mut() {
                *o += self.jitter_rad * normal(&mut self.noise);
            }
        }
        let ctrl = self.data.ctrl_mut();
        for a in 0..2 {
            for j in 0..6 {
                ctrl[index[8 * a + j]] = targets[7 * a + j] + off[6 * a + j];
            }
            let g = unnormalize_gripper(targets[7 * a + 6]);
            ctrl[index[8 * a + 6]] = g;
            ctrl[index[8 * a + 7]] = -g;
        }
    }

    /// A hold: each arm joint's target becomes where it is; the grippers
    /// keep their targets, so what they hold stays held.
    pub fn hold_arms(&mut self) {
        let index = self.ctrl;
        let at: Vec<f64> = self.arm_qpos.iter().map(|&q| self.data.qpos()[q]).collect();
        let ctrl = self.data.ctrl_mut();
        for a in 0..2 {
            for j in 0..6 {
                ctrl[index[8 * a + j]] = at[6 * a + j];
            }
        }
    }

    /// One control period (`Physics.step(n)` with `legacy_step`), then the
    /// reward. An error names the MuJoCo warnings the period raised (dm_control
    /// raises PhysicsError on them: the simulation became invalid).
    pub fn step(&mut self) -> Result<(), String> {
        let before: Vec<i32> = self.data.ffi().warning.iter().map(|w| w.number).collect();
        self.data.step2();
        for _ in 1..self.substeps {
            self.data.step();
        }
        self.data.step1();
        self.reward = self.compute_reward();
        self.max_reward = self.max_reward.max(self.reward);
        let raised: Vec<&str> = self
            .data
            .ffi()
            .warning
            .iter()
            .zip(&before)
            .enumerate()
            .filter(|(_, (w, b))| w.number > **b)
            .map(|(i, _)| WARNINGS.get(i).copied().unwrap_or("a warning"))
            .collect();
        if raised.is_empty() {
            Ok(())
        } else {
            Err(format!(
                "MuJoCo: the simulation became invalid at t = {:.3} s ({})",
                self.data.ffi().time,
                raised.join(", ")
            ))
        }
    }

    /// The simulated time, s.
    pub fn time(&self) -> f64 {
        self.data.ffi().time
    }

    /// Each object's free-joint qpos: position, quaternion (w x y z).
    pub fn objects(&self) -> Vec<(&str, [f64; 7])> {
        let qpos = self.data.qpos();
        self.objects
            .iter()
            .map(|(name, adr)| {
                let mut p = [0.0; 7];
                p.copy_from_slice(&qpos[*adr..*adr + 7]);
                (name.as_str(), p)
            })
            .collect()
    }

    /// Puts an object (a free body, by name) at a pose and the switch at a
    /// position, and brings the rest of the state along (a forward pass),
    /// as a test sets a scene up; an error names what the scene lacks.
    pub fn place(&mut self, name: &str, pose: [f64; 7]) -> Result<(), String> {
        let adr = self
            .objects
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, a)| *a)
            .ok_or_else(|| format!("the scene has no object '{name}'"))?;
        self.data.qpos_mut()[adr..adr + 7].copy_from_slice(&pose);
        let nv_adr = {
            let m = self.model().ffi();
            let j = (0..m.njnt as usize)
                .find(|&j| unsafe { *m.jnt_qposadr.add(j) } as usize == adr)
                .expect("every address came from a joint");
            unsafe { *m.jnt_dofadr.add(j) as usize }
        };
        self.data.qvel_mut()[nv_adr..nv_adr + 6].fill(0.0);
        self.forward_without_actuation();
        Ok(())
    }

    /// Sets the smoothie's switch joint (m along its travel).
    pub fn set_switch(&mut self, position: f64) -> Result<(), String> {
        let adr = self
            .fixtures
            .as_ref()
            .map(|f| f.switch_qpos)
            .ok_or("only the smoothie has a switch")?;
        self.data.qpos_mut()[adr] = position;
        self.forward_without_actuation();
        Ok(())
    }

    /// The smoothie's blender as it is now, and the counter.
    pub fn blender(&self) -> Option<(Blender, Counter)> {
        self.fixtures.as_ref().map(|f| {
            let mut b = f.blender.clone();
            b.switch = self.data.qpos()[f.switch_qpos];
            b.switch_knob = self.data.geom_xpos()[f.knob];
            (b, f.counter)
        })
    }

    /// Each arm's fingertip point in the world (the table's frame), left first.
    pub fn fingertips(&self) -> [[f64; 3]; 2] {
        let (xpos, xmat) = (self.data.xpos(), self.data.xmat());
        self.grippers.map(|b| {
            let (p, r) = (xpos[b], xmat[b]);
            [
                p[0] + r[0] * FINGERTIP,
                p[1] + r[3] * FINGERTIP,
                p[2] + r[6] * FINGERTIP,
            ]
        })
    }

    /// The last period's reward (0 after a reset without contacts).
    pub fn reward(&self) -> u32 {
        self.reward
    }

    /// The highest reward since the reset.
    pub fn max_reward(&self) -> u32 {
        self.max_reward
    }

    /// The task's reward from the current contacts, as gym-aloha's
    /// `get_reward` computes it (ordered pairs: geom1, geom2).
    fn compute_reward(&self) -> u32 {
        let d = self.data.ffi();
        let pairs: Vec<(i32, i32)> = (0..d.ncon as usize)
            .map(|i| {
                let c = unsafe { &*d.contact.add(i) };
                (c.geom1, c.geom2)
            })
            .collect();
        let has = |a: i32, b: i32| pairs.contains(&(a, b));
        let g = &self.geoms;
        match self.task {
            Task::Smoothie => 0,
            Task::TransferCube => {
                let right = has(g.item, g.right_finger);
                let left = has(g.item, g.left_finger);
                let table = has(g.item, g.table);
                let mut r = 0;
                if right {
                    r = 1;
                }
                if right && !table {
                    r = 2;
                }
                if left {
                    r = 3;
                }
                if left && !table {
                    r = 4;
                }
                r
            }
            Task::Insertion => {
                let right = has(g.item, g.right_finger);
                let left = g.socket.iter().any(|&s| has(s, g.left_finger));
                let peg_table = has(g.item, g.table);
                let socket_table = g.socket.iter().any(|&s| has(s, g.table));
                let peg_socket = g.socket.iter().any(|&s| has(g.item, s));
                let pin = has(g.item, g.pin);
                let mut r = 0;
                if left && right {
                    r = 1;
                }
                if left && right && !peg_table && !socket_table {
                    r = 2;
                }
                if peg_socket && !peg_table && !socket_table {
                    r = 3;
                }
                if pin {
                    r = 4;
                }
                r
            }
        }
    }

    /// The joints' ranges from the model, in ALOHA order: the arms' in
    /// radians, each gripper's its left finger's, normalised.
    pub fn joint_ranges(&self) -> [(f64, f64); DOF] {
        let m = self.model().ffi();
        let mut out = [(0.0, 0.0); DOF];
        let range_of_qpos = |adr: usize| -> (f64, f64) {
            let j = (0..m.njnt as usize)
                .find(|&j| unsafe { *m.jnt_qposadr.add(j) } as usize == adr)
                .expect("every address came from a joint");
            unsafe { (*m.jnt_range.add(2 * j), *m.jnt_range.add(2 * j + 1)) }
        };
        for a in 0..2 {
            for j in 0..6 {
                out[7 * a + j] = range_of_qpos(self.arm_qpos[6 * a + j]);
            }
            let (lo, hi) = range_of_qpos(self.finger_qpos[a][0]);
            out[7 * a + 6] = (normalize_gripper(lo), normalize_gripper(hi));
        }
        out
    }

    /// The simulation's full state (qpos, qvel, act, mocap), for the cameras.
    pub fn snapshot(&self) -> Snapshot {
        let d = &self.data;
        Snapshot {
            time: d.ffi().time,
            qpos: d.qpos().to_vec(),
            qvel: d.qvel().to_vec(),
            act: d.act().to_vec(),
            mocap_pos: d.mocap_pos().concat(),
            mocap_quat: d.mocap_quat().concat(),
        }
    }
}

/// What a camera needs of the state to draw it.
#[derive(Debug, Clone)]
pub struct Snapshot {
    pub time: f64,
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
    pub act: Vec<f64>,
    pub mocap_pos: Vec<f64>,
    pub mocap_quat: Vec<f64>,
}

/// mjtWarning's names, in its order.
const WARNINGS: [&str; 7] = [
    "inertia",
    "contactfull",
    "cnstrfull",
    "badqpos",
    "badqvel",
    "badqacc",
    "badctrl",
];
