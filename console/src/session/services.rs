//! What a session's steps share, built once when the runner begins: the
//! config, the bus, the cancel token, the plugins (and through them the
//! models), the open session (store, recorder, lock) and where tree versions
//! are written. Planning, execution and every recovery round take it; none
//! reaches into another for its parts.

use super::bus::Bus;
use super::config::PlannerSettings;
use super::config::SessionConfig;
use super::error::{kept_hint, SessionError};
use super::event::{Event, SessionEvent, SessionStatus};
use super::experts::PluginExperts;
use super::recorder::Recorder;
use super::store::Store;
use crate::bt::estimate::{self, Rates};
use crate::bt::Document;
use crate::cancel::CancelToken;
use crate::dialogue::inclusion::Inclusion;
use crate::dialogue::journal::Journal;
use crate::dialogue::planner::{PlanMode, Planner, Scope, Vocabulary};
use crate::dialogue::prompts::Prompts;
use crate::dialogue::{AnswerStatus, Answered, DialogueEvent, Question};
use crate::exec::record;
use crate::llm::LlmService;
use crate::plugins::Registry;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

pub(super) struct Opened {
    pub id: String,
    pub instruction: String,
    pub store: Arc<Store>,
    pub recorder: Recorder,
    /// This process's hold on the session, released when the runner goes.
    pub _lock: super::lock::SessionLock,
}

/// The session's shared parts.
pub(super) struct Services {
    pub config: SessionConfig,
    pub bus: Arc<Bus>,
    /// Stops a dialogue during a long LLM call or backoff.
    pub cancel: CancelToken,
    pub registry: Registry,
    /// The stored session; none for `exec` alone.
    pub session: Option<Opened>,
    /// Tree versions go to `out_dir/SESSION/vN.xml` and `final.xml`.
    pub out_dir: PathBuf,
}

impl Services {
    pub(super) fn opened(&self) -> Result<&Opened, SessionError> {
        self.session
            .as_ref()
            .ok_or_else(|| SessionError::Setup("no session is open".into()))
    }

    /// Emits `event` and waits until the store has it.
    pub(super) fn durable(&self, event: impl Into<Event>) -> Result<(), SessionError> {
        let seq = self.bus.emit(event);
        if let Some(s) = &self.session {
            s.recorder
                .wait(seq)
                .map_err(|e| SessionError::Record(format!("{e}{}", kept_hint(&s.id))))?;
        }
        Ok(())
    }

    pub(super) fn status(
        &self,
        status: SessionStatus,
        rho: Option<f64>,
        tree: Option<&Path>,
    ) -> Result<(), SessionError> {
        let Some(s) = &self.session else {
            return Ok(());
        };
        self.durable(SessionEvent::SessionStatus {
            session: s.id.clone(),
            status,
            rho,
            tree: tree.map(|p| p.display().to_string()),
        })
    }

    pub(super) fn experts(&self) -> Result<PluginExperts, SessionError> {
        let budget = Duration::from_secs_f64(self.config.bindings.exec.constructor_s);
        let mut experts = PluginExperts {
            experts: Vec::new(),
            budget: Duration::from_secs_f64(self.config.bindings.exec.expert_call_s),
        };
        for e in &self.config.experts {
            let setup = moa_plugin_api::Setup {
                instance: e.name.as_str().into(),
                config_json: super::config::table_json(&e.config).into(),
                seed: self.config.seed.unwrap_or(0),
                base_dir: self.config.base_dir().display().to_string().into(),
                run: crate::plugins::new_run_id().into(),
            };
            let mut w = self
                .registry
                .new_expert(&e.plugin, setup, budget)
                .map_err(|err| SessionError::Setup(format!("expert '{}': {err}", e.name)))?;
            // A cancel abandons an expert call in flight.
            w.set_interrupt(self.cancel.flag());
            experts.experts.push((e.name.clone(), w));
        }
        Ok(experts)
    }

    pub(super) fn vocabulary(&self) -> Result<Vocabulary, SessionError> {
        self.config
            .planner_vocabulary()
            .map_err(SessionError::Setup)
    }

    pub(super) fn llm(&self) -> Result<Arc<dyn LlmService>, SessionError> {
        self.registry
            .llm()
            .ok_or_else(|| SessionError::Setup(format!("{}: no [models]", self.config.file())))
    }

