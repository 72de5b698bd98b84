//! The offline planner (`make bench-planner`): the smoothie and the cocktail with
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

use moa_e2e_tests::built;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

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
}

fn plan(root: &Path, task: &Task, mode: &'static str, drafts: bool, dir: &Path) -> Row {
    let config = with_mode(root, task.config, mode, drafts, dir);
    let t0 = Instant::now();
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
    };
    let Some(tree) = done.and_then(|d| d["tree"].as_str()) else {
        let err = String::from_utf8_lossy(&out.stderr);
        row.note = format!("no tree: {}", err.lines().next().unwrap_or("").trim());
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
    row
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir().unwrap();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "offline planner, SmolLM2-135M (Q8_0), {threads} cores; N-TED to the hand-written tree\n"
    );
    println!(
        "| task | mode | N-TED | planning | model calls | generated tokens | decode | turns | |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|---|");
    for task in &TASKS {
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
