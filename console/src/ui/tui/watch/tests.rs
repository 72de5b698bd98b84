//! The watch screen driven as its loop drives it: a replay's timeline (a
//! step back restores the statuses exactly, 4× plays four times the time),
//! search and folds, the executor's keys against a fake executor, and every
//! pane at 80×24 and 120×40 without colour.

use super::state::Pane;
use super::timeline::Speed;
use super::Screen;
use crate::bt::engine::{Category, NodeEvent, Status};
use crate::exec::{ExecEvent, NodeRow};
use crate::monitor::remote::{BlackboardEntry, HookInfo, HookMode, HookPosition, RemoteExecutor};
use crate::session::Event;
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::backend::TestBackend;
use ratatui::Terminal;
use std::sync::{Arc, Mutex};

fn row(uid: u32, parent: Option<u32>, kind: Category, id: &str, name: Option<&str>) -> NodeRow {
    NodeRow {
        uid,
        parent,
        kind,
        id: id.into(),
        name: name.map(String::from),
        line: uid,
        num_cycles: None,
    }
}

/// BT.CPP's example of `tests/replay_logs.rs`: a Sequence with a Script, a
/// SubTree `Go` (a retried A0), a Fallback (C0, A1 `grab`) and an Inverter.
pub fn rows() -> Vec<NodeRow> {
    use Category::*;
    vec![
        row(1, None, Control, "Sequence", Some("seq")),
        row(2, Some(1), Action, "Script", None),
        row(3, Some(1), SubTree, "Go", None),
        row(4, Some(3), Decorator, "RetryUntilSuccessful", None),
        row(5, Some(4), Action, "A0", None),
        row(6, Some(1), Control, "Fallback", None),
        row(7, Some(6), Condition, "C0", None),
        row(8, Some(6), Action, "A1", Some("grab")),
        row(9, Some(1), Decorator, "Inverter", None),
        row(10, Some(9), Action, "AlwaysFailure", None),
    ]
}

fn started(rows: Vec<NodeRow>) -> Event {
    Event::exec(
        0.0,
        ExecEvent::RunStarted {
            tree: "MainTree".into(),
            seed: 0,
            robot: "test".into(),
            rate_hz: 0.0,
            time_scale: 1.0,
            nodes: rows,
            version: 0,
            continues: None,
        },
    )
}

fn tr(t: f64, uid: u32, from: Status, to: Status) -> Event {
    Event::exec(
        t,
        ExecEvent::Node(NodeEvent::Transition {
            uid,
            id: format!("n{uid}"),
            from,
            to,
        }),
    )
}

/// A run: (time, uid, to) in order, each `from` what the node was.
pub fn run(rows: Vec<NodeRow>, steps: &[(f64, u32, Status)]) -> Vec<Event> {
    let mut last = vec![Status::Idle; rows.len() + 1];
    let mut out = vec![started(rows)];
    for &(t, uid, to) in steps {
        out.push(tr(t, uid, last[uid as usize], to));
        last[uid as usize] = to;
    }
    out
}

use Status::{Failure as F, Idle as I, Running as R, Success as S};

/// The example's run: A0 fails once and is retried, grab runs and succeeds.
pub fn steps() -> Vec<(f64, u32, Status)> {
    vec![
        (0.0, 1, R),
        (0.0, 2, S),
        (0.0, 3, R),
        (0.0, 4, R),
        (0.0, 5, R),
        (0.5, 5, F),
        (0.5, 5, I),
        (0.6, 5, R),
        (1.5, 5, S),
        (1.5, 4, S),
        (1.5, 3, S),
        (1.6, 6, R),
        (1.6, 7, F),
        (1.6, 8, R),
        (2.5, 8, S),
        (2.5, 6, S),
        (2.6, 9, R),
        (2.6, 10, F),
        (2.6, 9, S),
        (2.6, 1, S),
    ]
}

fn key(c: KeyCode) -> KeyEvent {
    KeyEvent::new(c, KeyModifiers::NONE)
}

fn keys(s: &mut Screen, codes: &[KeyCode]) -> bool {
    codes.iter().any(|c| s.key(key(*c)))
}

