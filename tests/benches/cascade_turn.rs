//! LLM calls and wall time of a planning session for K = 1..5 experts, against a
//! scripted OpenAI-compatible server answering every call after 200 ms. Four
//! questions; expert k answers Qk only, so K ≤ 4 experts leave 4 − K questions to
//! the operator and K = 5 stops after the fourth expert (early exit: its residual
//! is empty). The release binary and expert-llm plugin are used, as an operator
//! would run them.

use moa_e2e_tests::{completion, plugin_file, target_dir, ScriptedServer};
use serde_json::Value;
use std::process::Command;
use std::time::{Duration, Instant};

const LATENCY: Duration = Duration::from_millis(200);

fn tree() -> String {
    let t = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/trees/smoothie.xml"),
    )
    .unwrap();
    format!("```xml\n{t}\n```")
}

fn main() {
    let release = target_dir().join("release");
    let bin = release.join("moa-console");
    let lib = release.join(plugin_file("moa-plugin-expert-llm"));
    assert!(
        bin.exists() && lib.exists(),
        "build first: cargo build --release -p moa-console -p moa-plugin-expert-llm (make bench-plan does)"
    );
    println!("| K experts | expert calls (turn 1) | LLM calls (session) | operator answers | session wall time | turn 1 wall time |");
    println!("|---:|---:|---:|---:|---:|---:|");
    for k in 1..=5usize {
        let dir = tempfile::tempdir().unwrap();
        std::fs::copy(&lib, dir.path().join(lib.file_name().unwrap())).unwrap();
        let tree = tree();
        let server = ScriptedServer::start(Box::new(move |_, body: &Value| {
            let p = body["messages"][0]["content"].as_str().unwrap_or_default();
            let reply = if p.contains("List the information") {
                if p.contains("What is known so far") {
                    "NONE".to_string()
                } else {
                    "Q1: one?\nQ2: two?\nQ3: three?\nQ4: four?".to_string()
                }
            } else if let Some(i) = p.find("You are the expert number ") {
                let n: usize = p[i + 26..]
                    .chars()
                    .take_while(|c| c.is_ascii_digit())
                    .collect::<String>()
                    .parse()
                    .unwrap();
                format!("a) Analysis\nonly Q{n}\nb) Answer\nQ{n}: answer {n}\nc) Output of questions not answered\n")
            } else {
                tree.clone()
            };
            (200, completion(&reply), LATENCY)
        }));
        let mut cfg = format!(
            "plugin_dirs = [{:?}]\nstore = \"s.sqlite\"\n[models.m]\nprovider = \"openai\"\nbase_url = \"{}/v1\"\nmodel = \"x\"\nretries = 0\n[planner]\nmodel = \"m\"\n",
            dir.path().display().to_string(),
            server.url
        );
        std::fs::write(dir.path().join("p.md"), "Answer only your own question.").unwrap();
        for e in 1..=k {
            cfg += &format!(
                "[[experts]]\nname = \"e{e}\"\nplugin = \"expert-llm\"\nconfig = {{ title = \"expert number {e}\", model = \"m\", prerequisites = \"p.md\" }}\n"
            );
        }
        cfg += "[vocabulary.actions]\n";
        for id in [
            "PutOneStrawberryInBlender",
            "PutOneBananaInBlender",
            "PutOneKiwiInBlender",
            "CloseBlenderLid",
            "SwitchBlenderOn",
            "SwitchBlenderOff",
            "InformStaffProblem",
        ] {
            cfg += &format!("{id} = \"\"\n");
        }
        cfg += "[vocabulary.conditions]\n";
        for id in [
            "IsStrawberryAvailable",
            "IsStrawberryInBlender",
            "IsBananaAvailable",
            "IsBananaInBlender",
            "IsKiwiAvailable",
            "IsKiwiInBlender",
            "IsBlenderLidClosed",
            "IsBlenderOn",
            "IsBlenderOff",
        ] {
            cfg += &format!("{id} = \"\"\n");
        }
        std::fs::write(dir.path().join("s.toml"), cfg).unwrap();
        std::fs::write(
            dir.path().join("a.toml"),
            "[answers]\nQ1 = \"op\"\nQ2 = \"op\"\nQ3 = \"op\"\nQ4 = \"op\"\n",
        )
        .unwrap();
        // Events are read as they come, so the turn is timed from the first tree
        // (turn 0) to the updated one (turn 1).
        let t0 = Instant::now();
        let mut child = Command::new(&bin)
            .current_dir(dir.path())
            .env("XDG_STATE_HOME", dir.path())
            .args([
                "plan",
                "--json",
                "--instruction",
                "Make a smoothie",
                "--answers",
                "a.toml",
                "--config",
                "s.toml",
            ])
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let mut events: Vec<(Duration, Value)> = Vec::new();
        for line in std::io::BufRead::lines(std::io::BufReader::new(child.stdout.take().unwrap())) {
            events.push((t0.elapsed(), serde_json::from_str(&line.unwrap()).unwrap()));
        }
        assert!(child.wait().unwrap().success());
        let wall = t0.elapsed();
        let at = |turn: u64| {
            events
                .iter()
                .find(|(_, e)| e["event"] == "TREE" && e["turn"] == turn)
                .map(|(t, _)| *t)
                .unwrap()
        };
        let turn_time = at(1) - at(0);
        let turn = &events.iter().find(|(_, e)| e["event"] == "TURN").unwrap().1;
        let calls = server.requests.lock().unwrap().len();
        let operator = events
            .iter()
            .filter(|(_, e)| e["event"] == "ANSWER" && e["by"] == "operator")
            .count();
        println!(
            "| {k} | {} | {calls} | {operator} | {:.2} s | {:.2} s |",
            turn["expert_calls"],
            wall.as_secs_f64(),
            turn_time.as_secs_f64()
        );
    }
}
