//! The offline planner (`make bench-planner`). First issue 41's bench: nine
//! tasks over vocabularies at least twice what each needs (`bench_tasks`), each with
//! its scripted answers; per task the N-TED and node similarity to the
//! reference, the questions and how many reached the operator, the inclusion
//! batches a turn, the encoder's guesses against the reference, ρ, the model
//! calls, the wall and CPU time (docs/benchmarks.md). Then the smoothie and the cocktail with
//! their example answers, planned by the embedded SmolLM2-135M in steps mode and,
//! in the same run, in free-XML mode; then five tasks steps mode was not built
//! on (tea, plants, table, laundry, pancakes: `examples/sessions/unseen/`); per plan the normalised TED of the final
//! tree to the hand-written reference (by `eval ted`), the planning wall time, the
//! model calls, the tokens they generated and the decode rate (tokens a second
//! after each call's first, from `LLM_CALL`'s `first_token_ms`). Runs the dev
//! build `make demo` uses.
//!
//! Free-XML mode runs the same session with `mode = "xml"`: the config is copied
//! to a temporary directory with its relative paths made absolute.

#[path = "common/llama.rs"]
mod llama;

use moa_e2e_tests::built;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::Instant;

/// The `[models.planner]` every session plans with instead of its own, when
/// the bench is given a server (`MOA_BENCH_PLANNER_GGUF`, `MOA_BENCH_PLANNER_URL`).
static PLANNER: OnceLock<Option<String>> = OnceLock::new();

struct Task {
    name: &'static str,
    config: &'static str,
    instruction: &'static str,
    answers: &'static str,
    reference: &'static str,
    /// Also planned in free-XML mode (the two tasks steps mode was built on).
    xml_too: bool,
}

/// An unseen task: `examples/sessions/unseen/NAME.toml`, its answers beside it,
/// its reference `examples/trees/unseen/NAME.xml` (compiled by `bt steps` from
/// NAME.steps).
const fn unseen(
    name: &'static str,
    config: &'static str,
    answers: &'static str,
    reference: &'static str,
    instruction: &'static str,
) -> Task {
    Task {
        name,
        config,
        instruction,
        answers,
        reference,
        xml_too: false,
    }
}

const TASKS: [Task; 7] = [
    Task {
        name: "smoothie",
        config: "examples/sessions/demo.toml",
        instruction: "Make a smoothie",
        answers: "examples/sessions/demo-answers.toml",
        reference: "examples/trees/smoothie.xml",
        xml_too: true,
    },
    Task {
        name: "cocktail",
        config: "examples/sessions/cocktail.toml",
        instruction: "Make a Margarita",
        answers: "examples/sessions/cocktail-answers.toml",
        reference: "examples/trees/cocktail.xml",
        xml_too: true,
    },
    unseen(
        "tea",
        "examples/sessions/unseen/tea.toml",
        "examples/sessions/unseen/tea-answers.toml",
        "examples/trees/unseen/tea.xml",
        "Make a cup of tea with two sugars",
    ),
    unseen(
        "plants",
        "examples/sessions/unseen/plants.toml",
        "examples/sessions/unseen/plants-answers.toml",
        "examples/trees/unseen/plants.xml",
        "Water the plants",
    ),
    unseen(
        "table",
        "examples/sessions/unseen/table.toml",
        "examples/sessions/unseen/table-answers.toml",
        "examples/trees/unseen/table.xml",
        "Set the table for dinner",
    ),
    unseen(
        "laundry",
        "examples/sessions/unseen/laundry.toml",
        "examples/sessions/unseen/laundry-answers.toml",
        "examples/trees/unseen/laundry.xml",
        "Do the laundry",
    ),
    unseen(
        "pancakes",
        "examples/sessions/unseen/pancakes.toml",
        "examples/sessions/unseen/pancakes-answers.toml",
        "examples/trees/unseen/pancakes.xml",
        "Make three pancakes",
    ),
];

