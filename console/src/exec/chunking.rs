//! How the rows of a policy's chunks become one joint target per control
//! period: open-loop (the first n rows of each chunk, openpi's way) or ACT's
//! temporal ensembling over overlapping chunks. Pure bookkeeping in control
//! steps; the leaf decides when to ask and when an answer has come.
//!
//! Steps count the rows sent since the action started. A chunk planned from the
//! observation taken at step `s` predicts step `s + j` with its row `j`.

use moa_plugin_api::ActionChunk;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// How an action's chunks are executed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Execution {
    /// Each chunk plays `action_horizon` rows (all of them when unset), then the next.
    OpenLoop,
    /// Every chunk that predicts the step votes, older ones weighted more:
    /// a_t = Σ w_i â_i / Σ w_i, w_i = exp(−m·i), i = 0 the oldest.
    Ensemble,
}

/// The per-action settings, resolved from `[actions.ID]` over `[exec]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChunkPlan {
    pub execution: Execution,
    /// Open-loop: rows played of each chunk (None: all).
    pub action_horizon: Option<u32>,
    /// Ask for the next chunk this many rows before it is needed (0: ask when
    /// it is needed and wait for it, as openpi's broker does).
    pub prefetch_rows: u32,
    /// Ensembling's m.
    pub ensemble_m: f64,
}

impl Default for ChunkPlan {
    fn default() -> Self {
        ChunkPlan {
            execution: Execution::OpenLoop,
            action_horizon: None,
            prefetch_rows: 0,
            ensemble_m: 0.01,
        }
    }
}

/// An ensembled target that came out infinite or NaN: refused, never sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("the ensembled target for step {step} is not finite")]
pub struct NonFinite {
    pub step: u64,
}

/// What became of an answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Adopted {
    /// Its rows from `offset` on are in use.
    Yes { offset: u64 },
    /// It came so late that every row it has is in the past.
    Stale,
}

#[derive(Debug, Clone)]
struct Planned {
    /// The step its row 0 predicts.
    obs_step: u64,
    /// Steps it covers: [from, until).
    from: u64,
    until: u64,
    chunk: ActionChunk,
}

impl Planned {
    fn row(&self, step: u64) -> Option<&[f64]> {
        (self.from..self.until)
            .contains(&step)
            .then(|| self.chunk.row((step - self.obs_step) as usize))
    }
}

#[derive(Debug, Clone)]
pub struct Chunker {
    plan: ChunkPlan,
    /// Open-loop: the one chunk playing; ensembling: every chunk still alive,
    /// oldest first.
    live: VecDeque<Planned>,
    /// A chunk that said done was adopted: nothing more is asked for.
    done: bool,
}

impl Chunker {
    pub fn new(plan: ChunkPlan) -> Chunker {
        Chunker {
            plan,
            live: VecDeque::new(),
            done: false,
        }
    }

    pub fn plan(&self) -> &ChunkPlan {
        &self.plan
    }

    /// The last step any live chunk covers (exclusive); 0 when none.
    fn until(&self) -> u64 {
        self.live.iter().map(|p| p.until).max().unwrap_or(0)
    }

    /// Whether a new chunk should be asked for at `step` (none is out).
    pub fn wants(&self, step: u64) -> bool {
        if self.done {
            return false;
        }
        match self.plan.execution {
            Execution::OpenLoop => step + u64::from(self.plan.prefetch_rows) >= self.until(),
            // ACT asks at every step; asking ahead cannot help when every
            // answer is welcome as soon as it comes.
            Execution::Ensemble => true,
        }
    }

    /// Whether the answer out must be had before `step` can be commanded: open
    /// loop, when the playing chunk ends there; ensembling, when nothing covers
    /// the step, or, without prefetch, always (ACT's synchronous loop).
    pub fn needs(&self, step: u64, asked_at: u64) -> bool {
        match self.plan.execution {
            Execution::OpenLoop => step >= self.until(),
            Execution::Ensemble => {
                step >= self.until() || step >= asked_at + u64::from(self.plan.prefetch_rows)
            }
        }
    }

    /// Takes a chunk planned from the observation at `obs_step`, arriving at
    /// `step` (≥ `obs_step`).
    pub fn adopt(&mut self, obs_step: u64, step: u64, chunk: ActionChunk) -> Adopted {
        let horizon = u64::from(chunk.horizon);
        let offset = step.saturating_sub(obs_step);
        if offset >= horizon {
            return Adopted::Stale;
        }
        let done = chunk.done;
        match self.plan.execution {
            Execution::OpenLoop => {
                let rows = match self.plan.action_horizon {
                    Some(n) if !done => u64::from(n).min(horizon - offset),
                    _ => horizon - offset,
                };
                // The old chunk's rows past this step are dropped.
                self.live.clear();
                self.live.push_back(Planned {
                    obs_step,
                    from: step,
                    until: step + rows,
                    chunk,
                });
            }
            Execution::Ensemble => self.live.push_back(Planned {
                obs_step,
                from: step,
                until: obs_step + horizon,
                chunk,
            }),
        }
        self.done |= done;
        Adopted::Yes { offset }
    }

