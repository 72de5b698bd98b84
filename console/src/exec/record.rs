//! Node outcomes per (action ID, policy), appended as JSON lines, and the
//! per-action success-rate table built from them (the paper's Table IV form).

use super::events::{ActionEnd, ExecEvent};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

/// One node's tally over a run: its calls, how many were ok and how many
/// failed, and the time spent in them.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NodeTally {
    pub attempts: u32,
    pub successes: u32,
    pub failures: u32,
    pub time_s: f64,
    /// Times it returned SKIPPED (a `_skipIf`, a `_while`, `SkipUnlessUpdated`).
    pub skipped: u32,
    /// Ticks whose result a monitor's hook gave instead of the node.
    pub replaced: u32,
    /// Times a monitor's breakpoint held the tree at it.
    pub held: u32,
}

impl NodeTally {
    /// Another tally of the same node (a step before and after a tree swap).
    pub fn add(&mut self, o: &NodeTally) {
        self.attempts += o.attempts;
        self.successes += o.successes;
        self.failures += o.failures;
        self.time_s += o.time_s;
        self.skipped += o.skipped;
        self.replaced += o.replaced;
        self.held += o.held;
    }

    pub fn count(&mut self, ok: bool) {
        self.attempts += 1;
        if ok {
            self.successes += 1;
        } else {
            self.failures += 1;
        }
    }
}

/// Per-node tallies of one run, by uid, for the headless closing table and the
/// TUI's marks. Conditions (their verdicts), staff alerts (ok) and halted
/// attempts (a call, neither ok nor failed) are counted from the run's events;
/// actions from its recorded outcomes (ok = its verifying condition held, or,
/// with none after it, it succeeded).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tallies {
    pub nodes: BTreeMap<u32, NodeTally>,
    pub alerts: u32,
    /// The monitor whose hooks acted in the run ("Groot2").
    pub hooks_by: Option<String>,
}

impl Tallies {
    pub fn observe(&mut self, e: &ExecEvent) {
        match e {
            ExecEvent::ActionEnded {
                uid,
                end: ActionEnd::Halted,
                duration_s,
                ..
            } => {
                let t = self.nodes.entry(*uid).or_default();
                t.attempts += 1;
                t.time_s += duration_s;
            }
            ExecEvent::Verdict { uid, status, .. } => self
                .nodes
                .entry(*uid)
                .or_default()
                .count(*status == crate::bt::engine::Status::Success),
            ExecEvent::OperatorAlert { uid, .. } => {
                self.alerts += 1;
                self.nodes.entry(*uid).or_default().count(true);
            }
            ExecEvent::Node(crate::bt::engine::NodeEvent::Skipped { uid, .. }) => {
                self.nodes.entry(*uid).or_default().skipped += 1;
            }
            ExecEvent::HookApplied { uid, by, times, .. } => {
                let t = self.nodes.entry(*uid).or_default();
                t.replaced = t.replaced.saturating_add(*times);
                self.hooks_by = Some(by.clone());
            }
            ExecEvent::BreakpointHeld { uid, by, .. } => {
                self.nodes.entry(*uid).or_default().held += 1;
                self.hooks_by = Some(by.clone());
            }
            _ => {}
        }
    }

    pub fn add_outcomes(&mut self, outcomes: &[Outcome]) {
        for o in outcomes {
            let t = self.nodes.entry(o.uid).or_default();
            t.time_s += o.duration_s;
            t.count(o.success);
        }
    }

    pub fn get(&self, uid: u32) -> Option<&NodeTally> {
        self.nodes.get(&uid)
    }
}

/// One action attempt: did it achieve what its verifying condition checks?
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    pub uid: u32,
    pub action_id: String,
    pub policy: String,
    pub success: bool,
    pub end: ActionEnd,
    /// The condition whose verdict decided; none when no condition followed.
    pub verified_by: Option<String>,
    pub duration_s: f64,
    pub t_s: f64,
}

/// An outcome as stored: with the run it belongs to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordLine {
    pub run: String,
    pub tree: String,
    pub seed: u64,
    #[serde(flatten)]
    pub outcome: Outcome,
}

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{file}: {source}")]
    Io {
        file: String,
        source: std::io::Error,
    },
    #[error("{file}:{line}: not an outcome record: {message}")]
    Garbled {
        file: String,
        line: usize,
        message: String,
    },
}

/// `$XDG_DATA_HOME/moa-console/outcomes.jsonl` (else `~/.local/share/...`).
pub fn default_path() -> PathBuf {
    let base = std::env::var_os("XDG_DATA_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/share")))
        .unwrap_or_else(|| PathBuf::from("."));
    base.join("moa-console").join("outcomes.jsonl")
}