/// `config` with `mode` set under [planner] (and the embedded model's drafts
/// off unless `drafts`), written to `dir` with every `"../` path of the
/// examples made absolute.
fn with_mode(root: &Path, config: &str, mode: &str, drafts: bool, dir: &Path) -> PathBuf {
    let path = root.join(config);
    let base = path.parent().unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let text = text
        .replace("\"../", &format!("\"{}/../", base.display()))
        .replace("[planner]\n", &format!("[planner]\nmode = \"{mode}\"\n"));
    let text = match PLANNER.get().cloned().flatten() {
        Some(block) => with_planner(&text, &block),
        None => text,
    };
    let text = if drafts {
        text
    } else {
        text.replace(
            "provider = \"embedded\"\n",
            "provider = \"embedded\"\ndrafts = false\n",
        )
    };
    let out = dir.join(format!(
        "{mode}-{drafts}-{}",
        path.file_name().unwrap().to_string_lossy()
    ));
    std::fs::write(&out, text).unwrap();
    out
}

/// `text` with the body of its `[models.planner]` table replaced by `block`.
fn with_planner(text: &str, block: &str) -> String {
    let head = "[models.planner]\n";
    let Some(at) = text.find(head) else {
        return text.to_string();
    };
    let body = at + head.len();
    let end = text[body..]
        .find("\n[")
        .map_or(text.len(), |k| body + k + 1);
    format!("{}{block}\n{}", &text[..body], &text[end..])
}

/// The planner's server, if the bench is given one: `MOA_BENCH_PLANNER_GGUF`
/// starts `target/llama-server` on that GGUF; `MOA_BENCH_PLANNER_URL` names an
/// OpenAI-compatible server already running (`MOA_BENCH_PLANNER_MODEL` its
/// model, default `smollm2`). Its grammars go as GBNF (llama.cpp's `grammar`).
fn planner_server(root: &Path) -> (Option<llama::Server>, Option<(String, String)>) {
    let var = |k| {
        std::env::var(k)
            .ok()
            .filter(|v: &String| !v.trim().is_empty())
    };
    let model = var("MOA_BENCH_PLANNER_MODEL").unwrap_or_else(|| "smollm2".into());
    if let Some(gguf) = var("MOA_BENCH_PLANNER_GGUF") {
        let server = llama::start(root, Path::new(&gguf), 8192, &model).unwrap_or_else(|| {
            panic!("MOA_BENCH_PLANNER_GGUF: no target/llama-server serving {gguf}")
        });
        let url = server.url.clone();
        return (Some(server), Some((url, format!("llama-server on {gguf}"))));
    }
    (
        None,
        var("MOA_BENCH_PLANNER_URL").map(|u| (u.clone(), format!("the server at {u}"))),
    )
}

/// The fewest tokens a call decodes to count in the decode rate.
const DECODE_MIN: u64 = 8;

struct Row {
    task: &'static str,
    mode: &'static str,
    nted: Option<f64>,
    seconds: f64,
    calls: usize,
    generated: u64,
    /// Tokens a second after each call's first, over the calls that decoded
    /// at least `DECODE_MIN` tokens (the prompt's reading left out).
    decode: Option<f64>,
    turns: String,
    note: String,
    /// Each call's tokens and the final tree: what drafts must not change.
    replies: (Vec<Option<u64>>, Option<String>),
    /// The plan process's CPU time (user + system).
    cpu: f64,
    /// Its JSON events and the final tree's path.
    events: Vec<serde_json::Value>,
    tree: Option<String>,
}

/// CPU seconds (user + system) of the children waited for so far.
fn children_cpu() -> f64 {
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: getrusage writes the struct it is given.
    unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut u) };
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 / 1e6;
    s(u.ru_utime) + s(u.ru_stime)
}

