//! Zhang–Shasha against the `apted` crate on random 1,000-node trees
//! (docs/benchmarks.md). The trees are also written to
//! `target/bench-ted-trees.txt` so that `benches/anchor/ted_anchor.py` times
//! Python's zss and apted on exactly the same pair.

use criterion::{criterion_group, criterion_main, Criterion};
use moa_console::metrics::ted::ted;
use moa_console::metrics::tree::{MetricTree, Nested};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::hint::black_box;
use std::time::Duration;

/// A random recursive tree: node k hangs under a uniformly chosen earlier node.
fn random_tree(rng: &mut StdRng, nodes: usize, alphabet: u8) -> Nested {
    let labels: Vec<String> = (0..nodes)
        .map(|_| ((b'a' + rng.gen_range(0..alphabet)) as char).to_string())
        .collect();
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); nodes];
    for k in 1..nodes {
        children[rng.gen_range(0..k)].push(k);
    }
    fn build(k: usize, labels: &[String], children: &[Vec<usize>]) -> Nested {
        Nested(
            labels[k].clone(),
            children[k]
                .iter()
                .map(|&c| build(c, labels, children))
                .collect(),
        )
    }
    build(0, &labels, &children)
}

fn to_apted(n: &Nested) -> apted::Node<apted::StringNodeData> {
    let mut node = apted::Node::new(apted::StringNodeData::new(&n.0));
    for c in &n.1 {
        node.add_child(to_apted(c));
    }
    node
}

fn benches(c: &mut Criterion) {
    let mut rng = StdRng::seed_from_u64(1000);
    let (a, b) = (
        random_tree(&mut rng, 1000, 8),
        random_tree(&mut rng, 1000, 8),
    );
    let (ta, tb) = (MetricTree::from_nested(&a), MetricTree::from_nested(&b));
    let (xa, xb) = (to_apted(&a), to_apted(&b));
    let ours = ted(&ta, &tb).ted;
    let theirs = apted::APTED::new(apted::StringUnitCostModel).compute_edit_distance(&xa, &xb);
    assert_eq!(
        ours as f32, theirs,
        "both algorithms must agree before they are timed"
    );
    let out =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/bench-ted-trees.txt");
    if let Err(e) = std::fs::write(
        &out,
        format!("{}\n{}\n{ours}\n", ta.to_bracket(), tb.to_bracket()),
    ) {
        eprintln!("cannot write {}: {e}", out.display());
    }
    eprintln!("TED of the two 1,000-node trees: {ours} (zhang-shasha) = {theirs} (apted crate)");

    let mut g = c.benchmark_group("ted_1000_nodes");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(8))
        .warm_up_time(Duration::from_secs(1));
    g.bench_function("zhang_shasha", |bch| {
        bch.iter(|| black_box(ted(black_box(&ta), black_box(&tb))))
    });
    g.bench_function("apted_crate", |bch| {
        bch.iter(|| {
            black_box(
                apted::APTED::new(apted::StringUnitCostModel)
                    .compute_edit_distance(black_box(&xa), black_box(&xb)),
            )
        })
    });
    g.finish();
}

criterion_group!(ted_benches, benches);
criterion_main!(ted_benches);
