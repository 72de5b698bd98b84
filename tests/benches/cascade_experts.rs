//! The cascade measured (`make bench-cascade`, docs/benchmarks.md, issue 41): the
//! labelled questions of `benches/cascade/questions.toml` through the console's
//! own cascade (`dialogue::cascade::Cascade`, the partition it enforces) over
//! real expert plugins, one turn per session's cascade; per expert what it
//! answered and abstained on, its precision and recall, the misroutes
//! (answered by another expert than the labelled one, or answered where the
//! question should have been forwarded to the operator) and ρ.
//!
//! Rows: `expert-facts` over each cascade's facts files (offline, always); and,
//! where a model is given, `expert-llm` over the same knowledge (the robot's
//! platform spec, the recipe's facts file as its prerequisites P_k):
//! `MOA_CASCADE_LLM=embedded` (the embedded SmolLM2-135M, Q4_1), or
//! `MOA_CASCADE_LLM=http://127.0.0.1:8080/v1` (any OpenAI-compatible server,
//! `MOA_CASCADE_LLM_MODEL` its model name, default `smollm2`); with neither and
//! an executable `target/llama-server` (llama.cpp's server, issue 41 item 3),
//! the bench starts it on the Q8_0 GGUF and uses it. Runs the dev build of the
//! plugins (`make build`).

#[path = "common/llama.rs"]
mod llama;

use moa_console::cancel::CancelToken;
use moa_console::dialogue::cascade::Cascade;
use moa_console::dialogue::{By, Experts, MemoryJournal, Question};
use moa_console::llm::{build_provider, ModelConfig, Provider, Router};
use moa_console::plugins::{load_dirs, new_run_id, Registry, Worker};
use moa_console::session::PluginExperts;
use moa_plugin_api::{ExpertBox, Setup};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Deserialize)]
struct Set {
    cascades: BTreeMap<String, CascadeSpec>,
    q: Vec<Labelled>,
}

#[derive(Deserialize)]
struct CascadeSpec {
    experts: Vec<ExpertSpec>,
}

#[derive(Deserialize, Clone)]
struct ExpertSpec {
    name: String,
    facts: String,
    /// The robot's platform spec, which expert-llm renders as its P_k.
    platform: Option<String>,
}

#[derive(Deserialize)]
struct Labelled {
    cascade: String,
    text: String,
    expect: String,
    #[serde(default)]
    answer: Vec<String>,
}

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Facts,
    Llm,
}

fn expert(registry: &Registry, root: &Path, kind: Kind, e: &ExpertSpec) -> Worker<ExpertBox> {
    let embeddings = root.join("target/models/all-MiniLM-L6-v2");
    let (plugin, config) = match (kind, &e.platform) {
        (Kind::Facts, _) => (
            "expert-facts",
            serde_json::json!({"title": title(&e.name), "facts": e.facts, "embeddings": embeddings}),
        ),
        (Kind::Llm, Some(p)) => (
            "expert-llm",
            serde_json::json!({"title": title(&e.name), "model": "local", "platform": p}),
        ),
        (Kind::Llm, None) => (
            "expert-llm",
            serde_json::json!({"title": title(&e.name), "model": "local", "prerequisites": e.facts}),
        ),
    };
    let setup = Setup {
        instance: e.name.as_str().into(),
        config_json: config.to_string().into(),
        seed: 0,
        base_dir: root.display().to_string().into(),
        run: new_run_id().into(),
    };
    registry
        .new_expert(plugin, setup, Duration::from_secs(120))
        .unwrap_or_else(|err| panic!("{plugin} {}: {err}", e.name))
}

fn title(name: &str) -> &'static str {
    if name == "robot" {
        "Robot Expert"
    } else {
        "Task Domain Expert"
    }
}

/// One question's outcome: who answered it, with what.
struct Outcome<'a> {
    q: &'a Labelled,
    by: String,
    text: String,
    /// The experts that saw it and abstained.
    abstained: Vec<String>,
}

