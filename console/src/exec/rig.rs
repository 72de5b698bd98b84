//! The plugin instances of one run and what the leaves share: the robot, the
//! policy and checker instances by name, the observations around the last
//! action, the events produced, and the outcome of every action attempt.

use super::bindings::ExecSettings;
use super::events::{ActionEnd, ExecEvent, InstanceState};
use super::record::Outcome;
use super::safety::{Edge, Finding, Refusal};
use crate::bt::engine::{LeafError, Status};
use crate::plugins::{CallError, InFlight, Worker};
use moa_plugin_api::abi_stable::std_types::{RResult, RVec};
use moa_plugin_api::{
    ActionChunk, CheckReply, CheckRequest, CheckerBox, Observation, PluginError, PolicyBox,
    RobotBox, RobotInfo, StepRequest,
};
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

/// Call budgets, from the session's `[exec]`.
#[derive(Debug, Clone, Copy)]
pub struct Budgets {
    pub robot: Duration,
    pub policy: Duration,
    pub checker: Duration,
}

impl From<&ExecSettings> for Budgets {
    fn from(e: &ExecSettings) -> Self {
        Budgets {
            robot: Duration::from_secs_f64(e.robot_call_s),
            policy: Duration::from_secs_f64(e.policy_call_s),
            checker: Duration::from_secs_f64(e.checker_call_s),
        }
    }
}

/// The observations a condition is judged on.
#[derive(Debug, Clone, Default)]
pub struct Snapshot {
    pub before: Option<Observation>,
    pub after: Option<Observation>,
}

/// An action attempt waiting for its verifying condition.
#[derive(Debug, Clone)]
pub struct Pending {
    pub uid: u32,
    pub action_id: String,
    pub policy: String,
    pub status: Status,
    pub end: ActionEnd,
    pub duration_s: f64,
    pub t: f64,
}

pub struct Rig {
    pub robot: Worker<RobotBox>,
    pub robot_info: RobotInfo,
    pub policies: BTreeMap<String, Worker<PolicyBox>>,
    pub checkers: BTreeMap<String, Worker<CheckerBox>>,
    pub budgets: Budgets,
    pub snapshot: Snapshot,
    /// (uid of the leaf that produced it, time, order, event), in order.
    pub events: Vec<(u32, f64, u64, ExecEvent)>,
    /// Where plugins' events wait during the run; its counter orders both kinds.
    pub plugin_events: Arc<crate::plugins::PluginEvents>,
    pub pending: Option<Pending>,
    pub outcomes: Vec<Outcome>,
    /// The action whose control loop is running, if any.
    pub running_action: Option<u32>,
    /// The run's clock at the current tick, seconds.
    pub now_s: f64,
    pub stop_flag: Option<Arc<std::sync::atomic::AtomicBool>>,
    /// The limits every target passes before the driver (none without a
    /// platform spec).
    pub edge: Option<Edge>,
    /// The last row the driver was sent: a held robot is sent it again.
    pub last_target: Option<Vec<f64>>,
    /// When the driver last got a command, for the watchdog.
    pub fed: Arc<super::watchdog::Feed>,
    /// A monitor that shows what the robot saw and was told.
    pub tap: Option<Arc<dyn super::RobotTap>>,
    /// Plugin calls a stop abandoned in flight, so far.
    pub interrupted_calls: u64,
    /// Told at once when an action ends (the session makes it durable).
    pub step_done: Option<StepDoneHook>,
}

/// Where an action's end goes the moment it happens: (time, `STEP_DONE`).
pub type StepDoneHook = Arc<dyn Fn(f64, ExecEvent) + Send + Sync>;

/// A step asked of a policy, its answer to come.
pub type StepInFlight = InFlight<RResult<ActionChunk, PluginError>>;

/// Why `send` sent nothing.
enum Sent {
    NonFinite(Refusal),
    Robot(LeafError),
}

/// Why a row did not reach the robot.
#[derive(Debug)]
pub enum CommandError {
    /// The robot edge refused it; the robot holds.
    Refused(Refusal),
    Robot(LeafError),
}

pub type SharedRig = Arc<Mutex<Rig>>;

pub fn lock(rig: &SharedRig) -> MutexGuard<'_, Rig> {
    rig.lock().unwrap_or_else(|e| e.into_inner())
}

