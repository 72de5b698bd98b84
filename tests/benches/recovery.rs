//! Task success with and without recovery: the smoothie session of
//! `tests/recovery.rs` on sim-aloha with a banana skill that succeeds with
//! probability P per attempt (three attempts per banana), over N seeded runs
//! each way. Without recovery a banana step that fails for good calls the
//! staff and the smoothie goes without it; with recovery the scripted planner
//! repairs the step with a kiwi step and the answers file keeps it. A run is a
//! task success when its tree succeeded and no staff was called. The
//! operator's extra answers are the recovery rounds' answers by the operator;
//! ρ is the rounds' mean.
//!
//! `cargo bench -p moa-e2e-tests --bench recovery` (`MOA_BENCH_RUNS`, default
//! 40; `MOA_BENCH_P`, default 0.3). Needs the debug build of the console and
//! sim-aloha (`make build`).

use moa_e2e_tests::recovery::{server, session};
use moa_e2e_tests::{console_in, plugin_dir};
use serde_json::Value;

fn env_or<T: std::str::FromStr>(key: &str, default: T) -> T {
    std::env::var(key)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

struct Tally {
    runs: usize,
    successes: usize,
    rounds: usize,
    kept: usize,
    operator_answers: usize,
    rho: Vec<f64>,
}

fn measure(runs: u32, p: f64, recovery: &str) -> Tally {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = server();
    let session = session(dir.path(), &server.url, p);
    let text = std::fs::read_to_string(&session).unwrap();
    std::fs::write(
        &session,
        format!("{text}\n[recovery]\nmax_repairs = 2\nmax_per_node = 2\n"),
    )
    .unwrap();
    std::fs::write(
        dir.path().join("answers.toml"),
        format!("[answers]\ncup = \"the tall glass\"\n{recovery}"),
    )
    .unwrap();
    let out = console_in(dir.path())
        .args([
            "run",
            &session.display().to_string(),
            "--json",
            "--no-record",
        ])
        .args([
            "--instruction",
            "Make a smoothie",
            "--answers",
            "answers.toml",
        ])
        .args(["--seed", "1", "--runs", &runs.to_string()])
        .output()
        .unwrap();
    let v: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let mut t = Tally {
        runs: 0,
        successes: 0,
        rounds: 0,
        kept: 0,
        operator_answers: 0,
        rho: Vec::new(),
    };
    let mut alerted = false;
    for e in &v {
        match e["event"].as_str().unwrap_or_default() {
            "RUN_STARTED" => alerted = false,
            "OPERATOR_ALERT" => alerted = true,
            "RUN_ENDED" => {
                t.runs += 1;
                if e["status"] == "SUCCESS" && !alerted {
                    t.successes += 1;
                }
            }
            "RECOVERY_STARTED" => t.rounds += 1,
            "RECOVERY_DECIDED" if e["decision"] == "accept" => t.kept += 1,
            "ANSWER" if e["by"] == "operator" && e["turn"].as_u64().is_some_and(|n| n >= 1000) => {
                t.operator_answers += 1
            }
            "TURN" if e["turn"].as_u64().is_some_and(|n| n >= 1000) => {
                if let Some(r) = e["rho"].as_f64() {
                    t.rho.push(r)
                }
            }
            _ => {}
        }
    }
    assert_eq!(
        t.runs,
        runs as usize,
        "every run ends: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    t
}

fn main() {
    let runs: u32 = env_or("MOA_BENCH_RUNS", 40);
    let p: f64 = env_or("MOA_BENCH_P", 0.3);
    let off = measure(runs, p, "");
    let on = measure(runs, p, "[recovery]\ndecision = \"accept\"\n");
    println!("| recovery | runs | task success | rounds | repairs kept | operator answers | ρ (rounds) |");
    println!("|---|---:|---:|---:|---:|---:|---:|");
    for (name, t) in [
        ("off (staff fallback)", &off),
        ("ask, kept by the operator", &on),
    ] {
        let rho = if t.rho.is_empty() {
            "–".to_string()
        } else {
            format!("{:.2}", t.rho.iter().sum::<f64>() / t.rho.len() as f64)
        };
        println!(
            "| {name} | {} | {:.0}% ({}/{}) | {} | {} | {} | {rho} |",
            t.runs,
            100.0 * t.successes as f64 / t.runs as f64,
            t.successes,
            t.runs,
            t.rounds,
            t.kept,
            t.operator_answers
        );
    }
}
