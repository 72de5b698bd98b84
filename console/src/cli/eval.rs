//! `moa-console eval ted|table`: the paper's Experiment 1 metrics on tree files.

use super::exit::Exit;
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use moa_console::bt::known_leaves::KnownLeaves;
use moa_console::metrics::similarity::{self, node_similarity, phrases, Embedder};
use moa_console::metrics::table::{Block, Format, Table};
use moa_console::metrics::ted::{ted, ted_with_script, EditOp};
use moa_console::metrics::tree::{executable_tree, LabelMode, MetricNode, MetricTree};
use serde_json::json;
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum EvalCommand {
    /// Normalised tree edit distance (Zhang–Shasha, Li & Zhang normalisation) of two trees.
    #[command(
        after_help = "Example:\n  $ moa-console eval ted examples/eval/baseline/A.xml examples/eval/proposed/A2.xml --explain"
    )]
    Ted(TedArgs),
    /// Node similarity (Sentence-BERT, mean best cosine) of A's nodes against B's.
    #[command(
        after_help = "Example:\n  $ moa-console eval similarity examples/eval/baseline/A.xml examples/eval/proposed/A2.xml"
    )]
    Similarity(SimilarityArgs),
    /// The paper's Tables II and III from two sets of trees: baseline vs baseline,
    /// proposed vs baseline, with mean ± sample standard deviation per block.
    #[command(
        after_help = "Example:\n  $ moa-console eval table --dir examples/eval/baseline examples/eval/proposed --metric ted"
    )]
    Table(TableArgs),
}

#[derive(Args)]
pub struct SimilarityArgs {
    /// The first tree (A).
    #[arg(value_name = "A.xml")]
    a: PathBuf,
    /// The second tree (B).
    #[arg(value_name = "B.xml")]
    b: PathBuf,
    #[command(flatten)]
    model: ModelArg,
    /// Known action/condition IDs (decides which leaves are conditions).
    #[arg(long, value_name = "FILE")]
    leaves: Option<PathBuf>,
    /// One JSON object: similarity (A against B), reverse (B against A), n1, n2.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct ModelArg {
    /// all-MiniLM-L6-v2 directory (default: MOA_EMBED_MODEL, the data directory, or
    /// target/models of this checkout, which `make models` fills).
    #[arg(long, value_name = "DIR")]
    model: Option<PathBuf>,
}

