//! `bt steps`: a step list compiled into the paper's idiom over a session's
//! vocabulary. The unseen tasks' reference trees (`make bench-planner`) are what
//! it compiles from their step lists, and a bad line is named.

use moa_e2e_tests::built;
use std::path::Path;
use std::process::Command;

const TASKS: [(&str, &str); 5] = [
    ("tea", "Make a cup of tea with two sugars"),
    ("plants", "Water the plants"),
    ("table", "Set the table for dinner"),
    ("laundry", "Do the laundry"),
    ("pancakes", "Make three pancakes"),
];

fn steps(root: &Path, list: &Path, task: &str, title: &str) -> std::process::Output {
    Command::new(built("moa-console"))
        .args(["bt", "steps"])
        .arg(list)
        .arg("--config")
        .arg(root.join(format!("examples/sessions/unseen/{task}.toml")))
        .args(["--title", title])
        .output()
        .unwrap()
}

#[test]
fn the_unseen_references_are_their_step_lists_compiled() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    // The tasks steps mode was not built on, then issue 41's bench tasks.
    for (task, instruction) in TASKS.into_iter().chain(moa_e2e_tests::BENCH_TASKS) {
        let list = root.join(format!("examples/trees/unseen/{task}.steps"));
        let out = steps(&root, &list, task, instruction);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let reference =
            std::fs::read_to_string(root.join(format!("examples/trees/unseen/{task}.xml")))
                .unwrap();
        assert_eq!(
            String::from_utf8_lossy(&out.stdout).trim_end(),
            reference.trim_end(),
            "{task}"
        );
        let check = Command::new(built("moa-console"))
            .args(["bt", "check"])
            .arg(root.join(format!("examples/trees/unseen/{task}.xml")))
            .output()
            .unwrap();
        assert!(
            check.status.success(),
            "{task}: {}",
            String::from_utf8_lossy(&check.stdout)
        );
    }
}

#[test]
fn a_step_outside_the_vocabulary_is_named_with_its_line() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir().unwrap();
    let list = dir.path().join("bad.steps");
    std::fs::write(&list, "- FillKettle\n- BoilKettle\n").unwrap();
    let out = steps(&root, &list, "tea", "tea");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.steps")
            && err.contains("steps line 2")
            && err.contains("'BoilKettle' is not a step action"),
        "{err}"
    );
}