fn typed(s: &mut Screen, text: &str) {
    let codes: Vec<KeyCode> = text.chars().map(KeyCode::Char).collect();
    keys(s, &codes);
}

fn replay() -> Screen {
    Screen::replay(run(rows(), &steps()), "replay ref.btlog", false)
}

fn statuses(s: &Screen) -> Vec<(Status, Option<Status>)> {
    let m = s.watch.live.marks.as_ref().expect("marks");
    m.0.iter().map(|m| (m.status, m.last)).collect()
}

fn screen_text(s: &mut Screen, w: u16, h: u16) -> Terminal<TestBackend> {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| s.draw(f)).unwrap();
    t
}

fn text(s: &mut Screen, w: u16, h: u16) -> String {
    format!("{}", screen_text(s, w, h).backend())
}

/// Every place of the timeline reached forward, then again backward (and
/// by jumps), shows the same statuses, history and running times; in a long
/// run too, where the step back starts from a checkpoint.
#[test]
fn a_step_back_restores_the_statuses_exactly() {
    for steps in [steps(), long_steps(3_000)] {
        let mut s = Screen::replay(run(rows(), &steps), "r", false);
        let n = s.timeline.as_ref().unwrap().len();
        assert_eq!(n, steps.len());
        let mut forward = vec![(statuses(&s), s.watch.live.since.clone())];
        for _ in 0..n {
            keys(&mut s, &[KeyCode::Right]);
            forward.push((statuses(&s), s.watch.live.since.clone()));
        }
        assert_eq!(s.timeline.as_ref().unwrap().k, n);
        for k in (0..n).rev() {
            keys(&mut s, &[KeyCode::Left]);
            assert_eq!(s.timeline.as_ref().unwrap().k, k);
            assert_eq!(
                (statuses(&s), s.watch.live.since.clone()),
                forward[k],
                "back at {k}"
            );
        }
        // A jump back from the end to the middle, and to the start.
        keys(&mut s, &[KeyCode::End]);
        let t = s.timeline.as_mut().unwrap();
        t.seek(&mut s.watch, n / 2);
        assert_eq!((statuses(&s), s.watch.live.since.clone()), forward[n / 2]);
        keys(&mut s, &[KeyCode::Home]);
        assert_eq!(statuses(&s), forward[0].0);
    }
    // The example's own: at its 9th transition A0 runs again after a FAILURE.
    let mut s = replay();
    keys(&mut s, &[KeyCode::Right; 8]);
    let m = s.watch.live.marks.as_ref().unwrap().get(5);
    assert_eq!((m.status, m.last), (R, Some(R)));
    keys(&mut s, &[KeyCode::Left]);
    let m = s.watch.live.marks.as_ref().unwrap().get(5);
    assert_eq!((m.status, m.last), (I, Some(F)), "IDLE, was FAILURE");
    assert!(text(&mut s, 80, 24).contains("(last time: FAILURE)"));
}

/// A run that retries A0 `n / 2` times, a transition every 10 ms.
fn long_steps(n: usize) -> Vec<(f64, u32, Status)> {
    (0..n)
        .map(|k| (k as f64 * 0.01, 5, if k % 2 == 0 { R } else { F }))
        .collect()
}