fn plan(root: &Path, task: &Task, mode: &'static str, drafts: bool, dir: &Path) -> Row {
    let config = with_mode(root, task.config, mode, drafts, dir);
    let (t0, cpu0) = (Instant::now(), children_cpu());
    let out = Command::new(built("moa-console"))
        .current_dir(dir)
        .env("XDG_STATE_HOME", dir)
        .env("XDG_DATA_HOME", dir)
        .args([
            "plan",
            "--json",
            "--instruction",
            task.instruction,
            "--config",
        ])
        .arg(&config)
        .arg("--answers")
        .arg(root.join(task.answers))
        .arg("--out")
        .arg(dir.join(format!("plans-{}-{mode}-{drafts}", task.name)))
        .output()
        .unwrap();
    let seconds = t0.elapsed().as_secs_f64();
    let cpu = children_cpu() - cpu0;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let events: Vec<serde_json::Value> = stdout
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let llm: Vec<&serde_json::Value> = events.iter().filter(|e| e["event"] == "LLM_CALL").collect();
    let generated = llm
        .iter()
        .filter_map(|e| e["completion_tokens"].as_u64())
        .sum();
    let (mut after_first, mut decoding_s) = (0u64, 0f64);
    for e in &llm {
        let (Some(n), Some(first), Some(total)) = (
            e["completion_tokens"].as_u64(),
            e["first_token_ms"].as_f64(),
            e["latency_ms"].as_f64(),
        ) else {
            continue;
        };
        if n >= DECODE_MIN {
            after_first += n - 1;
            decoding_s += (total - first) / 1e3;
        }
    }
    let decode = (decoding_s > 0.0).then(|| after_first as f64 / decoding_s);
    let done = events.iter().find(|e| e["event"] == "DONE");
    let mut row = Row {
        task: task.name,
        mode,
        nted: None,
        seconds,
        calls: llm.len(),
        generated,
        decode,
        turns: done.map_or("–".into(), |d| d["turns"].to_string()),
        note: String::new(),
        replies: (
            llm.iter()
                .map(|e| e["completion_tokens"].as_u64())
                .collect(),
            done.and_then(|d| d["tree"].as_str())
                .and_then(|t| std::fs::read_to_string(t).ok()),
        ),
        cpu,
        tree: done.and_then(|d| d["tree"].as_str()).map(str::to_string),
        events: Vec::new(),
    };
    let Some(tree) = done.and_then(|d| d["tree"].as_str()) else {
        let err = String::from_utf8_lossy(&out.stderr);
        row.note = format!("no tree: {}", err.lines().next().unwrap_or("").trim());
        row.events = events;
        return row;
    };
    let ted = Command::new(built("moa-console"))
        .args(["eval", "ted", "--json", tree])
        .arg(root.join(task.reference))
        .output()
        .unwrap();
    match serde_json::from_slice::<serde_json::Value>(&ted.stdout) {
        Ok(v) => row.nted = v["normalized"].as_f64(),
        Err(_) => {
            row.note = String::from_utf8_lossy(&ted.stderr)
                .lines()
                .next()
                .unwrap_or("")
                .to_string()
        }
    }
    row.events = events;
    row
}

/// Issue 41's bench (`moa_e2e_tests::BENCH_TASKS`, then the tea over its
/// kitchen); each a vocabulary at least twice what the task
/// needs, distractors with and without parameters, scripted answers whose
/// `[steps]` say what the task needs, an expert-facts recipe where a lab would
/// have one.
fn bench_tasks() -> impl Iterator<Item = (&'static str, &'static str)> {
    moa_e2e_tests::BENCH_TASKS
        .into_iter()
        .chain([("tea-kitchen", "Make a cup of tea with two sugars")])
}

/// The action IDs a tree names (its staff action left out).
fn actions(xml: &str) -> std::collections::BTreeSet<String> {
    xml.split("<Action ID=\"")
        .skip(1)
        .filter_map(|s| s.split('"').next())
        .filter(|a| *a != "InformStaffProblem")
        .map(str::to_string)
        .collect()
}

/// What one plan's events say of its dialogue.
#[derive(Default)]
struct Dialogue {
    questions: u64,
    inclusion: usize,
    by_experts: usize,
    to_operator: usize,
    inclusion_to_operator: usize,
    /// The most operator batches holding inclusion questions in one turn.
    batches_per_turn: usize,
    /// Inclusion guesses the operator's answer went against.
    flipped: usize,
    rho: Option<f64>,
}

