//! A run that did not end, read back from the session's events: the last
//! RUN_STARTED with no completed RUN_ENDED after it, whatever ended the
//! process (the operator's stop, a signal, a fault, `kill -9`). What was done,
//! the tree it ran, and its last checkpoint, so that the operator can have it
//! go on from the stop or run it again from the first step; a finished step
//! is never done again without their word.

use super::event::Event;
use crate::bt::engine::{Checkpoint, Status};
use crate::exec::{ActionEnd, ExecEvent, VerdictKind};

/// Where a run that did not end stands.
#[derive(Debug, Clone, PartialEq)]
pub struct Interrupted {
    /// The run's seed (its RUN_STARTED's).
    pub seed: u64,
    /// The tree the run was on when it ended: the session's version of it
    /// (0: unknown, an older stream) and the file its RUN_STARTED named.
    pub version: u32,
    pub tree: String,
    /// The last checkpoint: its clock time, its state, and the version of the
    /// tree it is of (a repair may have gone in after it).
    pub checkpoint: Option<(f64, Checkpoint, u32)>,
    /// The actions that ended after that checkpoint (their `STEP_DONE`s):
    /// uid and status.
    pub done_since: Vec<(u32, Status)>,
    /// The run's clock when it ended.
    pub stopped_at: f64,
    /// The operator stopped it (a STOPPED event), rather than the process ending.
    pub stopped: bool,
    /// What was done, in one line: "stopped at 10.8 s in PutOneStrawberryInBlender,
    /// cycle 2 of 2; verified so far: IsStrawberryInBlender ×1".
    pub summary: String,
}

/// The session's run that did not end, if its last one did not.
pub fn interrupted(events: &[Event]) -> Option<Interrupted> {
    fn exec(e: &Event) -> Option<&crate::exec::Stamped> {
        match e {
            Event::Exec(s) => Some(s),
            _ => None,
        }
    }
    let mut last_start = None;
    let mut origin = None;
    for (i, e) in events.iter().enumerate() {
        if let Some(s) = exec(e) {
            if let ExecEvent::RunStarted { continues, .. } = &s.event {
                last_start = Some(i);
                if continues.is_none() {
                    origin = Some(i);
                }
            }
        }
    }
    let last = last_start?;
    let completed = events[last..]
        .iter()
        .filter_map(exec)
        .any(|s| matches!(s.event, ExecEvent::RunEnded { stopped: false, .. }));
    if completed {
        return None;
    }
    // A continuation always follows its origin in the same session.
    let origin = origin.unwrap_or(last);
    let mut run = Interrupted {
        seed: 0,
        version: 0,
        tree: String::new(),
        checkpoint: None,
        done_since: Vec::new(),
        stopped_at: 0.0,
        stopped: false,
        summary: String::new(),
    };
    let mut done = Done::default();
    for s in events[origin..].iter().filter_map(exec) {
        run.stopped_at = run.stopped_at.max(s.t);
        match &s.event {
            ExecEvent::RunStarted {
                seed,
                tree,
                version,
                ..
            } => {
                run.seed = *seed;
                run.tree = tree.clone();
                run.version = *version;
                run.stopped = false;
            }
            ExecEvent::RunResumed {
                replaced: Some(_),
                version,
                tree,
                ..
            } if *version > 0 => {
                run.version = *version;
                run.tree = tree.clone();
            }
            ExecEvent::Checkpoint { state } => {
                run.checkpoint = Some((s.t, state.clone(), run.version));
                run.done_since.clear();
            }
            ExecEvent::StepDone { uid, status, .. } => run.done_since.push((*uid, *status)),
            ExecEvent::Stopped { .. } => run.stopped = true,
            e => done.observe(e),
        }
    }
    run.summary = done.summary(run.stopped, run.stopped_at);
    Some(run)
}

/// An action under way: its ID and where its counters stood (k of n).
#[derive(Debug)]
struct UnderWay {
    id: String,
    cycle: Option<(i32, i32)>,
    attempt: Option<(i32, i32)>,
}

/// What a run did, as far as its events tell.
#[derive(Debug, Default)]
struct Done {
    /// The action under way.
    current: Option<UnderWay>,
    /// The action that ended last (not halted).
    last_ended: Option<String>,
    /// The verdict that follows an action's end verifies it.
    after_action: bool,
    /// Conditions that held right after an action, in the order first seen.
    verified: Vec<(String, u32)>,
    alerts: u32,
}