/// At 4× a tick of 0.5 s plays 2 s of the recording, at 1× 0.5 s; max
/// plays `MAX_STEP` transitions a tick; play stops at the end.
#[test]
fn play_at_4x_advances_four_times_the_time() {
    let steps = long_steps(1_000);
    let until = |t: f64| steps.iter().filter(|s| s.0 <= t).count();
    for (speed, want) in [(Speed::X1, 0.5), (Speed::X4, 2.0)] {
        let mut s = Screen::replay(run(rows(), &steps), "r", false);
        let t = s.timeline.as_mut().unwrap();
        t.speed = speed;
        keys(&mut s, &[KeyCode::Char(' ')]);
        s.tick(0.5, std::time::Instant::now());
        let t = s.timeline.as_ref().unwrap();
        assert!((t.clock - want).abs() < 1e-9, "{speed:?}: {}", t.clock);
        assert_eq!(t.k, until(want), "{speed:?}");
        assert_eq!(s.watch.place.unwrap().t, t.clock);
        s.tick(0.5, std::time::Instant::now());
        let t = s.timeline.as_ref().unwrap();
        assert!((t.clock - 2.0 * want).abs() < 1e-9, "{speed:?}");
    }
    let mut s = Screen::replay(run(rows(), &steps), "r", false);
    keys(
        &mut s,
        &[KeyCode::Char('p'), KeyCode::Char('p'), KeyCode::Char(' ')],
    );
    assert_eq!(s.timeline.as_ref().unwrap().speed, Speed::Max);
    s.tick(0.1, std::time::Instant::now());
    assert_eq!(s.timeline.as_ref().unwrap().k, super::timeline::MAX_STEP);
    for _ in 0..100 {
        s.tick(0.1, std::time::Instant::now());
    }
    let t = s.timeline.as_ref().unwrap();
    assert_eq!((t.k, t.playing), (steps.len(), false), "stops at the end");
    // Jumps by time.
    keys(&mut s, &[KeyCode::Home, KeyCode::Char(']')]);
    assert_eq!(s.timeline.as_ref().unwrap().k, until(1.0));
    keys(&mut s, &[KeyCode::Char('}'), KeyCode::Char('[')]);
    assert_eq!(s.timeline.as_ref().unwrap().k, until(9.99 - 1.0));
}

/// `/` finds names, IDs and paths, n N go round, a match in a folded
/// SubTree opens it; z folds the selected node, Z every SubTree.
#[test]
fn search_and_folds() {
    let mut s = replay();
    keys(&mut s, &[KeyCode::Char('/')]);
    typed(&mut s, "grab");
    keys(&mut s, &[KeyCode::Enter]);
    assert_eq!(s.watch.selected_uid(), Some(8), "by name");
    keys(&mut s, &[KeyCode::Char('/')]);
    typed(&mut s, "a");
    keys(&mut s, &[KeyCode::Enter]);
    let hits = s.watch.hits();
    assert!(hits.contains(&5) && hits.contains(&8) && hits.contains(&10));
    keys(&mut s, &[KeyCode::Char('N')]);
    // By ID, and by path: `Go/` is in the path of the SubTree's nodes only.
    keys(
        &mut s,
        &[KeyCode::Esc, KeyCode::Char('g'), KeyCode::Char('/')],
    );
    typed(&mut s, "seq/Go/");
    assert_eq!(s.watch.hits(), vec![4, 5]);
    keys(&mut s, &[KeyCode::Esc]);
    // Fold the SubTree, then search into it.
    keys(&mut s, &[KeyCode::Char('g'), KeyCode::Down, KeyCode::Down]);
    assert_eq!(s.watch.selected_uid(), Some(3));
    keys(&mut s, &[KeyCode::Char('z')]);
    assert_eq!(s.watch.visible(), vec![1, 2, 3, 6, 7, 8, 9, 10]);
    keys(&mut s, &[KeyCode::Char('z')]);
    assert_eq!(s.watch.visible().len(), 10);
    keys(&mut s, &[KeyCode::Char('Z')]);
    assert!(!s.watch.visible().contains(&4));
    keys(&mut s, &[KeyCode::Char('/')]);
    typed(&mut s, "A0");
    keys(&mut s, &[KeyCode::Enter]);
    assert_eq!(s.watch.selected_uid(), Some(5), "the fold opened");
    keys(&mut s, &[KeyCode::Char('/')]);
    typed(&mut s, "nothing such");
    keys(&mut s, &[KeyCode::Enter]);
    assert!(text(&mut s, 80, 24).contains("no match for “nothing such”"));
}

/// What the fake executor was asked, in order.
type Calls = Arc<Mutex<Vec<String>>>;

/// An executor that answers from memory and writes down what it is asked.
struct Fake {
    calls: Calls,
    hooks: Vec<HookInfo>,
    held: Option<u16>,
}