    /// The success rates of the estimate gate: `exec.rates`, else what the
    /// outcome record holds; None when neither exists.
    pub(super) fn rates(&self, record: Option<&Path>) -> Result<Option<Rates>, SessionError> {
        if let Some(path) = &self.config.bindings.exec.rates {
            let text =
                crate::input::read_text(path).map_err(|e| SessionError::Setup(e.to_string()))?;
            return Rates::from_toml(&text, &path.display().to_string())
                .map(Some)
                .map_err(|e| SessionError::Setup(e.to_string()));
        }
        let Some(path) = record.filter(|p| p.exists()) else {
            return Ok(None);
        };
        let lines = record::read(path).map_err(|e| SessionError::Setup(e.to_string()))?;
        let mut by_id: BTreeMap<String, (u32, u32)> = BTreeMap::new();
        for l in &lines {
            let e = by_id.entry(l.outcome.action_id.clone()).or_default();
            e.0 += u32::from(l.outcome.success);
            e.1 += 1;
        }
        Ok(Some(Rates {
            by_id: by_id
                .into_iter()
                .map(|(k, (ok, n))| (k, f64::from(ok) / f64::from(n)))
                .collect(),
            // Conditions and unseen actions: no evidence against them.
            default: Some(1.0),
        }))
    }

    /// The horizon estimate of `doc` from the session's rates, if any.
    pub(super) fn estimate_doc(&self, doc: &Document, record: Option<&Path>) -> Option<f64> {
        let rates = self.rates(record).ok().flatten()?;
        let tree = crate::bt::dry_run::inert_tree(doc)?;
        let opts = estimate::Options {
            threshold: self.config.bindings.exec.estimate_threshold,
            ..estimate::Options::default()
        };
        estimate::estimate(&tree, &rates, &opts)
            .ok()
            .map(|e| e.estimate)
    }

    /// Whether a run of this session repairs its failures: a stored session
    /// with a planner, and `[recovery]` not off.
    pub(super) fn recovers(&self) -> bool {
        self.session.is_some()
            && self.config.planner.is_some()
            && self.config.recovery.mode != super::config::RecoveryMode::Off
    }

    /// The operator's recorded words on recovery round `round` (counted from
    /// 1, as the stream is; a store an older build wrote is counted up when
    /// opened, `store::rounds_from_one`) of this session (an earlier
    /// process's, before a crash or a stop), in order: the tree version each
    /// was said of, the decision, its note.
    pub(super) fn recorded_repair_words(&self, round: u32) -> Vec<(u32, String, Option<String>)> {
        let Ok(s) = self.opened() else {
            return Vec::new();
        };
        let events = match s.store.events(&s.id) {
            Ok(e) => e,
            Err(e) => {
                tracing::warn!("recovery: the recorded decisions cannot be read: {e}");
                return Vec::new();
            }
        };
        events
            .into_iter()
            .filter_map(|e| match e {
                Event::Session(SessionEvent::RecoveryDecided {
                    round: r,
                    decision,
                    version,
                    by,
                    why,
                    // A stop was the word on that run, not on the repair: the
                    // operator's word to go on (or restart) supersedes it.
                }) if r == round && by != "console" && by != "auto" && decision != "stop" => {
                    Some((version, decision, why))
                }
                _ => None,
            })
            .collect()
    }

    /// Records the repaired tree as a version of the session's (written as
    /// `vN.xml`, its `TREE` event in the stream); its version.
    pub(super) fn record_repaired_tree(&self, turn: u32, xml: &str) -> Result<u32, String> {
        let mut journal = self.journal();
        let version = journal.tree_version(turn, xml)?;
        journal.record(DialogueEvent::Tree {
            turn,
            version,
            repairs: 0,
            path: None,
            xml: xml.to_string(),
            rows: Default::default(),
        })?;
        Ok(version)
    }

    pub(super) fn tree_path(&self, version: u32) -> PathBuf {
        let id = self.session.as_ref().map_or("", |s| s.id.as_str());
        self.out_dir.join(id).join(format!("v{version}.xml"))
    }

    /// The dialogue's journal for this session.
    pub(super) fn journal(&self) -> SessionJournal<'_> {
        SessionJournal { svc: self }
    }

    /// What the planner needs, from the config and the plugins, and the
    /// experts it asks: for the planning dialogue and every recovery round alike.
    pub(super) fn planning(&self) -> Result<(Planning, PluginExperts), SessionError> {
        let Some(settings) = self.config.planner.clone() else {
            return Err(SessionError::Setup(format!(
                "{}: no [planner] section (planner.model names one of [models])",
                self.config.file()
            )));
        };
        let prompts = Prompts::load(settings.prompts_dir.as_deref())
            .map_err(|e| SessionError::Setup(e.to_string()))?;
        let inclusion = Inclusion::new(
            settings
                .embeddings
                .clone()
                .or_else(|| Some(crate::metrics::similarity::model_dir(None))),
        );
        let planning = Planning {
            inclusion,
            prompts,
            vocabulary: self.vocabulary()?,
            llm: self.llm()?,
            mode: self.config.plan_mode(),
            settings,
        };
        Ok((planning, self.experts()?))
    }
}