    /// The target for `step`, None when no chunk covers it (the robot holds).
    /// Chunks that end before `step` are let go. An ensembled target that is
    /// not finite is refused here, before the robot edge.
    pub fn target(&mut self, step: u64) -> Result<Option<Vec<f64>>, NonFinite> {
        while self.live.front().is_some_and(|p| p.until <= step) {
            self.live.pop_front();
        }
        match self.plan.execution {
            Execution::OpenLoop => Ok(self
                .live
                .front()
                .and_then(|p| p.row(step))
                .map(<[f64]>::to_vec)),
            Execution::Ensemble => {
                let rows: Vec<&[f64]> = self.live.iter().filter_map(|p| p.row(step)).collect();
                if rows.is_empty() {
                    return Ok(None);
                }
                ensemble(&rows, self.plan.ensemble_m)
                    .map(Some)
                    .ok_or(NonFinite { step })
            }
        }
    }

    /// Whether a live chunk has a row for `step`.
    pub fn covers(&self, step: u64) -> bool {
        self.live.iter().any(|p| (p.from..p.until).contains(&step))
    }

    /// A done chunk was adopted and has played out: the action is over.
    pub fn finished(&self, step: u64) -> bool {
        self.done && step >= self.until()
    }
}

/// ACT's weighted mean of the predictions for one step, oldest first. The
/// weights are normalised in log space (the largest is 1), so no `m` in its
/// range overflows them, and the mean is taken of normalised weights, so
/// finite rows give a finite mean however large they are. None when there is
/// no row, or the mean is not finite (the caller refuses it).
pub fn ensemble(rows: &[&[f64]], m: f64) -> Option<Vec<f64>> {
    let first = rows.first()?;
    let n = rows.len();
    // log w_i = −m·i; its largest value is at i = 0 for m ≥ 0, else at the newest.
    let top = if m >= 0.0 { 0.0 } else { -m * (n - 1) as f64 };
    let weights: Vec<f64> = (0..n).map(|i| (-m * i as f64 - top).exp()).collect();
    let total: f64 = weights.iter().sum();
    let mut mean = vec![0.0; first.len()];
    for (row, w) in rows.iter().zip(&weights) {
        let p = w / total;
        for (s, v) in mean.iter_mut().zip(row.iter()) {
            *s += p * v;
        }
    }
    mean.iter().all(|v| v.is_finite()).then_some(mean)
}

#[cfg(test)]
mod tests {
    use super::*;
    use moa_plugin_api::abi_stable::std_types::RVec;
    use proptest::prelude::*;

    fn chunk(rows: &[f64], done: bool) -> ActionChunk {
        ActionChunk {
            horizon: rows.len() as u32,
            dof: 1,
            targets: RVec::from(rows.to_vec()),
            done,
        }
    }

    fn open_loop(n: Option<u32>, prefetch: u32) -> Chunker {
        Chunker::new(ChunkPlan {
            action_horizon: n,
            prefetch_rows: prefetch,
            ..ChunkPlan::default()
        })
    }

    #[test]
    fn open_loop_plays_n_rows_and_asks_ahead_by_the_prefetch() {
        let mut c = open_loop(Some(3), 2);
        assert!(c.wants(0) && c.needs(0, 0));
        assert_eq!(
            c.adopt(0, 0, chunk(&[0.0, 1.0, 2.0, 3.0, 4.0], false)),
            Adopted::Yes { offset: 0 }
        );
        assert_eq!(c.target(0).unwrap(), Some(vec![0.0]));
        assert!(!c.wants(0), "3 rows to go, the prefetch is 2");
        assert!(c.wants(1));
        // Asked at step 1; it comes at step 3, when the first chunk's 3 rows are
        // used: its rows 0 and 1 are the past, row 2 lines up with step 3.
        assert_eq!(c.target(2).unwrap(), Some(vec![2.0]));
        assert!(c.needs(3, 1));
        assert_eq!(
            c.adopt(1, 3, chunk(&[10.0, 11.0, 12.0, 13.0, 14.0], false)),
            Adopted::Yes { offset: 2 }
        );
        assert_eq!(c.target(3).unwrap(), Some(vec![12.0]));
        assert_eq!(c.target(5).unwrap(), Some(vec![14.0]));
        assert_eq!(c.target(6).unwrap(), None, "the chunk has run out: hold");
        // A reply so late all its rows are past is not used.
        assert_eq!(c.adopt(1, 9, chunk(&[1.0; 5], false)), Adopted::Stale);
    }

    #[test]
    fn a_done_chunk_plays_to_its_end_and_nothing_more_is_asked() {
        let mut c = open_loop(Some(2), 0);
        c.adopt(0, 0, chunk(&[0.0, 1.0, 2.0, 3.0], true));
        assert!(!c.wants(1) && !c.finished(3));
        assert_eq!(c.target(3).unwrap(), Some(vec![3.0]));
        assert!(c.finished(4));
    }

