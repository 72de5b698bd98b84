//! The simulated skill policy backend: an action node's ID names a skill that moves
//! the joints along keyframes for a few seconds and changes the scene as it goes,
//! succeeding with a per-skill probability (a failed attempt misses its grasp or
//! its push and leaves the scene as it was). Defaults are the per-action success
//! rates of the best policies in the paper's Table IV.

use crate::robot::{DOF, HOME};
use crate::world::{self, SharedScene};
use moa_plugin_api::abi_stable::std_types::RVec;
use moa_plugin_api::{ActionChunk, ActionRequest, Host, PluginError, Policy, Setup, StepRequest};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Deserialize;
use std::collections::BTreeMap;

/// Per-attempt success probability when neither config nor params say otherwise.
pub const DEFAULT_SUCCESS: [(&str, f64); 6] = [
    ("PutOneStrawberryInBlender", 0.3),
    ("PutOneBananaInBlender", 0.6),
    ("PutOneKiwiInBlender", 0.6),
    ("CloseBlenderLid", 0.7),
    ("SwitchBlenderOn", 1.0),
    ("SwitchBlenderOff", 1.0),
];

#[derive(Debug, Clone, PartialEq)]
enum Effect {
    Grasp { arm: usize, fruit: String },
    ReleaseIntoBlender { arm: usize },
    CloseLid,
    Switch(bool),
    Pour { bottle: String, ml: f64 },
    CloseShaker,
    Shake,
    PourIntoGlass,
    Serve,
}

struct Skill {
    /// (time s, joint targets); linear in between, held after the last.
    keyframes: Vec<(f64, [f64; DOF])>,
    /// Effects in time order, applied only when the attempt succeeds.
    effects: Vec<(f64, Effect)>,
}

impl Skill {
    fn duration(&self) -> f64 {
        self.keyframes.last().map(|k| k.0).unwrap_or(0.0)
    }

    fn pose_at(&self, t: f64) -> [f64; DOF] {
        let k = &self.keyframes;
        let i = k.partition_point(|(kt, _)| *kt <= t);
        if i == 0 {
            return k[0].1;
        }
        if i == k.len() {
            return k[i - 1].1;
        }
        let (t0, a) = k[i - 1];
        let (t1, b) = k[i];
        let s = (t - t0) / (t1 - t0);
        let mut out = [0.0; DOF];
        for j in 0..DOF {
            out[j] = a[j] + s * (b[j] - a[j]);
        }
        out
    }
}

/// One arm moved to (waist, shoulder, elbow, gripper), the other at home.
fn pose(arm: usize, waist: f64, shoulder: f64, elbow: f64, gripper: f64) -> [f64; DOF] {
    let mut q = HOME;
    let o = arm * 7;
    q[o] = waist;
    q[o + 1] = shoulder;
    q[o + 2] = elbow;
    q[o + 6] = gripper;
    q
}

const LEFT: usize = 0;
const RIGHT: usize = 1;

/// Pick from the table, place in the jar: reach, grasp, carry, release, home.
fn pick_and_place(arm: usize, fruit_waist: f64, fruit: &str) -> Skill {
    let jar_waist = if arm == LEFT { 0.7 } else { -0.7 };
    Skill {
        keyframes: vec![
            (0.0, HOME),
            (0.8, pose(arm, fruit_waist, 0.2, 0.6, 1.0)),
            (1.2, pose(arm, fruit_waist, 0.35, 0.5, 0.0)),
            (2.2, pose(arm, jar_waist, 0.0, 0.8, 0.0)),
            (2.6, pose(arm, jar_waist, 0.0, 0.8, 1.0)),
            (3.0, HOME),
        ],
        effects: vec![
            (
                1.2,
                Effect::Grasp {
                    arm,
                    fruit: fruit.into(),
                },
            ),
            (2.6, Effect::ReleaseIntoBlender { arm }),
        ],
    }
}

/// Reach a point, do something there, come back.
fn press(arm: usize, waist: f64, duration: f64, effect: Effect) -> Skill {
    Skill {
        keyframes: vec![
            (0.0, HOME),
            (duration * 0.45, pose(arm, waist, 0.3, 0.4, 0.0)),
            (duration * 0.6, pose(arm, waist, 0.4, 0.35, 0.0)),
            (duration, HOME),
        ],
        effects: vec![(duration * 0.6, effect)],
    }
}

/// The speeds of the simulated blender's switch (the optional `speed` port).
pub const BLENDER_SPEEDS: [&str; 3] = ["low", "medium", "high"];

