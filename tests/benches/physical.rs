//! The paper's Table IV and Sec. V-C in physics: on mujoco-aloha's smoothie
//! tabletop (examples/sessions/physical.toml: gym-aloha's rig in MuJoCo, the
//! scripted policy through inverse kinematics, the state checker), with the
//! noise of that config (the policy's aim, the arms' calibration and jitter,
//! the pieces' places), and nothing that decides a success:
//!
//! 1. each vocabulary action N times (a tree of the action and its verifying
//!    condition, a fresh table per seed; the switch-off's table starts with
//!    the blender on), its per-attempt success with its standard error
//!    (`moa-console stats`);
//! 2. the horizon estimate of the smoothie tree from those measured rates
//!    (`bt estimate --from-runs`);
//! 3. the smoothie tree M times (`exec --runs M`): the measured end-to-end
//!    success (the tree succeeded and no staff was called) with its standard
//!    error, beside the estimate, and the per-attempt rates in the tree;
//! 4. the repair on a physical failure: the same M runs planned and run by
//!    `run` with a scripted planner on 127.0.0.1 that plans the smoothie tree
//!    and, asked to repair a step that failed for good, gives the step again
//!    (its pieces, dropped beside the jar or missed on the counter, are still
//!    there to pick), with `[recovery] mode = "off"` (the paper's staff
//!    fallback) and `"auto"`; what became of the failed pieces (the checker's
//!    reasons: dropped beside the jar, missed, fell off the table).
//!
//! `make bench-physics` (MOA_BENCH_N, MOA_BENCH_M: default 50 each;
//! MOA_BENCH_SEED: the first seed, default 1; MOA_BENCH_PARTS: any of
//! "actions,smoothie,recovery", default all). Simulated clock, no cameras.
//! Needs the debug build of the console and mujoco-aloha (`make mujoco`).

use moa_e2e_tests::{console_in, plugin_dir, ScriptedServer};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Instant;

fn env_or<T: std::str::FromStr>(key: &str, default: T) -> T {
    std::env::var(key)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples")
}

/// The actions, their verifying conditions, and what their table starts with.
const ACTIONS: [(&str, &str, &str); 6] = [
    ("PutOneStrawberryInBlender", "IsStrawberryInBlender", ""),
    ("PutOneBananaInBlender", "IsBananaInBlender", ""),
    ("PutOneKiwiInBlender", "IsKiwiInBlender", ""),
    ("CloseBlenderLid", "IsBlenderLidClosed", ""),
    ("SwitchBlenderOn", "IsBlenderOn", ""),
    ("SwitchBlenderOff", "IsBlenderOff", "blender_on"),
];

/// physical.toml's execution half (robot, policy, checker, exec), its plugin
/// folder `dir`, its platform named by its path; `robot_extra` set in the
/// robot's config; `more` (TOML) added.
fn session(dir: &Path, robot_extra: &[(&str, toml::Value)], more: &str) -> String {
    let text = std::fs::read_to_string(examples().join("sessions/physical.toml")).unwrap();
    let mut t: toml::Table = toml::from_str(&text).unwrap();
    let mut out = toml::Table::new();
    out.insert(
        "plugin_dirs".into(),
        toml::Value::Array(vec![dir.display().to_string().into()]),
    );
    for key in [
        "default_policy",
        "default_checker",
        "robot",
        "policies",
        "checkers",
        "exec",
    ] {
        out.insert(
            key.into(),
            t.remove(key)
                .unwrap_or_else(|| panic!("physical.toml has no {key}")),
        );
    }
    let robot = out["robot"]["config"].as_table().unwrap().clone();
    let mut robot = robot;
    for (k, v) in robot_extra {
        robot.insert(k.to_string(), v.clone());
    }
    out["robot"]
        .as_table_mut()
        .unwrap()
        .insert("config".into(), robot.into());
    let exec = out["exec"].as_table_mut().unwrap();
    let platform = examples().join("platforms/aloha-mujoco.toml");
    exec.insert("platform".into(), platform.display().to_string().into());
    let more: toml::Table = toml::from_str(more).unwrap();
    out.extend(more);
    toml::to_string(&out).unwrap()
}

