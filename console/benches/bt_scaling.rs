//! Load and tick of the engine from 1,000 to 1,000,000 leaves (docs/benchmarks.md).
//!
//! `cargo bench -p moa-console --bench bt_scaling` sweeps the shapes (a flat
//! Sequence; Sequences of 10 nested down to 100 leaves each; a spine 1,000
//! Sequences deep), loads (parse + validate + build + drop) and ticks (events
//! on and off) each at 1k, 10k, 100k and 990k leaves (1M nodes is the validator's limit;
//! `BT_SCALING_MAX` caps the size),
//! prints a table and writes `target/bt_scaling.json`, which
//! `docs/plot_bt_scaling.py` draws. Times are this thread's CPU time, the
//! median of a few samples, as the BT.CPP anchor counts its own.
//! `profile WHAT SHAPE N REPS` repeats one phase, for perf or callgrind;
//! `time WHAT SHAPE N SAMPLES BATCH` times one; `mem SHAPE N` prints the peak
//! RSS growth of one load (`make bench-bt` runs it for 100k and 990k leaves).

mod common;

// The allocator the console binary runs with (console/src/main.rs).
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

use moa_console::bt::dry_run::ScriptedFactory;
use moa_console::bt::engine::{build_tree, BuildOptions, ManualClock, Tree};
use moa_console::bt::{parse_document, validate};
use std::hint::black_box;

