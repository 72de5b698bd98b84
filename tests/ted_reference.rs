//! Our Zhang–Shasha distances equal Python's `zss` and `apted` on a few hundred
//! seeded random trees (`tests/ted/driver.py`, run with the venv `make test` makes).

use moa_console::metrics::ted::ted;
use moa_console::metrics::tree::MetricTree;
use moa_e2e_tests::random_labelled_tree;
use rand::{Rng, SeedableRng};

#[test]
fn distances_equal_python_zss_and_apted() {
    let Some(py) = moa_e2e_tests::reference_python() else {
        return;
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x7ed_2011);
    let mut pairs = Vec::new();
    let mut trees = Vec::new();
    for _ in 0..300 {
        let (n1, n2) = (rng.gen_range(1..60), rng.gen_range(1..60));
        let alphabet = rng.gen_range(2..6);
        let a = MetricTree::from_nested(&random_labelled_tree(&mut rng, n1, alphabet));
        let b = MetricTree::from_nested(&random_labelled_tree(&mut rng, n2, alphabet));
        pairs.push([a.to_bracket(), b.to_bracket()]);
        trees.push((a, b));
    }
    let reply: serde_json::Value =
        moa_e2e_tests::run_driver(&py, "ted/driver.py", &serde_json::json!({ "pairs": pairs }));
    let mut nonzero = 0;
    for (k, (a, b)) in trees.iter().enumerate() {
        let ours = ted(a, b).ted as u64;
        nonzero += usize::from(ours > 0);
        assert_eq!(
            ours,
            reply["zss"][k].as_u64().unwrap(),
            "zss differs on pair {k}: {:?}",
            pairs[k]
        );
        assert_eq!(
            ours,
            reply["apted"][k].as_u64().unwrap(),
            "apted differs on pair {k}: {:?}",
            pairs[k]
        );
    }
    assert!(nonzero > 250, "the pairs should mostly differ");
}
