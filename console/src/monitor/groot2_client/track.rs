//! What the client knows of the executor's tree: its node table and each
//! node's last status, and the execution events a STATUS buffer or recorded
//! transitions make of it. Pure: the caller gives the time.

use super::Recorded;
use crate::bt::engine::{NodeEvent, Status};
use crate::exec::{ExecEvent, LoopStats, NodeRow, Stamped};
use std::collections::HashMap;

/// One attached tree.
pub struct Tracker {
    pub rows: Vec<NodeRow>,
    index: HashMap<u16, usize>,
    last: Vec<Status>,
    /// The STATUS code each node had at the last poll (255: none yet).
    code: Vec<u8>,
    /// What the root last returned.
    root: Status,
    /// The latest time stamped, so the stream's times never go back.
    t: f64,
    /// The main tree's ID (FULLTREE's tree with an empty `_fullpath`): the
    /// RUN_STARTED's `tree`, the name its blackboard is asked by.
    pub main: Option<String>,
}

impl Tracker {
    /// `rows` have u16 uids (the node table of a FULLTREE).
    pub fn new(rows: Vec<NodeRow>) -> Tracker {
        let index = rows
            .iter()
            .enumerate()
            .filter_map(|(i, r)| Some((u16::try_from(r.uid).ok()?, i)))
            .collect();
        let n = rows.len();
        Tracker {
            rows,
            index,
            last: vec![Status::Idle; n],
            code: vec![255; n],
            root: Status::Idle,
            t: 0.0,
            main: None,
        }
    }

    /// RUN_STARTED for this tree at `t`: its `tree` the main tree's ID
    /// (`executor` when the XML named none), its `robot` the executor.
    pub fn started(&mut self, executor: &str, t: f64) -> Stamped {
        self.t = self.t.max(t);
        Stamped {
            t: self.t,
            event: ExecEvent::RunStarted {
                tree: self.main.clone().unwrap_or_else(|| executor.to_string()),
                seed: 0,
                robot: format!("Groot2 publisher at {executor}"),
                rate_hz: 0.0,
                time_scale: 1.0,
                nodes: self.rows.clone(),
                version: 0,
                continues: None,
            },
        }
    }

    /// RUN_ENDED at `t`: what the root last returned; `stopped` when the
    /// client left (or lost) an executor that may go on.
    pub fn ended(&mut self, stopped: bool, t: f64) -> Stamped {
        self.t = self.t.max(t);
        Stamped {
            t: self.t,
            event: ExecEvent::RunEnded {
                status: self.root,
                stopped,
                ticks: 0,
                sim_time_s: self.t,
                wall_time_s: self.t,
                loop_stats: LoopStats::default(),
            },
        }
    }

    fn change(&mut self, i: usize, to: Status, t: f64, out: &mut Vec<Stamped>) {
        let from = std::mem::replace(&mut self.last[i], to);
        if from == to {
            return;
        }
        let row = &self.rows[i];
        if row.parent.is_none() && to != Status::Idle {
            self.root = to;
        }
        self.t = self.t.max(t);
        out.push(Stamped {
            t: self.t,
            event: ExecEvent::Node(NodeEvent::Transition {
                uid: row.uid,
                id: row.id.clone(),
                from,
                to,
            }),
        });
    }

    /// A STATUS buffer at `t`: a TRANSITION per node whose code changed
    /// since the last one; a node back at IDLE after a status it was not
    /// seen in shows that status first ("was SUCCESS"). Uids not in the
    /// tree and unknown codes are counted, not followed.
    pub fn status(&mut self, buf: &[(u16, u8)], t: f64, out: &mut Vec<Stamped>) -> usize {
        let mut unknown = 0;
        for &(uid, code) in buf {
            let (Some(&i), Some((now, was))) = (self.index.get(&uid), super::status_code(code))
            else {
                unknown += 1;
                continue;
            };
            if std::mem::replace(&mut self.code[i], code) == code {
                continue;
            }
            if let Some(was) = was.filter(|w| *w != self.last[i]) {
                self.change(i, was, t, out);
            }
            self.change(i, now, t, out);
        }
        unknown
    }

