//! Differential test of scripting against the real BehaviorTree.CPP: seeded random
//! trees with scripts, pre/post conditions, blackboard nodes and the entry-updated
//! nodes run on our engine and on BT.CPP (PyPI `behaviortreepy`); the leaf calls
//! of every tick, the root statuses, where a tick throws, and the root
//! blackboard's final entries must be identical.

use moa_e2e_tests::scripted::{random_scripted_case, random_scripted_case_with};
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

/// The same, with the nodes BT.CPP refuses when it creates the tree (Script or
/// ScriptCondition without `code` or with only spaces, Precondition without
/// `if`, the entry-updated nodes without `entry`, a Loop without `queue` or with
/// one its type cannot convert) and an entry `n` set from a string that a
/// Repeat or RetryUntilSuccessful port may have typed as an int when the tree
/// was created, read and assigned by scripts.
#[test]
fn random_scripted_trees_with_load_refusals_and_typed_entries_run_like_btcpp() {
    let Some(py) = moa_e2e_tests::reference_python() else {
        return;
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x7e9e_d0a7);
    let cases: Vec<Case> = (0..2000)
        .map(|_| random_scripted_case_with(&mut rng, true))
        .collect();
    let request = serde_json::json!({"actions": ACTIONS, "conditions": CONDITIONS, "cases": cases});
    let reply: DriverReply = moa_e2e_tests::run_driver(&py, "btcpp/driver.py", &request);
    assert_eq!(reply.results.len(), cases.len());
    let mut mismatches = Vec::new();
    let (mut refused, mut typed, mut typed_ran) = (0, 0, 0);
    for (i, (case, theirs)) in cases.iter().zip(&reply.results).enumerate() {
        let ours = run_ours(case);
        refused += usize::from(
            theirs
                .error
                .as_deref()
                .is_some_and(|e| e.starts_with("load:")),
        );
        if case.xml.contains("=\"{n}\"") && case.xml.contains("output_key=\"n\"") {
            typed += 1;
            // An int entry read by a script after a string was set: no error.
            let read = case.xml.contains("n ") || case.xml.contains("(n");
            typed_ran += usize::from(read && theirs.error.is_none());
        }
        mismatches.extend(mismatch(i, case, &ours, theirs));
    }
    eprintln!(
        "compared {} scripted cases against behaviortreepy {}: {refused} refused at load, {typed} with a typed entry n ({typed_ran} read it and ran without error)",
        cases.len(),
        reply.version
    );
    assert_no_mismatches(&mismatches, cases.len());
    assert!(
        refused > 100 && typed > 100 && typed_ran > 30,
        "{refused} refused at load, {typed} typed entries, {typed_ran} read without error"
    );
}
