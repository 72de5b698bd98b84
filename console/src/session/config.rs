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
pub use crate::exec::bindings::{
    table_json, ActionBinding, Bindings, ConditionBinding, ExecSettings, Instance, OnBudget,
    SECONDS,
};
use indexmap::IndexMap;
use moa_plugin_api::diagnostics::printable;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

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
    /// Let the planner write BT.CPP scripts (Script, ScriptCondition, _skipIf…).
    #[serde(default)]
    pub scripts: bool,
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
            scripts: self.scripts,
        }
    }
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
    recovery: super::recovery::RecoverySettings,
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
    pub recovery: super::recovery::RecoverySettings,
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
mod tests {
    use super::*;
    use std::time::Duration;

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
        assert_eq!(
            c.bindings.policy_for("PutOneKiwiInBlender").unwrap().0,
            "sim"
        );
        assert_eq!(
            c.bindings.budget_for("CloseBlenderLid"),
            Duration::from_secs(5)
        );
        assert_eq!(
            c.bindings.budget_for("PutOneKiwiInBlender"),
            Duration::from_secs(20)
        );
        assert_eq!(c.bindings.checker_for("IsBlenderOn"), None);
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
            (
                "drafts",
                "false",
                "models.m.drafts: only the embedded provider drafts tokens",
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