fn one_action_tree(action: &str, condition: &str) -> String {
    format!(
        r#"<root BTCPP_format="4" main_tree_to_execute="One">
  <BehaviorTree ID="One">
    <Sequence>
      <Action ID="{action}"/>
      <Condition ID="{condition}"/>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel><Action ID="{action}"/><Condition ID="{condition}"/></TreeNodesModel>
</root>"#
    )
}

fn run_console(dir: &Path, args: &[&str]) -> (String, String) {
    let out = console_in(dir).args(args).output().unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    );
    // exec with --runs exits 0 once every run finished, whatever they gave.
    assert!(
        out.status.code().is_some_and(|c| c == 0 || c == 1),
        "moa-console {args:?}: {stderr}"
    );
    (stdout, stderr)
}

#[derive(Debug, Clone, serde::Deserialize)]
struct Rate {
    action_id: String,
    successes: u64,
    attempts: u64,
    rate: f64,
    std_error: f64,
}

fn rates(dir: &Path, record: &Path) -> Vec<Rate> {
    let (out, _) = run_console(
        dir,
        &["stats", "--record", &record.display().to_string(), "--json"],
    );
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("stats: {e}: {out}"))
}

fn estimate(dir: &Path, record: &Path) -> f64 {
    let tree = examples().join("trees/smoothie.xml");
    let (out, _) = run_console(
        dir,
        &[
            "bt",
            "estimate",
            &tree.display().to_string(),
            "--from-runs",
            &record.display().to_string(),
            "--json",
        ],
    );
    let v: Value =
        serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("estimate: {e}: {out}"));
    v["estimate"].as_f64().unwrap()
}

/// Per run: did it succeed without staff; the staff alerts; the failures'
/// reasons (VERDICTs of verifying conditions that did not hold).
#[derive(Default)]
struct Runs {
    runs: usize,
    successes: usize,
    alerts: usize,
    rounds: usize,
    kept: usize,
    failures: Vec<String>,
    /// Rounds that kept nothing: their decision and why.
    declined: Vec<String>,
    /// Repair rounds by the action that had failed.
    repaired: std::collections::BTreeMap<String, usize>,
    /// Runs with a repair of that action that ended in task success.
    repaired_ok: std::collections::BTreeMap<String, usize>,
    /// Staff calls by the fallback's node name.
    alerts_by: std::collections::BTreeMap<String, usize>,
}

fn tally(stdout: &str) -> Runs {
    let mut r = Runs::default();
    let mut alerted = false;
    let mut repaired_here: std::collections::BTreeSet<String> = Default::default();
    for line in stdout.lines() {
        let Ok(e) = serde_json::from_str::<Value>(line) else {
            continue;
        };
        match e["event"].as_str().unwrap_or_default() {
            "RUN_STARTED" => {
                alerted = false;
                repaired_here.clear();
            }
            "OPERATOR_ALERT" => {
                alerted = true;
                r.alerts += 1;
                let name = e["name"].as_str().unwrap_or("(unnamed)");
                *r.alerts_by.entry(name.to_string()).or_default() += 1;
            }
            "VERDICT" if e["verdict"] != "holds" => {
                if let Some(reason) = e["reason"].as_str() {
                    if reason.contains("in the jar:")
                        || reason.contains("the lid is")
                        || reason.contains("the switch")
                    {
                        r.failures.push(reason.to_string());
                    }
                }
            }
            "RUN_ENDED" => {
                r.runs += 1;
                if e["status"] == "SUCCESS" && !alerted {
                    r.successes += 1;
                    for a in &repaired_here {
                        *r.repaired_ok.entry(a.clone()).or_default() += 1;
                    }
                }
            }
            "RECOVERY_STARTED" => {
                r.rounds += 1;
                let action = e["failure"]["failed_action"].as_str().unwrap_or("(none)");
                *r.repaired.entry(action.to_string()).or_default() += 1;
                repaired_here.insert(action.to_string());
            }
            "RECOVERY_DECIDED" if e["decision"] == "accept" => r.kept += 1,
            "RECOVERY_DECIDED" => r.declined.push(format!(
                "{}: {}",
                e["decision"].as_str().unwrap_or_default(),
                e["why"].as_str().unwrap_or_default()
            )),
            _ => {}
        }
    }
    r
}

