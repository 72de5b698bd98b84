//! The metrics (docs/benchmarks.md): Zhang–Shasha against the `apted` crate on
//! random 1,000-node trees, and node-phrase embedding throughput. The trees are also
//! written to `target/bench-ted-trees.txt` so that `benches/anchor/ted_anchor.py`
//! times Python's zss and apted on exactly the same pair.

use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use candle_transformers::models::bert::{BertModel, Config, DTYPE};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use moa_console::metrics::similarity::{model_dir, Embedder, BATCH};
use moa_console::metrics::ted::ted;
use moa_console::metrics::tree::{MetricTree, Nested};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::hint::black_box;
use std::time::Duration;

/// A random recursive tree: node k hangs under a uniformly chosen earlier node.
fn random_tree(rng: &mut StdRng, nodes: usize, alphabet: u8) -> Nested {
    let labels: Vec<String> = (0..nodes)
        .map(|_| ((b'a' + rng.gen_range(0..alphabet)) as char).to_string())
        .collect();
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); nodes];
    for k in 1..nodes {
        children[rng.gen_range(0..k)].push(k);
    }
    fn build(k: usize, labels: &[String], children: &[Vec<usize>]) -> Nested {
        Nested(
            labels[k].clone(),
            children[k]
                .iter()
                .map(|&c| build(c, labels, children))
                .collect(),
        )
    }
    build(0, &labels, &children)
}

fn to_apted(n: &Nested) -> apted::Node<apted::StringNodeData> {
    let mut node = apted::Node::new(apted::StringNodeData::new(&n.0));
    for c in &n.1 {
        node.add_child(to_apted(c));
    }
    node
}

fn benches(c: &mut Criterion) {
    let mut rng = StdRng::seed_from_u64(1000);
    let (a, b) = (
        random_tree(&mut rng, 1000, 8),
        random_tree(&mut rng, 1000, 8),
    );
    let (ta, tb) = (MetricTree::from_nested(&a), MetricTree::from_nested(&b));
    let (xa, xb) = (to_apted(&a), to_apted(&b));
    let ours = ted(&ta, &tb).ted;
    let theirs = apted::APTED::new(apted::StringUnitCostModel).compute_edit_distance(&xa, &xb);
    assert_eq!(
        ours as f32, theirs,
        "both algorithms must agree before they are timed"
    );
    let out =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/bench-ted-trees.txt");
    if let Err(e) = std::fs::write(
        &out,
        format!("{}\n{}\n{ours}\n", ta.to_bracket(), tb.to_bracket()),
    ) {
        eprintln!("cannot write {}: {e}", out.display());
    }
    eprintln!("TED of the two 1,000-node trees: {ours} (zhang-shasha) = {theirs} (apted crate)");

    let mut g = c.benchmark_group("ted_1000_nodes");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(8))
        .warm_up_time(Duration::from_secs(1));
    g.bench_function("zhang_shasha", |bch| {
        bch.iter(|| black_box(ted(black_box(&ta), black_box(&tb))))
    });
    g.bench_function("apted_crate", |bch| {
        bch.iter(|| {
            black_box(
                apted::APTED::new(apted::StringUnitCostModel)
                    .compute_edit_distance(black_box(&xa), black_box(&xb)),
            )
        })
    });
    g.finish();
}

/// Every node phrase of the example trees (the paper's smoothie and cocktail, the
/// eval sets), in tree order: what `eval table` embeds.
fn example_phrases() -> Vec<String> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
    let mut files: Vec<std::path::PathBuf> = ["trees", "eval/baseline", "eval/proposed"]
        .iter()
        .flat_map(|d| {
            std::fs::read_dir(root.join(d))
                .into_iter()
                .flatten()
                .flatten()
                .map(|e| e.path())
        })
        .filter(|p| p.extension().is_some_and(|e| e == "xml"))
        .collect();
    files.sort();
    files
        .iter()
        .flat_map(|f| {
            let doc = moa_console::bt::load_file(f).expect("example parses");
            let t = moa_console::metrics::tree::executable_tree(&doc, None, Default::default())
                .expect("example validates");
            moa_console::metrics::similarity::phrases(&t)
        })
        .collect()
}