fn run<'s>(
    registry: &Registry,
    root: &Path,
    kind: Kind,
    set: &'s Set,
) -> (Vec<Outcome<'s>>, usize) {
    let mut out = Vec::new();
    let mut calls = 0;
    for (name, spec) in &set.cascades {
        let labelled: Vec<&Labelled> = set.q.iter().filter(|q| &q.cascade == name).collect();
        assert!(!labelled.is_empty(), "cascade {name} has no question");
        let questions: Vec<Question> = labelled
            .iter()
            .enumerate()
            .map(|(i, q)| Question::new(format!("Q{}", i + 1), q.text.clone()))
            .collect();
        // The session's own adapter over the plugin workers.
        let mut experts = PluginExperts {
            experts: spec
                .experts
                .iter()
                .map(|e| (e.name.clone(), expert(registry, root, kind, e)))
                .collect(),
            budget: Duration::from_secs(600),
        };
        let mut journal = MemoryJournal::default();
        let cancel = CancelToken::new();
        let passed = Cascade {
            experts: &mut experts,
            journal: &mut journal,
            cancel: &cancel,
        }
        .run(1, &questions, "")
        .expect("the cascade runs");
        eprintln!(
            "cascade {name}: {} of {} answered by experts",
            passed.proxies.len(),
            questions.len()
        );
        calls += passed.calls;
        for (q, l) in questions.iter().zip(&labelled) {
            let answered = passed.proxies.iter().find(|a| a.question.label == q.label);
            let (by, text) = match answered {
                Some(a) => (
                    match &a.by {
                        By::Agent(n) => n.clone(),
                        By::Operator => "operator".into(),
                    },
                    a.text.clone(),
                ),
                None => ("operator".into(), String::new()),
            };
            let abstained = experts
                .names()
                .into_iter()
                .take_while(|n| *n != by)
                .collect();
            out.push(Outcome {
                q: l,
                by,
                text,
                abstained,
            });
        }
    }
    (out, calls)
}

fn right(o: &Outcome) -> bool {
    let text = o.text.to_lowercase();
    o.by == o.q.expect
        && (o.by == "operator" || o.q.answer.iter().any(|a| text.contains(&a.to_lowercase())))
}

fn ratio(n: usize, d: usize) -> String {
    if d == 0 {
        "–".into()
    } else {
        format!("{:.2}", n as f64 / d as f64)
    }
}

fn report(row: &str, outcomes: &[Outcome], calls: usize, seconds: f64) {
    let mut names: Vec<String> = Vec::new();
    for o in outcomes {
        for n in o.abstained.iter().chain([&o.by]) {
            if n != "operator" && !names.contains(n) {
                names.push(n.clone());
            }
        }
        if o.q.expect != "operator" && !names.contains(&o.q.expect) {
            names.push(o.q.expect.clone());
        }
    }
    println!(
        "\n{row}: {} questions, {calls} expert calls, {seconds:.1} s\n",
        outcomes.len()
    );
    println!("| expert | saw | answered | abstained | right | wrong answer | misrouted here (another expert's) | answered, should forward | precision | recall |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for n in &names {
        let saw = outcomes
            .iter()
            .filter(|o| o.abstained.contains(n) || &o.by == n)
            .count();
        let mine: Vec<&Outcome> = outcomes.iter().filter(|o| &o.by == n).collect();
        let good = mine.iter().filter(|o| right(o)).count();
        let wrong = mine
            .iter()
            .filter(|o| &o.q.expect == n && !right(o))
            .count();
        let other = mine
            .iter()
            .filter(|o| &o.q.expect != n && o.q.expect != "operator")
            .count();
        let forward = mine.iter().filter(|o| o.q.expect == "operator").count();
        let labelled = outcomes.iter().filter(|o| &o.q.expect == n).count();
        println!(
            "| {n} | {saw} | {} | {} | {good} | {wrong} | {other} | {forward} | {} | {} |",
            mine.len(),
            saw - mine.len(),
            ratio(good, mine.len()),
            ratio(good, labelled)
        );
    }
    let to_operator: Vec<&Outcome> = outcomes.iter().filter(|o| o.by == "operator").collect();
    let should = outcomes.iter().filter(|o| o.q.expect == "operator").count();
    let rightly = to_operator
        .iter()
        .filter(|o| o.q.expect == "operator")
        .count();
    println!(
        "| (operator) | {} | {} | – | {rightly} | – | {} expert questions left to it | – | {} | {} |",
        outcomes.len(),
        to_operator.len(),
        to_operator.len() - rightly,
        ratio(rightly, to_operator.len()),
        ratio(rightly, should)
    );
    let proxied = outcomes.len() - to_operator.len();
    println!(
        "\nρ = {} ({proxied} of {} answered by an expert; {} labelled for an expert, so at most {}); right answers {} of {}",
        ratio(proxied, outcomes.len()),
        outcomes.len(),
        outcomes.len() - should,
        ratio(outcomes.len() - should, outcomes.len()),
        outcomes.iter().filter(|o| right(o)).count(),
        outcomes.len()
    );
    for o in outcomes.iter().filter(|o| !right(o)) {
        println!(
            "  miss: [{}] {:?}: expected {}, got {} {:?}",
            o.q.cascade, o.q.text, o.q.expect, o.by, o.text
        );
    }
}

