//! Differential test against the real BehaviorTree.CPP: seeded random trees and leaf
//! scripts run on our engine and on BT.CPP (PyPI `behaviortreepy`, driven by
//! `btcpp/driver.py`); leaf-call traces and root statuses must be identical.
//!
//! The Python environment is made by `make test` (`make btcpp-venv`); point
//! `MOA_BTCPP_PYTHON` at another interpreter that has `behaviortreepy` to override.

use moa_e2e_tests::{
    as_written, assert_no_mismatches, mismatch, random_case, run_ours, Case, DriverReply, ACTIONS,
    CONDITIONS,
};
use rand::SeedableRng;
use std::path::{Path, PathBuf};

fn run_btcpp(py: &Path, actions: &[&str], conditions: &[&str], cases: &[Case]) -> DriverReply {
    let request = serde_json::json!({"actions": actions, "conditions": conditions, "cases": cases});
    moa_e2e_tests::run_driver(py, "btcpp/driver.py", &request)
}

#[test]
fn random_trees_tick_exactly_like_btcpp() {
    let Some(py) = moa_e2e_tests::reference_python() else {
        return;
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x5eed_b7c9);
    let cases: Vec<_> = (0..1500).map(|_| random_case(&mut rng)).collect();
    // BT.CPP reads what our writer produced, so the writer is checked too.
    let written: Vec<Case> = cases.iter().map(as_written).collect();
    let reply = run_btcpp(&py, ACTIONS, CONDITIONS, &written);
    assert_eq!(reply.results.len(), cases.len());
    let mut mismatches = Vec::new();
    let mut ticks = 0;
    let mut calls = 0;
    for (i, (case, theirs)) in cases.iter().zip(&reply.results).enumerate() {
        let ours = run_ours(case);
        ticks += theirs.ticks.len();
        calls += theirs.ticks.iter().map(|t| t.calls.len()).sum::<usize>();
        mismatches.extend(mismatch(i, case, &ours, theirs));
    }
    eprintln!(
        "compared {} cases, {ticks} ticks, {calls} leaf calls against behaviortreepy {}",
        cases.len(),
        reply.version
    );
    assert_no_mismatches(&mismatches, cases.len());
    assert!(
        ticks > 5000 && calls > 6000,
        "the generator should exercise the engine ({ticks} ticks, {calls} calls)"
    );
}

/// Typed ports with literals BT.CPP converts when it creates the tree (numbers
/// through `std::from_chars` and a range check, bools from a list; `"3.5"` loads
/// as 3, `"+1"`, `" 1"` or `"-1"` for an unsigned port are refused) and timed
/// nodes whose literal it refuses: the same trees load, or are refused, and tick
/// the same.
#[test]
fn random_trees_with_odd_literals_load_and_tick_like_btcpp() {
    let Some(py) = moa_e2e_tests::reference_python() else {
        return;
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x0dd_11e7);
    let cases: Vec<_> = (0..1500)
        .map(|_| moa_e2e_tests::random_case_with(&mut rng, true))
        .collect();
    let written: Vec<Case> = cases.iter().map(as_written).collect();
    let reply = run_btcpp(&py, ACTIONS, CONDITIONS, &written);
    assert_eq!(reply.results.len(), cases.len());
    let mut mismatches = Vec::new();
    let (mut refused, mut odd_loaded) = (0, 0);
    for (i, (case, theirs)) in cases.iter().zip(&reply.results).enumerate() {
        let ours = run_ours(case);
        let load_error = theirs
            .error
            .as_deref()
            .is_some_and(|e| e.starts_with("load:"));
        refused += usize::from(load_error);
        // A literal the plain generator never writes (it writes 0..=3, ±n and bools).
        // A literal that loads and that the plain generator never writes.
        let odd = moa_e2e_tests::ODD_INTS_LOADING
            .iter()
            .chain(moa_e2e_tests::ODD_BOOLS_LOADING)
            .chain(&["1x", "1.9"])
            .filter(|v| v.parse::<i64>().is_err() && v.parse::<bool>().is_err())
            .any(|v| case.xml.contains(&format!("=\"{v}\"")));
        odd_loaded += usize::from(odd && !load_error);
        mismatches.extend(mismatch(i, case, &ours, theirs));
    }
    eprintln!(
        "compared {} cases against behaviortreepy {}: {refused} refused at load, {odd_loaded} loaded with an odd literal",
        cases.len(),
        reply.version
    );
    assert_no_mismatches(&mismatches, cases.len());
    assert!(
        refused > 100 && odd_loaded > 50 && refused < cases.len() / 2,
        "both verdicts must be exercised: {refused} refused, {odd_loaded} odd literals loaded"
    );
}

