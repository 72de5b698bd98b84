//! The operator console's cost: the time to draw the tree view of a 500-node
//! tree, and the bytes a 50-node tree ticking at 50 Hz sends to the terminal per
//! second, drawn the way the console draws (events applied in batches, a frame
//! at most every 100 ms, ratatui sending only the cells that changed).
//!
//! And the watch screen (`replay FILE.btlog`, attach) on a 2,000-node tree:
//! a frame, and applying a transition to every node.
//!
//! `cargo bench -p moa-console --bench tui` (part of `make bench`).

use moa_console::bt::dry_run::{Script, ScriptedFactory};
use moa_console::bt::engine::{build_tree, BuildOptions, Event as EngineEvent, ManualClock};
use moa_console::dialogue::DialogueEvent;
use moa_console::exec::ExecEvent;
use moa_console::session::Event;
use moa_console::ui::tui::state::{App, View};
use moa_console::ui::tui::update::apply;
use moa_console::ui::tui::views;
use ratatui::backend::{CrosstermBackend, TestBackend};
use ratatui::Terminal;
use std::io::Write;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// `n` retried action + condition pairs under one Sequence: 1 + 3n nodes.
fn tree_xml(pairs: usize) -> String {
    let mut s = String::from(
        r#"<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M"><Sequence name="all">"#,
    );
    for k in 0..pairs {
        s += &format!(
            r#"<RetryUntilSuccessful num_attempts="3"><Sequence><Action ID="Step{k}" name="step {k}"/></Sequence></RetryUntilSuccessful>"#
        );
    }
    s + "</Sequence></BehaviorTree></root>"
}

fn app_with(xml: &str) -> App {
    let mut app = App::new("bench", false, false);
    app.view = View::Tree;
    apply(
        &mut app,
        &Event::Dialogue(DialogueEvent::Tree {
            turn: 0,
            version: 1,
            repairs: 0,
            path: None,
            xml: xml.to_string(),
            rows: moa_console::bt::TreeRows::of(xml, "tree.xml"),
        }),
    );
    app
}

/// Counts what would go to the terminal.
fn start_run(app: &mut App) {
    let started = ExecEvent::RunStarted {
        tree: "bench.xml".into(),
        seed: 0,
        robot: "bench".into(),
        rate_hz: 50.0,
        time_scale: 1.0,
        nodes: Vec::new(),
        version: 0,
        continues: None,
    };
    apply(app, &Event::exec(0.0, started));
}

struct Counting(Arc<AtomicU64>);

