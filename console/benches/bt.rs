//! Criterion benchmarks of the tree core (docs/benchmarks.md):
//! load (parse + validate + build) of a 10,000-leaf flat Sequence and of a
//! 10×10×100 nested one, and one tick of a 10,000-leaf always-SUCCESS Sequence
//! with status-change events recorded. `make bench` also runs the BT.CPP anchor.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use moa_console::bt::dry_run::ScriptedFactory;
use moa_console::bt::engine::{build_tree, BuildOptions, ManualClock, Tree};
use moa_console::bt::parse_document;
use std::hint::black_box;
use std::time::Duration;

/// `<Sequence>` of `n` leaves; `leaf` is the element text of one leaf.
pub fn flat(n: usize, leaf: &str) -> String {
    let mut s = String::from("<root BTCPP_format=\"4\"><BehaviorTree ID=\"Main\"><Sequence>\n");
    for _ in 0..n {
        s.push_str(leaf);
        s.push('\n');
    }
    s.push_str("</Sequence></BehaviorTree></root>\n");
    s
}

/// 10 Sequences of 10 Sequences of 100 leaves.
pub fn nested(leaf: &str) -> String {
    let mut s = String::from("<root BTCPP_format=\"4\"><BehaviorTree ID=\"Main\"><Sequence>\n");
    for _ in 0..10 {
        s.push_str("<Sequence>\n");
        for _ in 0..10 {
            s.push_str("<Sequence>\n");
            for _ in 0..100 {
                s.push_str(leaf);
                s.push('\n');
            }
            s.push_str("</Sequence>\n");
        }
        s.push_str("</Sequence>\n");
    }
    s.push_str("</Sequence></BehaviorTree></root>\n");
    s
}

/// The scripted shape of docs/benchmarks.md: a Sequence of 999 leaves (1,000
/// nodes), each with a `_skipIf`, every tenth a `Script` that touches numbers.
pub fn scripted() -> String {
    let mut s = String::from("<root BTCPP_format=\"4\"><BehaviorTree ID=\"Main\"><Sequence>\n");
    for k in 0..999 {
        if k % 10 == 9 {
            s.push_str("<Script code=\"m := n * 2 + 1\" _skipIf=\"n &gt; 5\"/>\n");
        } else {
            s.push_str("<AlwaysSuccess _skipIf=\"n &gt; 5\"/>\n");
        }
    }
    s.push_str("</Sequence></BehaviorTree></root>\n");
    s
}

fn load(xml: &str) -> Tree {
    let doc = parse_document(xml, "bench.xml").expect("bench XML parses");
    let mut f = ScriptedFactory::default();
    let opts = BuildOptions {
        known_leaves: None,
        clock: Box::new(ManualClock::new()),
    };
    build_tree(&doc, &mut f, opts).expect("bench tree builds").0
}

fn benches(c: &mut Criterion) {
    let builtin = "<AlwaysSuccess/>";
    let custom = "<Action ID=\"PutOneStrawberryInBlender\" name=\"put\"/>";
    let mut g = c.benchmark_group("load_validate_build");
    for (name, xml) in [
        ("flat_10000_AlwaysSuccess", flat(10_000, builtin)),
        ("nested_10x10x100_AlwaysSuccess", nested(builtin)),
        ("flat_10000_custom_leaves", flat(10_000, custom)),
        ("scripted_1000", scripted()),
    ] {
        g.bench_function(name, |b| b.iter(|| black_box(load(black_box(&xml)))));
    }
    g.finish();

    let mut g = c.benchmark_group("tick");
    for (name, xml, events) in [
        (
            "flat_10000_AlwaysSuccess_events_on",
            flat(10_000, builtin),
            true,
        ),
        (
            "flat_10000_AlwaysSuccess_events_off",
            flat(10_000, builtin),
            false,
        ),
        (
            "flat_10000_custom_leaves_events_on",
            flat(10_000, custom),
            true,
        ),
    ] {
        let mut tree = load(&xml);
        tree.set_recording(events);
        tick_bench(&mut g, name, &mut tree);
    }
    for (name, events) in [
        ("scripted_1000_events_on", true),
        ("scripted_1000_events_off", false),
    ] {
        let mut tree = load(&scripted());
        tree.set_recording(events);
        tree.blackboard_mut()
            .set(0, "n", moa_console::bt::script::Value::Int(1));
        tick_bench(&mut g, name, &mut tree);
    }
    g.finish();
}

fn tick_bench(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    tree: &mut Tree,
) {
    g.bench_function(name, |b| {
        b.iter_batched_ref(
            || (),
            |_| {
                let s = tree.tick_exactly_once().expect("tick");
                // Consume the events as a subscriber would.
                black_box(tree.drain_events().count());
                black_box(s)
            },
            BatchSize::SmallInput,
        )
    });
}

criterion_group! {
    name = bt;
    config = Criterion::default().sample_size(30).measurement_time(Duration::from_secs(4)).warm_up_time(Duration::from_secs(1));
    targets = benches
}
criterion_main!(bt);
