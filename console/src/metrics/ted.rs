//! Tree edit distance: Zhang & Shasha (1989) with unit costs, and the
//! normalisation of Li & Zhang (2011), d = 2·TED / (|T1| + |T2| + TED) ∈ [0, 1].
//!
//! Trees are in post-order; each node has its leftmost leaf descendant `l(i)`, and
//! the keyroots are the highest node of each distinct `l`. The forest-distance table
//! is one flat buffer reused for every keyroot pair, labels are interned to integers
//! so a rename test is one comparison, and no allocation happens inside the loops.

use super::tree::MetricTree;
use std::collections::HashMap;

/// One step of an optimal edit script, by post-order index in each tree.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(tag = "op", rename_all = "lowercase")]
pub enum EditOp {
    /// Same label: no cost.
    Keep {
        a: usize,
        b: usize,
    },
    Rename {
        a: usize,
        b: usize,
    },
    Delete {
        a: usize,
    },
    Insert {
        b: usize,
    },
}

impl EditOp {
    pub fn cost(self) -> u32 {
        match self {
            EditOp::Keep { .. } => 0,
            _ => 1,
        }
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TedResult {
    pub ted: u32,
    pub n1: usize,
    pub n2: usize,
    pub normalized: f64,
}

/// Li & Zhang's normalisation with unit costs (α = 1).
pub fn normalized(ted: u32, n1: usize, n2: usize) -> f64 {
    let denom = (n1 + n2) as f64 + ted as f64;
    if denom == 0.0 {
        0.0
    } else {
        2.0 * ted as f64 / denom
    }
}

/// What Zhang–Shasha needs of a tree.
struct Prepared {
    labels: Vec<u32>,
    lmld: Vec<usize>,
    keyroots: Vec<usize>,
}

fn prepare(t: &MetricTree, interner: &mut HashMap<String, u32>) -> Prepared {
    let n = t.len();
    let mut labels = Vec::with_capacity(n);
    let mut lmld = Vec::with_capacity(n);
    for (i, node) in t.nodes.iter().enumerate() {
        let next = interner.len() as u32;
        labels.push(*interner.entry(node.label.clone()).or_insert(next));
        // Post-order: children come before their parent.
        lmld.push(t.children[i].first().map_or(i, |&c| lmld[c]));
    }
    let mut seen = vec![false; n];
    let mut keyroots: Vec<usize> = (0..n)
        .rev()
        .filter(|&i| !std::mem::replace(&mut seen[lmld[i]], true))
        .collect();
    keyroots.reverse();
    Prepared {
        labels,
        lmld,
        keyroots,
    }
}

/// Distance tables for one pair of trees.
struct Zs<'p> {
    a: &'p Prepared,
    b: &'p Prepared,
    /// Tree distances, row-major |a| × |b|.
    td: Vec<u32>,
    /// Forest distances of the current keyroot pair.
    fd: Vec<u32>,
}

impl Zs<'_> {
    /// Fills the forest table of the keyroot pair (i, j) and the tree distances of
    /// every subtree pair it settles.
    fn forest(&mut self, i: usize, j: usize) {
        let (a, b) = (self.a, self.b);
        let m = b.labels.len();
        let (li, lj) = (a.lmld[i], b.lmld[j]);
        let cols = j - lj + 2;
        let rows = i - li + 2;
        let fd = &mut self.fd[..rows * cols];
        for (y, v) in fd[..cols].iter_mut().enumerate() {
            *v = y as u32;
        }
        for x in 1..rows {
            let ax = li + x - 1;
            let whole_a = a.lmld[ax] == li;
            let px = a.lmld[ax] - li;
            fd[x * cols] = x as u32;
            let la = a.labels[ax];
            for y in 1..cols {
                let by = lj + y - 1;
                let del = fd[(x - 1) * cols + y] + 1;
                let ins = fd[x * cols + y - 1] + 1;
                let v = if whole_a && b.lmld[by] == lj {
                    let ren = fd[(x - 1) * cols + y - 1] + u32::from(la != b.labels[by]);
                    let v = del.min(ins).min(ren);
                    self.td[ax * m + by] = v;
                    v
                } else {
                    let py = b.lmld[by] - lj;
                    del.min(ins).min(fd[px * cols + py] + self.td[ax * m + by])
                };
                fd[x * cols + y] = v;
            }
        }
    }

    fn run(&mut self) -> u32 {
        for &i in &self.a.keyroots {
            for &j in &self.b.keyroots {
                self.forest(i, j);
            }
        }
        let m = self.b.labels.len();
        self.td[(self.a.labels.len() - 1) * m + m - 1]
    }