fn se(k: usize, n: usize) -> f64 {
    let p = k as f64 / n as f64;
    (p * (1.0 - p) / n as f64).sqrt()
}

/// Kinds of failure from the checker's reasons.
fn kinds(failures: &[String]) -> String {
    let mut counts: std::collections::BTreeMap<&str, usize> = Default::default();
    for f in failures {
        let kind = if f.contains("dropped beside the jar") {
            "dropped beside the jar"
        } else if f.contains("the grasp missed") {
            "grasp missed"
        } else if f.contains("fell off the table") {
            "fell off the table"
        } else if f.contains("still in a gripper") {
            "still held"
        } else if f.contains("rests outside the jar") {
            "on the blender, outside the jar"
        } else if f.contains("moved") {
            "moved along the counter"
        } else if f.contains("the lid is") {
            "lid not seated"
        } else if f.contains("the switch") {
            "switch short of its end"
        } else {
            "other"
        };
        *counts.entry(kind).or_default() += 1;
    }
    counts
        .iter()
        .map(|(k, n)| format!("{k} {n}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The scripted planner: the smoothie tree, no questions; a step that
/// failed for good is given back as it was (its attempts again).
fn planner() -> ScriptedServer {
    let tree = std::fs::read_to_string(examples().join("trees/smoothie.xml")).unwrap();
    ScriptedServer::start(Box::new(move |_path, body: &Value| {
        let prompt = moa_e2e_tests::message_text(&body["messages"][0]["content"]);
        let reply = if prompt.contains("one step failed for good") {
            let failed = prompt
                .split("The step that failed")
                .nth(1)
                .and_then(|s| s.split("```xml").nth(1))
                .and_then(|s| s.split("```").next())
                .unwrap_or_default()
                .trim()
                .to_string();
            // The prompt shows the step as a whole document already.
            if failed.contains("<root") {
                format!("```xml\n{failed}\n```")
            } else {
                format!("```xml\n<root BTCPP_format=\"4\" main_tree_to_execute=\"Repair\">\n<BehaviorTree ID=\"Repair\">\n{failed}\n</BehaviorTree>\n</root>\n```")
            }
        } else if prompt.contains("List the information the tree needs") {
            "NONE".to_string()
        } else if prompt.contains("Reply with the XML of the tree only")
            || prompt.contains("Update the behavior tree")
        {
            format!("```xml\n{tree}\n```")
        } else {
            return (
                400,
                format!("unexpected prompt: {prompt}"),
                std::time::Duration::ZERO,
            );
        };
        (
            200,
            moa_e2e_tests::completion(&reply),
            std::time::Duration::ZERO,
        )
    }))
}

const VOCABULARY: &str = r#"
[vocabulary.actions]
PutOneStrawberryInBlender = "put one strawberry in the blender"
PutOneBananaInBlender = "put one banana in the blender"
PutOneKiwiInBlender = "put one kiwi in the blender"
CloseBlenderLid = "close the lid"
SwitchBlenderOn = "switch the blender on"
SwitchBlenderOff = "switch the blender off"
InformStaffProblem = "ask the staff for help"

[vocabulary.conditions]
IsStrawberryAvailable = "a strawberry is on the counter"
IsStrawberryInBlender = "the strawberry is in the jar"
IsBananaAvailable = "a banana is on the counter"
IsBananaInBlender = "the banana is in the jar"
IsKiwiAvailable = "a kiwi is on the counter"
IsKiwiInBlender = "the kiwi is in the jar"
IsBlenderLidClosed = "the lid is on"
IsBlenderOn = "the blender runs"
IsBlenderOff = "the blender is off"
"#;

fn main() {
    let n: u32 = env_or("MOA_BENCH_N", 50);
    let m: u32 = env_or("MOA_BENCH_M", 50);
    let seed: u64 = env_or("MOA_BENCH_SEED", 1);
    let parts: String = env_or("MOA_BENCH_PARTS", "actions,smoothie,recovery".to_string());
    let dir = plugin_dir(&["mujoco-aloha"]);
    let d = dir.path();
    let total = Instant::now();
    let seed_s = seed.to_string();
    let per_action = d.join("per-action.jsonl");
    let mut measured: Vec<Rate> = Vec::new();
    let mut smoothie: Option<Runs> = None;
    let mut smoothie_secs = 0.0;

    if parts.contains("actions") {
        let t0 = Instant::now();
        for (action, condition, start) in ACTIONS {
            let extra: Vec<(&str, toml::Value)> = if start == "blender_on" {
                vec![("blender_on", true.into())]
            } else {
                vec![]
            };
            let cfg = d.join(format!("{action}.toml"));
            std::fs::write(&cfg, session(d, &extra, "")).unwrap();
            let tree = d.join(format!("{action}.xml"));
            std::fs::write(&tree, one_action_tree(action, condition)).unwrap();
            let t = Instant::now();
            run_console(
                d,
                &[
                    "exec",
                    &tree.display().to_string(),
                    "--config",
                    &cfg.display().to_string(),
                    "--runs",
                    &n.to_string(),
                    "--seed",
                    &seed_s,
                    "--record",
                    &per_action.display().to_string(),
                ],
            );
            eprintln!("{action}: {n} runs in {:.0} s", t.elapsed().as_secs_f64());
        }
        measured = rates(d, &per_action);
        println!("\nPer action, {n} seeded attempts each (seeds {seed}..{}), each on a fresh table ({:.0} s):\n", seed + n as u64 - 1, t0.elapsed().as_secs_f64());
        println!("| action | successes | rate ± s.e. |");
        println!("|---|---:|---:|");
        for r in &measured {
            println!(
                "| {} | {}/{} | {:.2} ± {:.2} |",
                r.action_id, r.successes, r.attempts, r.rate, r.std_error
            );
        }
        let est = estimate(d, &per_action);
        println!("\nbt estimate examples/trees/smoothie.xml --from-runs (these rates): {est:.3}");
    }

    if parts.contains("smoothie") {
        let t0 = Instant::now();
        let cfg = d.join("smoothie.toml");
        std::fs::write(&cfg, session(d, &[], "")).unwrap();
        let record = d.join("smoothie.jsonl");
        let tree = examples().join("trees/smoothie.xml");
        let (out, _) = run_console(
            d,
            &[
                "exec",
                &tree.display().to_string(),
                "--config",
                &cfg.display().to_string(),
                "--runs",
                &m.to_string(),
                "--seed",
                &seed_s,
                "--json",
                "--record",
                &record.display().to_string(),
            ],
        );
        let r = tally(&out);
        assert_eq!(r.runs, m as usize, "every run ends");
        smoothie_secs = t0.elapsed().as_secs_f64();
        println!(
            "\nThe smoothie tree, {m} runs (seeds {seed}..{}, {:.0} s): end-to-end success {}/{} = {:.2} ± {:.2} (staff called {} times)",
            seed + m as u64 - 1,
            t0.elapsed().as_secs_f64(),
            r.successes,
            r.runs,
            r.successes as f64 / r.runs as f64,
            se(r.successes, r.runs),
            r.alerts
        );
        if !measured.is_empty() {
            println!(
                "estimate from the per-action rates: {:.3}",
                estimate(d, &per_action)
            );
        }
        println!(
            "estimate from the attempts in these runs: {:.3}",
            estimate(d, &record)
        );
        println!("\n| action | in the tree | alone |");
        println!("|---|---:|---:|");
        for t in rates(d, &record) {
            let alone = measured
                .iter()
                .find(|a| a.action_id == t.action_id)
                .map(|a| format!("{:.2} ± {:.2}", a.rate, a.std_error))
                .unwrap_or_else(|| "–".into());
            println!(
                "| {} | {}/{} = {:.2} ± {:.2} | {alone} |",
                t.action_id, t.successes, t.attempts, t.rate, t.std_error
            );
        }
        println!("failed attempts: {}", kinds(&r.failures));
        smoothie = Some(r);
    }

    if parts.contains("recovery") {
        let server = planner();
        let mut rows = Vec::new();
        // Without recovery `run` runs the planned tree, smoothie.xml, on the
        // same config and seeds as the smoothie part did: those runs.
        let modes: &[&str] = match smoothie.take() {
            Some(r) => {
                rows.push(("off (the exec runs above)", r, smoothie_secs));
                &["auto"]
            }
            None => &["off", "auto"],
        };
        for &mode in modes {
            let t0 = Instant::now();
            let sub = d.join(format!("recovery-{mode}"));
            std::fs::create_dir_all(&sub).unwrap();
            let planning = format!(
                "store = \"sessions.sqlite\"\n\n[models.planner]\nprovider = \"openai\"\nbase_url = \"{}/v1\"\nmodel = \"scripted-planner\"\nretries = 0\n\n[planner]\nmodel = \"planner\"\nmax_turns = 2\n{VOCABULARY}\n[recovery]\nmode = \"{mode}\"\nmax_repairs = 4\nmax_per_node = 2\n",
                server.url
            );
            let cfg = sub.join("session.toml");
            std::fs::write(&cfg, session(d, &[], &planning)).unwrap();
            std::fs::write(sub.join("answers.toml"), "[answers]\n").unwrap();
            let (out, err) = run_console(
                &sub,
                &[
                    "run",
                    &cfg.display().to_string(),
                    "--instruction",
                    "Make a smoothie",
                    "--answers",
                    "answers.toml",
                    "--json",
                    "--no-record",
                    "--seed",
                    &seed_s,
                    "--runs",
                    &m.to_string(),
                ],
            );
            let r = tally(&out);
            assert_eq!(r.runs, m as usize, "every run ends: {err}");
            rows.push((mode, r, t0.elapsed().as_secs_f64()));
        }
        println!(
            "\nRepair on physical failures, the smoothie {m} times each way (seeds {seed}..{}):\n",
            seed + m as u64 - 1
        );
        println!(
            "| recovery | task success | staff called | repair rounds | repairs kept | wall |"
        );
        println!("|---|---:|---:|---:|---:|---:|");
        for (mode, r, secs) in &rows {
            let name = match *mode {
                "off" => "off (staff fallback)",
                "auto" => "auto (the failed step again)",
                other => other,
            };
            println!(
                "| {name} | {}/{} = {:.2} ± {:.2} | {} | {} | {} | {secs:.0} s |",
                r.successes,
                r.runs,
                r.successes as f64 / r.runs as f64,
                se(r.successes, r.runs),
                r.alerts,
                r.rounds,
                r.kept
            );
        }
        for (mode, r, _) in &rows {
            println!("failed attempts ({mode}): {}", kinds(&r.failures));
            let mut why = r.declined.clone();
            why.sort();
            why.dedup();
            if !why.is_empty() {
                println!("rounds that kept nothing ({mode}): {why:?}");
            }
            if !r.alerts_by.is_empty() {
                println!("staff calls by step ({mode}): {:?}", r.alerts_by);
            }
            if !r.repaired.is_empty() {
                println!("repair rounds by failed action ({mode}): {:?}", r.repaired);
                println!(
                    "runs with a repair of that action that ended in task success ({mode}): {:?}",
                    r.repaired_ok
                );
            }
        }
    }
    println!("\nwall time: {:.0} s", total.elapsed().as_secs_f64());
}
