//! The horizon estimate of the paper's Sec. V-C: with independent attempts, how
//! likely the whole tree is to succeed, and which nodes drag it down.
//!
//! Per-attempt success p per leaf ID comes from a rates file. A Sequence is the
//! product of its children, a Fallback 1 − Π(1 − p), RetryUntilSuccessful(n)
//! 1 − (1 − p)^n, Repeat(k) p^k, Parallel follows its thresholds (children taken
//! to complete in order, as within one BT.CPP tick). An escalation leaf
//! (`InformStaffProblem`) ends the task unfinished, so it counts as failure.

use super::engine::{Category, NodeInfo, Tree};
use super::schema::blackboard_key;
use super::Span;
use serde::Serialize;
use std::collections::BTreeMap;

pub const DEFAULT_ESCALATION: &str = "InformStaffProblem";
pub const DEFAULT_THRESHOLD: f64 = 0.5;

#[derive(Debug, thiserror::Error)]
pub enum EstimateError {
    #[error("{file}: {message}")]
    Rates { file: String, message: String },
    /// A rates file that is not TOML: `file:line:col: key: message`.
    #[error("{0}")]
    RatesToml(String),
    #[error("{}", .0.join("\n"))]
    Tree(Vec<String>),
}

/// Leaf ID → per-attempt success probability.
#[derive(Debug, Clone, Default)]
pub struct Rates {
    pub by_id: BTreeMap<String, f64>,
    pub default: Option<f64>,
}

impl Rates {
    /// `PutOneStrawberryInBlender = 0.3`, optional `default = P`.
    pub fn from_toml(text: &str, file: &str) -> Result<Rates, EstimateError> {
        let bad = |message: String| EstimateError::Rates {
            file: file.into(),
            message,
        };
        let table: toml::Table = toml::from_str(text)
            .map_err(|e| EstimateError::RatesToml(crate::input::toml_error(text, file, &e)))?;
        let mut rates = Rates::default();
        for (k, v) in table {
            let p = match v {
                toml::Value::Float(f) => f,
                toml::Value::Integer(i) => i as f64,
                other => {
                    return Err(bad(format!(
                        "`{k}` must be a probability between 0 and 1, found {}",
                        other.type_str()
                    )))
                }
            };
            if !(0.0..=1.0).contains(&p) || p.is_nan() {
                return Err(bad(format!(
                    "`{k}` = {p} is not a probability between 0 and 1"
                )));
            }
            if k == "default" {
                rates.default = Some(p);
            } else {
                rates.by_id.insert(k, p);
            }
        }
        Ok(rates)
    }
}