    /// An optimal edit script, traced back through the tables.
    fn script(&mut self) -> Vec<EditOp> {
        let (a, b) = (self.a, self.b);
        let mut ops = Vec::new();
        let mut pending = vec![(a.labels.len() - 1, b.labels.len() - 1)];
        while let Some((i, j)) = pending.pop() {
            // Recomputing the pair restores its forest table (the tree distances it
            // rewrites are the same values).
            self.forest(i, j);
            let (li, lj) = (a.lmld[i], b.lmld[j]);
            let cols = j - lj + 2;
            let (mut x, mut y) = (i - li + 1, j - lj + 1);
            while x > 0 || y > 0 {
                let here = self.fd[x * cols + y];
                if x > 0 && here == self.fd[(x - 1) * cols + y] + 1 {
                    ops.push(EditOp::Delete { a: li + x - 1 });
                    x -= 1;
                } else if y > 0 && here == self.fd[x * cols + y - 1] + 1 {
                    ops.push(EditOp::Insert { b: lj + y - 1 });
                    y -= 1;
                } else {
                    let (ax, by) = (li + x - 1, lj + y - 1);
                    if a.lmld[ax] == li && b.lmld[by] == lj {
                        ops.push(if a.labels[ax] == b.labels[by] {
                            EditOp::Keep { a: ax, b: by }
                        } else {
                            EditOp::Rename { a: ax, b: by }
                        });
                        x -= 1;
                        y -= 1;
                    } else {
                        // The two subtrees are matched as wholes: resolve them later.
                        pending.push((ax, by));
                        x = a.lmld[ax] - li;
                        y = b.lmld[by] - lj;
                    }
                }
            }
        }
        ops.reverse();
        ops
    }
}

fn with_tables<R>(t1: &MetricTree, t2: &MetricTree, f: impl FnOnce(&mut Zs<'_>) -> R) -> Option<R> {
    if t1.is_empty() || t2.is_empty() {
        return None;
    }
    let mut interner = HashMap::new();
    let a = prepare(t1, &mut interner);
    let b = prepare(t2, &mut interner);
    let (n, m) = (t1.len(), t2.len());
    let mut zs = Zs {
        a: &a,
        b: &b,
        td: vec![0; n * m],
        fd: vec![0; (n + 1) * (m + 1)],
    };
    Some(f(&mut zs))
}

fn result(d: u32, t1: &MetricTree, t2: &MetricTree) -> TedResult {
    TedResult {
        ted: d,
        n1: t1.len(),
        n2: t2.len(),
        normalized: normalized(d, t1.len(), t2.len()),
    }
}

/// The default cap on the two tables `ted` allocates (`eval --max-memory-mb`).
pub const DEFAULT_MAX_TABLE_MB: u64 = 1024;

/// Bytes of the two tables Zhang–Shasha needs for trees of `n1` and `n2` nodes.
pub fn table_bytes(n1: usize, n2: usize) -> u128 {
    let (n, m) = (n1 as u128, n2 as u128);
    (n * m + (n + 1) * (m + 1)) * std::mem::size_of::<u32>() as u128
}

/// Refuses a comparison whose tables would exceed `max_mb` MiB, with the figure.
pub fn check_memory(n1: usize, n2: usize, max_mb: u64) -> Result<(), String> {
    let need = table_bytes(n1, n2);
    if need > u128::from(max_mb) << 20 {
        return Err(format!(
            "comparing trees of {n1} and {n2} nodes needs {:.1} MiB of tables; the cap is {max_mb} MiB (raise it with --max-memory-mb)",
            need as f64 / (1u64 << 20) as f64
        ));
    }
    Ok(())
}

/// The unit-cost tree edit distance and its normalisation.
pub fn ted(t1: &MetricTree, t2: &MetricTree) -> TedResult {
    // Against an empty tree, every node of the other is inserted or deleted.
    let d = with_tables(t1, t2, |zs| zs.run()).unwrap_or((t1.len() + t2.len()) as u32);
    result(d, t1, t2)
}

/// The distance and one optimal edit script (in post-order of the trees).
pub fn ted_with_script(t1: &MetricTree, t2: &MetricTree) -> (TedResult, Vec<EditOp>) {
    let computed = with_tables(t1, t2, |zs| {
        let d = zs.run();
        (d, zs.script())
    });
    let (d, ops) = computed.unwrap_or_else(|| {
        let ops = (0..t1.len())
            .map(|a| EditOp::Delete { a })
            .chain((0..t2.len()).map(|b| EditOp::Insert { b }));
        ((t1.len() + t2.len()) as u32, ops.collect())
    });
    (result(d, t1, t2), ops)
}

#[cfg(test)]
mod tests {
    use super::super::tree::Nested;
    use super::*;

    fn n(l: &str, c: Vec<Nested>) -> Nested {
        Nested(l.into(), c)
    }

    #[test]
    fn the_zhang_shasha_paper_example() {
        // f(d(a, c(b)), e) vs f(c(d(a, b)), e): distance 2.
        let t1 = MetricTree::from_nested(&n(
            "f",
            vec![
                n("d", vec![n("a", vec![]), n("c", vec![n("b", vec![])])]),
                n("e", vec![]),
            ],
        ));
        let t2 = MetricTree::from_nested(&n(
            "f",
            vec![
                n("c", vec![n("d", vec![n("a", vec![]), n("b", vec![])])]),
                n("e", vec![]),
            ],
        ));
        let r = ted(&t1, &t2);
        assert_eq!((r.ted, r.n1, r.n2), (2, 6, 6));
        assert!((r.normalized - 4.0 / 14.0).abs() < 1e-12);
        let (_, ops) = ted_with_script(&t1, &t2);
        assert_eq!(ops.iter().map(|o| o.cost()).sum::<u32>(), 2);
    }

    #[test]
    fn single_nodes_and_renames() {
        let a = MetricTree::from_nested(&n("a", vec![]));
        let b = MetricTree::from_nested(&n("b", vec![]));
        assert_eq!(ted(&a, &a).ted, 0);
        assert_eq!(ted(&a, &b).ted, 1);
        assert_eq!(ted(&a, &MetricTree::default()).ted, 1);
        assert_eq!(normalized(0, 0, 0), 0.0);
    }
}
