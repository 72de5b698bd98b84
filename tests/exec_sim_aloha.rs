//! The example trees on the real sim-aloha plugin, loaded through the host from
//! its built cdylib: a seed where every skill succeeds, a seed where the
//! strawberries exhaust their attempts, and success rates over many seeded runs.

use moa_console::exec::record::{rates, RecordLine};
use moa_e2e_tests::{example, exec_in, plugin_dir};

fn session() -> String {
    example("sessions/sim-aloha.toml")
}

#[test]
fn the_smoothie_succeeds_without_staff_when_every_skill_succeeds() {
    let dir = plugin_dir(&["sim-aloha"]);
    // Seed 2: every attempt of every skill succeeds.
    let run = exec_in(dir.path(), &example("trees/smoothie.xml"), &session(), 2).unwrap();
    assert_eq!(run.summary.status.as_str(), "SUCCESS");
    assert!(run.of("OPERATOR_ALERT").is_empty(), "no staff needed");
    let ended = run.of("ACTION_ENDED");
    let ids: Vec<&str> = ended.iter().map(|e| e["id"].as_str().unwrap()).collect();
    assert_eq!(
        ids,
        [
            "PutOneStrawberryInBlender",
            "PutOneStrawberryInBlender",
            "PutOneBananaInBlender",
            "PutOneBananaInBlender",
            "PutOneKiwiInBlender",
            "CloseBlenderLid",
            "SwitchBlenderOn",
            "SwitchBlenderOff"
        ]
    );
    for v in run.of("VERDICT") {
        assert_eq!(v["verdict"], "holds", "{v}");
    }
    assert!(run.summary.outcomes.iter().all(|o| o.success));
    // The skills take their time on the simulated clock, and Delay waits 10 s.
    assert!(
        run.summary.sim_time_s > 30.0 && run.summary.sim_time_s < 31.0,
        "{}",
        run.summary.sim_time_s
    );
    // The last verdict saw the scene the skills made.
    let last = run.of("VERDICT").last().copied().cloned().unwrap();
    assert_eq!(last["id"], "IsBlenderOff");
}

#[test]
fn strawberries_that_fail_three_times_fall_back_to_staff() {
    let dir = plugin_dir(&["sim-aloha"]);
    // Seed 1: the first strawberry misses three times.
    let run = exec_in(dir.path(), &example("trees/smoothie.xml"), &session(), 1).unwrap();
    assert_eq!(run.summary.status.as_str(), "SUCCESS");
    let alerts = run.of("OPERATOR_ALERT");
    assert_eq!(alerts.len(), 1);
    assert_eq!(alerts[0]["name"], "ask staff: strawberry");
    // The retry counter went 1, 2, 3 of 3 before the alert.
    let alert_at = run
        .events
        .iter()
        .position(|e| e["event"] == "OPERATOR_ALERT")
        .unwrap();
    let retries: Vec<(i64, i64)> = run.events[..alert_at]
        .iter()
        .filter(|e| e["event"] == "COUNTER" && e["kind"] == "retry" && e["done"].as_i64() > Some(0))
        .map(|e| (e["done"].as_i64().unwrap(), e["total"].as_i64().unwrap()))
        .collect();
    assert_eq!(retries, [(1, 3), (2, 3), (3, 3)]);
    let attempts: Vec<&serde_json::Value> = run.events[..alert_at]
        .iter()
        .filter(|e| e["event"] == "ACTION_STARTED")
        .map(|e| &e["attempt"])
        .collect();
    assert_eq!(
        attempts,
        [
            &serde_json::json!([1, 3]),
            &serde_json::json!([2, 3]),
            &serde_json::json!([3, 3])
        ]
    );
    let misses = run
        .summary
        .outcomes
        .iter()
        .take(3)
        .filter(|o| o.action_id == "PutOneStrawberryInBlender" && !o.success)
        .count();
    assert_eq!(misses, 3);
}

#[test]
fn recorded_success_rates_agree_with_the_configured_probabilities() {
    let dir = plugin_dir(&["sim-aloha"]);
    let tree = example("trees/smoothie.xml");
    // 150 runs: the ground truth reads the scene, not the pixels, so the cameras
    // render small here (640×480 would only copy megabytes per observation).
    let small = session().replace(
        "world = \"default\",",
        "world = \"default\", resolution = [64, 48],",
    );
    assert!(small.contains("resolution"));
    let mut lines = Vec::new();
    for seed in 100..250 {
        let run = exec_in(dir.path(), &tree, &small, seed).unwrap();
        lines.extend(run.summary.outcomes.into_iter().map(|outcome| RecordLine {
            run: seed.to_string(),
            tree: "smoothie.xml".into(),
            seed,
            outcome,
        }));
    }
    let rows = rates(&lines);
    let configured = [
        ("PutOneStrawberryInBlender", 0.3),
        ("PutOneBananaInBlender", 0.6),
        ("PutOneKiwiInBlender", 0.6),
        ("CloseBlenderLid", 0.7),
        ("SwitchBlenderOn", 1.0),
        ("SwitchBlenderOff", 1.0),
    ];
    for (id, p) in configured {
        let r = rows.iter().find(|r| r.action_id == id).unwrap();
        assert_eq!(r.policy, "skills");
        let n = r.attempts as f64;
        // Four standard errors of a binomial proportion (and exact for p = 1).
        let tolerance = 4.0 * (p * (1.0 - p) / n).sqrt() + 1e-12;
        assert!(
            (r.rate - p).abs() <= tolerance,
            "{id}: {}/{} = {:.3}, configured {p} (±{tolerance:.3})",
            r.successes,
            r.attempts,
            r.rate
        );
        assert!(r.attempts >= 150, "{id}: only {} attempts", r.attempts);
    }
}

#[test]
fn the_cocktail_tree_pours_through_its_subtree_ports() {
    let dir = plugin_dir(&["sim-aloha"]);
    let run = exec_in(dir.path(), &example("trees/cocktail.xml"), &session(), 3).unwrap();
    assert_eq!(run.summary.status.as_str(), "SUCCESS");
    assert!(
        run.of("OPERATOR_ALERT").is_empty(),
        "{:?}",
        run.of("OPERATOR_ALERT")
    );
    let poured: Vec<String> = run
        .of("VERDICT")
        .iter()
        .filter(|v| v["id"] == "IsIngredientInShaker")
        .map(|v| v["reason"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(poured.len(), 3, "{poured:?}");
    assert!(
        poured[0].starts_with("tequila in the shaker: 0 ml before, 45 ml after"),
        "{poured:?}"
    );
    assert!(poured[2].starts_with("orange_liqueur"), "{poured:?}");
}