impl Done {
    fn observe(&mut self, e: &ExecEvent) {
        match e {
            ExecEvent::ActionStarted {
                id, cycle, attempt, ..
            } => {
                self.current = Some(UnderWay {
                    id: id.clone(),
                    cycle: *cycle,
                    attempt: *attempt,
                });
                self.after_action = false;
            }
            // A halted action was under way, not done.
            ExecEvent::ActionEnded { end, .. } if *end == ActionEnd::Halted => {}
            // An action's end as it was said (before its tick's other events,
            // which a process killed then did not record), or as the tick reported it.
            ExecEvent::StepDone { id, .. } | ExecEvent::ActionEnded { id, .. } => {
                self.current = None;
                self.last_ended = Some(id.clone());
                self.after_action = true;
            }
            ExecEvent::Verdict { id, verdict, .. }
                if std::mem::take(&mut self.after_action) && *verdict == VerdictKind::Holds =>
            {
                match self.verified.iter_mut().find(|(c, _)| c == id) {
                    Some((_, n)) => *n += 1,
                    None => self.verified.push((id.clone(), 1)),
                }
            }
            ExecEvent::Verdict { .. } => self.after_action = false,
            ExecEvent::OperatorAlert { .. } => self.alerts += 1,
            _ => {}
        }
    }