fn dialogue(events: &[serde_json::Value]) -> Dialogue {
    let mut d = Dialogue::default();
    let of = |name: &'static str| events.iter().filter(move |e| e["event"] == name);
    d.questions = of("TURN").filter_map(|t| t["questions"].as_u64()).sum();
    d.inclusion = of("QUESTION")
        .filter(|q| q["allowed"]["kind"] == "include")
        .count();
    let mut per_turn = std::collections::BTreeMap::<u64, usize>::new();
    for p in of("OPERATOR_PENDING") {
        let qs = p["questions"].as_array().cloned().unwrap_or_default();
        d.to_operator += qs.len();
        let inc: Vec<_> = qs
            .iter()
            .filter(|q| q["allowed"]["kind"] == "include")
            .collect();
        if !inc.is_empty() {
            *per_turn.entry(p["turn"].as_u64().unwrap_or(0)).or_default() += 1;
        }
        d.inclusion_to_operator += inc.len();
        for q in inc {
            let said = of("ANSWER").find(|a| {
                a["turn"] == p["turn"] && a["label"] == q["label"] && a["by"] == "operator"
            });
            let yes = said.and_then(|a| a["text"].as_str()) == Some("yes");
            if said.is_some() && q["allowed"]["guess"].as_bool() != Some(yes) {
                d.flipped += 1;
            }
        }
    }
    d.batches_per_turn = per_turn.values().copied().max().unwrap_or(0);
    d.by_experts = of("ANSWER").filter(|a| a["by"] != "operator").count();
    d.rho = of("DONE").next().and_then(|e| e["rho"].as_f64());
    d
}

/// How many inclusion questions' guesses (the encoder's cosine against 0.20)
/// say what the reference does: a step is needed when the reference has it.
fn right_guesses(
    events: &[serde_json::Value],
    wanted: &std::collections::BTreeSet<String>,
) -> String {
    let guesses: Vec<(bool, bool)> = events
        .iter()
        .filter(|e| e["event"] == "QUESTION" && e["allowed"]["kind"] == "include")
        .filter_map(|q| {
            let action = q["allowed"]["action"].as_str()?;
            Some((q["allowed"]["guess"].as_bool()?, wanted.contains(action)))
        })
        .collect();
    let right = guesses.iter().filter(|(g, w)| g == w).count();
    let missed = guesses.iter().filter(|(g, w)| !g && *w).count();
    format!("{right} of {} ({missed} needed guessed no)", guesses.len())
}

/// Node similarity of the plan against the reference (`eval similarity`).
fn similarity(root: &Path, tree: &str, reference: &str) -> Option<f64> {
    let out = Command::new(built("moa-console"))
        .args(["eval", "similarity", "--json", tree])
        .arg(root.join(reference))
        .arg("--model")
        .arg(root.join("target/models/all-MiniLM-L6-v2"))
        .output()
        .ok()?;
    serde_json::from_slice::<serde_json::Value>(&out.stdout).ok()?["similarity"].as_f64()
}

/// Issue 41's table: each bench task planned once in steps mode.
fn bench(root: &Path, dir: &Path, only: &dyn Fn(&str) -> bool) {
    println!("\n| task | step actions (needed) | N-TED | encoder guesses right (0.20) | node similarity | questions | asked of the operator (inclusion) | inclusion batches a turn | guesses flipped | answered by experts | ρ | distractors kept | needed dropped | model calls | planning | CPU | |");
    println!(
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"
    );
    for (name, instruction) in bench_tasks() {
        if !only(name) {
            continue;
        }
        let config = format!("examples/sessions/unseen/{name}.toml");
        let answers = if name == "tea-kitchen" {
            "examples/sessions/unseen/tea-answers.toml".to_string()
        } else {
            format!("examples/sessions/unseen/{name}-answers.toml")
        };
        let reference = format!(
            "examples/trees/unseen/{}.xml",
            name.trim_end_matches("-kitchen")
        );
        let task = Task {
            name,
            config: Box::leak(config.clone().into_boxed_str()),
            instruction,
            answers: Box::leak(answers.into_boxed_str()),
            reference: Box::leak(reference.clone().into_boxed_str()),
            xml_too: false,
        };
        let r = plan(root, &task, "steps", true, dir);
        let d = dialogue(&r.events);
        let vocabulary = std::fs::read_to_string(root.join(&config)).unwrap();
        let steps = vocabulary.matches("[vocabulary.actions.").count();
        let wanted = actions(&std::fs::read_to_string(root.join(&reference)).unwrap());
        let got = r
            .tree
            .as_deref()
            .and_then(|t| std::fs::read_to_string(t).ok())
            .map(|x| actions(&x))
            .unwrap_or_default();
        let sim = r
            .tree
            .as_deref()
            .and_then(|t| similarity(root, t, &reference));
        println!(
            "| {name} | {steps} ({}) | {} | {} | {} | {} ({} inclusion) | {} ({}) | {} | {} of {} | {} | {} | {} | {} | {} | {:.1} s | {:.1} s | {} |",
            wanted.len(),
            r.nted.map_or("–".into(), |n| format!("{n:.3}")),
            right_guesses(&r.events, &wanted),
            sim.map_or("–".into(), |s| format!("{s:.3}")),
            d.questions,
            d.inclusion,
            d.to_operator,
            d.inclusion_to_operator,
            d.batches_per_turn,
            d.flipped,
            d.inclusion_to_operator,
            d.by_experts,
            d.rho.map_or("–".into(), |x| format!("{x:.2}")),
            got.difference(&wanted).count(),
            wanted.difference(&got).count(),
            r.calls,
            r.seconds,
            r.cpu,
            r.note
        );
    }
}

