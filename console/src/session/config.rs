//! The session config (TOML): which plugins drive the robot, which policy runs
//! each action ID, which checker judges each condition, and the loop's budgets.
//!
//! ```toml
//! plugin_dirs = ["../../target/debug"]     # relative to this file
//! default_policy = "sim"
//! default_checker = "truth"
//!
//! [robot]
//! plugin = "sim-aloha"
//!
//! [policies.sim]
//! plugin = "sim-aloha"
//!
//! [checkers.truth]
//! plugin = "sim-aloha"
//!
//! [actions.PutOneStrawberryInBlender]
//! policy = "sim"
//! instruction = "put one strawberry in the blender"
//! budget_s = 20
//! ```

use crate::dialogue::planner::PlanMode;
use crate::dialogue::vocabulary::{Entry, Port, PortValues, Vocabulary};
use indexmap::IndexMap;
use moa_plugin_api::diagnostics::printable;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A TOML syntax or type error, as one line with its place.
    #[error("{line}")]
    Toml { line: String },
    #[error("cannot read {}: {source}", printable(file))]
    Read {
        file: String,
        source: std::io::Error,
    },
    /// Names from the file are in the message: escaped, it stays one line.
    #[error("{}: {}", printable(file), printable(message))]
    Invalid { file: String, message: String },
}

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
    pub execution: Option<crate::exec::chunking::Execution>,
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
    pub execution: crate::exec::chunking::Execution,
    /// Ask for the next chunk this many rows before it is needed, while the
    /// current one plays (0: ask when needed and wait).
    pub prefetch_rows: u32,
    /// Ensembling's weight decay m (w_i = exp(−m·i), i = 0 the oldest).
    pub ensemble_m: f64,
    /// What to do with a joint target outside the robot's limits.
    pub on_limit: crate::exec::safety::OnLimit,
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
            execution: crate::exec::chunking::Execution::OpenLoop,
            prefetch_rows: 0,
            ensemble_m: 0.01,
            on_limit: crate::exec::safety::OnLimit::Clamp,
            platform: None,
            unbounded: false,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerSettings {
    /// `[models.NAME]` the planner uses.
    pub model: String,
    /// Attempts to repair a tree the validator refuses.
    #[serde(default = "default_repairs")]
    pub max_repairs: u32,
    #[serde(default = "default_turns")]
    pub max_turns: u32,
    /// Questions kept per turn (the rest are dropped, with a warning in the log).
    #[serde(default = "default_questions")]
    pub max_questions: usize,
    /// Overrides of the prompt templates, by file name; relative to this file.
    pub prompts_dir: Option<PathBuf>,
    /// "xml" (free-form trees) or "steps" (a step list compiled into the paper's
    /// idiom); default: steps for the embedded model, xml for the others.
    pub mode: Option<PlanMode>,
    /// The action a failed step falls back to in steps mode.
    #[serde(default = "default_staff")]
    pub staff_action: String,
}

fn default_staff() -> String {
    "InformStaffProblem".into()
}

fn default_repairs() -> u32 {
    2
}

fn default_turns() -> u32 {
    5
}

fn default_questions() -> usize {
    8
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpertInstance {
    pub name: String,
    pub plugin: String,
    #[serde(default)]
    pub config: toml::Table,
}

/// A port an action's step sets: a question and the values it takes.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PortSpec {
    pub question: String,
    /// The words it may be; without them, a whole number.
    pub choices: Option<Vec<String>>,
}

/// `Id = "description"`, or a table for the steps planner.
#[derive(Debug, Clone, Deserialize)]
#[serde(try_from = "toml::Value")]
pub enum ActionSpec {
    Described(String),
    Full(ActionTable),
}

/// An action of the vocabulary in the table form.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionTable {
    pub description: String,
    /// The condition that verifies the action.
    #[serde(default)]
    pub verify: Option<String>,
    /// The condition that must hold before it.
    #[serde(default)]
    pub precondition: Option<String>,
    /// It is done a number of times; the question that asks how many.
    #[serde(default)]
    pub count: Option<String>,
    /// Time may have to pass after it; the question that asks how long (seconds).
    #[serde(default)]
    pub wait: Option<String>,
    #[serde(default)]
    pub ports: IndexMap<String, PortSpec>,
}