impl ModelArg {
    fn load(&self) -> Result<Embedder> {
        Ok(Embedder::load(&similarity::model_dir(
            self.model.as_deref(),
        ))?)
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Metric {
    Ted,
    Similarity,
    Both,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum Labels {
    /// `Action:ID`, `Condition:ID`, controls by tag, decorators with their parameter.
    Kind,
    /// Node IDs only.
    IdOnly,
}

impl From<Labels> for LabelMode {
    fn from(l: Labels) -> Self {
        match l {
            Labels::Kind => LabelMode::Kind,
            Labels::IdOnly => LabelMode::IdOnly,
        }
    }
}

#[derive(Args)]
pub struct TedArgs {
    /// The first tree (A).
    #[arg(value_name = "A.xml")]
    a: PathBuf,
    /// The second tree (B).
    #[arg(value_name = "B.xml")]
    b: PathBuf,
    /// How nodes are labelled for the comparison: kind (`Action:ID`, controls
    /// by tag) or id-only.
    #[arg(long, value_enum, default_value = "kind")]
    labels: Labels,
    /// Print an optimal edit script (renames, deletions, insertions with their places).
    #[arg(long)]
    explain: bool,
    /// Known action/condition IDs (decides which leaves are conditions).
    #[arg(long, value_name = "FILE")]
    leaves: Option<PathBuf>,
    /// One JSON object: ted, n1, n2, normalized (and script with --explain).
    #[arg(long)]
    json: bool,
    /// Refuse a comparison whose tables would need more memory than this (MiB).
    #[arg(long, value_name = "MB", default_value_t = moa_console::metrics::ted::DEFAULT_MAX_TABLE_MB)]
    max_memory_mb: u64,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum TableFormat {
    Md,
    Csv,
    Json,
}

#[derive(Args)]
pub struct TableArgs {
    /// Trees generated without proxy answers (the baseline condition).
    #[arg(long, num_args = 1.., value_name = "TREE", required_unless_present = "dir")]
    baseline: Vec<PathBuf>,
    /// Trees generated with proxy answers, compared against the baseline ones.
    #[arg(long, num_args = 1.., value_name = "TREE", required_unless_present = "dir")]
    proposed: Vec<PathBuf>,
    /// Take every *.xml of BASELINE_DIR and PROPOSED_DIR instead (sorted by name).
    #[arg(long, num_args = 2, value_names = ["BASELINE_DIR", "PROPOSED_DIR"], conflicts_with_all = ["baseline", "proposed"])]
    dir: Vec<PathBuf>,
    /// The tables as Markdown, CSV or one JSON object.
    #[arg(long, value_enum, default_value = "md")]
    format: TableFormat,
    /// How nodes are labelled for the comparison: kind (`Action:ID`, controls
    /// by tag) or id-only.
    #[arg(long, value_enum, default_value = "kind")]
    labels: Labels,
    /// Known action/condition IDs (decides which leaves are conditions).
    #[arg(long, value_name = "FILE")]
    leaves: Option<PathBuf>,
    /// Which tables: TED (Table II), node similarity (Table III) or both.
    #[arg(long, value_enum, default_value = "both")]
    metric: Metric,
    /// Also draw the matrices as heatmaps into this SVG file.
    #[arg(long, value_name = "OUT.svg")]
    plot: Option<PathBuf>,
    #[command(flatten)]
    model: ModelArg,
}

pub fn run(cmd: EvalCommand) -> Result<Exit> {
    match cmd {
        EvalCommand::Ted(a) => ted_cmd(a),
        EvalCommand::Similarity(a) => similarity_cmd(a),
        EvalCommand::Table(a) => table_cmd(a),
    }
}

fn load(path: &Path, known: Option<&KnownLeaves>, mode: LabelMode) -> Result<MetricTree> {
    let doc = moa_console::bt::load_file(path)?;
    Ok(executable_tree(&doc, known, mode)?)
}

fn leaves(path: &Option<PathBuf>) -> Result<Option<KnownLeaves>> {
    Ok(path.as_deref().map(KnownLeaves::load).transpose()?)
}

fn place(t: &MetricTree, n: &MetricNode) -> String {
    format!("{}:{}", t.file, n.span)
}

fn ted_cmd(a: TedArgs) -> Result<Exit> {
    let known = leaves(&a.leaves)?;
    let mode = a.labels.into();
    let (t1, t2) = (
        load(&a.a, known.as_ref(), mode)?,
        load(&a.b, known.as_ref(), mode)?,
    );
    moa_console::metrics::ted::check_memory(t1.len(), t2.len(), a.max_memory_mb)
        .map_err(anyhow::Error::msg)?;
    let (r, ops) = if a.explain {
        ted_with_script(&t1, &t2)
    } else {
        (ted(&t1, &t2), Vec::new())
    };
    let changes: Vec<&EditOp> = ops
        .iter()
        .filter(|o| !matches!(o, EditOp::Keep { .. }))
        .collect();
    if a.json {
        let mut v = json!({"ted": r.ted, "n1": r.n1, "n2": r.n2, "normalized": r.normalized});
        if a.explain {
            let node = |t: &MetricTree, i: usize| json!({"label": t.nodes[i].label, "line": t.nodes[i].span.line, "col": t.nodes[i].span.col});
            v["script"] = changes
                .iter()
                .map(|op| match **op {
                    EditOp::Rename { a, b } => {
                        json!({"op": "rename", "a": node(&t1, a), "b": node(&t2, b)})
                    }
                    EditOp::Delete { a } => json!({"op": "delete", "a": node(&t1, a)}),
                    EditOp::Insert { b } => json!({"op": "insert", "b": node(&t2, b)}),
                    EditOp::Keep { a, b } => {
                        json!({"op": "keep", "a": node(&t1, a), "b": node(&t2, b)})
                    }
                })
                .collect();
        }
        outln!("{v}")?;
        return Ok(Exit::Done);
    }
    outln!(
        "TED {} (|T1| = {}, |T2| = {}), normalized {:.3}",
        r.ted,
        r.n1,
        r.n2,
        r.normalized
    )?;
    if a.explain {
        let kept = ops.len() - changes.len();
        outln!(
            "edit script ({} change{}, {kept} node{} kept):",
            changes.len(),
            if changes.len() == 1 { "" } else { "s" },
            if kept == 1 { "" } else { "s" }
        )?;
        for op in changes {
            match *op {
                EditOp::Rename { a, b } => outln!(
                    "  rename {} → {}  ({} → {})",
                    t1.nodes[a].label,
                    t2.nodes[b].label,
                    place(&t1, &t1.nodes[a]),
                    place(&t2, &t2.nodes[b])
                )?,
                EditOp::Delete { a } => outln!(
                    "  delete {}  ({})",
                    t1.nodes[a].label,
                    place(&t1, &t1.nodes[a])
                )?,
                EditOp::Insert { b } => outln!(
                    "  insert {}  ({})",
                    t2.nodes[b].label,
                    place(&t2, &t2.nodes[b])
                )?,
                EditOp::Keep { .. } => {}
            }
        }
    }
    Ok(Exit::Done)
}

fn writeln_stdout(line: &str) -> Result<()> {
    use std::io::Write;
    writeln!(std::io::stdout(), "{line}")?;
    Ok(())
}

fn xml_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read directory {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "xml"))
        .collect();
    v.sort();
    if v.is_empty() {
        bail!("{} holds no .xml tree", dir.display());
    }
    Ok(v)
}

fn short_name(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| p.display().to_string())
}

/// Embeds the node phrases of all trees in one go (each distinct phrase once), with
/// a progress bar on a terminal; returns each tree's vectors.
fn embed_all(embedder: &Embedder, trees: &[&MetricTree]) -> Result<Vec<Vec<Vec<f32>>>> {
    let per_tree: Vec<Vec<String>> = trees.iter().map(|t| phrases(t)).collect();
    let flat: Vec<String> = per_tree.iter().flatten().cloned().collect();
    let distinct = flat.iter().collect::<std::collections::HashSet<_>>().len();
    let bar = indicatif::ProgressBar::new(distinct as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "embedding {pos}/{len} distinct node phrases {bar:30} {per_sec}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let vectors = embedder.embed(&flat, similarity::BATCH, |n| bar.inc(n as u64));
    bar.finish_and_clear();
    let mut vectors = vectors?.into_iter();
    Ok(per_tree
        .iter()
        .map(|p| vectors.by_ref().take(p.len()).collect())
        .collect())
}

fn similarity_cmd(a: SimilarityArgs) -> Result<Exit> {
    let known = leaves(&a.leaves)?;
    let (t1, t2) = (
        load(&a.a, known.as_ref(), LabelMode::Kind)?,
        load(&a.b, known.as_ref(), LabelMode::Kind)?,
    );
    let embedder = a.model.load()?;
    let e = embed_all(&embedder, &[&t1, &t2])?;
    let (ab, ba) = (node_similarity(&e[0], &e[1]), node_similarity(&e[1], &e[0]));
    if a.json {
        outln!(
            "{}",
            json!({"similarity": ab, "reverse": ba, "n1": t1.len(), "n2": t2.len()})
        )?;
    } else {
        outln!(
            "node similarity of {} against {}: {ab:.3} (the other way round: {ba:.3})",
            t1.file,
            t2.file
        )?;
    }
    Ok(Exit::Done)
}

fn table_cmd(a: TableArgs) -> Result<Exit> {
    let (baseline, proposed) = match a.dir.as_slice() {
        [b, p] => (xml_files(b)?, xml_files(p)?),
        _ => (a.baseline, a.proposed),
    };
    if baseline.len() < 2 {
        bail!("the baseline needs at least two trees to compare with each other");
    }
    let known = leaves(&a.leaves)?;
    let mode = a.labels.into();
    let base: Vec<MetricTree> = baseline
        .iter()
        .map(|p| load(p, known.as_ref(), mode))
        .collect::<Result<_>>()?;
    let prop: Vec<MetricTree> = proposed
        .iter()
        .map(|p| load(p, known.as_ref(), mode))
        .collect::<Result<_>>()?;
    // The largest pair decides the tables' size.
    let largest = |ts: &[MetricTree]| ts.iter().map(MetricTree::len).max().unwrap_or(0);
    moa_console::metrics::ted::check_memory(
        largest(&base).max(largest(&prop)),
        largest(&base),
        moa_console::metrics::ted::DEFAULT_MAX_TABLE_MB,
    )
    .map_err(anyhow::Error::msg)?;
    let bnames: Vec<String> = baseline.iter().map(|p| short_name(p)).collect();
    let pnames: Vec<String> = proposed.iter().map(|p| short_name(p)).collect();
    let mut tables = Vec::new();
    if a.metric != Metric::Similarity {
        let d = |x: &MetricTree, y: &MetricTree| ted(x, y).normalized;
        tables.push((
            "ted",
            Table {
                title: "Normalized TED against the baseline trees (lower is more similar)".into(),
                baseline: Block::build(&bnames, &bnames, true, true, |i, j| d(&base[i], &base[j])),
                proposed: Block::build(&pnames, &bnames, false, false, |i, j| {
                    d(&prop[i], &base[j])
                }),
            },
        ));
    }
    if a.metric != Metric::Ted {
        let embedder = a.model.load()?;
        let trees: Vec<&MetricTree> = base.iter().chain(&prop).collect();
        let e = embed_all(&embedder, &trees)?;
        let (eb, ep) = e.split_at(base.len());
        tables.push((
            "similarity",
            Table {
                title: "Node similarity against the baseline trees (higher is more similar)".into(),
                baseline: Block::build(&bnames, &bnames, true, false, |i, j| {
                    node_similarity(&eb[i], &eb[j])
                }),
                proposed: Block::build(&pnames, &bnames, false, false, |i, j| {
                    node_similarity(&ep[i], &eb[j])
                }),
            },
        ));
    }
    let format = match a.format {
        TableFormat::Md => Format::Markdown,
        TableFormat::Csv => Format::Csv,
        TableFormat::Json => Format::Json,
    };
    if format == Format::Json {
        let v: serde_json::Map<String, serde_json::Value> = tables
            .iter()
            .map(|(k, t)| (k.to_string(), serde_json::to_value(t).unwrap_or_default()))
            .collect();
        outln!("{}", serde_json::Value::Object(v))?;
    } else {
        let parts: Vec<String> = tables.iter().map(|(_, t)| t.render(format)).collect();
        if format == Format::Csv {
            // One CSV stream: the tables share their columns, so one header.
            let mut lines = parts
                .iter()
                .enumerate()
                .flat_map(|(k, p)| p.lines().skip(usize::from(k > 0)));
            lines.try_for_each(writeln_stdout)?;
        } else {
            out!("{}", parts.join("\n"))?;
        }
        if format == Format::Markdown {
            outln!()?;
        }
    }
    if let Some(path) = &a.plot {
        let refs: Vec<&Table> = tables.iter().map(|(_, t)| t).collect();
        moa_console::metrics::plot::write_svg(path, &refs).map_err(anyhow::Error::msg)?;
        errln!("wrote {}", path.display());
    }
    Ok(Exit::Done)
}
