//! A template plugin: copy this crate to start your own (see docs/plugins.md).
//! It provides a condition checker that reads pixels (does a camera's image change
//! across the action?) and a policy that holds the robot still for a while.

use moa_plugin_api::abi_stable::std_types::RVec;
use moa_plugin_api::*;
use serde::Deserialize;

/// Reads the instance's config table; unknown keys are refused by name.
fn config<T: serde::de::DeserializeOwned + Default>(setup: &Setup) -> Result<T, PluginError> {
    if setup.config_json.trim().is_empty() {
        return Ok(T::default());
    }
    serde_json::from_str(&setup.config_json)
        .map_err(|e| PluginError::invalid_config(format!("[{}]: {e}", setup.instance)))
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct CheckerConfig {
    /// The camera to compare.
    camera: String,
    /// Mean absolute pixel difference (0..255) above which the scene "changed".
    threshold: f64,
}

impl Default for CheckerConfig {
    fn default() -> Self {
        CheckerConfig {
            camera: "cam_high".into(),
            threshold: 0.5,
        }
    }
}

/// Holds when the chosen camera's image changed across the last action.
pub struct SceneChanged {
    c: CheckerConfig,
}

impl Checker for SceneChanged {
    fn check(&mut self, req: &CheckRequest) -> Result<CheckReply, PluginError> {
        let (Some(a), Some(b)) = (
            req.before.image(&self.c.camera),
            req.after.image(&self.c.camera),
        ) else {
            return Ok(CheckReply {
                verdict: Verdict::Uncertain,
                reason: format!("no image from camera '{}'", self.c.camera).into(),
            });
        };
        if a.data.len() != b.data.len() || a.data.is_empty() {
            return Ok(CheckReply {
                verdict: Verdict::Uncertain,
                reason: "the before and after images differ in size".into(),
            });
        }
        let diff: f64 = a
            .data
            .iter()
            .zip(b.data.iter())
            .map(|(x, y)| (*x as f64 - *y as f64).abs())
            .sum::<f64>()
            / a.data.len() as f64;
        let changed = diff > self.c.threshold;
        Ok(CheckReply {
            verdict: if changed {
                Verdict::Holds
            } else {
                Verdict::DoesNotHold
            },
            reason: format!(
                "mean pixel change {diff:.2} (threshold {})",
                self.c.threshold
            )
            .into(),
        })
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct PolicyConfig {
    /// How long to hold still, in seconds.
    hold_s: f64,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        PolicyConfig { hold_s: 1.0 }
    }
}

/// Sends the joint positions it first observed back as targets until `hold_s`
/// has passed. (Echoing each new observation instead would let an arm that
/// sags under gravity sag a little further every period.)
pub struct HoldStill {
    c: PolicyConfig,
    /// When the hold started, and the pose it holds.
    started: Option<(f64, Vec<f64>)>,
}

impl Policy for HoldStill {
    fn start(&mut self, _request: &ActionRequest) -> Result<(), PluginError> {
        self.started = None;
        Ok(())
    }

    fn step(&mut self, request: &StepRequest) -> Result<ActionChunk, PluginError> {
        let obs = &request.observation;
        let (t0, pose) = self
            .started
            .get_or_insert_with(|| (obs.timestamp_s, obs.joints.to_vec()));
        Ok(ActionChunk {
            horizon: 1,
            dof: pose.len() as u32,
            targets: RVec::from(pose.clone()),
            done: obs.timestamp_s - *t0 >= self.c.hold_s,
        })
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        Ok(())
    }
}

moa_plugin_api::export_plugin! {
    name: "template",
    description: "template: a pixel-change condition checker and a hold-still policy",
    config_example: r#"[checker]
plugin = "template"
config = { camera = "cam_high", threshold = 0.5 }"#,
    policy: |s: &Setup, _h: Host| config(s).map(|c| HoldStill { c, started: None }),
    checker: |s: &Setup, _h: Host| config(s).map(|c| SceneChanged { c }),
}

#[cfg(test)]
mod tests {
    use super::*;
    use moa_plugin_api::testing;

    #[test]
    fn a_changed_image_holds_and_an_unchanged_one_does_not() {
        let mut c = SceneChanged {
            c: CheckerConfig::default(),
        };
        let info = testing::aloha();
        let before = testing::observation(&info);
        let mut after = testing::observation(&info);
        after.images[0].data.iter_mut().for_each(|b| *b = 20);
        let changed = c
            .check(&testing::check_request("IsMoved", before.clone(), after))
            .unwrap();
        assert_eq!(changed.verdict, Verdict::Holds);
        let same = c
            .check(&testing::check_request("IsMoved", before.clone(), before))
            .unwrap();
        assert_eq!(same.verdict, Verdict::DoesNotHold);
    }

    #[test]
    fn hold_still_holds_the_first_pose_until_its_time_is_up() {
        let mut p = HoldStill {
            c: PolicyConfig { hold_s: 0.5 },
            started: None,
        };
        let mut obs = testing::observation(&testing::aloha());
        obs.timestamp_s = 2.0;
        obs.joints[0] = 0.5;
        let first = p.step(&testing::step_request(obs.clone(), 0)).unwrap();
        assert_eq!(first.targets.as_slice(), obs.joints.as_slice());
        assert!(!first.done);
        let held = obs.joints.to_vec();
        // The arm sagged a little: the target stays where it started.
        obs.joints[0] = 0.49;
        obs.timestamp_s = 2.3;
        let second = p.step(&testing::step_request(obs.clone(), 15)).unwrap();
        assert_eq!(second.targets.as_slice(), held.as_slice());
        assert!(!second.done);
        obs.timestamp_s = 2.6;
        assert!(p.step(&testing::step_request(obs, 30)).unwrap().done);
    }
}