// By hand rather than `untagged`, so that a typo in a table is named ("unknown
// field `verfy`") instead of "did not match any variant".
impl TryFrom<toml::Value> for ActionSpec {
    type Error = String;

    fn try_from(v: toml::Value) -> Result<ActionSpec, String> {
        match v {
            toml::Value::String(d) => Ok(ActionSpec::Described(d)),
            toml::Value::Table(t) => ActionTable::deserialize(t)
                .map(ActionSpec::Full)
                .map_err(|e| e.message().to_string()),
            other => Err(format!(
                "an action is a description (a string) or a table, not a {}",
                other.type_str()
            )),
        }
    }
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VocabularyTable {
    #[serde(default)]
    pub actions: IndexMap<String, ActionSpec>,
    #[serde(default)]
    pub conditions: IndexMap<String, String>,
}

impl VocabularyTable {
    /// The planner's vocabulary, in the file's order; `staff` is the fallback action.
    pub fn to_vocabulary(&self, staff: Option<String>) -> Vocabulary {
        let actions = self
            .actions
            .iter()
            .map(|(id, spec)| match spec {
                ActionSpec::Described(d) => Entry::plain(id, d),
                ActionSpec::Full(a) => Entry {
                    id: id.clone(),
                    description: a.description.clone(),
                    verify: a.verify.clone(),
                    precondition: a.precondition.clone(),
                    count: a.count.clone(),
                    wait: a.wait.clone(),
                    ports: a
                        .ports
                        .iter()
                        .map(|(name, p)| Port {
                            name: name.clone(),
                            question: p.question.clone(),
                            values: match &p.choices {
                                Some(c) => PortValues::Choices { choices: c.clone() },
                                None => PortValues::Number,
                            },
                        })
                        .collect(),
                },
            })
            .collect();
        let conditions = self
            .conditions
            .iter()
            .map(|(id, d)| Entry::plain(id, d))
            .collect();
        Vocabulary {
            actions,
            conditions,
            staff,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionConfig {
    #[serde(default)]
    pub plugin_dirs: Vec<PathBuf>,
    /// When given, only libraries listed here (file name → SHA-256 in hex) are
    /// loaded, and only with that hash.
    pub plugin_sha256: Option<BTreeMap<String, String>>,
    pub seed: Option<u64>,
    /// Needed by `exec`; `plan` does without.
    pub robot: Option<Instance>,
    #[serde(default)]
    pub policies: BTreeMap<String, Instance>,
    #[serde(default)]
    pub checkers: BTreeMap<String, Instance>,
    pub default_policy: Option<String>,
    pub default_checker: Option<String>,
    #[serde(default)]
    pub actions: BTreeMap<String, ActionBinding>,
    #[serde(default)]
    pub conditions: BTreeMap<String, ConditionBinding>,
    #[serde(default)]
    pub exec: ExecSettings,
    /// The LLMs of the session by name.
    #[serde(default)]
    pub models: BTreeMap<String, crate::llm::ModelConfig>,
    pub planner: Option<PlannerSettings>,
    /// The expert agents in cascade order.
    #[serde(default)]
    pub experts: Vec<ExpertInstance>,
    /// The action and condition IDs the planner may use, with descriptions.
    #[serde(default)]
    pub vocabulary: VocabularyTable,
    /// The session store (default: the data dir's sessions.sqlite); relative to this file.
    pub store: Option<PathBuf>,
    /// Where the file was read from (paths in it are relative to its folder).
    #[serde(skip)]
    pub file: String,
    /// The file's folder.
    #[serde(skip)]
    pub base_dir: PathBuf,
}

/// Row counts stay small (they size buffers and waits), m stays finite.
fn check_chunking(
    file: &str,
    at: &str,
    action_horizon: Option<u32>,
    prefetch_rows: Option<u32>,
    ensemble_m: Option<f64>,
) -> Result<(), ConfigError> {
    let invalid = |message: String| ConfigError::Invalid {
        file: file.into(),
        message,
    };
    if let Some(n) = action_horizon {
        if !(1..=MAX_ROWS).contains(&n) {
            return Err(invalid(format!(
                "{at}.action_horizon = {n}: give 1 to {MAX_ROWS} rows"
            )));
        }
    }
    if let Some(n) = prefetch_rows {
        if n > MAX_ROWS {
            return Err(invalid(format!(
                "{at}.prefetch_rows = {n}: give 0 (off) to {MAX_ROWS} rows"
            )));
        }
    }
    if let Some(m) = ensemble_m {
        if !(m.is_finite() && m.abs() <= 10.0) {
            return Err(invalid(format!(
                "{at}.ensemble_m = {m}: give a number between -10 and 10 (ACT uses 0.01)"
            )));
        }
    }
    Ok(())
}

/// The most rows a chunk setting may name (100 s at 50 Hz).
const MAX_ROWS: u32 = 5000;

/// The seconds a budget or timeout may be: a millisecond (less is no time for
/// any call) to about eleven days (more is no bound).
pub const SECONDS: std::ops::RangeInclusive<f64> = 0.001..=1e6;

fn secs(file: &str, what: &str, v: f64) -> Result<Duration, ConfigError> {
    if SECONDS.contains(&v) {
        Ok(Duration::from_secs_f64(v))
    } else {
        Err(ConfigError::Invalid {
            file: file.into(),
            message: format!(
                "{what} = {}: give a number of seconds from {} to {}",
                moa_plugin_api::diagnostics::number(v),
                SECONDS.start(),
                SECONDS.end()
            ),
        })
    }
}

/// Fields whose value names something the console refers to (and echoes).
const NAME_FIELDS: [&str; 7] = [
    "name",
    "plugin",
    "model",
    "default_policy",
    "default_checker",
    "policy",
    "checker",
];

/// Every key, and every value that is a name, free of control characters: they
/// end up in error lines, event streams and the terminal.
fn names_printable(v: &toml::Value, path: &str) -> Result<(), String> {
    let bad = |s: &str| s.chars().any(moa_plugin_api::diagnostics::is_unsafe_char);
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let here = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                if bad(k) {
                    return Err(format!(
                        "the key \"{}\" has a control character; names are printable",
                        printable(&here)
                    ));
                }
                if let (true, toml::Value::String(s)) = (NAME_FIELDS.contains(&k.as_str()), v) {
                    if bad(s) {
                        return Err(format!(
                            "{here} = \"{}\": a name has no control characters",
                            printable(s)
                        ));
                    }
                }
                names_printable(v, &here)?;
            }
        }
        toml::Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                names_printable(v, &format!("{path}[{i}]"))?;
            }
        }
        // TOML has nan and inf; JSON (what a plugin is given) has neither, and
        // no setting means them.
        toml::Value::Float(f) if !f.is_finite() => {
            return Err(format!(
                "{} = {f}: a number must be finite",
                printable(path)
            ))
        }
        _ => {}
    }
    Ok(())
}