#[derive(Debug, Clone)]
pub struct Options {
    /// Leaf IDs that hand the task to a person: p = 0.
    pub escalation: Vec<String>,
    pub threshold: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            escalation: vec![DEFAULT_ESCALATION.to_string()],
            threshold: DEFAULT_THRESHOLD,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct NodeEstimate {
    pub uid: u32,
    pub id: String,
    pub name: Option<String>,
    pub p: f64,
    #[serde(skip)]
    pub span: Span,
}

#[derive(Debug, Clone, Serialize)]
pub struct Estimate {
    /// End-to-end success probability of the main tree.
    pub estimate: f64,
    pub threshold: f64,
    /// Nodes below the threshold, weakest first.
    pub weak: Vec<NodeEstimate>,
    /// Every node, by uid.
    #[serde(skip)]
    pub nodes: Vec<NodeEstimate>,
}

/// Estimates a built tree (its node infos carry the structure and the ports).
pub fn estimate(tree: &Tree, rates: &Rates, opts: &Options) -> Result<Estimate, EstimateError> {
    let infos = tree.infos();
    let mut ps = vec![f64::NAN; infos.len()];
    let mut problems = Vec::new();
    if !infos.is_empty() {
        eval(tree.file(), infos, 0, rates, opts, &mut ps, &mut problems);
    }
    if !problems.is_empty() {
        return Err(EstimateError::Tree(problems));
    }
    let nodes: Vec<NodeEstimate> = infos
        .iter()
        .zip(&ps)
        .map(|(info, &p)| NodeEstimate {
            uid: info.uid,
            id: info.id.clone(),
            name: info.name.clone(),
            p,
            span: info.span,
        })
        .collect();
    // Escalation leaves are the designed way out, not weak nodes.
    let mut weak: Vec<NodeEstimate> = nodes
        .iter()
        .filter(|n| n.p < opts.threshold && !opts.escalation.contains(&n.id))
        .cloned()
        .collect();
    // Ties: the deeper (more specific) node first, so the leaf precedes its parents.
    weak.sort_by(|a, b| a.p.total_cmp(&b.p).then(b.uid.cmp(&a.uid)));
    Ok(Estimate {
        estimate: ps.first().copied().unwrap_or(1.0),
        threshold: opts.threshold,
        weak,
        nodes,
    })
}

fn eval(
    file: &str,
    infos: &[NodeInfo],
    i: usize,
    rates: &Rates,
    opts: &Options,
    ps: &mut [f64],
    problems: &mut Vec<String>,
) -> f64 {
    let info = &infos[i];
    let child: Vec<f64> = info
        .children
        .iter()
        .map(|&c| eval(file, infos, c as usize - 1, rates, opts, ps, problems))
        .collect();
    let mut at = At {
        where_: format!("{file}:{}", info.span),
        info,
        problems,
    };
    let first = child.first().copied().unwrap_or(1.0);
    let p = match info.category {
        Category::Action | Category::Condition => at.leaf(rates, opts),
        Category::SubTree => first,
        Category::Decorator => at.decorator(first),
        Category::Control => at.control(&child),
    };
    let p = with_conditions(&at.where_, info, p, at.problems);
    ps[i] = p;
    p
}

/// One node being estimated: where it is, and the problems found so far.
struct At<'a> {
    where_: String,
    info: &'a NodeInfo,
    problems: &'a mut Vec<String>,
}

