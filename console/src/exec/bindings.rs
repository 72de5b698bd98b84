//! What an execution is bound to: the robot, the policy and checker instances,
//! which one serves each action and condition ID, and the loop's settings. The
//! session config (`session::config`) embeds these tables as its `[robot]`,
//! `[policies]`, `[checkers]`, `[actions]`, `[conditions]` and `[exec]`; exec
//! reads nothing else of a session.

use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

/// A plugin instance: which library, and the table its constructor gets.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Instance {
    pub plugin: String,
    #[serde(default)]
    pub config: toml::Table,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionBinding {
    pub policy: Option<String>,
    /// Text for language-conditioned policies; defaults to the node's name.
    pub instruction: Option<String>,
    /// Passed to the policy's `start` as JSON.
    #[serde(default)]
    pub params: toml::Table,
    /// Execution budget of this action, seconds.
    pub budget_s: Option<f64>,
    /// How this action's chunks are played (over `[exec]`'s).
    pub execution: Option<super::chunking::Execution>,
    /// Open-loop: rows played of each chunk (openpi's `action_horizon`).
    pub action_horizon: Option<u32>,
    pub prefetch_rows: Option<u32>,
    pub ensemble_m: Option<f64>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConditionBinding {
    pub checker: Option<String>,
}

/// What an action's budget running out means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum OnBudget {
    /// The action ends (SUCCESS) and its verifying condition decides.
    #[default]
    Verify,
    /// The action FAILS.
    Fail,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExecSettings {
    /// Default execution budget of an action, seconds.
    pub budget_s: f64,
    pub on_budget: OnBudget,
    /// 0: run as fast as the plugins answer on a simulated clock; 1: real time;
    /// other values: faster or slower than real time.
    pub time_scale: f64,
    /// Longest a robot call (observe, command) may take, seconds.
    pub robot_call_s: f64,
    /// Longest a policy call (start, step, stop) may take, seconds.
    pub policy_call_s: f64,
    /// Longest a checker call may take, seconds (a VLM may be slow).
    pub checker_call_s: f64,
    /// Longest a plugin constructor may take, seconds.
    pub constructor_s: f64,
    /// Longest an expert agent may take to answer (it may call a slow model), seconds.
    pub expert_call_s: f64,
    /// Where node outcomes are appended (JSON lines); relative to the config file.
    pub record: Option<PathBuf>,
    /// Per-attempt success rates for the horizon estimate before a run (a
    /// `bt estimate --rates` file); without it `run` uses the recorded outcomes.
    pub rates: Option<PathBuf>,
    /// Nodes estimated below this are listed before a run.
    pub estimate_threshold: f64,
    /// A tree whose end-to-end estimate is below this runs only on the
    /// operator's explicit word.
    pub min_estimate: f64,
    /// How chunks are played: "open-loop" (each chunk's rows in turn) or
    /// "ensemble" (ACT's temporal ensembling).
    pub execution: super::chunking::Execution,
    /// Ask for the next chunk this many rows before it is needed, while the
    /// current one plays (0: ask when needed and wait).
    pub prefetch_rows: u32,
    /// Ensembling's weight decay m (w_i = exp(−m·i), i = 0 the oldest).
    pub ensemble_m: f64,
    /// What to do with a joint target outside the robot's limits.
    pub on_limit: super::safety::OnLimit,
    /// The platform spec whose `[[joints]]` limits and `[kinematics]` the
    /// robot edge enforces; relative to this file. Without it, the limits
    /// the robot plugin declares.
    pub platform: Option<PathBuf>,
    /// Run policies on a robot that declares no limits and has no platform
    /// spec: only NaN and infinity are refused then. Off: such a tree is
    /// refused before the robot moves.
    pub unbounded: bool,
}

impl Default for ExecSettings {
    fn default() -> Self {
        ExecSettings {
            budget_s: 20.0,
            on_budget: OnBudget::Verify,
            time_scale: 0.0,
            robot_call_s: 2.0,
            policy_call_s: 10.0,
            checker_call_s: 60.0,
            constructor_s: 60.0,
            expert_call_s: 300.0,
            record: None,
            rates: None,
            estimate_threshold: crate::bt::estimate::DEFAULT_THRESHOLD,
            min_estimate: 0.0,
            execution: super::chunking::Execution::OpenLoop,
            prefetch_rows: 0,
            ensemble_m: 0.01,
            on_limit: super::safety::OnLimit::Clamp,
            platform: None,
            unbounded: false,
        }
    }
}

impl ExecSettings {
    /// Every number in its range; the message names the key.
    pub fn check(&self) -> Result<(), Invalid> {
        let e = self;
        check_chunking("exec", None, Some(e.prefetch_rows), Some(e.ensemble_m))?;
        for (what, v) in [
            ("exec.budget_s", e.budget_s),
            ("exec.robot_call_s", e.robot_call_s),
            ("exec.policy_call_s", e.policy_call_s),
            ("exec.checker_call_s", e.checker_call_s),
            ("exec.constructor_s", e.constructor_s),
            ("exec.expert_call_s", e.expert_call_s),
        ] {
            secs(what, v)?;
        }
        if let Err(why) = super::TimeScale::new(e.time_scale) {
            return Err(format!(
                "exec.time_scale = {}: {why}",
                moa_plugin_api::diagnostics::number(e.time_scale)
            ));
        }
        for (what, v) in [
            ("exec.estimate_threshold", e.estimate_threshold),
            ("exec.min_estimate", e.min_estimate),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{what} = {v}: give a probability between 0 and 1"));
            }
        }
        Ok(())
    }
}

