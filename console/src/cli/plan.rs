//! `plan`: the planning dialogue, headless. `sessions`: what the store holds.

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use moa_console::dialogue::planner::{Entry, Planner, Vocabulary};
use moa_console::dialogue::prompts::Prompts;
use moa_console::dialogue::run::{Decision, Dialogue, DialogueEvent, Limits, Operator, Outcome};
use moa_console::dialogue::{Answered, Question};
use moa_console::exec::SessionConfig;
use moa_console::llm::{build_provider, LlmService, Router};
use moa_console::plugins::{load_dirs, PluginExperts};
use moa_console::session::{self, Store};
use serde_json::json;
use std::collections::BTreeMap;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

#[derive(Args)]
pub struct PlanArgs {
    #[arg(long, value_name = "SESSION.toml")]
    config: PathBuf,
    /// The task, as the operator would type it.
    #[arg(long, required_unless_present_any = ["resume", "replay"])]
    instruction: Option<String>,
    /// Operator answers: a TOML file, or `-` for JSON lines on stdin.
    #[arg(long, value_name = "FILE|-")]
    answers: Option<String>,
    /// Continue a session that stopped; nothing answered is asked again.
    #[arg(long, value_name = "ID", conflicts_with = "replay")]
    resume: Option<String>,
    /// Re-run a recorded session as a new one: every model reply and operator
    /// answer from the recording, no model called (a differing request is an error).
    #[arg(long, value_name = "ID", conflicts_with_all = ["instruction", "answers"])]
    replay: Option<String>,
    /// Events as JSON lines.
    #[arg(long)]
    json: bool,
    /// Where tree versions are written (`DIR/SESSION/vN.xml`, `final.xml`).
    #[arg(long, value_name = "DIR", default_value = "plans")]
    out: PathBuf,
}

#[derive(Subcommand)]
pub enum SessionsCommand {
    /// Every session in the store.
    List(StoreArg),
    /// One session: its answers and trees.
    Show(IdArg),
    /// One session as JSON: answers, trees, LLM exchanges.
    Export(IdArg),
}

#[derive(Args)]
pub struct StoreArg {
    /// The session store (default: the data dir's sessions.sqlite).
    #[arg(long, value_name = "FILE")]
    store: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct IdArg {
    id: String,
    #[arg(long, value_name = "FILE")]
    store: Option<PathBuf>,
}

/// `[answers]`: a question label or a text fragment → the answer.
/// `[proxy]`: a label → "accept", "reject" or "edit: new text" (default accept).
#[derive(serde::Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct AnswersFile {
    #[serde(default)]
    answers: BTreeMap<String, String>,
    #[serde(default)]
    proxy: BTreeMap<String, String>,
}

struct FileOperator(AnswersFile);

/// The operator of a recorded session: its stored answers and batch decisions.
struct RecordedOperator {
    store: Arc<Store>,
    session: String,
}

impl Operator for RecordedOperator {
    fn answer(&mut self, turn: u32, q: &Question) -> Result<Option<String>, String> {
        self.store
            .operator_answer(&self.session, turn, q)
            .map_err(|e| e.to_string())
    }

    fn confirm(&mut self, turn: u32, proxies: &[Answered]) -> Result<Vec<Decision>, String> {
        proxies
            .iter()
            .map(|p| {
                match self
                    .store
                    .proxy_decision(&self.session, turn, p)
                    .map_err(|e| e.to_string())?
                {
                    Some((s, _)) if s == "rejected" => Ok(Decision::Reject),
                    Some((s, t)) if s == "edited" => Ok(Decision::Edit(t)),
                    Some(_) => Ok(Decision::Accept),
                    None => Err(format!(
                        "the recording has no decision on {}'s answer to {} (turn {turn})",
                        p.by.as_str(),
                        p.question.label
                    )),
                }
            })
            .collect()
    }
}

fn decision(s: &str) -> Result<Decision, String> {
    match s.trim() {
        "accept" => Ok(Decision::Accept),
        "reject" => Ok(Decision::Reject),
        other => match other.strip_prefix("edit:") {
            Some(t) => Ok(Decision::Edit(t.trim().to_string())),
            None => Err(format!(
                "proxy decision `{other}`: use accept, reject or \"edit: new text\""
            )),
        },
    }
}