    #[test]
    fn ensembling_weighs_the_oldest_prediction_most() {
        let mut c = Chunker::new(ChunkPlan {
            execution: Execution::Ensemble,
            ensemble_m: 1.0,
            ..ChunkPlan::default()
        });
        c.adopt(0, 0, chunk(&[0.0, 0.0, 0.0], false));
        c.adopt(1, 1, chunk(&[1.0, 1.0, 1.0], false));
        let w1 = (-1.0f64).exp();
        let a = c.target(1).unwrap().unwrap()[0];
        assert!((a - w1 / (1.0 + w1)).abs() < 1e-12, "{a}");
        assert_eq!(
            c.target(3).unwrap(),
            Some(vec![1.0]),
            "only the newer chunk reaches step 3"
        );
    }

    /// What each step's target must be, from the whole list of chunks: (step of
    /// the observation, step it arrived, rows).
    fn offline(chunks: &[(u64, u64, Vec<f64>)], m: f64, steps: u64) -> Vec<Option<f64>> {
        (0..steps)
            .map(|t| {
                let mut live: Vec<&(u64, u64, Vec<f64>)> = chunks
                    .iter()
                    .filter(|(s, a, rows)| *a <= t && *s <= t && t < s + rows.len() as u64)
                    .collect();
                live.sort_by_key(|(s, a, _)| (*s, *a));
                let (mut num, mut den) = (0.0, 0.0);
                for (i, (s, _, rows)) in live.iter().enumerate() {
                    let w = (-m * i as f64).exp();
                    num += w * rows[(t - s) as usize];
                    den += w;
                }
                (den > 0.0).then(|| num / den)
            })
            .collect()
    }

    #[test]
    fn ensembling_never_overflows_its_weights_and_refuses_a_non_finite_mean() {
        // m = −10 over 100 chunks: exp(10·99) overflows unless normalised.
        let rows: Vec<Vec<f64>> = (0..100).map(|i| vec![i as f64]).collect();
        let refs: Vec<&[f64]> = rows.iter().map(Vec::as_slice).collect();
        let mean = ensemble(&refs, -10.0).unwrap();
        assert!(
            (mean[0] - 99.0).abs() < 1e-3,
            "the newest dominates: {mean:?}"
        );
        let mean = ensemble(&refs, 10.0).unwrap();
        assert!(mean[0].abs() < 1e-3, "the oldest dominates: {mean:?}");
        // Finite rows near f64::MAX: their plain sum is inf, their mean is not.
        let big = [f64::MAX, f64::MAX * 0.99];
        let refs: Vec<&[f64]> = big.iter().map(std::slice::from_ref).collect();
        let mean = ensemble(&refs, 0.0).unwrap();
        assert!(mean[0].is_finite() && mean[0] > f64::MAX * 0.98, "{mean:?}");
        // The chunker refuses rather than hands a NaN on.
        let mut c = Chunker::new(ChunkPlan {
            execution: Execution::Ensemble,
            ensemble_m: -10.0,
            ..ChunkPlan::default()
        });
        for s in 0..80 {
            let _ = c.adopt(s, s, chunk(&[1.0; 100], false));
            let t = c.target(s);
            assert!(
                t.as_ref()
                    .is_ok_and(|r| r.as_ref().is_some_and(|r| (r[0] - 1.0).abs() < 1e-9)),
                "{s}: {t:?}"
            );
        }
        let _ = c.adopt(80, 80, chunk(&[f64::NAN], false));
        assert_eq!(c.target(80), Err(NonFinite { step: 80 }));
    }

    proptest! {
        /// Chunks asked at increasing steps, each arriving some steps later (in
        /// order, as one connection answers): the online targets are the formula's.
        #[test]
        fn online_ensembling_equals_the_offline_formula(
            spec in prop::collection::vec((0u64..4, 0u64..4, prop::collection::vec(-3.0f64..3.0, 1..8)), 1..12),
            m in -0.5f64..0.5,
        ) {
            let mut chunks = Vec::new();
            let (mut s, mut a) = (0u64, 0u64);
            for (gap, delay, rows) in spec {
                s += gap;
                a = a.max(s + delay);
                chunks.push((s, a, rows));
            }
            let steps = chunks.iter().map(|(s, _, r)| s + r.len() as u64).max().unwrap_or(0) + 2;
            let want = offline(&chunks, m, steps);
            let mut c = Chunker::new(ChunkPlan { execution: Execution::Ensemble, ensemble_m: m, ..ChunkPlan::default() });
            let mut next = 0;
            for t in 0..steps {
                while next < chunks.len() && chunks[next].1 == t {
                    let (s, a, rows) = &chunks[next];
                    let _ = c.adopt(*s, *a, chunk(rows, false));
                    next += 1;
                }
                let got = c.target(t).unwrap().map(|r| r[0]);
                match (got, want[t as usize]) {
                    (Some(g), Some(w)) => prop_assert!((g - w).abs() < 1e-9, "step {}: {} vs {}", t, g, w),
                    (g, w) => prop_assert_eq!(g, w, "step {}", t),
                }
            }
        }
    }
}
