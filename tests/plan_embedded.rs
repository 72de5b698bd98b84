//! A whole `plan` session on the embedded SmolLM2-135M, on the CPU, offline: the
//! tree it writes loads (content not asserted: at 135M it is weak).

use moa_e2e_tests::built;
use std::path::Path;
use std::process::Command;

#[test]
fn the_embedded_model_plans_a_tree_that_bt_check_accepts() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let gguf = root.join("target/models/smollm2/SmolLM2-135M-Instruct.Q4_1.gguf");
    assert!(
        gguf.exists(),
        "{} is missing: run `make models`",
        gguf.display()
    );
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(built("moa-console"))
        .current_dir(dir.path())
        .env("XDG_STATE_HOME", dir.path())
        .env("XDG_DATA_HOME", dir.path())
        .args([
            "plan",
            "--json",
            "--instruction",
            "Make a smoothie",
            "--config",
        ])
        .arg(root.join("examples/sessions/plan-embedded.toml"))
        .arg("--answers")
        .arg(root.join("examples/sessions/catch-all-answers.toml"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    // 0: the planner had no more questions; 4: it stopped at its one-turn cap.
    assert!(
        matches!(out.status.code(), Some(0) | Some(4)),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let done: serde_json::Value = stdout
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .find(|e| e["event"] == "DONE")
        .expect("a DONE event");
    let tree = dir.path().join(done["tree"].as_str().unwrap());
    let check = Command::new(built("moa-console"))
        .args(["bt", "check"])
        .arg(&tree)
        .output()
        .unwrap();
    assert!(
        check.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&check.stdout),
        std::fs::read_to_string(&tree).unwrap()
    );
}