impl Operator for FileOperator {
    fn answer(&mut self, _turn: u32, q: &Question) -> Result<Option<String>, String> {
        if let Some(a) = self.0.answers.get(&q.label) {
            return Ok(Some(a.clone()));
        }
        let text = q.text.to_lowercase();
        let by_text = self.0.answers.iter().find(|(k, _)| {
            k.as_str() != "*"
                && moa_console::dialogue::questions::normalize_label(k).is_none()
                && text.contains(&k.to_lowercase())
        });
        // `"*"` answers whatever nothing else matched.
        Ok(by_text
            .or_else(|| self.0.answers.get_key_value("*"))
            .map(|(_, v)| v.clone()))
    }

    fn confirm(&mut self, _turn: u32, proxies: &[Answered]) -> Result<Vec<Decision>, String> {
        proxies
            .iter()
            .map(|p| match self.0.proxy.get(&p.question.label) {
                Some(d) => decision(d),
                None => Ok(Decision::Accept),
            })
            .collect()
    }
}

/// Questions out as JSON lines on stdout, answers in as JSON lines on stdin.
struct StdinOperator;

fn read_json_line() -> Result<serde_json::Value, String> {
    let mut line = String::new();
    let n = std::io::stdin()
        .lock()
        .read_line(&mut line)
        .map_err(|e| e.to_string())?;
    if n == 0 {
        return Err("stdin ended while an answer was expected".into());
    }
    serde_json::from_str(&line).map_err(|e| format!("not a JSON line ({e}): {}", line.trim()))
}

impl Operator for StdinOperator {
    fn answer(&mut self, turn: u32, q: &Question) -> Result<Option<String>, String> {
        println!(
            "{}",
            json!({"event": "ASK", "turn": turn, "label": q.label, "text": q.text})
        );
        let _ = std::io::stdout().flush();
        let v = read_json_line()?;
        if v["label"] != q.label.as_str() {
            return Err(format!("expected the answer to {}, got {v}", q.label));
        }
        Ok(v["text"].as_str().map(str::to_string))
    }

    fn confirm(&mut self, turn: u32, proxies: &[Answered]) -> Result<Vec<Decision>, String> {
        let list: Vec<serde_json::Value> = proxies
            .iter()
            .map(|p| json!({"label": p.question.label, "question": p.question.text, "by": p.by.as_str(), "text": p.text}))
            .collect();
        println!(
            "{}",
            json!({"event": "CONFIRM", "turn": turn, "answers": list})
        );
        let _ = std::io::stdout().flush();
        let v = read_json_line()?;
        if v["accept"] == "all" {
            return Ok(vec![Decision::Accept; proxies.len()]);
        }
        let d = &v["decisions"];
        proxies
            .iter()
            .map(|p| match &d[p.question.label.as_str()] {
                serde_json::Value::Null => Ok(Decision::Accept),
                serde_json::Value::String(s) => decision(s),
                other => match other["edit"].as_str() {
                    Some(t) => Ok(Decision::Edit(t.to_string())),
                    None => Err(format!("decision for {}: {other}", p.question.label)),
                },
            })
            .collect()
    }
}

/// The session store the config names, or the default one.
pub(super) fn open_store(config: &SessionConfig) -> Result<Store> {
    let path = config.store.clone().unwrap_or_else(session::default_path);
    Ok(Store::open(&path)?)
}

fn write_tree(out: &Path, session: &str, name: &str, xml: &str) -> Result<PathBuf> {
    let dir = out.join(session);
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let path = dir.join(name);
    // BT.CPP-loadable: Selector is written as Fallback.
    let text = match moa_console::bt::parse_document(xml, name) {
        Ok(doc) => moa_console::bt::xml_write::write_document(
            &doc,
            moa_console::bt::xml_write::WriteOptions { btcpp: true },
        ),
        Err(_) => xml.to_string(),
    };
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(path)
}