/// The paper's smoothie trees, written by `bt fmt --btcpp`, load in BT.CPP itself.
#[test]
fn example_trees_written_in_btcpp_form_load_in_btcpp() {
    let Some(py) = moa_e2e_tests::reference_python() else {
        return;
    };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/trees");
    let mut actions = Vec::new();
    let mut conditions = Vec::new();
    let mut cases = Vec::new();
    for name in ["smoothie.xml", "smoothie_six_strawberries.xml"] {
        let text = std::fs::read_to_string(root.join(name)).unwrap();
        let doc = moa_console::bt::parse_document(&text, name).unwrap();
        for e in doc.models.iter().flat_map(|m| &m.entries) {
            match e.kind {
                moa_console::bt::ExplicitTag::Condition => conditions.push(e.id.clone()),
                _ => actions.push(e.id.clone()),
            }
        }
        let xml = moa_console::bt::xml_write::write_document(
            &doc,
            moa_console::bt::xml_write::WriteOptions {
                btcpp: true,
                ..Default::default()
            },
        );
        // Eight ticks reach the 10 s blend Delay and wait in it; BT.CPP's Delay runs on
        // wall-clock time and ours on a clock that stands still, so both keep waiting.
        cases.push(Case {
            xml,
            scripts: Default::default(),
            ticks: 8,
            blackboard: false,
        });
    }
    actions.sort();
    actions.dedup();
    conditions.sort();
    conditions.dedup();
    let a: Vec<&str> = actions.iter().map(String::as_str).collect();
    let c: Vec<&str> = conditions.iter().map(String::as_str).collect();
    let reply = run_btcpp(&py, &a, &c, &cases);
    for (case, theirs) in cases.iter().zip(&reply.results) {
        assert!(
            theirs.error.is_none(),
            "BT.CPP refused our output: {:?}\n{}",
            theirs.error,
            case.xml
        );
        let calls: usize = theirs.ticks.iter().map(|t| t.calls.len()).sum();
        assert!(
            theirs.ticks.len() == 8 && calls >= 19,
            "the ticks should reach the blender: 5 fruit × 3 calls, lid 2, switch on 2 ({calls} calls)"
        );
        let ours = moa_e2e_tests::run_ours_with(case, &a, &c);
        assert_eq!(ours.ticks, theirs.ticks, "the smoothie ticks differently");
    }
}

/// Trees the steps planner compiles (random step lists over the demo session's
/// vocabulary) load in BT.CPP and tick exactly as ours, leaves failing at random.
#[test]
fn compiled_step_lists_load_and_tick_like_btcpp() {
    use moa_console::dialogue::steps::{compile, Step};
    use rand::Rng;
    let Some(py) = moa_e2e_tests::reference_python() else {
        return;
    };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/sessions/demo.toml");
    let config = moa_console::session::SessionConfig::load(&root).unwrap();
    let v = config
        .vocabulary
        .to_vocabulary(Some("InformStaffProblem".into()));
    let step_actions: Vec<_> = v.step_actions().cloned().collect();
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x57e9);
    let mut cases = Vec::new();
    for _ in 0..200 {
        let n = rng.gen_range(1..8);
        let steps: Vec<Step> = (0..n)
            .map(|_| match rng.gen_range(0..10) {
                0 => Step::Wait {
                    seconds: rng.gen_range(1..5),
                },
                1 => Step::Check {
                    condition: v.conditions[rng.gen_range(0..v.conditions.len())]
                        .id
                        .clone(),
                },
                _ => {
                    let a = &step_actions[rng.gen_range(0..step_actions.len())];
                    Step::Action {
                        id: a.id.clone(),
                        count: a.count.as_ref().map(|_| rng.gen_range(1..4)),
                        ports: vec![],
                    }
                }
            })
            .collect();
        let xml = compile(&steps, &v, "random plan").unwrap();
        let doc = moa_console::bt::parse_document(&xml, "compiled.xml").unwrap();
        let written = moa_console::bt::xml_write::write_document(
            &doc,
            moa_console::bt::xml_write::WriteOptions {
                btcpp: true,
                ..Default::default()
            },
        );
        // Each leaf (by uid) succeeds or fails at random, then repeats its last status.
        let leaves = doc
            .main_tree()
            .and_then(|t| t.root())
            .map_or(0, |r| r.count()) as u32;
        let scripts = (1..=leaves)
            .map(|uid| {
                let s: Vec<String> = (0..rng.gen_range(1..4))
                    .map(|_| if rng.gen_bool(0.7) { "S" } else { "F" }.to_string())
                    .collect();
                (uid, s)
            })
            .collect();
        cases.push(Case {
            xml: written,
            scripts,
            ticks: 40,
            blackboard: false,
        });
    }
    let a: Vec<&str> = v.action_ids();
    let c: Vec<&str> = v.condition_ids();
    let reply = run_btcpp(&py, &a, &c, &cases);
    assert_eq!(reply.results.len(), cases.len());
    for (case, theirs) in cases.iter().zip(&reply.results) {
        assert!(
            theirs.error.is_none(),
            "BT.CPP refused a compiled tree: {:?}\n{}",
            theirs.error,
            case.xml
        );
        let ours = moa_e2e_tests::run_ours_with(case, &a, &c);
        assert_eq!(ours.ticks, theirs.ticks, "ticks differ:\n{}", case.xml);
    }
}
