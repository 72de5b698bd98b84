//! The Rust embedder reproduces sentence-transformers' all-MiniLM-L6-v2 embeddings
//! (tests/similarity/reference.json, made by tests/similarity/make_reference.py) to
//! 1e-5 per component. Needs the model that `make models` unpacks.

use moa_console::metrics::similarity::{Embedder, MODEL_FILES};
use std::path::PathBuf;

fn model() -> Option<PathBuf> {
    let dir = std::env::var_os("MOA_EMBED_MODEL")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/models/all-MiniLM-L6-v2")
        });
    if dir.join(MODEL_FILES[0]).exists() {
        return Some(dir);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "CI must check the embedder: run `make models` (missing {})",
        dir.display()
    );
    eprintln!(
        "SKIPPED: no embedding model at {} (run `make models`)",
        dir.display()
    );
    None
}

#[test]
fn embeddings_equal_sentence_transformers() {
    let Some(dir) = model() else { return };
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/similarity/reference.json"),
    )
    .unwrap();
    let reference: serde_json::Value = serde_json::from_str(&text).unwrap();
    let sentences: Vec<String> = reference["sentences"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap().to_string())
        .collect();
    let embedder = Embedder::load(&dir).unwrap();
    // Batches of 4 mix lengths, so padding must not change any embedding.
    let ours = embedder.embed(&sentences, 4, |_| {}).unwrap();
    let mut worst = 0f64;
    for (k, row) in ours.iter().enumerate() {
        let expected: Vec<f64> = reference["embeddings"][k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(row.len(), expected.len());
        for (x, y) in row.iter().zip(&expected) {
            worst = worst.max((*x as f64 - y).abs());
        }
        let cos: f64 = row.iter().zip(&expected).map(|(x, y)| *x as f64 * y).sum();
        assert!(
            cos > 0.99999,
            "sentence {k} {:?}: cosine {cos}",
            sentences[k]
        );
    }
    eprintln!("largest difference from sentence-transformers: {worst:.2e}");
    assert!(
        worst <= 1e-5,
        "largest component difference {worst:.2e} > 1e-5"
    );
}

#[test]
fn a_missing_model_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let e = Embedder::load(dir.path()).err().expect("no model there");
    assert!(
        e.to_string().contains("run `make models`")
            && e.to_string().contains("model.safetensors is missing"),
        "{e}"
    );
}

#[test]
fn repeated_sentences_get_the_same_vector_in_their_place() {
    let Some(dir) = model() else { return };
    let e = Embedder::load(&dir).unwrap();
    let s: Vec<String> = ["do in sequence", "is kiwi in blender", "do in sequence"]
        .map(String::from)
        .to_vec();
    let v = e.embed(&s, 2, |_| {}).unwrap();
    assert_eq!(v.len(), 3);
    assert_eq!(v[0], v[2]);
    assert_ne!(v[0], v[1]);
    let alone = e.embed(&s[1..2], 64, |_| {}).unwrap();
    let d: f32 = alone[0]
        .iter()
        .zip(&v[1])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    assert!(d < 1e-6, "batching changed an embedding by {d}");
}

#[test]
fn the_thread_count_changes_no_embedding() {
    let Some(dir) = model() else { return };
    let sentences: Vec<String> = (0..40)
        .map(|k| format!("put {k} strawberries in the blender, then close the lid"))
        .chain(["do in sequence".to_string(), "a".to_string()])
        .collect();
    let one = Embedder::load(&dir)
        .unwrap()
        .with_threads(1)
        .embed(&sentences, 8, |_| {})
        .unwrap();
    let mut done = 0;
    let three = Embedder::load(&dir)
        .unwrap()
        .with_threads(3)
        .embed(&sentences, 8, |n| done += n)
        .unwrap();
    assert_eq!(
        done,
        sentences.len(),
        "progress counts every distinct sentence"
    );
    assert_eq!(
        one, three,
        "each sentence is computed the same way on any thread"
    );
}
