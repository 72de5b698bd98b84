//! The state checker: judges a condition from the simulated state the robot
//! publishes (`sim_state_json`, [`Scene`]) before and after the last action:
//! the smoothie's conditions on the tabletop (a piece inside the jar's
//! volume, the lid seated on the rim, the switch's travel) and gym-aloha's
//! two tasks' success (its reward at 4).

use crate::tabletop::{Scene, FRUITS, SWITCH_OFF, SWITCH_ON};
use moa_plugin_api::{CheckReply, CheckRequest, Checker, Host, PluginError, Setup, Verdict};
use serde::Deserialize;

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {}

pub struct StateChecker;

pub const PREDICATES: [&str; 11] = [
    "IsStrawberryAvailable",
    "IsBananaAvailable",
    "IsKiwiAvailable",
    "IsStrawberryInBlender",
    "IsBananaInBlender",
    "IsKiwiInBlender",
    "IsBlenderLidClosed",
    "IsBlenderOn",
    "IsBlenderOff",
    "IsCubeTransferred",
    "IsPegInserted",
];

impl StateChecker {
    pub fn new(setup: &Setup, _host: Host) -> Result<StateChecker, PluginError> {
        let _: Config = crate::parse_config(setup)?;
        Ok(StateChecker)
    }
}

/// `IsKiwiAvailable` → kiwi, for a suffix.
fn fruit_of(id: &str, suffix: &str) -> Option<&'static str> {
    let name = id.strip_prefix("Is")?.strip_suffix(suffix)?.to_lowercase();
    FRUITS.iter().copied().find(|f| *f == name)
}

/// The predicate's truth in `after` (and `before`), with a reason.
pub fn judge(
    id: &str,
    before: &Scene,
    after: &Scene,
    action_between: bool,
) -> Result<(bool, String), String> {
    if let Some(fruit) = fruit_of(id, "Available") {
        after.blender()?;
        let n = after.count_on_counter(fruit);
        return Ok((n > 0, format!("{n} {fruit} piece(s) on the counter")));
    }
    if let Some(fruit) = fruit_of(id, "InBlender") {
        after.blender()?;
        let (b, a) = (before.count_in_jar(fruit), after.count_in_jar(fruit));
        // After an action: did it add one? Before any: is there one?
        return Ok(if action_between {
            let mut reason = format!("{fruit} pieces in the jar: {b} before, {a} after");
            if a <= b {
                reason += &format!("; {}", where_it_went(fruit, before, after));
            }
            (a > b, reason)
        } else {
            (a > 0, format!("{a} {fruit} piece(s) in the jar"))
        });
    }
    match id {
        "IsBlenderLidClosed" => after.lid_closed(),
        "IsBlenderOn" | "IsBlenderOff" => {
            let travel = after.switch_travel()?;
            let holds = if id == "IsBlenderOn" {
                travel >= SWITCH_ON
            } else {
                travel <= SWITCH_OFF
            };
            Ok((
                holds,
                format!(
                    "the switch is at {:.0}% of its travel (on from {:.0}%, off up to {:.0}%)",
                    travel * 100.0,
                    SWITCH_ON * 100.0,
                    SWITCH_OFF * 100.0
                ),
            ))
        }
        "IsCubeTransferred" | "IsPegInserted" => {
            let task = if id == "IsCubeTransferred" {
                "transfer_cube"
            } else {
                "insertion"
            };
            if after.task != task {
                return Err(format!(
                    "{id} is gym-aloha's {task} task's success; the scene is the {} task",
                    after.task
                ));
            }
            // An episode succeeds when its reward reached 4 at some step
            // (gym-aloha ends it there; ACT and LeRobot count it so).
            let (reward, best) = (after.reward.unwrap_or(0), after.max_reward.unwrap_or(0));
            Ok((
                best >= crate::rig::Task::MAX_REWARD,
                format!(
                    "gym-aloha's reward is {reward}, {best} at best since the start (success at 4)"
                ),
            ))
        }
        other => Err(format!(
            "no state predicate '{other}'; mujoco-aloha knows {}",
            PREDICATES.join(", ")
        )),
    }
}

/// What became of the piece of `fruit` the last action moved most: none
/// moved (the grasp missed), or where it lies now.
pub fn where_it_went(fruit: &str, before: &Scene, after: &Scene) -> String {
    let moved = after
        .pieces(fruit)
        .filter_map(|(name, p)| {
            let q = before.objects.get(name)?;
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            Some((name, *p, d))
        })
        .max_by(|a, b| a.2.total_cmp(&b.2));
    let Some((name, p, d)) = moved.filter(|m| m.2 >= 0.01) else {
        return format!("no {fruit} piece moved (the grasp missed)");
    };
    let (Some(b), Some(c)) = (&after.blender, &after.counter) else {
        return format!("{name} moved {:.0} cm", d * 100.0);
    };
    let axis = ((p[0] - b.jar_center[0]).powi(2) + (p[1] - b.jar_center[1]).powi(2)).sqrt();
    let tips = [after.fingertips.left, after.fingertips.right];
    let near_tip = tips.iter().any(|t| {
        ((p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2) + (p[2] - t[2]).powi(2)).sqrt() < 0.03
    });
    let at = format!("({:.3}, {:.3}, {:.3})", p[0], p[1], p[2]);
    if after.in_jar(&p) {
        format!("{name} is in the jar")
    } else if near_tip {
        format!("{name} is still in a gripper, at {at}")
    } else if p[2] < c.z - 0.05 {
        format!("{name} fell off the table, to {at}")
    } else if after.on_counter(&p) {
        if axis < 0.15 {
            format!("{name} was dropped beside the jar: it lies on the counter {:.0} cm from the jar's axis, at {at}", axis * 100.0)
        } else {
            format!(
                "{name} was moved {:.0} cm on the counter, to {at}",
                d * 100.0
            )
        }
    } else {
        format!(
            "{name} rests outside the jar, {:.0} cm from its axis, at {at}",
            axis * 100.0
        )
    }
}

impl Checker for StateChecker {
    fn supports(&self, predicate_id: &str) -> Result<(), PluginError> {
        if PREDICATES.contains(&predicate_id) {
            Ok(())
        } else {
            Err(PluginError::invalid_input(format!(
                "no state predicate for '{predicate_id}'"
            )))
        }
    }

    fn check(&mut self, req: &CheckRequest) -> Result<CheckReply, PluginError> {
        let read = |json: &str, which: &str| -> Result<Scene, String> {
            if json.is_empty() {
                return Err(format!(
                    "the {which} observation carries no simulated state (is the robot mujoco-aloha?)"
                ));
            }
            Scene::parse(json).map_err(|e| format!("the {which} observation: {e}"))
        };
        let scenes = read(&req.before.sim_state_json, "before")
            .and_then(|b| Ok((b, read(&req.after.sim_state_json, "after")?)));
        let (before, after) = match scenes {
            Ok(s) => s,
            Err(reason) => {
                return Ok(CheckReply {
                    verdict: Verdict::Uncertain,
                    reason: reason.into(),
                })
            }
        };
        let id = req.predicate_id.as_str();
        let (holds, reason) = judge(id, &before, &after, req.action_between)
            .map_err(|e| PluginError::invalid_input(format!("{id}: {e}")))?;
        Ok(CheckReply {
            verdict: if holds {
                Verdict::Holds
            } else {
                Verdict::DoesNotHold
            },
            reason: reason.into(),
        })
    }
}
