//! Tree edit distance: metric properties by proptest, and equality with the
//! `apted` crate (Pawlik & Augsten's algorithm) on random trees.

use moa_console::metrics::ted::{normalized, ted, ted_with_script, EditOp};
use moa_console::metrics::tree::{MetricTree, Nested};
use proptest::prelude::*;

fn nested() -> impl Strategy<Value = Nested> {
    let label = prop::sample::select(vec!["a", "b", "c", "d"]).prop_map(String::from);
    label
        .clone()
        .prop_map(|l| Nested(l, vec![]))
        .prop_recursive(6, 48, 4, move |inner| {
            (label.clone(), prop::collection::vec(inner, 1..4)).prop_map(|(l, c)| Nested(l, c))
        })
}

fn to_apted(n: &Nested) -> apted::Node<apted::StringNodeData> {
    let mut node = apted::Node::new(apted::StringNodeData::new(&n.0));
    for c in &n.1 {
        node.add_child(to_apted(c));
    }
    node
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn zero_on_equal_trees_and_symmetric(a in nested(), b in nested()) {
        let (ta, tb) = (MetricTree::from_nested(&a), MetricTree::from_nested(&b));
        prop_assert_eq!(ted(&ta, &ta).ted, 0);
        prop_assert_eq!(ted(&ta, &tb).ted, ted(&tb, &ta).ted);
        let r = ted(&ta, &tb);
        prop_assert!(r.normalized >= 0.0 && r.normalized <= 1.0);
        prop_assert_eq!(r.ted == 0, a == b);
    }

    #[test]
    fn equals_the_apted_crate(a in nested(), b in nested()) {
        let d = ted(&MetricTree::from_nested(&a), &MetricTree::from_nested(&b)).ted;
        let reference = apted::APTED::new(apted::StringUnitCostModel).compute_edit_distance(&to_apted(&a), &to_apted(&b));
        prop_assert_eq!(d as f32, reference);
    }

    #[test]
    fn normalized_distance_obeys_the_triangle_inequality(a in nested(), b in nested(), c in nested()) {
        let (ta, tb, tc) = (MetricTree::from_nested(&a), MetricTree::from_nested(&b), MetricTree::from_nested(&c));
        let d = |x: &MetricTree, y: &MetricTree| ted(x, y).normalized;
        prop_assert!(d(&ta, &tc) <= d(&ta, &tb) + d(&tb, &tc) + 1e-12);
    }

    #[test]
    fn the_edit_script_costs_the_distance_and_covers_every_node_once(a in nested(), b in nested()) {
        let (ta, tb) = (MetricTree::from_nested(&a), MetricTree::from_nested(&b));
        let (r, ops) = ted_with_script(&ta, &tb);
        prop_assert_eq!(ops.iter().map(|o| o.cost()).sum::<u32>(), r.ted);
        let mut seen_a = vec![0; ta.len()];
        let mut seen_b = vec![0; tb.len()];
        for op in &ops {
            match *op {
                EditOp::Keep { a, b } | EditOp::Rename { a, b } => {
                    seen_a[a] += 1;
                    seen_b[b] += 1;
                    prop_assert_eq!(ta.nodes[a].label == tb.nodes[b].label, matches!(op, EditOp::Keep { .. }));
                }
                EditOp::Delete { a } => seen_a[a] += 1,
                EditOp::Insert { b } => seen_b[b] += 1,
            }
        }
        prop_assert!(seen_a.iter().chain(&seen_b).all(|&n| n == 1));
    }
}

#[test]
fn normalisation_matches_li_and_zhang() {
    assert_eq!(normalized(3, 5, 7), 6.0 / 15.0);
}