impl RemoteExecutor for Fake {
    fn blackboard(&mut self, instance: &str) -> Result<Vec<BlackboardEntry>, String> {
        self.calls
            .lock()
            .unwrap()
            .push(format!("blackboard {instance}"));
        let e = |key: &str, value| BlackboardEntry {
            key: key.into(),
            value,
        };
        Ok(vec![
            e("count", serde_json::json!(7)),
            e("label", serde_json::json!("hello")),
            e(
                "pose",
                serde_json::json!({"x": 0.25, "y": -1.0, "frame": "map"}),
            ),
            e("waypoints", serde_json::json!([1, 2, 3])),
        ])
    }
    fn set_hook(&mut self, uid: u16, position: HookPosition, mode: HookMode) -> Result<(), String> {
        self.calls
            .lock()
            .unwrap()
            .push(format!("set {uid} {position:?} {mode:?}"));
        self.hooks
            .retain(|h| !(h.uid == uid && h.position == position));
        self.hooks.push(HookInfo {
            uid,
            position,
            mode,
            enabled: true,
            once: false,
        });
        if mode == HookMode::Breakpoint {
            self.held = Some(uid);
        }
        Ok(())
    }
    fn remove_hook(&mut self, uid: u16, position: HookPosition) -> Result<(), String> {
        self.calls
            .lock()
            .unwrap()
            .push(format!("remove {uid} {position:?}"));
        self.hooks
            .retain(|h| !(h.uid == uid && h.position == position));
        Ok(())
    }
    fn resume(&mut self, uid: u16, position: HookPosition) -> Result<(), String> {
        self.calls
            .lock()
            .unwrap()
            .push(format!("resume {uid} {position:?}"));
        self.held = None;
        Ok(())
    }
    fn resume_all(&mut self) -> Result<(), String> {
        self.calls.lock().unwrap().push("resume all".into());
        self.held = None;
        Ok(())
    }
    fn hooks(&mut self) -> Result<Vec<HookInfo>, String> {
        Ok(self.hooks.clone())
    }
    fn held_at(&mut self) -> Option<u16> {
        self.held
    }
}

/// A live screen with a fake executor, the example's first 14 transitions in.
fn attached() -> (Screen, Calls) {
    let calls = Calls::default();
    let fake = Fake {
        calls: calls.clone(),
        hooks: Vec::new(),
        held: None,
    };
    let mut s = Screen::live("attach :1667", false, Some(Box::new(fake)));
    let now = std::time::Instant::now();
    for e in run(rows(), &steps()).iter().take(15) {
        s.event(e, now);
    }
    s.watch.clock = 2.0;
    (s, calls)
}

fn select(s: &mut Screen, uid: u32) {
    s.watch.select(Some(uid));
}

/// b a c C x call the executor on the selected node; R asks which result,
/// then names the node and the result before y sets it; quitting takes off
/// every hook the screen set.
#[test]
fn hook_keys_call_the_executor_and_quit_removes_ours() {
    let (mut s, calls) = attached();
    select(&mut s, 8);
    keys(&mut s, &[KeyCode::Char('b')]);
    assert_eq!(s.watch.held, Some(8));
    assert!(text(&mut s, 80, 24).contains("HELD at uid 8"));
    keys(&mut s, &[KeyCode::Char('c')]);
    select(&mut s, 5);
    keys(
        &mut s,
        &[KeyCode::Char('a'), KeyCode::Char('C'), KeyCode::Char('x')],
    );
    select(&mut s, 7);
    keys(&mut s, &[KeyCode::Char('R')]);
    assert!(text(&mut s, 80, 24).contains("replace the result of ‘C0’ (uid 7):"));
    keys(&mut s, &[KeyCode::Char('f')]);
    let bar = text(&mut s, 80, 24);
    assert!(
        bar.contains("replace ‘C0’ (uid 7)'s result with FAILURE?"),
        "{bar}"
    );
    keys(&mut s, &[KeyCode::Char('y')]);
    // A second replace, answered no.
    select(&mut s, 8);
    keys(
        &mut s,
        &[KeyCode::Char('R'), KeyCode::Char('s'), KeyCode::Char('n')],
    );
    assert_eq!(s.watch.note.as_deref(), Some("not replaced"));
    let before_quit = calls.lock().unwrap().clone();
    assert_eq!(
        before_quit,
        [
            "set 8 Before Breakpoint",
            "resume 8 Before",
            "set 5 After Breakpoint",
            "resume all",
            "remove 5 After",
            "set 7 Before Replace(Failure)",
        ]
    );
    assert!(keys(&mut s, &[KeyCode::Char('q')]));
    let after: Vec<String> = calls.lock().unwrap()[before_quit.len()..].to_vec();
    assert_eq!(after, ["remove 8 Before", "remove 7 Before"]);
    // Without an executor the keys do nothing and the panes are not offered.
    let mut r = replay();
    keys(&mut r, &[KeyCode::Char('b'), KeyCode::Tab, KeyCode::Tab]);
    assert_eq!(r.watch.pane, Pane::Running);
    assert!(!text(&mut r, 120, 40).contains("blackboard"));
}