    fn summary(&self, stopped: bool, at: f64) -> String {
        let how = if stopped { "stopped" } else { "interrupted" };
        let mut s = format!("{how} at {at:.1} s");
        match (&self.current, &self.last_ended) {
            (Some(UnderWay { id, cycle, attempt }), _) => {
                s += &format!(" in {id}");
                let of = |what: &str, c: &Option<(i32, i32)>| {
                    c.filter(|(_, n)| *n > 0)
                        .map(|(k, n)| format!("{what} {k} of {n}"))
                };
                let counters: Vec<String> = [of("cycle", cycle), of("attempt", attempt)]
                    .into_iter()
                    .flatten()
                    .collect();
                if !counters.is_empty() {
                    s += &format!(", {}", counters.join(", "));
                }
            }
            (None, Some(id)) => s += &format!(" after {id}"),
            (None, None) => s += " before its first action",
        }
        if self.verified.is_empty() {
            s += "; nothing verified yet";
        } else {
            let v: Vec<String> = self
                .verified
                .iter()
                .map(|(c, n)| format!("{c} ×{n}"))
                .collect();
            s += &format!("; verified so far: {}", v.join(", "));
        }
        if self.alerts > 0 {
            s += &format!("; {}", super::ending::handed_to_staff(self.alerts));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::exec::{LoopStats, Stamped};

    fn ex(t: f64, event: ExecEvent) -> Event {
        Event::Exec(Stamped { t, event })
    }

    fn started(continues: bool) -> ExecEvent {
        ExecEvent::RunStarted {
            tree: "plans/s1/v2.xml".into(),
            seed: 7,
            robot: "sim-aloha".into(),
            rate_hz: 50.0,
            time_scale: 0.0,
            nodes: Vec::new(),
            version: 2,
            continues: continues.then(|| crate::exec::Continues {
                stopped_at: 3.0,
                checkpoint_at: 2.0,
                restarted: Vec::new(),
            }),
        }
    }

    fn action(id: &str, cycle: (i32, i32)) -> ExecEvent {
        ExecEvent::ActionStarted {
            uid: 4,
            id: id.into(),
            name: id.into(),
            policy: "skills".into(),
            attempt: Some((1, 3)),
            cycle: Some(cycle),
            budget_s: 20.0,
            instruction: String::new(),
        }
    }

    fn ended(id: &str, end: ActionEnd) -> ExecEvent {
        ExecEvent::ActionEnded {
            uid: 4,
            id: id.into(),
            policy: "skills".into(),
            status: Status::Success,
            end,
            steps: 10,
            duration_s: 1.0,
            held: 0,
            clamps: 0,
        }
    }

    fn verdict(id: &str, v: VerdictKind) -> ExecEvent {
        ExecEvent::Verdict {
            uid: 5,
            id: id.into(),
            checker: "sim".into(),
            verdict: v,
            reason: String::new(),
            status: Status::Success,
        }
    }

    fn run_ended(stopped: bool) -> ExecEvent {
        ExecEvent::RunEnded {
            status: Status::Running,
            stopped,
            ticks: 3,
            sim_time_s: 1.0,
            wall_time_s: 1.0,
            loop_stats: LoopStats::default(),
        }
    }

    fn checkpoint() -> ExecEvent {
        ExecEvent::Checkpoint {
            state: Checkpoint {
                nodes: 9,
                shape: "ab".into(),
                states: Vec::new(),
                completed: Vec::new(),
                loops: Vec::new(),
                entries: Vec::new(),
            },
        }
    }

    #[test]
    fn a_stopped_run_says_where_it_stood_and_what_was_verified() {
        let events = vec![
            ex(0.0, started(false)),
            ex(0.1, verdict("IsStrawberryAvailable", VerdictKind::Holds)),
            ex(0.1, action("PutOneStrawberryInBlender", (1, 2))),
            ex(4.0, ended("PutOneStrawberryInBlender", ActionEnd::Done)),
            ex(4.0, verdict("IsStrawberryInBlender", VerdictKind::Holds)),
            ex(4.0, checkpoint()),
            ex(4.1, action("PutOneStrawberryInBlender", (2, 2))),
            ex(10.8, ended("PutOneStrawberryInBlender", ActionEnd::Halted)),
            ex(10.8, ExecEvent::Stopped { latency_ms: 3.0 }),
            ex(10.8, run_ended(true)),
        ];
        let run = interrupted(&events).expect("a stopped run did not end");
        assert_eq!(
            run.summary,
            "stopped at 10.8 s in PutOneStrawberryInBlender, cycle 2 of 2, attempt 1 of 3; verified so far: IsStrawberryInBlender ×1"
        );
        assert_eq!((run.seed, run.version), (7, 2));
        assert_eq!(run.checkpoint.as_ref().map(|c| (c.0, c.2)), Some((4.0, 2)));
        assert!(run.stopped);
    }

    #[test]
    fn a_killed_run_and_its_continuation_are_read_as_one() {
        let events = vec![
            ex(0.0, started(false)),
            ex(0.1, action("SwitchBlenderOn", (1, 1))),
            ex(2.0, ended("SwitchBlenderOn", ActionEnd::Done)),
            ex(2.0, verdict("IsBlenderOn", VerdictKind::Holds)),
            ex(2.0, checkpoint()),
            // killed here; the continuation starts, and is killed too
            ex(3.0, started(true)),
            ex(3.1, action("SwitchBlenderOff", (1, 1))),
        ];
        let run = interrupted(&events).unwrap();
        assert!(!run.stopped);
        assert!(
            run.summary
                .starts_with("interrupted at 3.1 s in SwitchBlenderOff"),
            "{}",
            run.summary
        );
        assert!(run.summary.ends_with("verified so far: IsBlenderOn ×1"));
        assert_eq!(run.checkpoint.unwrap().0, 2.0);
    }

    #[test]
    fn the_actions_that_ended_after_the_last_checkpoint_are_kept_for_it() {
        let done = |uid| ExecEvent::StepDone {
            uid,
            id: "A".into(),
            status: Status::Success,
        };
        let events = vec![
            ex(0.0, started(false)),
            ex(1.0, done(3)),
            ex(1.0, checkpoint()),
            ex(2.0, done(5)),
            // killed before the checkpoint of the tick in which 5 ended
        ];
        let run = interrupted(&events).unwrap();
        assert_eq!(run.done_since, vec![(5, Status::Success)]);
        assert_eq!(run.checkpoint.unwrap().0, 1.0);
    }

    #[test]
    fn a_run_that_ended_is_not_interrupted_and_one_that_never_started_neither() {
        let mut events = vec![ex(0.0, started(false)), ex(1.0, run_ended(false))];
        assert!(interrupted(&events).is_none());
        assert!(interrupted(&[]).is_none());
        // A second run after a completed one, killed before any action.
        events.push(ex(0.0, started(false)));
        let run = interrupted(&events).unwrap();
        assert_eq!(
            run.summary,
            "interrupted at 0.0 s before its first action; nothing verified yet"
        );
        assert!(run.checkpoint.is_none());
    }

    #[test]
    fn a_verdict_that_did_not_follow_an_action_verifies_nothing() {
        let events = vec![
            ex(0.0, started(false)),
            ex(0.0, verdict("IsStrawberryAvailable", VerdictKind::Holds)),
            ex(0.5, action("A", (1, 1))),
            ex(1.0, ended("A", ActionEnd::Done)),
            ex(1.0, verdict("IsA", VerdictKind::DoesNotHold)),
            ex(1.0, verdict("IsB", VerdictKind::Holds)),
            ex(
                2.0,
                ExecEvent::OperatorAlert {
                    uid: 9,
                    name: "staff".into(),
                },
            ),
        ];
        let run = interrupted(&events).unwrap();
        assert_eq!(
            run.summary,
            "interrupted at 2.0 s after A; nothing verified yet; 1 step handed to staff"
        );
    }
}
