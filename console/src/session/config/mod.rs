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
use crate::dialogue::vocabulary::Vocabulary;
pub use crate::exec::bindings::{
    table_json, ActionBinding, Bindings, ConditionBinding, ExecSettings, Instance, OnBudget,
    SECONDS,
};
use crate::text::printable;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod names;
mod recovery;
mod vocabulary;

use names::names_printable;
pub use recovery::{RecoveryMode, RecoverySettings};
pub use vocabulary::{ActionSpec, ActionTable, PortSpec, VocabularyTable};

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
    /// Steps mode: the all-MiniLM-L6-v2 directory whose cosines guess the
    /// steps the model could not decide on (default: as `eval similarity`
    /// finds it); relative to this file.
    pub embeddings: Option<PathBuf>,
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

/// The session file as written: one flat TOML table (its keys are the public
/// interface and stay where they are).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SessionFile {
    #[serde(default)]
    plugin_dirs: Vec<PathBuf>,
    plugin_sha256: Option<BTreeMap<String, String>>,
    seed: Option<u64>,
    robot: Option<Instance>,
    #[serde(default)]
    policies: BTreeMap<String, Instance>,
    #[serde(default)]
    checkers: BTreeMap<String, Instance>,
    default_policy: Option<String>,
    default_checker: Option<String>,
    #[serde(default)]
    actions: BTreeMap<String, ActionBinding>,
    #[serde(default)]
    conditions: BTreeMap<String, ConditionBinding>,
    #[serde(default)]
    exec: ExecSettings,
    #[serde(default)]
    models: BTreeMap<String, crate::llm::ModelConfig>,
    planner: Option<PlannerSettings>,
    #[serde(default)]
    experts: Vec<ExpertInstance>,
    #[serde(default)]
    vocabulary: VocabularyTable,
    #[serde(default)]
    blackboard: BTreeMap<String, crate::exec::bindings::BlackboardValue>,
    #[serde(default)]
    enums: BTreeMap<String, i64>,
    store: Option<PathBuf>,
    #[serde(default)]
    monitor: crate::monitor::settings::MonitorSettings,
    #[serde(default)]
    recovery: RecoverySettings,
}

/// A session: the plugins it may load, what the execution is bound to, the
/// models, the planner, the experts and the vocabulary.
#[derive(Debug, Clone)]
pub struct SessionConfig {
    pub plugin_dirs: Vec<PathBuf>,
    /// When given, only libraries listed here (file name → SHA-256 in hex) are
    /// loaded, and only with that hash.
    pub plugin_sha256: Option<BTreeMap<String, String>>,
    pub seed: Option<u64>,
    /// The robot, policies, checkers, their bindings and `[exec]`, with the
    /// file they were read from.
    pub bindings: Bindings,
    /// The LLMs of the session by name.
    pub models: BTreeMap<String, crate::llm::ModelConfig>,
    pub planner: Option<PlannerSettings>,
    /// The expert agents in cascade order.
    pub experts: Vec<ExpertInstance>,
    /// The action and condition IDs the planner may use, with descriptions.
    pub vocabulary: VocabularyTable,
    /// The session store (default: the data dir's sessions.sqlite); relative to this file.
    pub store: Option<PathBuf>,
    /// `[monitor]`: Groot2 / Foxglove servers and BT.CPP log files, as written.
    pub monitor: crate::monitor::settings::MonitorSettings,
    /// `[recovery]`: repairing the plan at a step that failed for good.
    pub recovery: RecoverySettings,
}

impl SessionFile {
    fn into_config(self, file: &str) -> SessionConfig {
        SessionConfig {
            plugin_dirs: self.plugin_dirs,
            plugin_sha256: self.plugin_sha256,
            seed: self.seed,
            bindings: Bindings {
                robot: self.robot,
                policies: self.policies,
                checkers: self.checkers,
                default_policy: self.default_policy,
                default_checker: self.default_checker,
                actions: self.actions,
                conditions: self.conditions,
                exec: self.exec,
                blackboard: self.blackboard,
                enums: self.enums,
                file: file.to_string(),
                base_dir: PathBuf::from("."),
            },
            models: self.models,
            planner: self.planner,
            experts: self.experts,
            vocabulary: self.vocabulary,
            store: self.store,
            monitor: self.monitor,
            recovery: self.recovery,
        }
    }
}