fn shape(name: &str, n: usize) -> String {
    match name {
        "flat" => common::flat(n, common::BUILTIN),
        "custom" => common::flat(n, common::CUSTOM),
        // Levels of 10 Sequences down to 100 leaves each (n = 100 · 10^levels),
        // or to n / 10^levels each where n is no such number.
        "nested" => {
            let levels = (n / 100).max(1).ilog10();
            common::balanced(levels, n / 10usize.pow(levels), common::BUILTIN)
        }
        "scripted" => common::scripted(),
        "deep" => common::deep(1000, n / 1000, common::BUILTIN),
        other => panic!("unknown shape {other}"),
    }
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

/// The median of `samples` timings of `batch` calls of `f`, per call, in µs.
fn median_us(samples: usize, batch: usize, mut f: impl FnMut()) -> f64 {
    let mut v: Vec<f64> = (0..samples)
        .map(|_| {
            let t0 = common::thread_cpu();
            for _ in 0..batch {
                f();
            }
            (common::thread_cpu() - t0).as_secs_f64() * 1e6 / batch as f64
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// A field of /proc/self/status (VmRSS, VmHWM) in KiB.
fn status_kib(field: &str) -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").expect("read /proc/self/status");
    s.lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .expect("a field of /proc/self/status")
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    match a.as_slice() {
        ["profile", what, sh, n, reps, ..] => {
            let xml = shape(sh, n.parse().unwrap());
            let reps: usize = reps.parse().unwrap();
            match *what {
                "parse" => (0..reps).for_each(|_| drop(black_box(parse_document(&xml, "b.xml")))),
                "validate" => {
                    let doc = parse_document(&xml, "b.xml").unwrap();
                    for _ in 0..reps {
                        black_box(validate::validate(&doc, &Default::default()));
                    }
                }
                "load" => (0..reps).for_each(|_| drop(black_box(load(&xml)))),
                "build" => {
                    let doc = parse_document(&xml, "b.xml").unwrap();
                    for _ in 0..reps {
                        let opts = BuildOptions {
                            known_leaves: None,
                            clock: Box::new(ManualClock::new()),
                        };
                        let mut f = ScriptedFactory::default();
                        drop(black_box(build_tree(&doc, &mut f, opts).unwrap()));
                    }
                }
                "tick_on" | "tick_off" => {
                    let mut t = load(&xml);
                    t.set_recording(*what == "tick_on");
                    t.blackboard_mut()
                        .set(0, "n", moa_console::bt::script::Value::Int(1));
                    for _ in 0..reps {
                        black_box(t.tick_exactly_once().unwrap());
                        black_box(t.drain_events().count());
                    }
                }
                w => panic!("unknown phase {w}"),
            }
        }
        ["time", what, sh, n, samples, batch] => {
            let xml = shape(sh, n.parse().unwrap());
            let (samples, batch) = (samples.parse().unwrap(), batch.parse().unwrap());
            let us = match *what {
                "load" => median_us(samples, batch, || drop(black_box(load(&xml)))),
                "tick_on" | "tick_off" => {
                    let mut t = load(&xml);
                    t.set_recording(*what == "tick_on");
                    t.blackboard_mut()
                        .set(0, "n", moa_console::bt::script::Value::Int(1));
                    median_us(samples, batch, || {
                        black_box(t.tick_exactly_once().unwrap());
                        black_box(t.drain_events().count());
                    })
                }
                w => panic!("unknown phase {w}"),
            };
            println!("{what} {sh} {n}: {us:.2} µs");
        }
        ["mem", sh, n, ..] => {
            let xml = shape(sh, n.parse().unwrap());
            // Reset the peak once the XML is built: only the load's own memory
            // counts, as `anchor/btcpp_anchor.py` measures BT.CPP's.
            std::fs::write("/proc/self/clear_refs", "5").expect("reset the peak RSS");
            let before = status_kib("VmRSS");
            let t = black_box(load(&xml));
            let growth = status_kib("VmHWM") - before;
            println!(
                "{{\"shape\":\"{sh}\",\"nodes\":{},\"peak_growth_kib\":{growth},\"peak_bytes_per_node\":{:.1}}}",
                t.len(),
                growth as f64 * 1024.0 / t.len() as f64
            );
        }
        [] | ["--bench", ..] => sweep(),
        _ => eprintln!(
            "usage: bt_scaling [profile WHAT SHAPE N REPS | time WHAT SHAPE N SAMPLES BATCH | mem SHAPE N]"
        ),
    }
}

/// Samples and calls per sample for a phase of `n` leaves: about 10M leaf
/// visits per load row and 50M per tick row, at least 3 samples.
fn plan(n: usize, tick: bool) -> (usize, usize) {
    let budget = if tick { 50_000_000 } else { 10_000_000 };
    let calls = (budget / n).max(3);
    let samples = calls.clamp(3, 15);
    (samples, calls.div_ceil(samples))
}

fn sweep() {
    let max: usize = std::env::var("BT_SCALING_MAX")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1_000_000);
    // The largest just under the validator's limit of 1,000,000 expanded nodes.
    let sizes: Vec<usize> = [1_000, 10_000, 100_000, 990_000]
        .into_iter()
        .filter(|&n| n <= max)
        .collect();
    let mut rows = Vec::new();
    println!(
        "{:<8} {:>9} {:>10} {:>13} {:>13} {:>13} {:>9}",
        "shape", "leaves", "nodes", "load µs", "tick on µs", "tick off µs", "ns/node"
    );
    for sh in ["flat", "nested", "deep"] {
        for &n in &sizes {
            let xml = shape(sh, n);
            let mut t = load(&xml);
            let nodes = t.len();
            let (s, b) = plan(n, false);
            let load_us = median_us(s, b, || drop(black_box(load(&xml))));
            let (s, b) = plan(n, true);
            let mut tick = |on: bool| {
                t.set_recording(on);
                median_us(s, b, || {
                    black_box(t.tick_exactly_once().unwrap());
                    black_box(t.drain_events().count());
                })
            };
            let (on, off) = (tick(true), tick(false));
            println!(
                "{sh:<8} {n:>9} {nodes:>10} {load_us:>13.1} {on:>13.1} {off:>13.1} {:>9.1}",
                load_us * 1e3 / nodes as f64
            );
            rows.push(format!(
                "{{\"shape\":\"{sh}\",\"leaves\":{n},\"nodes\":{nodes},\"load_us\":{load_us:.3},\"tick_on_us\":{on:.3},\"tick_off_us\":{off:.3}}}"
            ));
        }
    }
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/bt_scaling.json");
    std::fs::write(&out, format!("[\n{}\n]\n", rows.join(",\n"))).expect("write bt_scaling.json");
    println!("wrote {}", out.display());
}