impl At<'_> {
    /// An integer port, `default` when absent or not a number; one read from
    /// the blackboard is a problem.
    fn int_port(&mut self, port: &str, default: i64) -> i64 {
        let (where_, info) = (&self.where_, self.info);
        match info.port(port) {
            None => default,
            Some(v) if blackboard_key(v).is_some() => {
                self.problems.push(format!("{where_}: {} takes {port} from the blackboard ({v}); the estimate needs a number", info.id));
                default
            }
            // The engine reads a literal as BT.CPP converts it ("3.5" is 3).
            Some(v) => crate::bt::schema::convert_int(v, false).unwrap_or(default),
        }
    }

    fn not_estimable(&mut self, why: &str) {
        self.problems
            .push(not_estimable(&self.where_, self.info, why));
    }

    /// An action's or a condition's per-attempt success.
    fn leaf(&mut self, rates: &Rates, opts: &Options) -> f64 {
        let info = self.info;
        if opts.escalation.contains(&info.id) {
            return 0.0;
        }
        match info.id.as_str() {
            "AlwaysSuccess" | "Sleep" | "Script" | "SetBlackboard" | "UnsetBlackboard" => 1.0,
            "AlwaysFailure" => 0.0,
            "ScriptCondition" => match constant(info.port("code")) {
                Some(holds) => f64::from(u8::from(holds)),
                None => {
                    self.not_estimable("its code reads the blackboard");
                    1.0
                }
            },
            "WasEntryUpdated" => {
                self.not_estimable("it depends on when the entry is written");
                1.0
            }
            id => match rates.by_id.get(id) {
                Some(&p) => p,
                None if info.category == Category::Condition => 1.0,
                None => match rates.default {
                    Some(p) => p,
                    None => {
                        // A key of the file close to this ID is likely its typo.
                        let near =
                            crate::text::did_you_mean(id, rates.by_id.keys().map(String::as_str));
                        self.problems.push(format!(
                            "{}: no success rate for action {id}{near}: add `{id} = P` or `default = P` to the rates file",
                            self.where_
                        ));
                        1.0
                    }
                },
            },
        }
    }

    /// A decorator's success, its child's being `first`.
    fn decorator(&mut self, first: f64) -> f64 {
        let info = self.info;
        match info.id.as_str() {
            "Inverter" => 1.0 - first,
            "ForceSuccess" => 1.0,
            "ForceFailure" => 0.0,
            "Repeat" => match self.int_port("num_cycles", 1) {
                // A Repeat without end only ever stops by failing.
                -1 => 0.0,
                k => first.powi(k.max(0) as i32),
            },
            "RetryUntilSuccessful" => match self.int_port("num_attempts", 1) {
                -1 => {
                    if first > 0.0 {
                        1.0
                    } else {
                        0.0
                    }
                }
                k => 1.0 - (1.0 - first).powi(k.max(0) as i32),
            },
            "KeepRunningUntilFailure" => 0.0,
            "Precondition" => match (
                constant(info.port("if")),
                info.port("else").unwrap_or("FAILURE"),
            ) {
                (Some(true), _) => first,
                (Some(false), "SUCCESS") => 1.0,
                (Some(false), "FAILURE") => 0.0,
                _ => {
                    self.not_estimable("its `if` reads the blackboard");
                    first
                }
            },
            "SkipUnlessUpdated" | "WaitValueUpdate" => {
                self.not_estimable("it depends on when the entry is written");
                first
            }
            _ => first, // RunOnce, Delay, Timeout
        }
    }

    /// A control node's success, its children's being `child`.
    fn control(&mut self, child: &[f64]) -> f64 {
        let n = child.len() as i64;
        let first = child.first().copied().unwrap_or(1.0);
        match self.info.id.as_str() {
            "Fallback" | "Selector" | "AsyncFallback" | "ReactiveFallback" => {
                1.0 - child.iter().map(|p| 1.0 - p).product::<f64>()
            }
            "Parallel" => {
                let thr = |t: i64| if t < 0 { (n + t + 1).max(0) } else { t };
                let success = thr(self.int_port("success_count", -1));
                let failure = thr(self.int_port("failure_count", 1));
                parallel(child, success, failure)
            }
            "ParallelAll" => {
                let m = self.int_port("max_failures", 1);
                let m = if m < 0 { (n + m + 1).max(0) } else { m };
                at_most_failures(child, m - 1)
            }
            "IfThenElse" | "WhileDoElse" => {
                let c = first;
                let then = child.get(1).copied().unwrap_or(0.0);
                let els = child.get(2).copied().unwrap_or(0.0);
                c * then + (1.0 - c) * els
            }
            id if id.starts_with("Switch") => switch(self.info, child),
            _ => child.iter().product(), // the Sequence family
        }
    }
}

/// The truth of a script known at load (`"true"`, `"0"`); `None` when it reads
/// the blackboard or does not parse.
fn constant(code: Option<&str>) -> Option<bool> {
    let script = crate::bt::script::Script::parse(code?).ok()?;
    script.constant()?.to_bool().ok()
}

fn not_estimable(where_: &str, info: &NodeInfo, why: &str) -> String {
    format!(
        "{where_}: not estimable: {} ({}) {why}, which the estimate cannot know at load",
        info.display_name(),
        info.id
    )
}

/// Pre-conditions decide before the node runs: a constant `_failureIf`,
/// `_successIf` or `_skipIf` that holds gives 0, 1 or 1 (a skipped child does
/// not fail its parent); one that reads the blackboard is listed as not estimable.
fn with_conditions(where_: &str, info: &NodeInfo, p: f64, problems: &mut Vec<String>) -> f64 {
    let mut p = p;
    for (key, if_true) in [("_failureIf", 0.0), ("_successIf", 1.0), ("_skipIf", 1.0)] {
        let Some(code) = info.port(key) else { continue };
        match constant(Some(code)) {
            Some(true) => return if_true,
            Some(false) => {}
            None => problems.push(not_estimable(
                where_,
                info,
                &format!("its {key} reads the blackboard"),
            )),
        }
    }
    if let Some(code) = info.port("_while") {
        match constant(Some(code)) {
            Some(false) => p = 1.0,
            Some(true) => {}
            None => problems.push(not_estimable(
                where_,
                info,
                "its _while reads the blackboard",
            )),
        }
    }
    p
}