impl SessionConfig {
    /// Where the file was read from (paths in it are relative to its folder).
    pub fn file(&self) -> &str {
        &self.bindings.file
    }

    /// The file's folder.
    pub fn base_dir(&self) -> &Path {
        &self.bindings.base_dir
    }

    /// The planner's vocabulary, its staff action set from `[planner]`; an
    /// error in one line when steps mode lacks the staff action or there are
    /// no actions at all.
    pub fn planner_vocabulary(&self) -> Result<Vocabulary, String> {
        let staff = self.planner.as_ref().map(|p| p.staff_action.clone());
        let mut v = self.vocabulary.to_vocabulary(None);
        if let Some(s) = staff.filter(|s| v.action(s).is_some()) {
            v.staff = Some(s);
        } else if self.plan_mode() == PlanMode::Steps {
            return Err(format!(
                "{}: planner.mode = \"steps\" needs its staff action ({}) in [vocabulary.actions]",
                self.file(),
                self.planner
                    .as_ref()
                    .map_or("InformStaffProblem", |p| p.staff_action.as_str())
            ));
        }
        if v.actions.is_empty() {
            return Err(format!(
                "{}: [vocabulary.actions] is empty: the planner needs the robot's action IDs",
                self.file()
            ));
        }
        Ok(v)
    }

    /// The plugins (by manifest name) the session's robot, policies,
    /// checkers and experts are instances of.
    pub fn plugins_used(&self) -> std::collections::BTreeSet<&str> {
        let b = &self.bindings;
        b.robot
            .iter()
            .chain(b.policies.values())
            .chain(b.checkers.values())
            .map(|i| i.plugin.as_str())
            .chain(self.experts.iter().map(|e| e.plugin.as_str()))
            .collect()
    }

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
        c.bindings.base_dir = if base.as_os_str().is_empty() {
            PathBuf::from(".")
        } else {
            base.to_path_buf()
        };
        // Addresses checked at load; paths stay as written until a run resolves
        // them against `base_dir`.
        c.monitor
            .resolve(&c.bindings.base_dir, "[monitor]")
            .map_err(|message| ConfigError::Invalid {
                file: path.display().to_string(),
                message,
            })?;
        for d in &mut c.plugin_dirs {
            if d.is_relative() {
                *d = base.join(&*d);
            }
        }
        if let Some(e) = c.planner.as_mut().and_then(|p| p.embeddings.as_mut()) {
            if e.is_relative() {
                *e = base.join(&*e);
            }
        }
        for m in c.models.values_mut() {
            let embedded = m.provider == crate::llm::ProviderKind::Embedded;
            if embedded && !m.model.is_empty() && Path::new(&m.model).is_relative() {
                m.model = base.join(&m.model).display().to_string();
            }
        }
        for r in [
            c.bindings.exec.record.as_mut(),
            c.bindings.exec.rates.as_mut(),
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
        let f: SessionFile = toml::from_str(text).map_err(|e| ConfigError::Toml {
            line: crate::input::toml_error(text, file, &e),
        })?;
        let c = f.into_config(file);
        if let Ok(v) = toml::from_str::<toml::Value>(text) {
            names_printable(&v, "").map_err(invalid)?;
            // Whatever the session's keys are, no text leaves with one in it.
            if let toml::Value::Table(t) = &v {
                crate::secrets::register_from_config(t);
            }
        }
        let unknown = |what: &str, name: &str, known: Vec<&str>| {
            invalid(crate::exec::bindings::unknown(what, name, known))
        };
        for (name, m) in &c.models {
            m.check(name).map_err(&invalid)?;
        }
        c.recovery.check().map_err(&invalid)?;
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
        c.bindings.check().map_err(invalid)?;
        Ok(c)
    }
}

#[cfg(test)]
mod tests;