/// The blackboard is the selected node's tree instance's: the main tree by
/// its ID, a SubTree's nodes by its path; fetched when the pane opens and
/// when the selection moves to another instance.
#[test]
fn the_blackboard_follows_the_selected_instance() {
    let (mut s, calls) = attached();
    select(&mut s, 8);
    keys(&mut s, &[KeyCode::Tab, KeyCode::Tab]);
    assert_eq!(s.watch.pane, Pane::Blackboard);
    select(&mut s, 2);
    keys(
        &mut s,
        &[KeyCode::Down, KeyCode::Down, KeyCode::Up, KeyCode::Up],
    );
    assert_eq!(
        *calls.lock().unwrap(),
        [
            "blackboard MainTree",
            "blackboard Go::3",
            "blackboard MainTree"
        ]
    );
    let collapsed = text(&mut s, 80, 24);
    assert!(collapsed.contains(r#"pose  object  {"x":0.25,"y":-1.0,"frame":"map"}"#));
    keys(&mut s, &[KeyCode::Char('e')]);
    let open = text(&mut s, 120, 40);
    assert!(open.contains("pose (object):") && open.contains(r#"    "x": 0.25,"#));
}

/// Live: the running list and times, "last time" history, a new tree's
/// events replacing the old.
#[test]
fn live_statuses_history_and_running_times() {
    let (mut s, _) = attached();
    // grab RUNNING since 1.6 s, the clock at 2.0.
    let screen = text(&mut s, 120, 40);
    assert!(screen.contains("● RUNNING 0.4 s"), "{screen}");
    assert!(
        screen.contains("since    1.600 s  seq/Fallback/grab"),
        "{screen}"
    );
    let running: Vec<u32> = s.watch.live.running().iter().map(|r| r.0).collect();
    assert_eq!(running, [1, 6, 8], "the longest running first");
    // A0 back to IDLE: what it was stays.
    s.event(&tr(2.1, 5, S, I), std::time::Instant::now());
    let screen = text(&mut s, 120, 40);
    let a0 = screen
        .lines()
        .find(|l| l.contains("■ A0"))
        .unwrap_or_default();
    assert!(a0.contains("(last time: SUCCESS)"), "{screen}");
    // A new tree: its nodes only.
    s.event(&started(big_rows(30)), std::time::Instant::now());
    assert_eq!(s.watch.visible().len(), 30);
    assert!(s.watch.recent.is_empty() && s.watch.live.running().is_empty());
}

/// The executor's notices (attach sends them as warnings) stay on the bar
/// until the next one; a key's own word goes over them while it lasts.
#[test]
fn the_executors_notices_stay_on_the_bar() {
    let (mut s, _) = attached();
    let now = std::time::Instant::now();
    let gone = "executor at 127.0.0.1:1667 not answering: timed out; retrying in 1 s";
    s.event(&Event::warning(None, gone), now);
    assert!(text(&mut s, 80, 24).contains("not answering: timed out"));
    // A key's note first; the notice again after the next key.
    select(&mut s, 8);
    keys(
        &mut s,
        &[KeyCode::Char('R'), KeyCode::Char('s'), KeyCode::Char('n')],
    );
    let noted = text(&mut s, 80, 24);
    assert!(noted.contains("not replaced") && !noted.contains("not answering"));
    keys(&mut s, &[KeyCode::Down]);
    assert!(text(&mut s, 80, 24).contains("not answering: timed out"));
    s.event(
        &Event::warning(None, "executor at 127.0.0.1:1667 answering again"),
        now,
    );
    let back = text(&mut s, 80, 24);
    assert!(back.contains("answering again") && !back.contains("not answering"));
}

/// A tree of `n` nodes: Sequences of ten actions under SubTrees.
pub fn big_rows(n: u32) -> Vec<NodeRow> {
    use Category::*;
    let mut rows = vec![row(1, None, Control, "Sequence", Some("root"))];
    let mut parent = 1;
    for uid in 2..=n {
        if uid % 11 == 2 {
            rows.push(row(
                uid,
                Some(1),
                SubTree,
                "Step",
                Some(&format!("step{uid}")),
            ));
            parent = uid;
        } else {
            rows.push(row(
                uid,
                Some(parent),
                Action,
                "Move",
                Some(&format!("move {uid}")),
            ));
        }
    }
    rows
}

/// Every pane, search, the confirmation line and the keys at both sizes.
#[test]
fn every_pane_at_80x24_and_120x40() {
    let mut mid = replay();
    keys(&mut mid, &[KeyCode::Right; 14]);
    let cases: Vec<(&str, Screen)> = vec![
        ("replay_running", mid),
        ("replay_transitions_filtered", {
            let mut s = replay();
            keys(&mut s, &[KeyCode::End, KeyCode::Tab]);
            select(&mut s, 5);
            keys(&mut s, &[KeyCode::Char('f')]);
            s
        }),
        ("search", {
            let mut s = replay();
            keys(&mut s, &[KeyCode::Char('/')]);
            typed(&mut s, "a");
            keys(&mut s, &[KeyCode::Enter, KeyCode::Char('n')]);
            s
        }),
        ("blackboard", {
            let (mut s, _) = attached();
            keys(&mut s, &[KeyCode::Tab, KeyCode::Tab]);
            s
        }),
        ("blackboard_open", {
            let (mut s, _) = attached();
            keys(&mut s, &[KeyCode::Tab, KeyCode::Tab, KeyCode::Char('e')]);
            s
        }),
        ("hooks", {
            let (mut s, _) = attached();
            select(&mut s, 8);
            keys(&mut s, &[KeyCode::Char('b')]);
            select(&mut s, 7);
            keys(
                &mut s,
                &[KeyCode::Char('R'), KeyCode::Char('s'), KeyCode::Char('y')],
            );
            keys(&mut s, &[KeyCode::Tab, KeyCode::Tab, KeyCode::Tab]);
            s
        }),
        ("confirm_replace", {
            let (mut s, _) = attached();
            select(&mut s, 8);
            keys(&mut s, &[KeyCode::Char('R'), KeyCode::Char('k')]);
            s
        }),
        ("help_attached", {
            let (mut s, _) = attached();
            keys(&mut s, &[KeyCode::Char('?')]);
            s
        }),
        ("help_replay", {
            let mut s = replay();
            keys(&mut s, &[KeyCode::Char('?')]);
            s
        }),
        ("big_tree", {
            let mut s = Screen::replay(
                run(big_rows(2_000), &[(0.0, 1, R), (0.1, 1500, R)]),
                "big",
                false,
            );
            keys(
                &mut s,
                &[KeyCode::End, KeyCode::Char('Z'), KeyCode::Char('/')],
            );
            typed(&mut s, "move 1500");
            keys(&mut s, &[KeyCode::Enter]);
            s
        }),
    ];
    for (name, mut s) in cases {
        for (w, h) in [(80u16, 24u16), (120, 40)] {
            let t = screen_text(&mut s, w, h);
            let b = t.backend().buffer();
            assert!(b
                .content()
                .iter()
                .all(|c| c.fg == ratatui::style::Color::Reset));
            let bar: String = (0..w).map(|x| b[(x, h - 1)].symbol()).collect();
            assert!(!bar.contains('…'), "{name} {w}: the bar is cut: {bar}");
            assert!(bar.contains("q quit") || bar.contains("y yes") || bar.contains("Esc no"));
            insta::assert_snapshot!(format!("watch_{name}_{w}x{h}"), t.backend());
        }
    }
}