    /// Recorded transitions; `start` is the client's time recording began.
    /// A record that repeats a node's status (seen already in a STATUS)
    /// adds nothing.
    pub fn recorded(&mut self, records: &[Recorded], start: f64, out: &mut Vec<Stamped>) -> usize {
        let mut unknown = 0;
        for r in records {
            let (Some(&i), Some((to, None))) =
                (self.index.get(&r.uid), super::status_code(r.status))
            else {
                unknown += 1;
                continue;
            };
            // The next STATUS compares with what the records left.
            self.code[i] = r.status;
            self.change(i, to, start + r.us as f64 / 1e6, out);
        }
        unknown
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bt::engine::Category;

    fn rows() -> Vec<NodeRow> {
        (1..=3)
            .map(|uid| NodeRow {
                uid,
                parent: (uid > 1).then_some(1),
                kind: if uid == 1 {
                    Category::Control
                } else {
                    Category::Action
                },
                id: format!("N{uid}"),
                name: None,
                line: uid,
                num_cycles: None,
            })
            .collect()
    }

    fn moves(out: &[Stamped]) -> Vec<(u32, Status, Status)> {
        out.iter()
            .filter_map(|s| match &s.event {
                ExecEvent::Node(NodeEvent::Transition { uid, from, to, .. }) => {
                    Some((*uid, *from, *to))
                }
                _ => None,
            })
            .collect()
    }

    #[test]
    fn a_status_buffer_gives_each_change_once_and_the_history_of_an_idle_node() {
        use Status::*;
        let mut t = Tracker::new(rows());
        let mut out = Vec::new();
        // Root RUNNING, N2 back to IDLE after SUCCESS, N3 IDLE; a stray uid.
        assert_eq!(
            t.status(&[(1, 1), (2, 12), (3, 0), (9, 2)], 0.5, &mut out),
            1
        );
        assert_eq!(
            moves(&out),
            [(1, Idle, Running), (2, Idle, Success), (2, Success, Idle)]
        );
        out.clear();
        assert_eq!(t.status(&[(1, 1), (2, 12), (3, 0)], 0.6, &mut out), 0);
        assert!(out.is_empty(), "nothing changed: {out:?}");
        t.status(&[(1, 2), (2, 12), (3, 13)], 0.7, &mut out);
        assert_eq!(
            moves(&out),
            [
                (1, Running, Success),
                (3, Idle, Failure),
                (3, Failure, Idle)
            ]
        );
        let ExecEvent::RunEnded { status, .. } = t.ended(true, 1.0).event else {
            unreachable!()
        };
        assert_eq!(status, Success);
    }

    #[test]
    fn recorded_transitions_are_stamped_from_the_recording_start_and_never_go_back() {
        use Status::*;
        let mut t = Tracker::new(rows());
        let mut out = Vec::new();
        t.status(&[(1, 1)], 2.0, &mut out);
        out.clear();
        let rec = |us, uid, status| Recorded { us, uid, status };
        // Uid 1 RUNNING is already known; 2 runs and succeeds; 7 is no node;
        // 12 is no recorded status.
        let unknown = t.recorded(
            &[
                rec(10, 1, 1),
                rec(500_000, 2, 1),
                rec(600_000, 2, 2),
                rec(1, 7, 1),
                rec(2, 3, 12),
            ],
            1.0,
            &mut out,
        );
        assert_eq!(unknown, 2);
        assert_eq!(moves(&out), [(2, Idle, Running), (2, Running, Success)]);
        let times: Vec<f64> = out.iter().map(|s| s.t).collect();
        assert_eq!(times, [2.0, 2.0], "not before the last stamp (2.0)");
        out.clear();
        t.recorded(&[rec(1_500_000, 2, 0)], 1.0, &mut out);
        assert_eq!(out[0].t, 2.5);
    }
}
