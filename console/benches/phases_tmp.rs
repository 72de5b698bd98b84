use moa_console::bt::dry_run::ScriptedFactory;
use moa_console::bt::engine::{build_tree, BuildOptions, ManualClock};
use moa_console::bt::parse_document;
use moa_console::bt::validate::{validate, Options};
use std::time::Instant;
fn main() {
    for leaf in ["<Action ID=\"PutOneStrawberryInBlender\" name=\"put\"/>"] {
        let mut s = String::from("<root BTCPP_format=\"4\"><BehaviorTree ID=\"Main\"><Sequence>\n");
        for _ in 0..10000 {
            s.push_str(leaf);
            s.push('\n');
        }
        s.push_str("</Sequence></BehaviorTree></root>\n");
        for _ in 0..40 {
            let t0 = Instant::now();
            let doc = parse_document(&s, "b.xml").unwrap();
            let t1 = Instant::now();
            let r = validate(&doc, &Options::default());
            let t2 = Instant::now();
            let mut f = ScriptedFactory::default();
            let _t = build_tree(
                &doc,
                &mut f,
                BuildOptions {
                    known_leaves: None,
                    clock: Box::new(ManualClock::new()),
                },
            )
            .unwrap();
            let t3 = Instant::now();
            println!(
                "{leaf}: parse {:?} validate {:?} build(incl validate) {:?} {}",
                t1 - t0,
                t2 - t1,
                t3 - t2,
                r.diagnostics.len()
            );
        }
    }
}
