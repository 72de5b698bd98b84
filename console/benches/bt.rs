//! Criterion benchmarks of the tree core (docs/benchmarks.md):
//! load (parse + validate + build) of a 10,000-leaf flat Sequence and of a
//! 10×10×100 nested one, and one tick of a 10,000-leaf always-SUCCESS Sequence
//! with status-change events recorded; loads of 100,000 and 990,000 leaves. `make bench-bt` also runs the BT.CPP
//! anchor and prints the ratios (`anchor/bt_ratios.py`).

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use moa_console::bt::dry_run::ScriptedFactory;
use moa_console::bt::engine::{build_tree, BuildOptions, ManualClock, Tree};
use moa_console::bt::parse_document;
use std::hint::black_box;
use std::time::Duration;

mod common;

// The allocator the console binary runs with (console/src/main.rs).
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;
use common::{flat, nested, scripted};

fn load(xml: &str) -> Tree {
    let doc = parse_document(xml, "bench.xml").expect("bench XML parses");
    let mut f = ScriptedFactory::default();
    let opts = BuildOptions {
        known_leaves: None,
        clock: Box::new(ManualClock::new()),
    };
    build_tree(&doc, &mut f, opts).expect("bench tree builds").0
}

fn benches(c: &mut Criterion<common::ThreadCpu>) {
    let (builtin, custom) = (common::BUILTIN, common::CUSTOM);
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

    // The large loads, in process: a few samples of one load each (990,000
    // leaves is the largest flat tree under the validator's 1,000,000 nodes).
    let mut g = c.benchmark_group("load_large");
    g.sample_size(10);
    for n in [100_000, 990_000] {
        let xml = flat(n, builtin);
        g.bench_function(format!("flat_{n}_AlwaysSuccess"), |b| {
            b.iter(|| black_box(load(black_box(&xml))))
        });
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
    g: &mut criterion::BenchmarkGroup<'_, common::ThreadCpu>,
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
    config = Criterion::default().with_measurement(common::ThreadCpu).sample_size(30).measurement_time(Duration::from_secs(4)).warm_up_time(Duration::from_secs(1));
    targets = benches
}
criterion_main!(bt);