/// The planner's parts, owned; `planner` lends them.
pub(super) struct Planning {
    pub settings: PlannerSettings,
    /// Steps mode: the steps the model left undecided, and the guesses' encoder.
    pub inclusion: Inclusion,
    pub prompts: Prompts,
    pub vocabulary: Vocabulary,
    pub llm: Arc<dyn LlmService>,
    pub mode: PlanMode,
}

impl Planning {
    /// The planner, for the task or for a repair.
    pub(super) fn planner(&self, scope: Scope) -> Planner<'_> {
        Planner {
            llm: self.llm.as_ref(),
            model: &self.settings.model,
            prompts: &self.prompts,
            vocabulary: &self.vocabulary,
            max_repairs: self.settings.max_repairs,
            max_questions: self.settings.max_questions,
            mode: self.mode,
            scope,
            inclusion: (self.mode == PlanMode::Steps).then_some(&self.inclusion),
        }
    }
}

/// The dialogue's journal for a stored session: events through the bus (the
/// store is one subscriber), each waited for until durable; tree versions
/// written to files; lookups from the store.
pub(super) struct SessionJournal<'s> {
    svc: &'s Services,
}

impl Journal for SessionJournal<'_> {
    fn record(&mut self, mut event: DialogueEvent) -> Result<(), String> {
        let s = self.svc.opened().map_err(|e| e.to_string())?;
        if let DialogueEvent::Tree {
            version,
            xml,
            path,
            rows,
            ..
        } = &mut event
        {
            let p = write_tree(&self.svc.out_dir, &s.id, &format!("v{version}.xml"), xml)
                .map_err(|e| e.to_string())?;
            let file = p.display().to_string();
            // Once, where the version is accepted: the views take these rows.
            *rows = crate::bt::TreeRows::of(xml, &file);
            *path = Some(file);
        }
        self.svc.durable(event).map_err(|e| e.to_string())
    }

    fn warn(&mut self, turn: u32, message: String) {
        self.svc.bus.emit(Event::warning(Some(turn), message));
    }

    fn operator_answer(&self, turn: u32, q: &Question) -> Result<Option<String>, String> {
        let s = self.svc.opened().map_err(|e| e.to_string())?;
        s.store
            .operator_answer(&s.id, turn, q)
            .map_err(|e| e.to_string())
    }

    fn proxy_decision(
        &self,
        turn: u32,
        p: &Answered,
    ) -> Result<Option<(AnswerStatus, String)>, String> {
        let s = self.svc.opened().map_err(|e| e.to_string())?;
        s.store
            .proxy_decision(&s.id, turn, p)
            .map_err(|e| e.to_string())
    }

    fn tree_version(&self, turn: u32, xml: &str) -> Result<u32, String> {
        let s = self.svc.opened().map_err(|e| e.to_string())?;
        s.store
            .tree_version(&s.id, turn, xml)
            .map_err(|e| e.to_string())
    }
}

/// Writes a tree version as strict BT.CPP XML (Selector as Fallback).
pub(super) fn write_tree(
    out: &Path,
    session: &str,
    name: &str,
    xml: &str,
) -> Result<PathBuf, SessionError> {
    write_text(out, session, name, &tree_text(xml, name))
}

/// Writes `text` as `out/SESSION/NAME`.
pub(super) fn write_text(
    out: &Path,
    session: &str,
    name: &str,
    text: &str,
) -> Result<PathBuf, SessionError> {
    let dir = out.join(session);
    let io = |what: &str, p: &Path, e: std::io::Error| {
        SessionError::Setup(format!("cannot {what} {}: {e}", p.display()))
    };
    std::fs::create_dir_all(&dir).map_err(|e| io("create", &dir, e))?;
    let path = dir.join(name);
    std::fs::write(&path, text).map_err(|e| io("write", &path, e))?;
    Ok(path)
}

/// A tree as the session writes it: strict BT.CPP XML when it reads.
pub(super) fn tree_text(xml: &str, name: &str) -> String {
    match crate::bt::parse_document(xml, name) {
        Ok(doc) => crate::bt::xml_write::write_document(
            &doc,
            crate::bt::xml_write::WriteOptions {
                btcpp: true,
                ..Default::default()
            },
        ),
        Err(_) => xml.to_string(),
    }
}