/// The probability mass the Parallel estimates may drop, in all: states less
/// likely than this together are not followed (what is printed is unchanged;
/// a Parallel of 20,000 even children takes a window of ~1,000 states, not 10,000).
const DROPPED_MASS: f64 = 1e-15;

/// Drops the unlikely ends of a window of states (together at most `budget`),
/// moving `lo` with the front; false when nothing is left.
fn trim(next: &[f64], lo: &mut i64, budget: f64, dist: &mut Vec<f64>) -> bool {
    let (mut a, mut b) = (0, next.len());
    let mut dropped = 0.0;
    while a < b && (next[a] == 0.0 || dropped + next[a] <= budget / 2.0) {
        dropped += next[a];
        a += 1;
    }
    dropped = 0.0;
    while b > a && (next[b - 1] == 0.0 || dropped + next[b - 1] <= budget / 2.0) {
        dropped += next[b - 1];
        b -= 1;
    }
    *lo += a as i64;
    dist.clear();
    dist.extend_from_slice(&next[a..b]);
    a < b
}

/// P(Parallel succeeds): children complete in order; after each, `need_s` successes
/// win, `need_f` failures or too few possible successes lose.
///
/// After t children an undecided state is its failure count f (successes are
/// t − f), and only f with t − need_s < f ≤ n − need_s can be undecided, so each
/// child costs at most min(need_s, n − need_s + 1) steps (linear for the default
/// thresholds), fewer once the unlikely states are dropped.
fn parallel(child: &[f64], need_s: i64, need_f: i64) -> f64 {
    let n = child.len() as i64;
    let decided = |s: i64, f: i64| -> Option<bool> {
        if s >= need_s {
            Some(true)
        } else if n - f < need_s || f == need_f {
            Some(false)
        } else {
            None
        }
    };
    let budget = DROPPED_MASS / child.len().max(1) as f64;
    // dist[f - lo] = probability of being undecided with f failures.
    let mut lo = 0i64;
    let mut dist = vec![1.0f64];
    let mut next: Vec<f64> = Vec::new();
    let mut win = 0.0;
    for (t, &p) in child.iter().enumerate() {
        let t = t as i64;
        next.clear();
        next.resize(dist.len() + 1, 0.0);
        for (k, &q) in dist.iter().enumerate() {
            let f = lo + k as i64;
            let s = t - f;
            for (s2, f2, w, at) in [(s + 1, f, p, k), (s, f + 1, 1.0 - p, k + 1)] {
                match decided(s2, f2) {
                    Some(true) => win += q * w,
                    Some(false) => {}
                    None => next[at] += q * w,
                }
            }
        }
        if !trim(&next, &mut lo, budget, &mut dist) {
            break;
        }
    }
    win
}

/// P(at most `k` of the independent children fail): failure counts past `k`
/// are never kept, nor the unlikely ends of the window.
fn at_most_failures(child: &[f64], k: i64) -> f64 {
    if k < 0 {
        return 0.0;
    }
    let budget = DROPPED_MASS / child.len().max(1) as f64;
    // dist[f - lo] = probability of f failures so far (f ≤ k).
    let mut lo = 0i64;
    let mut dist = vec![1.0f64];
    let mut next: Vec<f64> = Vec::new();
    for &p in child {
        let keep = (k - lo + 1).clamp(0, dist.len() as i64 + 1) as usize;
        next.clear();
        next.resize(keep, 0.0);
        for (f, &q) in dist.iter().enumerate() {
            if let Some(slot) = next.get_mut(f) {
                *slot += q * p;
            }
            if let Some(slot) = next.get_mut(f + 1) {
                *slot += q * (1.0 - p);
            }
        }
        if !trim(&next, &mut lo, budget, &mut dist) {
            return 0.0;
        }
    }
    dist.iter().sum()
}

