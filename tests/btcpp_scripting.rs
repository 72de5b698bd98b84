//! Differential test of scripting against the real BehaviorTree.CPP: seeded random
//! trees with scripts, pre/post conditions, blackboard nodes and the entry-updated
//! nodes run on our engine and on BT.CPP (PyPI `behaviortreepy`); the leaf calls
//! of every tick, the root statuses, where a tick throws, and the root
//! blackboard's final entries must be identical.

use moa_e2e_tests::scripted::random_scripted_case;
use moa_e2e_tests::{
    assert_no_mismatches, mismatch, run_ours, Case, DriverReply, ACTIONS, CONDITIONS,
};
use rand::SeedableRng;

#[test]
fn random_scripted_trees_run_exactly_like_btcpp() {
    let Some(py) = moa_e2e_tests::reference_python() else {
        return;
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x5c41_97ed);
    let cases: Vec<Case> = (0..2500).map(|_| random_scripted_case(&mut rng)).collect();
    let request = serde_json::json!({"actions": ACTIONS, "conditions": CONDITIONS, "cases": cases});
    let reply: DriverReply = moa_e2e_tests::run_driver(&py, "btcpp/driver.py", &request);
    assert_eq!(reply.results.len(), cases.len());
    let mut mismatches = Vec::new();
    let (mut ticks, mut errors, mut written) = (0, 0, 0);
    for (i, (case, theirs)) in cases.iter().zip(&reply.results).enumerate() {
        let ours = run_ours(case);
        ticks += theirs.ticks.len();
        errors += usize::from(theirs.error.is_some());
        written += theirs.blackboard.as_ref().map_or(0, |b| b.len());
        mismatches.extend(mismatch(i, case, &ours, theirs));
    }
    eprintln!(
        "compared {} scripted cases, {ticks} ticks, {errors} raised errors, {written} final entries against behaviortreepy {}",
        cases.len(),
        reply.version
    );
    assert_no_mismatches(&mismatches, cases.len());
    // The generator must reach the interesting paths, not only errors.
    assert!(ticks > 4000, "{ticks} ticks");
    assert!(
        errors < cases.len() / 4,
        "{errors} of {} cases threw",
        cases.len()
    );
}