impl Write for Counting {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.fetch_add(b.len() as u64, Ordering::Relaxed);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// A 2,000-node tree as an executor's node table: SubTrees of ten actions.
fn watch_rows(n: u32) -> Vec<moa_console::exec::NodeRow> {
    use moa_console::bt::engine::Category;
    let row = |uid, parent, kind, id: &str, name: String| moa_console::exec::NodeRow {
        uid,
        parent,
        kind,
        id: id.into(),
        name: Some(name),
        line: uid,
        num_cycles: None,
    };
    let mut rows = vec![row(1, None, Category::Control, "Sequence", "root".into())];
    let mut parent = 1;
    for uid in 2..=n {
        if uid % 11 == 2 {
            rows.push(row(
                uid,
                Some(1),
                Category::SubTree,
                "Step",
                format!("step{uid}"),
            ));
            parent = uid;
        } else {
            rows.push(row(
                uid,
                Some(parent),
                Category::Action,
                "Move",
                format!("move {uid}"),
            ));
        }
    }
    rows
}

/// The watch screen (3.): half the nodes RUNNING (a running time each), the
/// selection in the middle of the tree.
fn watch_frames() {
    use moa_console::bt::engine::{NodeEvent, Status};
    use moa_console::ui::tui::watch::Screen;
    let rows = watch_rows(2_000);
    let n = rows.len() as u32;
    let started = ExecEvent::RunStarted {
        tree: "M".into(),
        seed: 0,
        robot: "bench".into(),
        rate_hz: 0.0,
        time_scale: 1.0,
        nodes: rows,
        version: 0,
        continues: None,
    };
    let mut screen = Screen::live("bench", false, None);
    let now = Instant::now();
    screen.event(&Event::exec(0.0, started), now);
    let poll: Vec<Event> = (1..=n)
        .map(|uid| {
            let to = if uid % 2 == 0 {
                Status::Running
            } else {
                Status::Success
            };
            let e = NodeEvent::Transition {
                uid,
                id: "Move".into(),
                from: Status::Idle,
                to,
            };
            Event::exec(0.5, ExecEvent::Node(e))
        })
        .collect();
    let t0 = Instant::now();
    for e in &poll {
        screen.event(e, now);
    }
    let applied = t0.elapsed().as_secs_f64() * 1e6;
    screen.watch.selected = 1_000;
    for (w, h) in [(80u16, 24u16), (120, 40)] {
        let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
        let rounds: Vec<f64> = (0..9)
            .map(|_| {
                let t0 = Instant::now();
                for _ in 0..200 {
                    t.draw(|f| screen.draw(f)).unwrap();
                }
                t0.elapsed().as_secs_f64() / 200.0 * 1e6
            })
            .collect();
        println!(
            "watch screen, {n} nodes, {w}×{h}: {:.0} µs per frame (median of 9 × 200)",
            median(rounds)
        );
    }
    println!("watch screen, {n} nodes: a transition of every node applied in {applied:.0} µs");
}

fn main() {
    watch_frames();
    // 1. Drawing the tree view of a 500-node tree (499 = 1 + 3 × 166 nodes, +1).
    let xml = tree_xml(167);
    let mut app = app_with(&xml);
    let nodes = app.tree.nodes.len();
    start_run(&mut app);
    for (w, h) in [(80u16, 24u16), (120, 40)] {
        let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
        let rounds: Vec<f64> = (0..9)
            .map(|_| {
                let t0 = Instant::now();
                for _ in 0..200 {
                    app.dirty = true;
                    t.draw(|f| views::draw(f, &app)).unwrap();
                }
                t0.elapsed().as_secs_f64() / 200.0 * 1e6
            })
            .collect();
        println!(
            "tree view, {nodes} nodes, {w}×{h}: {:.0} µs per frame (median of 9 × 200)",
            median(rounds)
        );
    }

    // 2. Bytes to the terminal while a 50-node tree ticks at 50 Hz for 60 s of
    // simulated time: each leaf runs 10 ticks and fails, then runs 10 ticks and
    // succeeds, again and again (a script long enough never to settle).
    let xml = tree_xml(16);
    let doc = moa_console::bt::parse_document(&xml, "bench.xml").unwrap();
    let behaves = (0..16)
        .map(|k| {
            let cycle = vec!["R*10,F,R*10,S"; 400].join(",");
            (format!("Step{k}"), cycle.parse::<Script>().unwrap())
        })
        .collect();
    let mut factory = ScriptedFactory::new(behaves);
    let clock = ManualClock::new();
    let (mut tree, _) = build_tree(
        &doc,
        &mut factory,
        BuildOptions {
            known_leaves: None,
            clock: Box::new(clock.clone()),
        },
    )
    .unwrap();
    let mut app = app_with(&xml);
    let nodes = app.tree.nodes.len();
    start_run(&mut app);
    let written = Arc::new(AtomicU64::new(0));
    // A fixed 80×24 viewport: no terminal is asked for its size.
    let mut term = Terminal::with_options(
        CrosstermBackend::new(Counting(written.clone())),
        ratatui::TerminalOptions {
            viewport: ratatui::Viewport::Fixed(ratatui::layout::Rect::new(0, 0, 80, 24)),
        },
    )
    .unwrap();
    term.draw(|f| views::draw(f, &app)).unwrap();
    let first_frame = written.load(Ordering::Relaxed);
    let period = Duration::from_millis(20);
    let ticks = 60 * 50;
    let (mut events, mut frames) = (0u64, 0u64);
    for k in 0..ticks {
        let t = k as f64 * 0.02;
        let r = tree.tick_exactly_once().unwrap();
        for e in tree.drain_events().collect::<Vec<_>>() {
            if matches!(e, EngineEvent::LeafTick { .. }) {
                continue;
            }
            let ev = ExecEvent::Node(tree.describe(&e));
            events += 1;
            apply(&mut app, &Event::exec(t, ev));
        }
        clock.advance(period);
        // The console's slow tick: a frame every 5 control periods, if anything changed.
        if k % 5 == 4 && app.dirty {
            term.draw(|f| views::draw(f, &app)).unwrap();
            app.dirty = false;
            frames += 1;
        }
        if r.is_completed() {
            tree.halt_tree();
        }
    }
    let bytes = written.load(Ordering::Relaxed) - first_frame;
    println!(
        "terminal output, {nodes}-node tree at 50 Hz for 60 s (80×24): first frame {first_frame} bytes; then {events} events, {frames} frames, {:.1} KB/s",
        bytes as f64 / 60.0 / 1024.0
    );
}