/// The branch a literal `variable` selects; with a blackboard variable the weakest
/// branch is taken, since the estimate cannot know which will run.
fn switch(info: &NodeInfo, child: &[f64]) -> f64 {
    if let Some(var) = info
        .port("variable")
        .filter(|v| blackboard_key(v).is_none())
    {
        let cases = child.len().saturating_sub(1);
        for (k, &p) in child.iter().enumerate().take(cases) {
            if info
                .port(&format!("case_{}", k + 1))
                .is_some_and(|c| super::engine::switch_matches(var, c))
            {
                return p;
            }
        }
        return child.last().copied().unwrap_or(1.0);
    }
    child.iter().copied().fold(1.0, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every outcome of every child, run in order under the thresholds.
    fn parallel_by_enumeration(child: &[f64], need_s: i64, need_f: i64) -> f64 {
        let n = child.len();
        let mut win = 0.0;
        for bits in 0u32..(1 << n) {
            let w: f64 = (0..n)
                .map(|i| {
                    if bits >> i & 1 == 1 {
                        child[i]
                    } else {
                        1.0 - child[i]
                    }
                })
                .product();
            let (mut s, mut f) = (0i64, 0i64);
            for i in 0..n {
                if bits >> i & 1 == 1 {
                    s += 1
                } else {
                    f += 1
                }
                if s >= need_s {
                    win += w;
                    break;
                }
                if n as i64 - f < need_s || f == need_f {
                    break;
                }
            }
        }
        win
    }

    #[test]
    fn the_windowed_parallel_and_parallel_all_agree_with_enumeration() {
        let child = [0.9, 0.3, 0.75, 0.5, 0.0, 1.0, 0.6];
        for n in 0..=child.len() {
            let c = &child[..n];
            for need_s in 0..=n as i64 + 1 {
                for need_f in 0..=n as i64 + 1 {
                    let (a, b) = (
                        parallel(c, need_s, need_f),
                        parallel_by_enumeration(c, need_s, need_f),
                    );
                    assert!(
                        (a - b).abs() < 1e-12,
                        "n {n} s {need_s} f {need_f}: {a} vs {b}"
                    );
                }
            }
            for k in -1..=n as i64 {
                let brute: f64 = (0u32..(1 << n))
                    .filter(|bits| (n as u32 - bits.count_ones()) as i64 <= k)
                    .map(|bits| {
                        (0..n)
                            .map(|i| if bits >> i & 1 == 1 { c[i] } else { 1.0 - c[i] })
                            .product::<f64>()
                    })
                    .sum();
                let a = at_most_failures(c, k);
                assert!((a - brute).abs() < 1e-12, "n {n} k {k}: {a} vs {brute}");
            }
        }
    }

    #[test]
    fn a_rates_file_that_is_not_toml_is_one_line_with_its_place() {
        let e = Rates::from_toml("A = 0.5\nB = \n", "r.toml").unwrap_err();
        let line = e.to_string();
        assert!(line.starts_with("r.toml:2:"), "{line}");
        assert!(!line.contains('\n'), "{line}");
    }

    #[test]
    fn parallel_thresholds() {
        // success 1 of 2: fails only when both fail... but failure_count 1 stops at
        // the first failure of child 0.
        let p = parallel(&[0.5, 0.5], 1, 2);
        assert!((p - 0.75).abs() < 1e-12, "{p}");
        // all must succeed
        let p = parallel(&[0.5, 0.5], 2, 1);
        assert!((p - 0.25).abs() < 1e-12, "{p}");
        assert!((at_most_failures(&[0.5, 0.5], 0) - 0.25).abs() < 1e-12);
        assert!((at_most_failures(&[0.5, 0.5], 1) - 0.75).abs() < 1e-12);
    }

    #[test]
    fn rates_file_rejects_non_probabilities() {
        assert!(Rates::from_toml("A = 1.5", "r.toml").is_err());
        assert!(Rates::from_toml("A = \"x\"", "r.toml").is_err());
        let r = Rates::from_toml("A = 0.3\ndefault = 1", "r.toml").unwrap();
        assert_eq!(r.by_id["A"], 0.3);
        assert_eq!(r.default, Some(1.0));
    }
}