pub fn append(path: &Path, lines: &[RecordLine]) -> Result<(), RecordError> {
    let io = |source| RecordError::Io {
        file: path.display().to_string(),
        source,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(io)?;
    let mut buf = Vec::new();
    for l in lines {
        serde_json::to_writer(&mut buf, l).map_err(|e| io(e.into()))?;
        buf.push(b'\n');
    }
    // One write per run, so concurrent runs do not interleave within a line.
    f.write_all(&buf).map_err(io)?;
    f.flush().map_err(io)
}

pub fn read(path: &Path) -> Result<Vec<RecordLine>, RecordError> {
    let file = path.display().to_string();
    let f = std::fs::File::open(path).map_err(|source| RecordError::Io {
        file: file.clone(),
        source,
    })?;
    let mut out = Vec::new();
    for (i, line) in std::io::BufReader::new(f).lines().enumerate() {
        let line = line.map_err(|source| RecordError::Io {
            file: file.clone(),
            source,
        })?;
        if line.trim().is_empty() {
            continue;
        }
        out.push(
            serde_json::from_str(&line).map_err(|e| RecordError::Garbled {
                file: file.clone(),
                line: i + 1,
                message: e.to_string(),
            })?,
        );
    }
    Ok(out)
}

/// Success counts of one (action ID, policy).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RateRow {
    pub action_id: String,
    pub policy: String,
    pub successes: u64,
    pub attempts: u64,
    pub rate: f64,
    /// Standard error of the rate, √(p(1−p)/n).
    pub std_error: f64,
}

pub fn rates(lines: &[RecordLine]) -> Vec<RateRow> {
    let mut by: BTreeMap<(&str, &str), (u64, u64)> = BTreeMap::new();
    for l in lines {
        let e = by
            .entry((&l.outcome.action_id, &l.outcome.policy))
            .or_default();
        e.1 += 1;
        if l.outcome.success {
            e.0 += 1;
        }
    }
    by.into_iter()
        .map(|((a, p), (s, n))| {
            let rate = s as f64 / n as f64;
            RateRow {
                action_id: a.into(),
                policy: p.into(),
                successes: s,
                attempts: n,
                rate,
                std_error: (rate * (1.0 - rate) / n as f64).sqrt(),
            }
        })
        .collect()
}

/// Markdown: one row per action, one column per policy, "k/n (p)".
pub fn rates_markdown(rows: &[RateRow]) -> String {
    let policies: Vec<&str> = {
        let mut p: Vec<&str> = rows.iter().map(|r| r.policy.as_str()).collect();
        p.sort();
        p.dedup();
        p
    };
    let mut actions: Vec<&str> = rows.iter().map(|r| r.action_id.as_str()).collect();
    actions.dedup();
    let mut s = format!("| action | {} |\n", policies.join(" | "));
    s += &format!("|---|{}\n", "---:|".repeat(policies.len()));
    for a in actions {
        let cells: Vec<String> = policies
            .iter()
            .map(|p| {
                rows.iter()
                    .find(|r| r.action_id == a && r.policy == *p)
                    .map(|r| format!("{}/{} ({:.2})", r.successes, r.attempts, r.rate))
                    .unwrap_or_else(|| "–".into())
            })
            .collect();
        s += &format!("| {a} | {} |\n", cells.join(" | "));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(action: &str, policy: &str, success: bool) -> RecordLine {
        RecordLine {
            run: "r".into(),
            tree: "t.xml".into(),
            seed: 0,
            outcome: Outcome {
                uid: 1,
                action_id: action.into(),
                policy: policy.into(),
                success,
                end: ActionEnd::Done,
                verified_by: None,
                duration_s: 1.0,
                t_s: 0.0,
            },
        }
    }

    #[test]
    fn rates_count_per_action_and_policy_and_survive_a_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/outcomes.jsonl");
        let lines = vec![
            line("A", "dp", true),
            line("A", "dp", false),
            line("A", "pi", true),
            line("B", "dp", false),
        ];
        append(&path, &lines[..2]).unwrap();
        append(&path, &lines[2..]).unwrap();
        let back = read(&path).unwrap();
        assert_eq!(back, lines);
        let r = rates(&back);
        assert_eq!(r.len(), 3);
        assert_eq!((r[0].successes, r[0].attempts), (1, 2));
        let md = rates_markdown(&r);
        assert!(md.contains("| A | 1/2 (0.50) | 1/1 (1.00) |"), "{md}");
        assert!(md.contains("| B | 0/1 (0.00) | – |"), "{md}");
    }

    #[test]
    fn a_garbled_line_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("o.jsonl");
        std::fs::write(&path, "{\"run\":1}\n").unwrap();
        let e = read(&path).unwrap_err().to_string();
        assert!(e.contains("o.jsonl:1: not an outcome record"), "{e}");
    }
}