fn skill_for(id: &str, ports: &BTreeMap<String, String>) -> Result<Skill, PluginError> {
    let port = |name: &str| {
        ports.get(name).cloned().ok_or_else(|| {
            PluginError::invalid_input(format!("{id} needs its `{name}` input port"))
        })
    };
    Ok(match id {
        "PutOneStrawberryInBlender" => pick_and_place(LEFT, 0.1, "strawberry"),
        "PutOneBananaInBlender" => pick_and_place(LEFT, -0.35, "banana"),
        "PutOneKiwiInBlender" => pick_and_place(RIGHT, 0.3, "kiwi"),
        "CloseBlenderLid" => press(LEFT, 0.7, 2.5, Effect::CloseLid),
        "SwitchBlenderOn" => {
            // The speed is the operator's preference; the simulated blender runs
            // the same at every speed, but a speed it does not have is refused.
            if let Some(speed) = ports.get("speed") {
                if !BLENDER_SPEEDS.contains(&speed.as_str()) {
                    return Err(PluginError::invalid_input(format!(
                        "SwitchBlenderOn: the blender has no speed '{speed}' (it has {})",
                        BLENDER_SPEEDS.join(", ")
                    )));
                }
            }
            press(RIGHT, -0.9, 1.5, Effect::Switch(true))
        }
        "SwitchBlenderOff" => press(RIGHT, -0.9, 1.5, Effect::Switch(false)),
        "PourFromBottle" => {
            let bottle = port("bottle")?;
            if !world::BOTTLES.contains(&bottle.as_str()) {
                return Err(PluginError::invalid_input(format!(
                    "PourFromBottle: no bottle '{bottle}' on the table (there are {})",
                    world::BOTTLES.join(", ")
                )));
            }
            let ml: f64 = port("amount_ml")?.trim().parse().map_err(|_| {
                PluginError::invalid_input("PourFromBottle: amount_ml is not a number")
            })?;
            press(LEFT, -0.6, 3.0, Effect::Pour { bottle, ml })
        }
        "CloseShaker" => press(RIGHT, 0.5, 2.0, Effect::CloseShaker),
        "ShakeShaker" => press(RIGHT, 0.5, 1.5, Effect::Shake),
        "PourShakerIntoGlass" => press(RIGHT, 0.2, 3.0, Effect::PourIntoGlass),
        "ServeGlass" => press(RIGHT, 0.0, 2.0, Effect::Serve),
        other => {
            return Err(PluginError::invalid_input(format!(
                "sim-aloha has no skill for '{other}'; it knows {}",
                SKILLS.join(", ")
            )))
        }
    })
}

pub const SKILLS: [&str; 11] = [
    "PutOneStrawberryInBlender",
    "PutOneBananaInBlender",
    "PutOneKiwiInBlender",
    "CloseBlenderLid",
    "SwitchBlenderOn",
    "SwitchBlenderOff",
    "PourFromBottle",
    "CloseShaker",
    "ShakeShaker",
    "PourShakerIntoGlass",
    "ServeGlass",
];

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    #[serde(default = "crate::robot::default_world")]
    world: String,
    /// Rows per chunk.
    #[serde(default = "default_horizon")]
    horizon: u32,
    /// Per-skill success probabilities, over the defaults.
    #[serde(default)]
    success: BTreeMap<String, f64>,
}

fn default_horizon() -> u32 {
    10
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// This binding's success probability, over config and defaults.
    success: Option<f64>,
}

struct Running {
    id: String,
    skill: Skill,
    succeeds: bool,
    rate_hz: f64,
    /// Control steps issued so far.
    k: u64,
    applied: usize,
}

pub struct SkillPolicy {
    run: String,
    world: String,
    horizon: u32,
    success: BTreeMap<String, f64>,
    rng: StdRng,
    running: Option<Running>,
    host: Host,
}

fn check_probability(what: &str, p: f64) -> Result<f64, PluginError> {
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(PluginError::invalid_config(format!(
            "{what} = {p}: a probability must be in [0, 1]"
        )))
    }
}

impl SkillPolicy {
    pub fn new(setup: &Setup, host: Host) -> Result<SkillPolicy, PluginError> {
        let c: Config = crate::parse_config(setup)?;
        if c.horizon == 0 {
            return Err(PluginError::invalid_config("horizon must be at least 1"));
        }
        let mut success: BTreeMap<String, f64> = DEFAULT_SUCCESS
            .iter()
            .map(|(k, v)| (k.to_string(), *v))
            .collect();
        for (k, p) in c.success {
            if !SKILLS.contains(&k.as_str()) {
                return Err(PluginError::invalid_config(format!(
                    "success.{k}: no such skill (skills: {})",
                    SKILLS.join(", ")
                )));
            }
            success.insert(k.clone(), check_probability(&format!("success.{k}"), p)?);
        }
        Ok(SkillPolicy {
            run: setup.run.to_string(),
            world: c.world,
            horizon: c.horizon,
            success,
            rng: StdRng::seed_from_u64(setup.seed),
            running: None,
            host,
        })
    }

    fn scene(&self) -> Result<SharedScene, PluginError> {
        world::lookup(&self.run, &self.world).ok_or_else(|| {
            PluginError::backend(format!(
                "no sim-aloha world '{}': the session's robot must be sim-aloha with the same `world`",
                self.world
            ))
        })
    }

