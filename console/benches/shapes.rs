//! Hostile shapes (issue 14, item 7): documents built to hit the paths that were
//! quadratic, each read and validated once (or built and estimated), timed.
//! `cargo bench -p moa-console --bench shapes --profile dev`.

use moa_console::bt::dry_run::ScriptedFactory;
use moa_console::bt::engine::{build_tree, BuildOptions, ManualClock};
use moa_console::bt::estimate::{self, Rates};
use moa_console::bt::known_leaves::KnownLeaves;
use moa_console::bt::parse_document;
use moa_console::bt::schema::LeafKind;
use moa_console::bt::validate::{validate, Options};
use std::time::Instant;

fn shape(name: &str, xml: String) {
    shape_with(name, xml, None)
}

fn shape_with(name: &str, xml: String, known: Option<&KnownLeaves>) {
    let t0 = Instant::now();
    let doc = parse_document(&xml, name).expect("the shape parses");
    let read = t0.elapsed();
    let report = validate(
        &doc,
        &Options {
            known_leaves: known,
        },
    );
    let total = t0.elapsed();
    println!(
        "| {name} | {:.1} MB | {:.3} s | {:.3} s | {} |",
        xml.len() as f64 / 1e6,
        read.as_secs_f64(),
        total.as_secs_f64(),
        report.errors().count()
    );
}

/// A Parallel of `n` children, each succeeding with p = 0.5, built and estimated.
fn estimate_shape(name: &str, control: &str, n: usize) {
    let children = "<A/>".repeat(n);
    let xml = format!(
        r#"<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M">{control}{children}</{}></BehaviorTree><TreeNodesModel><Action ID="A"/></TreeNodesModel></root>"#,
        control
            .trim_start_matches('<')
            .split([' ', '>'])
            .next()
            .unwrap_or_default()
    );
    let t0 = Instant::now();
    let doc = parse_document(&xml, name).expect("the shape parses");
    let (tree, _) = build_tree(
        &doc,
        &mut ScriptedFactory::default(),
        BuildOptions {
            known_leaves: None,
            clock: Box::new(ManualClock::new()),
        },
    )
    .expect("the shape builds");
    let built = t0.elapsed();
    let rates = Rates::from_toml("A = 0.5", "rates.toml").expect("rates");
    let est = estimate::estimate(&tree, &rates, &estimate::Options::default())
        .expect("the shape estimates");
    let total = t0.elapsed();
    println!(
        "| {name} | {:.1} MB | {:.3} s | {:.3} s | p = {:.4} |",
        xml.len() as f64 / 1e6,
        built.as_secs_f64(),
        total.as_secs_f64(),
        est.estimate
    );
}

fn main() {
    println!("| shape | size | read | read + validate | errors |\n|---|---:|---:|---:|---:|");
    let n = 50_000;
    let models: String = (0..n).map(|i| format!(r#"<Action ID="A{i}"/>"#)).collect();
    let leaves: String = (0..n).step_by(10).map(|i| format!("<A{i}/>")).collect();
    shape(
        "50,000 model entries",
        format!(
            r#"<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M"><Sequence>{leaves}</Sequence></BehaviorTree><TreeNodesModel>{models}</TreeNodesModel></root>"#
        ),
    );
    // Unknown to a vocabulary of 1,000 IDs, as `plan` checks an LLM's tree.
    let unknown: String = (0..20_000).map(|i| format!("<Unknown{i}/>")).collect();
    let known =
        KnownLeaves::from_ids((0..1000).map(|i| (format!("Known{i}"), Some(LeafKind::Action))));
    shape_with(
        "20,000 nodes unknown to 1,000 IDs",
        format!(
            r#"<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M"><Sequence>{unknown}</Sequence></BehaviorTree></root>"#
        ),
        Some(&known),
    );
    let trees: String = (0..40_000)
        .map(|i| format!(r#"<BehaviorTree ID="T{i}"><AlwaysSuccess/></BehaviorTree>"#))
        .collect();
    let calls: String = (0..40_000)
        .step_by(4)
        .map(|i| format!(r#"<SubTree ID="T{i}"/>"#))
        .collect();
    shape(
        "40,000 trees, 10,000 SubTree calls",
        format!(
            r#"<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M"><Sequence>{calls}</Sequence></BehaviorTree>{trees}</root>"#
        ),
    );
    let attrs: String = (0..50_000).map(|i| format!(r#" a{i}="{i}""#)).collect();
    shape(
        "one element with 50,000 attributes",
        format!(
            r#"<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M"><AlwaysSuccess{attrs}/></BehaviorTree></root>"#
        ),
    );
    let deep: String = (0..96)
        .map(|t| {
            let inner = if t < 95 {
                format!(r#"<SubTree ID="T{}"/>"#, t + 1)
            } else {
                "<AlwaysSuccess/>".into()
            };
            format!(
                r#"<BehaviorTree ID="T{t}">{}{inner}{}</BehaviorTree>"#,
                "<Inverter>".repeat(250),
                "</Inverter>".repeat(250)
            )
        })
        .collect();
    shape(
        "96 chained SubTrees of 250 Inverters",
        format!(r#"<root BTCPP_format="4" main_tree_to_execute="T0">{deep}</root>"#),
    );
    println!("\n| estimate shape | size | read + build | + estimate | result |\n|---|---:|---:|---:|---:|");
    estimate_shape(
        "Parallel of 20,000, default thresholds",
        "<Parallel>",
        20_000,
    );
    estimate_shape(
        "Parallel of 20,000, 10,000 to succeed or fail",
        r#"<Parallel success_count="10000" failure_count="10000">"#,
        20_000,
    );
    estimate_shape(
        "ParallelAll of 20,000, 10,000 failures allowed",
        r#"<ParallelAll max_failures="10000">"#,
        20_000,
    );
}