/// Whether a config key names a secret (`api_key`, `token`, `password`, …); a
/// key ending in `_env` names an environment variable and is kept.
pub fn is_secret_key(key: &str) -> bool {
    let k = key.to_ascii_lowercase();
    if k.ends_with("_env") {
        return false;
    }
    k == "key"
        || k.ends_with("_key")
        || [
            "apikey",
            "api_key",
            "secret",
            "password",
            "passwd",
            "token",
            "bearer",
            "credential",
        ]
        .iter()
        .any(|s| k.contains(s))
}

/// The config text as the store keeps it: every value under a secret-like key,
/// at any depth, replaced by "<redacted>" (comments and layout are not kept).
pub fn redacted(text: &str) -> String {
    fn walk(v: &mut toml::Value) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t.iter_mut() {
                    if is_secret_key(k) {
                        *v = toml::Value::String("<redacted>".into());
                    } else {
                        walk(v);
                    }
                }
            }
            toml::Value::Array(a) => a.iter_mut().for_each(walk),
            _ => {}
        }
    }
    match toml::from_str::<toml::Value>(text) {
        Ok(mut v) => {
            walk(&mut v);
            toml::to_string(&v).unwrap_or_default()
        }
        // Only validated configs are stored; an unreadable one is not kept at all.
        Err(_) => String::new(),
    }
}

impl SessionConfig {
    /// The planner's mode: as set, else steps for the embedded model.
    pub fn plan_mode(&self) -> PlanMode {
        let Some(p) = &self.planner else {
            return PlanMode::Xml;
        };
        p.mode
            .unwrap_or_else(|| match self.models.get(&p.model).map(|m| m.provider) {
                Some(crate::llm::ProviderKind::Embedded) => PlanMode::Steps,
                _ => PlanMode::Xml,
            })
    }