/// `what 'name' is not defined (the defined ones), did you mean …?`
pub fn unknown(what: &str, name: &str, known: Vec<&str>) -> Invalid {
    let hint = crate::text::did_you_mean(name, known.iter().copied());
    let list = if known.is_empty() {
        "none is defined".to_string()
    } else {
        format!("defined: {}", known.join(", "))
    };
    format!("{what} '{name}' is not defined ({list}){hint}")
}

/// The bindings of one execution, with the file they were read from (paths in
/// them are relative to its folder).
#[derive(Debug, Clone, Default)]
pub struct Bindings {
    /// Needed by `exec`; `plan` does without.
    pub robot: Option<Instance>,
    pub policies: BTreeMap<String, Instance>,
    pub checkers: BTreeMap<String, Instance>,
    pub default_policy: Option<String>,
    pub default_checker: Option<String>,
    pub actions: BTreeMap<String, ActionBinding>,
    pub conditions: BTreeMap<String, ConditionBinding>,
    pub exec: ExecSettings,
    /// Root blackboard entries set before the tree is first ticked (`[blackboard]`),
    /// for the tree's scripts and `{key}` ports.
    pub blackboard: BTreeMap<String, BlackboardValue>,
    /// Scripting enums (`[enums]`, BT.CPP's `registerScriptingEnum`): names the
    /// tree's scripts read as these numbers.
    pub enums: BTreeMap<String, i64>,
    /// Where the bindings were read from, for messages.
    pub file: String,
    /// The file's folder.
    pub base_dir: PathBuf,
}

/// A `[blackboard]` value as TOML writes it: a whole number, a real, a bool (an
/// integer 1 or 0, as BT.CPP converts a bool) or a string.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum BlackboardValue {
    Int(i64),
    Real(f64),
    Bool(bool),
    Str(String),
}

impl From<&BlackboardValue> for crate::bt::script::Value {
    fn from(v: &BlackboardValue) -> Self {
        use crate::bt::script::Value;
        match v {
            BlackboardValue::Int(i) => Value::Int(*i),
            BlackboardValue::Real(r) => Value::Real(*r),
            BlackboardValue::Bool(b) => Value::Int(i64::from(*b)),
            BlackboardValue::Str(s) => Value::Str(s.clone()),
        }
    }
}

/// A reference that names nothing, or a number out of its range, as one line
/// (the caller adds the file).
pub type Invalid = String;