/// The load average, as /proc/loadavg gives it (the machine may be shared).
fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|l| l.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir().unwrap();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    // MOA_BENCH_TASKS=moka,cat runs only those tasks (of either table).
    let chosen = std::env::var("MOA_BENCH_TASKS")
        .ok()
        .filter(|c| !c.trim().is_empty());
    let only = |name: &str| {
        chosen
            .as_deref()
            .is_none_or(|c| c.split(',').any(|t| t.trim() == name))
    };
    let (_server, given) = planner_server(&root);
    let model = std::env::var("MOA_BENCH_PLANNER_MODEL").unwrap_or_else(|_| "smollm2".into());
    let planner = match &given {
        Some((url, what)) => {
            PLANNER.get_or_init(|| Some(format!(
                "provider = \"openai\"\nbase_url = {url:?}\nmodel = {model:?}\nconstraint = \"grammar\"\ntemperature = 0.0\nmax_tokens = 1024\ntimeout_s = 300\n"
            )));
            format!("{model} through {what}")
        }
        None => "SmolLM2-135M (each session's GGUF: Q4_1 as `make demo`)".to_string(),
    };
    println!(
        "planner {planner}, {threads} cores, load {} at the start; N-TED to the hand-written tree",
        load()
    );
    bench(&root, dir.path(), &only);
    println!("\nload {} after the bench tasks\n", load());
    if !TASKS.iter().any(|t| only(t.name)) {
        return;
    }
    println!(
        "| task | mode | N-TED | planning | model calls | generated tokens | decode | turns | |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|---|");
    for task in TASKS.iter().filter(|t| only(t.name)) {
        // Free XML decodes long replies: first one token a pass (the anchor),
        // then with drafts, which must give the same calls and tree.
        let runs: &[(&'static str, bool)] = if task.xml_too {
            &[("steps", true), ("xml", false), ("xml", true)]
        } else {
            &[("steps", true)]
        };
        let mut anchor = None;
        for &(mode, drafts) in runs {
            let mut r = plan(&root, task, mode, drafts, dir.path());
            if mode == "xml" && !drafts {
                anchor = Some(r.replies.clone());
            } else if mode == "xml" {
                let same = anchor.as_ref() == Some(&r.replies);
                r.note = format!(
                    "{}drafts on: {}",
                    r.note,
                    if same {
                        "the same calls and tree"
                    } else {
                        "NOT the same calls and tree"
                    }
                );
            }
            println!(
                "| {} | {}{} | {} | {:.1} s | {} | {} | {} | {} | {} |",
                r.task,
                r.mode,
                if drafts { "" } else { ", one token a pass" },
                r.nted.map_or("–".into(), |n| format!("{n:.3}")),
                r.seconds,
                r.calls,
                r.generated,
                r.decode.map_or("–".into(), |d| format!("{d:.1} tokens/s")),
                r.turns,
                r.note
            );
        }
    }
}