/// The most of a checker's reason that is kept.
const MAX_REASON: usize = 4096;

fn flatten<T>(r: Result<RResult<T, PluginError>, CallError>) -> Result<T, String> {
    match r {
        Ok(RResult::ROk(v)) => Ok(v),
        Ok(RResult::RErr(e)) => Err(moa_plugin_api::diagnostics::cut(
            &e.to_string(),
            crate::plugins::MAX_PLUGIN_TEXT,
        )
        .into_owned()),
        Err(e) => Err(e.to_string()),
    }
}

/// A preflight answer: a refusal is the plugin's reason as it wrote it.
fn support(r: Result<RResult<(), PluginError>, CallError>) -> Result<(), String> {
    match r {
        Ok(RResult::ROk(())) => Ok(()),
        Ok(RResult::RErr(e)) => Err(e.message.to_string()),
        Err(e) => Err(e.to_string()),
    }
}

impl Rig {
    pub fn emit(&mut self, uid: u32, t: f64, event: ExecEvent) {
        let seq = self.plugin_events.next_seq();
        self.events.push((uid, t, seq, event));
    }

    /// A plugin call of node `uid` failed; the node fails, the run goes on.
    pub fn fault(&mut self, uid: u32, t: f64, error: String) {
        self.emit(uid, t, ExecEvent::PluginFault { uid, error });
    }

    /// A robot that fails leaves nothing safe to do but stop: the run ends with
    /// an error naming the node.
    pub fn observe(&mut self) -> Result<Observation, LeafError> {
        let budget = self.budgets.robot;
        let who = self.robot.who().to_string();
        let obs = flatten(self.robot.call("observe", budget, |r| r.observe()))
            .map_err(|e| LeafError::new(format!("robot observe failed: {e}")))?;
        let dof = self.robot_info.dof();
        if obs.joints.len() != dof {
            return Err(LeafError::new(format!(
                "{who} returned {} joint positions for a {dof}-joint robot",
                obs.joints.len()
            )));
        }
        if let Some(img) = obs.images.iter().find(|i| !i.is_consistent()) {
            return Err(LeafError::new(format!(
                "{who}: image '{}' has {} bytes for {}×{} {:?}",
                img.camera,
                img.data.len(),
                img.width,
                img.height,
                img.encoding
            )));
        }
        if let Some(tap) = &self.tap {
            tap.observed(self.now_s, &obs);
        }
        Ok(obs)
    }

    /// One row to the driver, through the robot edge; what it clamped comes back.
    pub fn command(&mut self, row: Vec<f64>) -> Result<Vec<Finding>, CommandError> {
        let (row, found) = match (&self.edge, &self.last_target) {
            (Some(edge), Some(last)) => edge.filter(&row, last),
            (Some(edge), None) => edge.filter(&row, &[]),
            (None, _) => Ok((row, Vec::new())),
        }
        .map_err(CommandError::Refused)?;
        self.send(row).map_err(|e| match e {
            Sent::NonFinite(r) => CommandError::Refused(r),
            Sent::Robot(e) => CommandError::Robot(e),
        })?;
        Ok(found)
    }

    /// The last target again (the robot holds where it was told to be), or,
    /// before any, where it is.
    pub fn hold(&mut self, at: &[f64]) -> Result<(), LeafError> {
        let row = self.last_target.clone().unwrap_or_else(|| at.to_vec());
        self.send(row).map_err(|e| match e {
            Sent::NonFinite(r) => LeafError::new(format!("the robot cannot hold: {r}")),
            Sent::Robot(e) => e,
        })
    }

    /// A breakpoint holds the tree: the robot is sent its last target again
    /// (keeping the watchdog fed); before any target it has not moved.
    pub fn hold_last(&mut self) {
        let Some(row) = self.last_target.clone() else {
            return;
        };
        if let Err(e) = self.send_checked(row) {
            tracing::error!("robot hold at a breakpoint failed: {e}");
            self.safe_stop();
        }
    }

    /// The one way to the driver: nothing that is not finite passes, with or
    /// without a robot edge.
    fn send(&mut self, row: Vec<f64>) -> Result<(), Sent> {
        let names = &self.robot_info.joint_names;
        super::safety::finite(&row, |i| names.get(i).map(|n| n.to_string()))
            .map_err(Sent::NonFinite)?;
        self.send_checked(row).map_err(Sent::Robot)
    }