impl Bindings {
    /// Checks the references between the tables and every number's range.
    pub fn check(&self) -> Result<(), Invalid> {
        let policy_names = || self.policies.keys().map(String::as_str).collect();
        let checker_names = || self.checkers.keys().map(String::as_str).collect();
        if let Some(p) = &self.default_policy {
            if !self.policies.contains_key(p) {
                return Err(unknown("default_policy: policy", p, policy_names()));
            }
        }
        if let Some(k) = &self.default_checker {
            if !self.checkers.contains_key(k) {
                return Err(unknown("default_checker: checker", k, checker_names()));
            }
        }
        for (id, b) in &self.actions {
            if let Some(p) = &b.policy {
                if !self.policies.contains_key(p) {
                    return Err(unknown(
                        &format!("actions.{id}.policy: policy"),
                        p,
                        policy_names(),
                    ));
                }
            }
            if let Some(s) = b.budget_s {
                secs(&format!("actions.{id}.budget_s"), s)?;
            }
            check_chunking(
                &format!("actions.{id}"),
                b.action_horizon,
                b.prefetch_rows,
                b.ensemble_m,
            )?;
        }
        for (id, b) in &self.conditions {
            if let Some(k) = &b.checker {
                if !self.checkers.contains_key(k) {
                    return Err(unknown(
                        &format!("conditions.{id}.checker: checker"),
                        k,
                        checker_names(),
                    ));
                }
            }
        }
        self.exec.check()
    }

    /// The policy instance and binding for an action ID.
    pub fn policy_for(&self, action_id: &str) -> Option<(&str, Option<&ActionBinding>)> {
        let binding = self.actions.get(action_id);
        let name = binding
            .and_then(|b| b.policy.as_deref())
            .or(self.default_policy.as_deref())?;
        Some((name, binding))
    }

    pub fn checker_for(&self, condition_id: &str) -> Option<&str> {
        self.conditions
            .get(condition_id)
            .and_then(|b| b.checker.as_deref())
            .or(self.default_checker.as_deref())
    }

    /// How the action's chunks are played: its binding over `[exec]`.
    pub fn chunk_plan_for(&self, action_id: &str) -> super::chunking::ChunkPlan {
        let b = self.actions.get(action_id);
        super::chunking::ChunkPlan {
            execution: b.and_then(|b| b.execution).unwrap_or(self.exec.execution),
            action_horizon: b.and_then(|b| b.action_horizon),
            prefetch_rows: b
                .and_then(|b| b.prefetch_rows)
                .unwrap_or(self.exec.prefetch_rows),
            ensemble_m: b.and_then(|b| b.ensemble_m).unwrap_or(self.exec.ensemble_m),
        }
    }

    pub fn budget_for(&self, action_id: &str) -> Duration {
        let s = self
            .actions
            .get(action_id)
            .and_then(|b| b.budget_s)
            .unwrap_or(self.exec.budget_s);
        Duration::from_secs_f64(s)
    }
}

/// Row counts stay small (they size buffers and waits), m stays finite.
fn check_chunking(
    at: &str,
    action_horizon: Option<u32>,
    prefetch_rows: Option<u32>,
    ensemble_m: Option<f64>,
) -> Result<(), Invalid> {
    if let Some(n) = action_horizon {
        if !(1..=MAX_ROWS).contains(&n) {
            return Err(format!(
                "{at}.action_horizon = {n}: give 1 to {MAX_ROWS} rows"
            ));
        }
    }
    if let Some(n) = prefetch_rows {
        if n > MAX_ROWS {
            return Err(format!(
                "{at}.prefetch_rows = {n}: give 0 (off) to {MAX_ROWS} rows"
            ));
        }
    }
    if let Some(m) = ensemble_m {
        if !(m.is_finite() && m.abs() <= 10.0) {
            return Err(format!(
                "{at}.ensemble_m = {m}: give a number between -10 and 10 (ACT uses 0.01)"
            ));
        }
    }
    Ok(())
}

/// The most rows a chunk setting may name (100 s at 50 Hz).
const MAX_ROWS: u32 = 5000;

/// The seconds a budget or timeout may be: a millisecond (less is no time for
/// any call) to about eleven days (more is no bound).
pub const SECONDS: std::ops::RangeInclusive<f64> = 0.001..=1e6;

fn secs(what: &str, v: f64) -> Result<Duration, Invalid> {
    if SECONDS.contains(&v) {
        Ok(Duration::from_secs_f64(v))
    } else {
        Err(format!(
            "{what} = {}: give a number of seconds from {} to {}",
            moa_plugin_api::diagnostics::number(v),
            SECONDS.start(),
            SECONDS.end()
        ))
    }
}

/// A TOML table as the JSON a plugin constructor receives.
pub fn table_json(t: &toml::Table) -> String {
    serde_json::to_string(t).unwrap_or_else(|_| "{}".into())
}