/// Exit status: 0 planned, 1 error, 3 operator questions left unanswered (resume
/// with more answers), 4 the turn cap was reached.
pub fn plan(a: PlanArgs) -> Result<ExitCode> {
    let config = SessionConfig::load(&a.config)?;
    let Some(ps) = config.planner.clone() else {
        bail!(
            "{}: no [planner] section (planner.model names one of [models])",
            config.file
        );
    };
    let store = Arc::new(open_store(&config)?);
    let (session_id, instruction, memo) = match (&a.resume, &a.replay) {
        (Some(id), _) => {
            let s = store.session(id)?;
            (id.clone(), s.instruction, store.exchanges(id)?)
        }
        (None, Some(id)) => {
            let s = store.session(id)?;
            let new = store.create_session(&s.instruction, &std::fs::read_to_string(&a.config)?)?;
            (new, s.instruction, Vec::new())
        }
        (None, None) => {
            let instruction = a
                .instruction
                .clone()
                .expect("clap requires it without --resume");
            let id = store.create_session(&instruction, &std::fs::read_to_string(&a.config)?)?;
            (id, instruction, Vec::new())
        }
    };
    let mut providers: BTreeMap<String, Arc<dyn moa_console::llm::Provider>> = BTreeMap::new();
    let recording = match &a.replay {
        Some(id) => Some(store.exchanges(id)?),
        None => None,
    };
    for (name, m) in &config.models {
        let p: Arc<dyn moa_console::llm::Provider> = match &recording {
            Some(ex) => Arc::new(moa_console::llm::Replay::new(name, ex)),
            None => build_provider(name, m)?,
        };
        providers.insert(name.clone(), p);
    }
    let router: Arc<dyn LlmService> = Arc::new(
        Router::new(providers)
            .with_memo(memo)
            .with_recorder(store.clone().exchange_recorder(session_id.clone())),
    );
    let mut registry = load_dirs(&config.plugin_dirs);
    for f in &registry.failures {
        eprintln!("warning: plugin {}: {}", f.path.display(), f.reason);
    }
    registry.set_llm(router.clone());
    let budget = Duration::from_secs_f64(config.exec.constructor_s);
    let mut experts = PluginExperts {
        experts: Vec::new(),
        budget: Duration::from_secs_f64(config.exec.expert_call_s),
    };
    for e in &config.experts {
        let setup = moa_console::plugins::api::Setup {
            instance: e.name.as_str().into(),
            config_json: moa_console::exec::config::table_json(&e.config).into(),
            seed: config.seed.unwrap_or(0),
            base_dir: config.base_dir.display().to_string().into(),
        };
        let w = registry
            .new_expert(&e.plugin, setup, budget)
            .with_context(|| format!("expert '{}'", e.name))?;
        experts.experts.push((e.name.clone(), w));
    }
    let prompts = Prompts::load(ps.prompts_dir.as_deref())?;
    let vocabulary = Vocabulary {
        actions: config
            .vocabulary
            .actions
            .iter()
            .map(|(id, d)| Entry {
                id: id.clone(),
                description: d.clone(),
            })
            .collect(),
        conditions: config
            .vocabulary
            .conditions
            .iter()
            .map(|(id, d)| Entry {
                id: id.clone(),
                description: d.clone(),
            })
            .collect(),
    };
    if vocabulary.actions.is_empty() {
        bail!(
            "{}: [vocabulary.actions] is empty: the planner needs the robot's action IDs",
            config.file
        );
    }
    let mut operator: Box<dyn Operator> = match (&a.replay, a.answers.as_deref()) {
        (Some(recorded), _) => Box::new(RecordedOperator {
            store: store.clone(),
            session: recorded.clone(),
        }),
        (None, Some("-")) => Box::new(StdinOperator),
        (None, Some(path)) => {
            let text =
                std::fs::read_to_string(path).with_context(|| format!("cannot read {path}"))?;
            Box::new(FileOperator(
                toml::from_str(&text).with_context(|| format!("{path}: not an answers file"))?,
            ))
        }
        (None, None) => Box::new(FileOperator(AnswersFile::default())),
    };
    let mut dialogue = Dialogue {
        planner: Planner {
            llm: router.as_ref(),
            model: &ps.model,
            prompts: &prompts,
            vocabulary: &vocabulary,
            max_repairs: ps.max_repairs,
            max_questions: ps.max_questions,
        },
        experts: &mut experts,
        operator: operator.as_mut(),
        store: &store,
        session: &session_id,
        instruction: &instruction,
        limits: Limits {
            max_turns: ps.max_turns,
        },
    };
    let stdout = std::io::stdout();
    let mut write_err: Option<anyhow::Error> = None;
    let json_mode = a.json;
    let out_dir = a.out.clone();
    let sid = session_id.clone();
    let mut emit = |e: DialogueEvent| {
        let r: Result<()> = (|| {
            let mut out = stdout.lock();
            match &e {
                DialogueEvent::Tree { turn, version, xml, .. } => {
                    let path = write_tree(&out_dir, &sid, &format!("v{version}.xml"), xml)?;
                    if json_mode {
                        writeln!(out, "{}", json!({"event": "TREE", "turn": turn, "version": version, "path": path}))?;
                    } else {
                        writeln!(out, "turn {turn}: tree v{version} → {}", path.display())?;
                    }
                }
                _ if json_mode => writeln!(out, "{}", serde_json::to_string(&e)?)?,
                DialogueEvent::Question { label, text, .. } => writeln!(out, "  ? {label}: {text}")?,
                DialogueEvent::Answer { label, by, text, status, .. } => {
                    writeln!(out, "  → {label} [{by}, {status}]: {text}")?
                }
                DialogueEvent::Turn { turn, questions, proxy, rho, expert_calls } => writeln!(
                    out,
                    "turn {turn}: {questions} questions, {proxy} answered by experts ({expert_calls} calls), ρ = {rho:.2}"
                )?,
                DialogueEvent::Warning { message, .. } => writeln!(out, "  ! {message}")?,
            }
            Ok(())
        })();
        if let Err(err) = r {
            write_err.get_or_insert(err);
        }
    };
    let outcome = dialogue.run(&mut emit);
    if let Some(e) = write_err {
        return Err(e);
    }
    let outcome = match outcome {
        Ok(o) => o,
        Err(e) => {
            store.finish_session(&session_id, "failed", None, None)?;
            return Err(anyhow::Error::new(e).context(format!("session {session_id}")));
        }
    };
    let (tree, rho, turns, capped) = match outcome {
        Outcome::Done { tree, rho, turns } => (tree, rho, turns, false),
        Outcome::TurnCap { tree, rho, turns } => (tree, rho, turns, true),
        Outcome::NeedOperator { turn, questions } => {
            store.finish_session(&session_id, "waiting", None, None)?;
            let list: Vec<serde_json::Value> = questions
                .iter()
                .map(|q| json!({"label": q.label, "text": q.text}))
                .collect();
            if a.json {
                println!(
                    "{}",
                    json!({"event": "NEED_OPERATOR", "session": session_id, "turn": turn, "questions": list})
                );
            } else {
                println!("turn {turn}: the operator must answer (resume with --resume {session_id} --answers FILE):");
                for q in &questions {
                    println!("  {}: {}", q.label, q.text);
                }
            }
            return Ok(ExitCode::from(3));
        }
    };
    let path = write_tree(&a.out, &session_id, "final.xml", &tree)?;
    let status = if capped { "turn cap" } else { "planned" };
    store.finish_session(
        &session_id,
        status,
        Some(rho),
        Some(&path.display().to_string()),
    )?;
    if a.json {
        println!(
            "{}",
            json!({"event": "DONE", "session": session_id, "rho": rho, "turns": turns, "tree": path, "turn_cap": capped})
        );
    } else if capped {
        println!(
            "stopped at the turn cap ({turns} turns, planner.max_turns) with questions still coming; last tree: {} (session {session_id})",
            path.display()
        );
    } else {
        println!(
            "planned in {turns} turns, ρ = {rho:.2}: {} (session {session_id})",
            path.display()
        );
    }
    Ok(if capped {
        ExitCode::from(4)
    } else {
        ExitCode::SUCCESS
    })
}