    pub fn load(path: &Path) -> Result<SessionConfig, ConfigError> {
        let text = crate::input::read_text(path).map_err(|e| ConfigError::Read {
            file: path.display().to_string(),
            source: std::io::Error::other(e.reason()),
        })?;
        let mut c = Self::parse(&text, &path.display().to_string())?;
        let base = path.parent().unwrap_or(Path::new("."));
        c.base_dir = if base.as_os_str().is_empty() {
            PathBuf::from(".")
        } else {
            base.to_path_buf()
        };
        for d in &mut c.plugin_dirs {
            if d.is_relative() {
                *d = base.join(&*d);
            }
        }
        for m in c.models.values_mut() {
            let embedded = m.provider == crate::llm::ProviderKind::Embedded;
            if embedded && !m.model.is_empty() && Path::new(&m.model).is_relative() {
                m.model = base.join(&m.model).display().to_string();
            }
        }
        for r in [
            c.exec.record.as_mut(),
            c.exec.rates.as_mut(),
            c.store.as_mut(),
            c.planner.as_mut().and_then(|p| p.prompts_dir.as_mut()),
        ]
        .into_iter()
        .flatten()
        {
            if r.is_relative() {
                *r = base.join(&*r);
            }
        }
        Ok(c)
    }

    /// Parses and checks the references between sections.
    pub fn parse(text: &str, file: &str) -> Result<SessionConfig, ConfigError> {
        let invalid = |message: String| ConfigError::Invalid {
            file: file.into(),
            message,
        };
        let mut c: SessionConfig = toml::from_str(text).map_err(|e| ConfigError::Toml {
            line: crate::input::toml_error(text, file, &e),
        })?;
        c.file = file.to_string();
        c.base_dir = PathBuf::from(".");
        if let Ok(v) = toml::from_str::<toml::Value>(text) {
            names_printable(&v, "").map_err(invalid)?;
            // Whatever the session's keys are, no text leaves with one in it.
            if let toml::Value::Table(t) = &v {
                crate::secrets::register_from_config(t);
            }
        }
        let policy_names = || c.policies.keys().map(String::as_str);
        let checker_names = || c.checkers.keys().map(String::as_str);
        let unknown = |what: &str, name: &str, known: Vec<&str>| {
            let hint = crate::bt::diagnostics::did_you_mean(name, known.iter().copied());
            let list = if known.is_empty() {
                "none is defined".to_string()
            } else {
                format!("defined: {}", known.join(", "))
            };
            invalid(format!("{what} '{name}' is not defined ({list}){hint}"))
        };
        for (name, m) in &c.models {
            m.check(name).map_err(&invalid)?;
        }
        if let Some(p) = &c.planner {
            if !c.models.contains_key(&p.model) {
                let known: Vec<&str> = c.models.keys().map(String::as_str).collect();
                return Err(unknown("planner.model: model", &p.model, known));
            }
        }
        if let Some(problem) = c
            .vocabulary
            .to_vocabulary(None)
            .problems()
            .into_iter()
            .next()
        {
            return Err(invalid(problem));
        }
        // An expert's `model` names one of [models] (expert-llm's convention):
        // one that names none used to make the expert abstain all session.
        for e in &c.experts {
            if let Some(toml::Value::String(m)) = e.config.get("model") {
                if !c.models.contains_key(m) {
                    let known: Vec<&str> = c.models.keys().map(String::as_str).collect();
                    return Err(unknown(
                        &format!("experts '{}' config.model: model", e.name),
                        m,
                        known,
                    ));
                }
            }
        }
        let mut seen = std::collections::BTreeSet::new();
        for e in &c.experts {
            if !seen.insert(e.name.as_str()) {
                return Err(invalid(format!(
                    "experts: the name '{}' is used twice",
                    e.name
                )));
            }
        }
        if let Some(p) = &c.default_policy {
            if !c.policies.contains_key(p) {
                return Err(unknown(
                    "default_policy: policy",
                    p,
                    policy_names().collect(),
                ));
            }
        }
        if let Some(k) = &c.default_checker {
            if !c.checkers.contains_key(k) {
                return Err(unknown(
                    "default_checker: checker",
                    k,
                    checker_names().collect(),
                ));
            }
        }
        for (id, b) in &c.actions {
            if let Some(p) = &b.policy {
                if !c.policies.contains_key(p) {
                    return Err(unknown(
                        &format!("actions.{id}.policy: policy"),
                        p,
                        policy_names().collect(),
                    ));
                }
            }
            if let Some(s) = b.budget_s {
                secs(file, &format!("actions.{id}.budget_s"), s)?;
            }
            check_chunking(
                file,
                &format!("actions.{id}"),
                b.action_horizon,
                b.prefetch_rows,
                b.ensemble_m,
            )?;
        }
        for (id, b) in &c.conditions {
            if let Some(k) = &b.checker {
                if !c.checkers.contains_key(k) {
                    return Err(unknown(
                        &format!("conditions.{id}.checker: checker"),
                        k,
                        checker_names().collect(),
                    ));
                }
            }
        }
        let e = &c.exec;
        check_chunking(
            file,
            "exec",
            None,
            Some(e.prefetch_rows),
            Some(e.ensemble_m),
        )?;
        for (what, v) in [
            ("exec.budget_s", e.budget_s),
            ("exec.robot_call_s", e.robot_call_s),
            ("exec.policy_call_s", e.policy_call_s),
            ("exec.checker_call_s", e.checker_call_s),
            ("exec.constructor_s", e.constructor_s),
            ("exec.expert_call_s", e.expert_call_s),
        ] {
            secs(file, what, v)?;
        }
        if let Err(why) = crate::exec::check_time_scale(e.time_scale) {
            return Err(invalid(format!(
                "exec.time_scale = {}: {why}",
                moa_plugin_api::diagnostics::number(e.time_scale)
            )));
        }
        for (what, v) in [
            ("exec.estimate_threshold", e.estimate_threshold),
            ("exec.min_estimate", e.min_estimate),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(invalid(format!(
                    "{what} = {v}: give a probability between 0 and 1"
                )));
            }
        }
        Ok(c)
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
    pub fn chunk_plan_for(&self, action_id: &str) -> crate::exec::chunking::ChunkPlan {
        let b = self.actions.get(action_id);
        crate::exec::chunking::ChunkPlan {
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

/// A TOML table as the JSON a plugin constructor receives.
pub fn table_json(t: &toml::Table) -> String {
    serde_json::to_string(t).unwrap_or_else(|_| "{}".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found by the session_config fuzz target: a name with an escaped newline
    /// was echoed raw and split the error over two lines.
    #[test]
    fn a_name_with_control_characters_is_escaped_in_the_error() {
        let text = "[models.planner]\nprovider = \"openai\"\nmodel = \"m\"\n[planner]\nmodel = \"plan\\ner\\u001b[2J\"\n";
        let e = SessionConfig::parse(text, "s.toml")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "s.toml: planner.model = \"plan\\ner\\u{1b}[2J\": a name has no control characters"
        );
        let text = "[models.\"a\\tb\"]\nprovider = \"openai\"\nmodel = \"m\"\n";
        let e = SessionConfig::parse(text, "s.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("the key \"models.a\\tb\" has a control character"),
            "{e}"
        );
        // Whatever else a message echoes stays on its line.
        let e = ConfigError::Invalid {
            file: "s.toml".into(),
            message: "two\nlines".into(),
        };
        assert_eq!(e.to_string(), "s.toml: two\\nlines");
    }

    #[test]
    fn every_example_session_config_loads() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/sessions");
        let mut n = 0;
        for e in std::fs::read_dir(&dir).unwrap() {
            let path = e.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().to_string();
            // Answers files live beside the configs.
            if path.extension().is_some_and(|x| x == "toml") && !name.contains("answers") {
                SessionConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
                n += 1;
            }
        }
        assert!(n >= 4, "{n} configs in {}", dir.display());
    }

    const BASE: &str = r#"
        default_policy = "sim"
        [robot]
        plugin = "sim-aloha"
        [policies.sim]
        plugin = "sim-aloha"
        [checkers.truth]
        plugin = "sim-aloha"
    "#;

    #[test]
    fn bindings_fall_back_to_the_defaults() {
        let text = format!(
            "{BASE}\n[actions.CloseBlenderLid]\nbudget_s = 5\ninstruction = \"close the lid\"\n"
        );
        let c = SessionConfig::parse(&text, "s.toml").unwrap();
        assert_eq!(c.policy_for("PutOneKiwiInBlender").unwrap().0, "sim");
        assert_eq!(c.budget_for("CloseBlenderLid"), Duration::from_secs(5));
        assert_eq!(c.budget_for("PutOneKiwiInBlender"), Duration::from_secs(20));
        assert_eq!(c.checker_for("IsBlenderOn"), None);
    }

    #[test]
    fn a_reference_to_an_undefined_policy_is_named_with_a_suggestion() {
        let text = format!("{BASE}\n[actions.CloseBlenderLid]\npolicy = \"sm\"\n");
        let e = SessionConfig::parse(&text, "s.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("actions.CloseBlenderLid.policy: policy 'sm' is not defined"),
            "{e}"
        );
        assert!(e.contains("did you mean sim?"), "{e}");
    }

    #[test]
    fn the_vocabulary_keeps_the_files_order_and_checks_its_references() {
        let text = r#"
            [vocabulary.actions]
            InformStaffProblem = "tell the staff"
            [vocabulary.actions.Zebra]
            description = "z"
            verify = "IsDone"
            count = "How many?"
            [vocabulary.actions.Apple]
            description = "a"
            [vocabulary.conditions]
            IsDone = "done"
        "#;
        let c = SessionConfig::parse(text, "s.toml").unwrap();
        let v = c.vocabulary.to_vocabulary(None);
        assert_eq!(v.action_ids(), ["InformStaffProblem", "Zebra", "Apple"]);
        assert_eq!(v.action("Zebra").unwrap().verify.as_deref(), Some("IsDone"));
        // A typo is named, and so is a condition the vocabulary lacks.
        let e = SessionConfig::parse(&text.replace("verify =", "verfy ="), "s.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown field `verfy`"), "{e}");
        let e = SessionConfig::parse(
            &text.replace("verify = \"IsDone\"", "verify = \"IsDon\""),
            "s.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains(
                "vocabulary.actions.Zebra.verify: 'IsDon' is not in [vocabulary.conditions]"
            ) && e.contains("did you mean IsDone?"),
            "{e}"
        );
    }

    /// Numbers that became durations or loop counts used to panic later
    /// (`Duration::from_secs_f64(1e20)`, a backoff doubling past `Duration::MAX`).
    #[test]
    fn model_durations_and_retries_are_checked_when_the_config_is_read() {
        for (field, value, expect) in [
            (
                "timeout_s",
                "1e20",
                "models.m.timeout_s = 1e20: give seconds from 0.001 to 86400",
            ),
            ("timeout_s", "-1", "models.m.timeout_s = -1"),
            ("timeout_s", "nan", "models.m.timeout_s = NaN"),
            (
                "backoff_s",
                "1e19",
                "models.m.backoff_s = 10000000000000000000: give seconds from 0 to 30",
            ),
            ("backoff_s", "inf", "models.m.backoff_s = inf"),
            (
                "retries",
                "4000000000",
                "models.m.retries = 4000000000: at most 20",
            ),
        ] {
            let text = format!(
                "[models.m]\nprovider = \"openai\"\nbase_url = \"http://127.0.0.1:1/v1\"\nmodel = \"x\"\n{field} = {value}\n"
            );
            let e = SessionConfig::parse(&text, "s.toml")
                .unwrap_err()
                .to_string();
            assert!(
                e.contains(expect) && !e.contains('\n'),
                "{field} = {value}: {e}"
            );
        }
    }

    #[test]
    fn an_expert_naming_no_configured_model_is_refused_at_load() {
        let text = r#"
            [models.experts]
            provider = "openai"
            base_url = "http://127.0.0.1:1/v1"
            model = "x"
            [[experts]]
            name = "robot"
            plugin = "expert-llm"
            config = { title = "Robot Expert", model = "expert" }
        "#;
        let e = SessionConfig::parse(text, "s.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(
                "experts 'robot' config.model: model 'expert' is not defined (defined: experts)"
            ) && e.contains("did you mean experts?"),
            "{e}"
        );
        assert!(
            SessionConfig::parse(&text.replace("\"expert\" }", "\"experts\" }"), "s.toml").is_ok()
        );
    }

    #[test]
    fn unknown_keys_and_bad_numbers_are_refused() {
        let e = SessionConfig::parse(&format!("{BASE}\nplugin_dir = []\n"), "s.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown field `plugin_dir`"), "{e}");
        let e = SessionConfig::parse(&format!("{BASE}\n[exec]\nbudget_s = -1\n"), "s.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("exec.budget_s = -1"), "{e}");
    }
}
