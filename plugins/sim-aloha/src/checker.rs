//! The ground-truth condition checker: reads the simulator's scene from the
//! observations before and after the last action, with optional noise so that
//! a lab can rehearse an imperfect VLM.

use crate::world::{self, Scene};
use moa_plugin_api::{CheckReply, CheckRequest, Checker, Host, PluginError, Setup, Verdict};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    /// Probability that a verdict is flipped.
    #[serde(default)]
    flip_probability: f64,
    /// Probability that the checker answers "uncertain".
    #[serde(default)]
    uncertain_probability: f64,
}

pub struct GroundTruth {
    flip: f64,
    uncertain: f64,
    rng: StdRng,
}

pub const PREDICATES: [&str; 14] = [
    "IsStrawberryAvailable",
    "IsBananaAvailable",
    "IsKiwiAvailable",
    "IsStrawberryInBlender",
    "IsBananaInBlender",
    "IsKiwiInBlender",
    "IsBlenderLidClosed",
    "IsBlenderOn",
    "IsBlenderOff",
    "IsGlassOnTable",
    "IsBottleAvailable",
    "IsIngredientInShaker",
    "IsShakerClosed",
    "IsGlassFilled",
];

impl GroundTruth {
    pub fn new(setup: &Setup, _host: Host) -> Result<GroundTruth, PluginError> {
        let c: Config = crate::parse_config(setup)?;
        for (what, p) in [
            ("flip_probability", c.flip_probability),
            ("uncertain_probability", c.uncertain_probability),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(PluginError::invalid_config(format!(
                    "{what} = {p}: a probability must be in [0, 1]"
                )));
            }
        }
        Ok(GroundTruth {
            flip: c.flip_probability,
            uncertain: c.uncertain_probability,
            // Distinct from the policy's stream under the same session seed.
            rng: StdRng::seed_from_u64(setup.seed ^ 0x9e37_79b9_7f4a_7c15),
        })
    }
}

fn scene_of(json: &str, which: &str) -> Result<Scene, String> {
    if json.is_empty() {
        return Err(format!(
            "the {which} observation carries no simulator state (is the robot sim-aloha?)"
        ));
    }
    serde_json::from_str(json).map_err(|e| format!("the {which} simulator state is garbled: {e}"))
}

fn fruit_of(id: &str, suffix: &str) -> Option<&'static str> {
    let name = id.strip_prefix("Is")?.strip_suffix(suffix)?.to_lowercase();
    world::FRUITS.iter().copied().find(|f| *f == name)
}

/// The predicate's truth, with a reason.
fn judge(req: &CheckRequest, before: &Scene, after: &Scene) -> Result<(bool, String), PluginError> {
    let id = req.predicate_id.as_str();
    let port = |name: &str| {
        req.ports
            .iter()
            .find(|p| p.0.as_str() == name)
            .map(|p| p.1.to_string())
            .ok_or_else(|| {
                PluginError::invalid_input(format!("{id} needs its `{name}` input port"))
            })
    };
    if let Some(fruit) = fruit_of(id, "Available") {
        let n = after.on_table(fruit);
        return Ok((n > 0, format!("{fruit} on the table: {n}")));
    }
    if let Some(fruit) = fruit_of(id, "InBlender") {
        let (b, a) = (before.in_blender(fruit), after.in_blender(fruit));
        // After an action: did it add one? Otherwise: is there any?
        return Ok(if req.action_between {
            (
                a > b,
                format!("{fruit} in the blender: {b} before, {a} after"),
            )
        } else {
            (a > 0, format!("{fruit} in the blender: {a}"))
        });
    }
    let flag = |v: bool, yes: &str, no: &str| Ok((v, if v { yes } else { no }.to_string()));
    match id {
        "IsBlenderLidClosed" => flag(after.lid_closed, "the lid is on", "the lid is off"),
        "IsBlenderOn" => flag(after.blender_on, "the blender runs", "the blender is off"),
        "IsBlenderOff" => flag(!after.blender_on, "the blender is off", "the blender runs"),
        "IsGlassOnTable" => flag(after.glass_on_table, "a glass is on the table", "no glass"),
        "IsShakerClosed" => flag(
            after.shaker_closed,
            "the shaker is closed",
            "the shaker is open",
        ),
        "IsGlassFilled" => {
            let ml = after.glass_ml;
            Ok((ml > 0.0, format!("{ml:.0} ml in the glass")))
        }
        "IsBottleAvailable" => {
            let bottle = port("bottle")?;
            let left = after.bottles.get(&bottle).copied().unwrap_or(0.0);
            Ok((left > 0.0, format!("{left:.0} ml of {bottle} left")))
        }
        "IsIngredientInShaker" => {
            let bottle = port("bottle")?;
            let (b, a) = (before.in_shaker(&bottle), after.in_shaker(&bottle));
            Ok(if req.action_between {
                (
                    a > b,
                    format!("{bottle} in the shaker: {b:.0} ml before, {a:.0} ml after"),
                )
            } else {
                (a > 0.0, format!("{a:.0} ml of {bottle} in the shaker"))
            })
        }
        other => Err(PluginError::invalid_input(format!(
            "no ground truth for '{other}'; sim-aloha knows {}",
            PREDICATES.join(", ")
        ))),
    }
}

impl Checker for GroundTruth {
    fn supports(&self, predicate_id: &str) -> Result<(), PluginError> {
        if PREDICATES.contains(&predicate_id) {
            Ok(())
        } else {
            Err(PluginError::invalid_input(format!(
                "no ground truth for '{predicate_id}'"
            )))
        }
    }

    fn check(&mut self, req: &CheckRequest) -> Result<CheckReply, PluginError> {
        let scenes = scene_of(&req.before.sim_state_json, "before")
            .and_then(|b| Ok((b, scene_of(&req.after.sim_state_json, "after")?)));
        let (before, after) = match scenes {
            Ok(s) => s,
            Err(reason) => {
                return Ok(CheckReply {
                    verdict: Verdict::Uncertain,
                    reason: reason.into(),
                })
            }
        };
        let (holds, reason) = judge(req, &before, &after)?;
        // Draw both every time so that noise settings do not shift each other.
        let (u, f): (f64, f64) = (self.rng.gen(), self.rng.gen());
        let (verdict, reason) = if u < self.uncertain {
            (Verdict::Uncertain, format!("noise: uncertain ({reason})"))
        } else if f < self.flip {
            (
                if holds {
                    Verdict::DoesNotHold
                } else {
                    Verdict::Holds
                },
                format!("noise: flipped ({reason})"),
            )
        } else {
            (
                if holds {
                    Verdict::Holds
                } else {
                    Verdict::DoesNotHold
                },
                reason,
            )
        };
        Ok(CheckReply {
            verdict,
            reason: reason.into(),
        })
    }
}