    fn send_checked(&mut self, row: Vec<f64>) -> Result<(), LeafError> {
        let budget = self.budgets.robot;
        let kept = row.clone();
        flatten(
            self.robot
                .call("command", budget, move |r| r.command(RVec::from(row))),
        )
        .map_err(|e| LeafError::new(format!("robot command failed: {e}")))?;
        if let Some(tap) = &self.tap {
            tap.commanded(self.now_s, &kept);
        }
        self.last_target = Some(kept);
        self.fed.feed();
        Ok(())
    }

    /// Errors are logged: a stop must not fail louder than what it stops.
    pub fn safe_stop(&mut self) {
        let budget = self.budgets.robot;
        if let Err(e) = flatten(self.robot.call("safe_stop", budget, |r| r.safe_stop())) {
            tracing::error!("robot safe stop failed: {e}");
        }
    }

    fn policy(&mut self, name: &str) -> Result<&mut Worker<PolicyBox>, String> {
        self.policies
            .get_mut(name)
            .ok_or_else(|| format!("policy '{name}' is not instantiated"))
    }

    /// Plugin events emitted from now on are node `uid`'s (None: the action
    /// running, if any).
    pub fn serve(&self, uid: Option<u32>) {
        self.plugin_events.serve(uid.or(self.running_action));
    }

    pub fn policy_start(
        &mut self,
        uid: u32,
        name: &str,
        request: moa_plugin_api::ActionRequest,
    ) -> Result<(), String> {
        let budget = self.budgets.policy;
        self.serve(Some(uid));
        let r = self
            .policy(name)
            .map(|w| w.call("start", budget, move |p| p.start(request)));
        self.serve(None);
        flatten(r?)
    }

    /// Asks for a chunk for action `uid`; the policy thinks on its own thread
    /// while the loop goes on, and what it emits meanwhile is that action's.
    pub fn policy_submit(
        &mut self,
        uid: u32,
        name: &str,
        request: StepRequest,
    ) -> Result<StepInFlight, String> {
        let budget = self.budgets.policy;
        let r = self.policy(name)?.submit("step", budget, move |p| {
            crate::plugins::PluginEvents::serving_call(Some(uid), || p.step(&request))
        });
        self.note_lost(name, "policy", &r);
        r.map_err(|e| e.to_string())
    }

    /// The chunk asked for, when it has come (`wait`: wait for it); checked
    /// by the host's chunk rule.
    pub fn policy_collect(
        &mut self,
        uid: u32,
        name: &str,
        asked: &mut Option<StepInFlight>,
        wait: bool,
    ) -> Result<Option<ActionChunk>, String> {
        let dof = self.robot_info.dof();
        let Some(f) = asked.take() else {
            return Ok(None);
        };
        let r = if wait {
            self.serve(Some(uid));
            let r = self.policy(name).map(|w| w.wait(f));
            self.serve(None);
            r?
        } else {
            let worker = self.policy(name)?;
            match worker.poll(&f) {
                None => {
                    *asked = Some(f);
                    return Ok(None);
                }
                Some(r) => r,
            }
        };
        self.note_lost(name, "policy", &r);
        let chunk = flatten(r)?;
        validate_chunk(&chunk, dof)?;
        Ok(Some(chunk))
    }

    /// The preflight question: can policy `name` run `action_id`?
    pub fn policy_supports(&mut self, name: &str, action_id: &str) -> Result<(), String> {
        let budget = self.budgets.policy;
        let id = action_id.to_string();
        let r = self
            .policy(name)?
            .call("supports", budget, move |p| p.supports(id.as_str().into()));
        support(r)
    }

    /// Can checker `name` judge `predicate_id`?
    pub fn checker_supports(&mut self, name: &str, predicate_id: &str) -> Result<(), String> {
        let budget = self.budgets.checker;
        let id = predicate_id.to_string();
        let r = self
            .checkers
            .get_mut(name)
            .ok_or_else(|| format!("checker '{name}' is not instantiated"))?
            .call("supports", budget, move |c| c.supports(id.as_str().into()));
        support(r)
    }