pub fn sessions(cmd: SessionsCommand) -> Result<ExitCode> {
    let open = |p: &Option<PathBuf>| -> Result<Store> {
        Ok(Store::open(
            &p.clone().unwrap_or_else(session::default_path),
        )?)
    };
    match cmd {
        SessionsCommand::List(a) => {
            let s = open(&a.store)?.sessions()?;
            if a.json {
                println!("{}", serde_json::to_string(&s)?);
            } else {
                for r in s {
                    println!(
                        "{}  {:<9} ρ {:<5} {}",
                        r.id,
                        r.status,
                        r.rho
                            .map(|v| format!("{v:.2}"))
                            .unwrap_or_else(|| "–".into()),
                        r.instruction
                    );
                }
            }
        }
        SessionsCommand::Show(a) => {
            let st = open(&a.store)?;
            let s = st.session(&a.id)?;
            println!("{}: \"{}\" ({})", s.id, s.instruction, s.status);
            for r in st.answers(&a.id)? {
                println!(
                    "  turn {} {} {} → {} [{}, {}]",
                    r.turn, r.label, r.question, r.text, r.by, r.status
                );
            }
            for (v, t, _, _) in st.trees(&a.id)? {
                println!("  tree v{v} (turn {t})");
            }
        }
        SessionsCommand::Export(a) => {
            println!(
                "{}",
                serde_json::to_string_pretty(&open(&a.store)?.export(&a.id)?)?
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
