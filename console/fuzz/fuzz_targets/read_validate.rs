//! Any bytes through the XML reader and the validator; trees that validate are
//! also built, ticked with scripted leaves, and written back and re-read.
#![no_main]

use libfuzzer_sys::fuzz_target;
use moa_console::bt::dry_run::ScriptedFactory;
use moa_console::bt::engine::{build_tree, BuildOptions, ManualClock};
use moa_console::bt::parse_document;
use moa_console::bt::validate::{validate, Options};
use moa_console::bt::xml_write::{write_document, WriteOptions};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let Ok(doc) = parse_document(&text, "fuzz.xml") else {
        return;
    };
    let report = validate(&doc, &Options::default());
    if report.has_errors() {
        return;
    }
    let written = write_document(&doc, WriteOptions::default());
    let back = parse_document(&written, "fuzz.xml").expect("what we write reads back");
    assert_eq!(
        back.without_spans(),
        doc.without_spans(),
        "round trip changed the tree"
    );
    if report.summary.expanded_nodes > 20_000 {
        return;
    }
    let mut f = ScriptedFactory::default();
    let opts = BuildOptions {
        known_leaves: None,
        clock: Box::new(ManualClock::new()),
    };
    if let Ok((mut tree, _)) = build_tree(&doc, &mut f, opts) {
        for _ in 0..8 {
            match tree.tick_exactly_once() {
                Ok(s) if s.is_completed() => break,
                Ok(_) => {}
                Err(_) => break,
            }
        }
        tree.halt_tree();
    }
});