fn embedding(c: &mut Criterion) {
    let local =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/models/all-MiniLM-L6-v2");
    let embedder = match Embedder::load(&model_dir(None)).or_else(|_| Embedder::load(&local)) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("skipping the embedding benchmark: {e}");
            return;
        }
    };
    let nodes = example_phrases();
    // 1,000 distinct phrases of the same kind: each example phrase with one extra word.
    let words = [
        "now",
        "again",
        "first",
        "then",
        "slowly",
        "carefully",
        "left",
        "right",
        "twice",
        "once",
        "here",
        "there",
        "soon",
        "later",
        "quickly",
        "gently",
        "fully",
        "back",
        "up",
        "down",
    ];
    let mut distinct: Vec<String> = nodes
        .iter()
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .cloned()
        .collect();
    distinct = words
        .iter()
        .flat_map(|w| distinct.iter().map(move |p| format!("{p} {w}")))
        .take(1000)
        .collect();
    eprintln!(
        "{} example nodes ({} distinct phrases); {} distinct synthetic phrases",
        nodes.len(),
        nodes.iter().collect::<std::collections::HashSet<_>>().len(),
        distinct.len()
    );
    let dir = if model_dir(None).join("config.json").exists() {
        model_dir(None)
    } else {
        local
    };
    let anchor = CandleBert::load(&dir);
    let ours = embedder.embed(&distinct, BATCH, |_| {}).expect("embeds");
    let worst = anchor
        .embed(&distinct, BATCH)
        .iter()
        .flatten()
        .zip(ours.iter().flatten())
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    eprintln!("largest difference from candle's BertModel: {worst:.2e}");
    assert!(worst <= 1e-5, "the encoder and the anchor disagree");
    let one_thread = Embedder::load(&dir).expect("loads").with_threads(1);

    let mut g = c.benchmark_group("embed");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    g.throughput(Throughput::Elements(distinct.len() as u64));
    g.bench_function("1000_distinct_node_phrases", |b| {
        b.iter(|| {
            black_box(
                embedder
                    .embed(black_box(&distinct), BATCH, |_| {})
                    .expect("embeds"),
            )
        })
    });
    g.bench_function("1000_distinct_node_phrases_one_thread", |b| {
        b.iter(|| {
            black_box(
                one_thread
                    .embed(black_box(&distinct), BATCH, |_| {})
                    .expect("embeds"),
            )
        })
    });
    g.bench_function("1000_distinct_node_phrases_candle_bertmodel", |b| {
        b.iter(|| black_box(anchor.embed(black_box(&distinct), BATCH)))
    });
    g.throughput(Throughput::Elements(nodes.len() as u64));
    g.bench_function("all_nodes_of_the_example_trees", |b| {
        b.iter(|| {
            black_box(
                embedder
                    .embed(black_box(&nodes), BATCH, |_| {})
                    .expect("embeds"),
            )
        })
    });
    g.finish();
}

/// The anchor: candle-transformers' BertModel on padded, length-sorted batches, the
/// path the embedder took before `metrics::bert` (same pooling and normalisation).
struct CandleBert {
    model: BertModel,
    tokenizer: tokenizers::Tokenizer,
}

impl CandleBert {
    fn load(dir: &std::path::Path) -> CandleBert {
        let config: Config = serde_json::from_str(
            &std::fs::read_to_string(dir.join("config.json")).expect("config"),
        )
        .expect("config parses");
        let mut tokenizer =
            tokenizers::Tokenizer::from_file(dir.join("tokenizer.json")).expect("tokenizer");
        tokenizer
            .with_truncation(Some(tokenizers::TruncationParams {
                max_length: 256,
                ..Default::default()
            }))
            .expect("truncation");
        tokenizer.with_padding(Some(tokenizers::PaddingParams {
            strategy: tokenizers::PaddingStrategy::BatchLongest,
            ..Default::default()
        }));
        let weights = std::fs::read(dir.join("model.safetensors")).expect("weights");
        let vb = VarBuilder::from_buffered_safetensors(weights, DTYPE, &Device::Cpu)
            .expect("weights load");
        CandleBert {
            model: BertModel::load(vb, &config).expect("model loads"),
            tokenizer,
        }
    }

    fn embed(&self, sentences: &[String], batch: usize) -> Vec<Vec<f32>> {
        let mut order: Vec<usize> = (0..sentences.len()).collect();
        order.sort_by_key(|&k| sentences[k].len());
        let mut out = vec![Vec::new(); sentences.len()];
        for chunk in order.chunks(batch) {
            let texts: Vec<&str> = chunk.iter().map(|&k| sentences[k].as_str()).collect();
            let enc = self.tokenizer.encode_batch(texts, true).expect("tokenizes");
            let (rows, len) = (enc.len(), enc[0].get_ids().len());
            let flat = |f: &dyn Fn(&tokenizers::Encoding) -> &[u32]| -> Tensor {
                let v: Vec<u32> = enc.iter().flat_map(|e| f(e).to_vec()).collect();
                Tensor::from_vec(v, (rows, len), &Device::Cpu).expect("tensor")
            };
            let (ids, types, mask) = (
                flat(&|e| e.get_ids()),
                flat(&|e| e.get_type_ids()),
                flat(&|e| e.get_attention_mask()),
            );
            let pooled = (|| -> candle_core::Result<Vec<Vec<f32>>> {
                let hidden = self.model.forward(&ids, &types, Some(&mask))?;
                let m = mask.to_dtype(DType::F32)?.unsqueeze(2)?;
                let mean = hidden
                    .broadcast_mul(&m)?
                    .sum(1)?
                    .broadcast_div(&m.sum(1)?)?;
                let norm = mean.sqr()?.sum_keepdim(1)?.sqrt()?;
                mean.broadcast_div(&norm)?.to_vec2::<f32>()
            })()
            .expect("forward");
            for (&k, v) in chunk.iter().zip(pooled) {
                out[k] = v;
            }
        }
        out
    }
}

criterion_group!(metric_benches, benches, embedding);
criterion_main!(metric_benches);