    fn apply(&self, effect: &Effect) -> Result<(), PluginError> {
        let scene = self.scene()?;
        let mut s = world::lock(&scene);
        match effect {
            Effect::Grasp { arm, fruit } => {
                let n = s.table.entry(fruit.clone()).or_insert(0);
                if *n > 0 {
                    *n -= 1;
                    s.held[*arm] = Some(fruit.clone());
                }
            }
            Effect::ReleaseIntoBlender { arm } => {
                if let Some(fruit) = s.held[*arm].take() {
                    *s.blender.entry(fruit).or_insert(0) += 1;
                }
            }
            Effect::CloseLid => s.lid_closed = true,
            Effect::Switch(on) => s.blender_on = *on,
            Effect::Pour { bottle, ml } => {
                let left = s.bottles.get(bottle).copied().unwrap_or(0.0);
                let poured = ml.min(left);
                s.bottles.insert(bottle.clone(), left - poured);
                *s.shaker.entry(bottle.clone()).or_insert(0.0) += poured;
            }
            Effect::CloseShaker => s.shaker_closed = true,
            Effect::Shake => {
                if s.shaker_closed {
                    s.shakes += 1;
                }
            }
            Effect::PourIntoGlass => {
                if s.glass_on_table {
                    let total: f64 = s.shaker.values().sum();
                    s.glass_ml += total;
                    s.shaker.clear();
                }
            }
            Effect::Serve => {
                if s.glass_ml > 0.0 {
                    s.served = true;
                }
            }
        }
        Ok(())
    }
}

impl Policy for SkillPolicy {
    fn supports(&self, action_id: &str) -> Result<(), PluginError> {
        if SKILLS.contains(&action_id) {
            Ok(())
        } else {
            Err(PluginError::invalid_input(format!(
                "no skill for '{action_id}'"
            )))
        }
    }

    fn start(&mut self, request: &ActionRequest) -> Result<(), PluginError> {
        let ports: BTreeMap<String, String> = request
            .ports
            .iter()
            .map(|p| (p.0.to_string(), p.1.to_string()))
            .collect();
        let id = request.action_id.as_str();
        let skill = skill_for(id, &ports)?;
        let params: Params = if request.params_json.trim().is_empty() {
            Params::default()
        } else {
            serde_json::from_str(&request.params_json)
                .map_err(|e| PluginError::invalid_config(format!("params of {id}: {e}")))?
        };
        let p = match params.success {
            Some(p) => check_probability(&format!("params.success of {id}"), p)?,
            None => self.success.get(id).copied().unwrap_or(1.0),
        };
        if request.robot.dof() != DOF {
            return Err(PluginError::invalid_input(format!(
                "sim-aloha skills drive 14 joints; robot '{}' has {}",
                request.robot.name,
                request.robot.dof()
            )));
        }
        // Always draw, so one skill's probability does not shift the others' draws.
        let draw: f64 = self.rng.gen();
        self.scene()?;
        self.host.log(
            moa_plugin_api::LogLevel::Debug,
            &format!("skill {id} starts (p = {p})"),
        );
        self.running = Some(Running {
            id: id.to_string(),
            skill,
            succeeds: draw < p,
            rate_hz: request.robot.rate_hz,
            k: 0,
            applied: 0,
        });
        Ok(())
    }

    fn step(&mut self, request: &StepRequest) -> Result<ActionChunk, PluginError> {
        let horizon = self.horizon;
        let Some(r) = self.running.as_mut() else {
            return Err(PluginError::invalid_input("step() before start()"));
        };
        // The script goes on from where the robot was when the host observed it
        // (a prefetched request comes before the last chunk has played out).
        let k = request.rows_executed;
        let mut targets = Vec::with_capacity(horizon as usize * DOF);
        for i in 0..horizon as u64 {
            let t = (k + i + 1) as f64 / r.rate_hz;
            targets.extend_from_slice(&r.skill.pose_at(t));
        }
        r.k = k + horizon as u64;
        let until = r.k as f64 / r.rate_hz;
        let done = until >= r.skill.duration();
        let due: Vec<Effect> = r.skill.effects[r.applied..]
            .iter()
            .take_while(|(t, _)| *t <= until)
            .map(|(_, e)| e.clone())
            .collect();
        r.applied += due.len();
        let succeeds = r.succeeds;
        let id = r.id.clone();
        if succeeds {
            for e in &due {
                self.apply(e)?;
            }
        }
        if done {
            self.host.log(
                moa_plugin_api::LogLevel::Debug,
                &format!(
                    "skill {id} ends ({})",
                    if succeeds { "succeeded" } else { "missed" }
                ),
            );
        }
        Ok(ActionChunk {
            horizon,
            dof: DOF as u32,
            targets: RVec::from(targets),
            done,
        })
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        // A stopped pick drops what it holds back on the table.
        if self.running.take().is_some() {
            if let Ok(scene) = self.scene() {
                let mut s = world::lock(&scene);
                for arm in 0..2 {
                    if let Some(f) = s.held[arm].take() {
                        *s.table.entry(f).or_insert(0) += 1;
                    }
                }
            }
        }
        Ok(())
    }
}