/// The model behind the LLM row, if one is given or built: its config and a
/// server to keep alive while it runs.
fn llm_model(root: &Path) -> Option<(String, ModelConfig, Option<llama::Server>)> {
    let given = std::env::var("MOA_CASCADE_LLM")
        .ok()
        .filter(|v| !v.trim().is_empty());
    let (what, server, toml) = match given.as_deref() {
        Some("embedded") => {
            let gguf: PathBuf = root.join("target/models/smollm2/SmolLM2-135M-Instruct.Q4_1.gguf");
            (
                "the embedded SmolLM2-135M (Q4_1)".to_string(),
                None,
                format!(
                    "provider = \"embedded\"\nmodel = {:?}\nmax_tokens = 512\n",
                    gguf.display().to_string()
                ),
            )
        }
        Some(url) => (format!("the server at {url}"), None, server_model(url)),
        None => {
            let gguf = root.join("target/models/smollm2/SmolLM2-135M-Instruct.Q8_0.gguf");
            let server = llama::start(root, &gguf, 8192, "smollm2")?;
            let url = server.url.clone();
            (
                format!("target/llama-server (SmolLM2-135M Q8_0) at {url}"),
                Some(server),
                server_model(&url),
            )
        }
    };
    let config: ModelConfig = toml::from_str(&toml).expect("the LLM row's model config");
    Some((what, config, server))
}

fn server_model(url: &str) -> String {
    let model = std::env::var("MOA_CASCADE_LLM_MODEL").unwrap_or_else(|_| "smollm2".into());
    format!("provider = \"openai\"\nbase_url = {url:?}\nmodel = {model:?}\nmax_tokens = 512\ntemperature = 0.0\ntimeout_s = 300.0\n")
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let path = root.join("tests/benches/cascade/questions.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let set: Set = toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    for q in &set.q {
        assert!(
            set.cascades.contains_key(&q.cascade),
            "{}: no cascade {}",
            q.text,
            q.cascade
        );
        assert!(
            q.expect == "operator" || !q.answer.is_empty(),
            "{}: an expert's question needs its answer",
            q.text
        );
    }
    let mut registry = load_dirs(&[root.join("target/debug")]);
    let t0 = Instant::now();
    let (outcomes, calls) = run(&registry, &root, Kind::Facts, &set);
    report(
        "expert-facts (all-MiniLM-L6-v2, threshold 0.70; recipes by their [recipe])",
        &outcomes,
        calls,
        t0.elapsed().as_secs_f64(),
    );
    let Some((what, config, _server)) = llm_model(&root) else {
        println!("\nexpert-llm: no model given (MOA_CASCADE_LLM=embedded or an OpenAI-compatible URL) and no target/llama-server; row not run");
        return;
    };
    let provider: Arc<dyn Provider> =
        build_provider("local", &config).expect("the LLM row's provider");
    registry.set_llm(Arc::new(Router::new(BTreeMap::from([(
        "local".to_string(),
        provider,
    )]))));
    let t0 = Instant::now();
    let (outcomes, calls) = run(&registry, &root, Kind::Llm, &set);
    report(
        &format!("expert-llm over {what}"),
        &outcomes,
        calls,
        t0.elapsed().as_secs_f64(),
    );
}