    pub fn policy_stop(&mut self, uid: u32, name: &str) -> Result<(), String> {
        let budget = self.budgets.policy;
        self.serve(Some(uid));
        let r = self
            .policy(name)
            .map(|w| w.call("stop", budget, |p| p.stop()));
        self.serve(None);
        flatten(r?)
    }

    pub fn check(
        &mut self,
        uid: u32,
        name: &str,
        request: CheckRequest,
    ) -> Result<CheckReply, String> {
        let budget = self.budgets.checker;
        self.serve(Some(uid));
        let r = self
            .checkers
            .get_mut(name)
            .ok_or_else(|| format!("checker '{name}' is not instantiated"))
            .map(|c| c.call("check", budget, move |c| c.check(request)));
        self.serve(None);
        let r = r?;
        self.note_lost(name, "checker", &r);
        let mut reply = flatten(r)?;
        // A VLM's reason is a sentence; 15 MB of it is not shown or stored whole.
        if reply.reason.len() > MAX_REASON {
            reply.reason = moa_plugin_api::diagnostics::cut(&reply.reason, MAX_REASON)
                .into_owned()
                .into();
        }
        Ok(reply)
    }

    /// An operator stop was asked for: leaves start nothing new.
    pub fn stopping(&self) -> bool {
        self.stop_flag
            .as_ref()
            .is_some_and(|f| f.load(std::sync::atomic::Ordering::SeqCst))
    }

    /// A call that abandoned its instance is reported once, as a PLUGIN_STATUS.
    fn note_lost<T>(&mut self, instance: &str, kind: &str, r: &Result<T, CallError>) {
        // A policy's step a stop abandoned leaves its action neither done nor
        // failed: the tick it happened in is not checkpointed. (A checker's
        // abandoned call gives no verdict at all: see `CheckerLeaf`.)
        if kind == "policy" && matches!(r, Err(CallError::Interrupted { .. })) {
            self.interrupted_calls += 1;
        }
        let (state, reason) = match r {
            Err(e @ (CallError::Timeout { .. } | CallError::Interrupted { .. })) => {
                (InstanceState::Abandoned, e.to_string())
            }
            Err(e @ CallError::Gone { .. }) => (InstanceState::Gone, e.to_string()),
            _ => return,
        };
        let worker = match kind {
            "policy" => self.policies.get(instance).map(|w| w.who().to_string()),
            _ => self.checkers.get(instance).map(|w| w.who().to_string()),
        };
        let plugin = worker
            .as_deref()
            .and_then(|w| w.strip_prefix("plugin "))
            .and_then(|w| w.split(' ').next())
            .unwrap_or_default()
            .to_string();
        let uid = self.running_action.unwrap_or(0);
        let seq = self.plugin_events.next_seq();
        self.events.push((
            uid,
            self.now_s,
            seq,
            ExecEvent::PluginStatus {
                plugin,
                instance: format!("{kind} '{instance}'"),
                state,
                reason,
            },
        ));
    }

    /// Policies and checkers give up a call in flight when `flag` is set (an
    /// operator stop); the robot's calls are never interrupted, its safe stop
    /// must go through.
    pub fn set_interrupt(&mut self, flag: Arc<std::sync::atomic::AtomicBool>) {
        self.stop_flag = Some(flag.clone());
        for w in self.policies.values_mut() {
            w.set_interrupt(flag.clone());
        }
        for w in self.checkers.values_mut() {
            w.set_interrupt(flag.clone());
        }
    }

    /// Settles the pending attempt: by its verifying condition's verdict, or by
    /// its own status when no condition follows it.
    pub fn settle(&mut self, verified_by: Option<(&str, bool)>) {
        let Some(p) = self.pending.take() else {
            return;
        };
        let (success, by) = match verified_by {
            Some((cond, holds)) => (holds, Some(cond.to_string())),
            None => (p.status == Status::Success, None),
        };
        self.outcomes.push(Outcome {
            uid: p.uid,
            action_id: p.action_id,
            policy: p.policy,
            success,
            end: p.end,
            verified_by: by,
            duration_s: p.duration_s,
            t_s: p.t,
        });
    }
}

/// The host's chunk rule, shared with plugins' tests.
pub use moa_plugin_api::rules::validate_chunk;
