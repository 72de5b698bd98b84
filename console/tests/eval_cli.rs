//! `eval ted|similarity|table` on the real binary.

use std::path::PathBuf;
use std::process::Command;

fn run(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_moa-console"))
        .current_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".."))
        .env(
            "XDG_STATE_HOME",
            std::env::temp_dir().join("moa-console-test-state"),
        )
        .args(args)
        .output()
        .expect("binary runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

fn model_installed() -> bool {
    let ok = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../target/models/all-MiniLM-L6-v2/model.safetensors")
        .exists();
    assert!(
        ok || std::env::var_os("CI").is_none(),
        "CI must run the similarity commands: run `make models`"
    );
    if !ok {
        eprintln!("SKIPPED: no embedding model (run `make models`)");
    }
    ok
}

#[test]
fn ted_json_and_explain() {
    let (code, out, err) = run(&[
        "eval",
        "ted",
        "examples/trees/smoothie.xml",
        "examples/trees/smoothie_six_strawberries.xml",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(
        (v["ted"].as_u64(), v["n1"].as_u64(), v["n2"].as_u64()),
        (Some(1), Some(48), Some(48))
    );
    assert!((v["normalized"].as_f64().unwrap() - 2.0 / 97.0).abs() < 1e-12);

    let (_, out, _) = run(&[
        "eval",
        "ted",
        "examples/trees/smoothie.xml",
        "examples/trees/smoothie_six_strawberries.xml",
        "--explain",
    ]);
    assert!(out.contains("rename Repeat(2) → Repeat(6)  (examples/trees/smoothie.xml:9:7 → examples/trees/smoothie_six_strawberries.xml:9:7)"), "{out}");
    // With IDs only, the quantity no longer counts.
    let (_, out, _) = run(&[
        "eval",
        "ted",
        "examples/trees/smoothie.xml",
        "examples/trees/smoothie_six_strawberries.xml",
        "--labels",
        "id-only",
    ]);
    assert!(out.starts_with("TED 0 "), "{out}");
}

#[test]
fn an_invalid_tree_is_refused_with_its_errors() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.xml");
    std::fs::write(
        &bad,
        r#"<root><BehaviorTree ID="M"><Repeat><A/></Repeat></BehaviorTree></root>"#,
    )
    .unwrap();
    let (code, _, err) = run(&[
        "eval",
        "ted",
        bad.to_str().unwrap(),
        "examples/trees/smoothie.xml",
    ]);
    assert_eq!(code, 1);
    assert!(
        err.contains("is not valid") && err.contains("needs the port num_cycles"),
        "{err}"
    );
}

#[test]
fn table_of_ted_in_every_format() {
    let args = [
        "eval",
        "table",
        "--dir",
        "examples/eval/baseline",
        "examples/eval/proposed",
        "--metric",
        "ted",
    ];
    let (code, md, err) = run(&args);
    assert_eq!(code, 0, "{err}");
    assert!(
        md.contains("| baseline | A | - |")
            && md.contains("| proposed | A2 |")
            && md.contains("baseline vs baseline: "),
        "{md}"
    );
    let (_, json, _) = run(&[&args[..], &["--format", "json"]].concat());
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let base = &v["ted"]["baseline"];
    // The baseline block is symmetric, has no diagonal, and its mean is over the distinct pairs.
    assert!(base["values"][0][0].is_null());
    assert_eq!(base["values"][0][1], base["values"][1][0]);
    let pairs = [
        base["values"][0][1].as_f64().unwrap(),
        base["values"][0][2].as_f64().unwrap(),
        base["values"][1][2].as_f64().unwrap(),
    ];
    assert!((base["mean"].as_f64().unwrap() - pairs.iter().sum::<f64>() / 3.0).abs() < 1e-12);
    assert_eq!(v["ted"]["proposed"]["values"].as_array().unwrap().len(), 3);
    let (_, csv, _) = run(&[&args[..], &["--format", "csv"]].concat());
    assert!(csv.starts_with("table,block,row,A,B,C,row_mean\n"), "{csv}");
    assert_eq!(
        csv.lines()
            .filter(|l| l.contains(",baseline,") || l.contains(",proposed,"))
            .count(),
        10
    );
    let (code, _, err) = run(&[
        "eval",
        "table",
        "--baseline",
        "examples/eval/baseline/A.xml",
        "--proposed",
        "examples/eval/proposed/A2.xml",
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("at least two trees"), "{err}");
}

#[test]
fn similarity_and_the_full_table_with_a_plot() {
    if !model_installed() {
        return;
    }
    let (code, out, err) = run(&[
        "eval",
        "similarity",
        "examples/trees/smoothie.xml",
        "examples/trees/smoothie_six_strawberries.xml",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let s = v["similarity"].as_f64().unwrap();
    assert!(s > 0.99 && s <= 1.0 + 1e-6, "one decorator differs: {v}");
    let (_, out, _) = run(&[
        "eval",
        "similarity",
        "examples/trees/smoothie.xml",
        "examples/trees/cocktail.xml",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(
        v["similarity"].as_f64().unwrap() < s,
        "another task is less similar: {v}"
    );
    assert_ne!(v["similarity"], v["reverse"], "the measure is asymmetric");

    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("t.svg");
    let (code, out, err) = run(&[
        "eval",
        "table",
        "--dir",
        "examples/eval/baseline",
        "examples/eval/proposed",
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("Normalized TED") && out.contains("Node similarity"),
        "{out}"
    );
    let plot = std::fs::read_to_string(&svg).unwrap();
    assert!(
        plot.starts_with("<svg") && plot.matches("<rect").count() >= 36,
        "two tables of two 3×3 blocks"
    );
}
