//! Control-loop period jitter (p50/p99/max) of `exec` at 50 Hz in real time on
//! sim-aloha, and the host's overhead per plugin call (worker-thread round trip)
//! next to the same call made directly on the plugin's Rust type.
//!
//! The jitter is measured several times in one run, the loop's events going to
//! the session's bus: with no subscriber, with a JSON-lines subscriber that keeps
//! up, with that one plus a display subscriber that never reads (a stuck TUI),
//! with the TUI drawing; then with each monitor attached: a Groot2 server polled
//! by a client at 50 Hz, the same with a client stuck on an unread reply, a
//! Foxglove server with a client reading everything (cameras included), the same
//! with a client that subscribed and never reads, and an MCAP recording with
//! BT.CPP's two log files.
//!
//! `make bench-exec` (MOA_BENCH_SECONDS sets each real-time row, default 20).

use moa_console::exec::{Executor, StopHandle, TimeScale};
use moa_console::plugins::{load_dirs, Worker};
use moa_console::session::config::SessionConfig;
use moa_console::session::{Bus, Event};
use moa_plugin_api::abi_stable::std_types::RVec;
use moa_plugin_api::testing::FakeHost;
use moa_plugin_api::{Robot, Setup};
use std::time::{Duration, Instant};

const TREE: &str = r#"<root BTCPP_format="4" main_tree_to_execute="T">
  <BehaviorTree ID="T">
    <Repeat num_cycles="-1">
      <Sequence>
        <Action ID="SwitchBlenderOn"/>
        <Condition ID="IsBlenderOn"/>
        <Action ID="SwitchBlenderOff"/>
        <Condition ID="IsBlenderOff"/>
      </Sequence>
    </Repeat>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="SwitchBlenderOn"/><Action ID="SwitchBlenderOff"/>
    <Condition ID="IsBlenderOn"/><Condition ID="IsBlenderOff"/>
  </TreeNodesModel>
</root>"#;

const SESSION: &str = r#"
default_policy = "skills"
default_checker = "truth"
[robot]
plugin = "sim-aloha"
[policies.skills]
plugin = "sim-aloha"
[checkers.truth]
plugin = "sim-aloha"
"#;

fn release_plugins() -> std::path::PathBuf {
    let dir = moa_e2e_tests::target_dir().join("release");
    let lib = dir.join(moa_e2e_tests::plugin_file("moa-plugin-sim-aloha"));
    assert!(
        lib.exists(),
        "{} is missing: cargo build --release -p moa-plugin-sim-aloha (make bench-exec does)",
        lib.display()
    );
    let tmp = tempfile::tempdir().unwrap().keep();
    std::fs::copy(&lib, tmp.join(lib.file_name().unwrap())).unwrap();
    tmp
}

/// Median of `rounds` batches of `n` calls, in nanoseconds per call.
fn per_call(rounds: usize, n: u32, mut f: impl FnMut()) -> f64 {
    let mut batches: Vec<f64> = (0..rounds)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..n {
                f();
            }
            t.elapsed().as_nanos() as f64 / n as f64
        })
        .collect();
    batches.sort_by(f64::total_cmp);
    batches[rounds / 2]
}

fn main() {
    let seconds: f64 = std::env::var("MOA_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20.0);
    let dir = release_plugins();
    let registry = load_dirs(std::slice::from_ref(&dir));
    assert!(registry.failures.is_empty(), "{:?}", registry.failures);

    // Per-call overhead: an empty worker round trip, then sim-aloha's command and
    // observe through the host, and the same two calls made directly.
    let mut empty = Worker::spawn("empty", ()).unwrap();
    let budget = Duration::from_secs(5);
    let round_trip = per_call(9, 20_000, || empty.call("nop", budget, |_| ()).unwrap());
    let setup = |name: &str| Setup {
        instance: name.into(),
        config_json: "{\"world\": \"bench\"}".into(),
        seed: 0,
        base_dir: ".".into(),
        run: "bench".into(),
    };
    let mut robot = registry
        .new_robot("sim-aloha", setup("robot"), budget)
        .unwrap();
    let home: Vec<f64> = vec![0.0; 14];
    let via_command = per_call(9, 20_000, || {
        let row = RVec::from(home.clone());
        robot
            .call("command", budget, move |r| r.command(row))
            .unwrap();
    });
    let via_observe = per_call(9, 2_000, || {
        robot.call("observe", budget, |r| r.observe()).unwrap();
    });
    let host = FakeHost::new();
    let mut direct = moa_plugin_sim_aloha::SimRobot::new(&setup("direct"), host.host()).unwrap();
    let direct_command = per_call(9, 20_000, || direct.command(&home).unwrap());
    let direct_observe = per_call(9, 2_000, || {
        direct.observe().unwrap();
    });
    println!("host overhead per plugin call (median of 9 batches):");
    println!(
        "  empty worker round trip            {:>9.0} ns",
        round_trip
    );
    println!(
        "  robot.command: via host {:>9.0} ns, direct {:>9.0} ns, overhead {:>7.0} ns",
        via_command,
        direct_command,
        via_command - direct_command
    );
    println!(
        "  robot.observe: via host {:>9.0} ns, direct {:>9.0} ns, overhead {:>7.0} ns",
        via_observe,
        direct_observe,
        via_observe - direct_observe
    );

    // Jitter: the loop paced by the wall clock for `seconds`, per row.
    let mut config = SessionConfig::parse(SESSION, "bench.toml").unwrap();
    config.plugin_dirs = vec![dir];
    let doc = moa_console::bt::parse_document(TREE, "bench.xml").unwrap();
    println!("control loop, {seconds} s per row at 50 Hz in real time, events through the bus:");
    let rows = [
        Row::Bare,
        Row::Json,
        Row::JsonAndStalledView,
        Row::JsonAndTui,
        Row::Groot2,
        Row::Groot2Stuck,
        Row::Foxglove,
        Row::FoxgloveStuck,
        Row::Files,
    ];
    let only = std::env::var("MOA_BENCH_ROWS").ok();
    for row in rows {
        if only
            .as_deref()
            .is_some_and(|o| !row.label().to_lowercase().contains(&o.to_lowercase()))
        {
            continue;
        }
        let bus = Bus::new();
        let json = (row != Row::Bare).then(|| {
            let sub = bus.subscribe_complete("json");
            std::thread::spawn(move || {
                let mut out = std::io::sink();
                let mut n = 0u64;
                for e in sub.rx.iter() {
                    let _ = std::io::Write::write_all(&mut out, e.event.to_json_line().as_bytes());
                    n += 1;
                }
                n
            })
        });
        // Subscribed and never read: its queue fills, then updates are dropped.
        let stalled = (row == Row::JsonAndStalledView).then(|| bus.subscribe_display("tui", 16));
        // The console's own loop: events in batches, a frame at most every 100 ms.
        let tui = (row == Row::JsonAndTui).then(|| {
            let sub = bus.subscribe_display("tui", 8192);
            std::thread::spawn(move || tui_frames(sub))
        });
        // The tree the console draws, as a session's dialogue would have sent it.
        bus.emit(Event::Dialogue(
            moa_console::dialogue::DialogueEvent::Tree {
                turn: 0,
                version: 1,
                repairs: 0,
                path: None,
                xml: TREE.to_string(),
                rows: moa_console::bt::TreeRows::of(TREE, "tree.xml"),
            },
        ));
        let mut ex =
            Executor::prepare(&doc, &config.bindings, &registry, 0, TimeScale::REAL).unwrap();
        let files = tempfile::tempdir().unwrap();
        let monitors = row.monitors(files.path());
        let watchers = moa_console::monitor::Watchers::start(monitors.clone()).unwrap();
        watchers.attach(&mut ex, &doc, None, 0).unwrap();
        let forward = watchers.foxglove().cloned().map(|hub| {
            // As the session runner forwards its stream.
            let sub = bus.subscribe_complete("foxglove");
            std::thread::spawn(move || {
                for e in sub.rx.iter() {
                    if let Ok(v) = serde_json::to_value(&e.event) {
                        hub.event(&v);
                    }
                }
            })
        });
        let clients = Clients::start(row, &monitors);
        let stop = StopHandle::new();
        {
            let stop = stop.clone();
            std::thread::spawn(move || {
                std::thread::sleep(Duration::from_secs_f64(seconds));
                stop.stop();
            });
        }
        let summary = ex
            .run(&registry, &stop, &mut |item| {
                bus.emit(Event::from(item));
            })
            .unwrap();
        bus.close();
        if let Some(f) = forward {
            f.join().unwrap();
        }
        let seen = clients.finish();
        drop(watchers);
        let written = json.map(|t| t.join().unwrap()).unwrap_or(0);
        let frames = tui.map(|t| t.join().unwrap());
        let s = &summary.loop_stats;
        println!(
            "  {:<38} {} periods, {:.3} Hz; jitter p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms; {written} events written{}",
            row.label(),
            s.periods,
            s.rate_hz,
            s.jitter_p50_ms,
            s.jitter_p99_ms,
            s.jitter_max_ms,
            stalled
                .map(|v| format!(", {} display updates dropped", v.dropped()))
                .or(frames.map(|(f, b)| format!(", {f} frames, {b} bytes to the terminal")))
                .or(seen)
                .unwrap_or_default()
        );
    }
}

/// Draws what the console would, to a counted sink: (frames, bytes).
fn tui_frames(sub: moa_console::session::Subscription) -> (u64, u64) {
    use moa_console::ui::tui::{state::App, update::apply, views, TICK};
    use ratatui::backend::CrosstermBackend;
    let mut app = App::new("bench", false, false);
    let mut out = Vec::new();
    let mut term = ratatui::Terminal::with_options(
        CrosstermBackend::new(&mut out),
        ratatui::TerminalOptions {
            viewport: ratatui::Viewport::Fixed(ratatui::layout::Rect::new(0, 0, 80, 24)),
        },
    )
    .unwrap();
    let mut frames = 0;
    loop {
        std::thread::sleep(TICK);
        let mut closed = false;
        loop {
            match sub.rx.try_recv() {
                Ok(e) => {
                    apply(&mut app, &e.event);
                }
                Err(std::sync::mpsc::TryRecvError::Empty) => break,
                Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                    closed = true;
                    break;
                }
            }
        }
        if app.dirty {
            term.draw(|f| views::draw(f, &app)).unwrap();
            app.dirty = false;
            frames += 1;
        }
        if closed {
            break;
        }
    }
    drop(term);
    (frames, out.len() as u64)
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Row {
    Bare,
    Json,
    JsonAndStalledView,
    JsonAndTui,
    Groot2,
    Groot2Stuck,
    Foxglove,
    FoxgloveStuck,
    Files,
}

const GROOT2_PORT: u16 = 17_667;
const FOXGLOVE_PORT: u16 = 18_765;

impl Row {
    fn label(self) -> &'static str {
        match self {
            Row::Bare => "no subscriber:",
            Row::Json => "JSON-lines subscriber:",
            Row::JsonAndStalledView => "JSON lines + a display never read:",
            Row::JsonAndTui => "JSON lines + the TUI drawing:",
            Row::Groot2 => "JSON + Groot2, polled at 50 Hz:",
            Row::Groot2Stuck => "JSON + Groot2, polled + a stuck client:",
            Row::Foxglove => "JSON + Foxglove, a client reading:",
            Row::FoxgloveStuck => "JSON + Foxglove, a client never reading:",
            Row::Files => "JSON + MCAP, .btlog and SQLite files:",
        }
    }

    fn monitors(self, dir: &std::path::Path) -> moa_console::monitor::settings::Monitors {
        let local = |port| Some(std::net::SocketAddr::from(([127, 0, 0, 1], port)));
        let mut m = moa_console::monitor::settings::Monitors::default();
        match self {
            Row::Groot2 | Row::Groot2Stuck => m.groot2 = local(GROOT2_PORT),
            Row::Foxglove | Row::FoxgloveStuck => m.foxglove = local(FOXGLOVE_PORT),
            Row::Files => {
                m.mcap = Some(dir.join("bench.mcap"));
                m.btlog = Some(dir.join("bench.btlog"));
                m.btdb = Some(dir.join("bench.db3"));
            }
            _ => {}
        }
        m
    }
}

/// The clients of a row, each on a thread until the row ends.
struct Clients {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    threads: Vec<std::thread::JoinHandle<String>>,
}

impl Clients {
    fn start(row: Row, m: &moa_console::monitor::settings::Monitors) -> Clients {
        use std::sync::atomic::{AtomicBool, Ordering};
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        if let Some(addr) = m.groot2 {
            let s = stop.clone();
            threads.push(std::thread::spawn(move || {
                let mut c = moa_e2e_tests::groot2::Client::connect(addr.port());
                let mut polls = 0u64;
                while !s.load(Ordering::Relaxed) {
                    c.ask(b'S', None);
                    polls += 1;
                    std::thread::sleep(Duration::from_millis(20));
                }
                format!(", {polls} STATUS polls")
            }));
            if row == Row::Groot2Stuck {
                let s = stop.clone();
                threads.push(std::thread::spawn(move || groot2_stuck(addr.port(), &s)));
            }
        }
        if let Some(addr) = m.foxglove {
            let s = stop.clone();
            let read = row == Row::Foxglove;
            threads.push(std::thread::spawn(move || {
                foxglove_client(addr.port(), read, &s)
            }));
        }
        Clients { stop, threads }
    }

    fn finish(self) -> Option<String> {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        let seen: String = self
            .threads
            .into_iter()
            .filter_map(|t| t.join().ok())
            .collect();
        (!seen.is_empty()).then_some(seen)
    }
}

/// A Groot2 client that sends FULLTREE and never reads the reply.
fn groot2_stuck(port: u16, stop: &std::sync::atomic::AtomicBool) -> String {
    use zeromq::{Socket, SocketSend};
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut sock = zeromq::ReqSocket::new();
        sock.connect(&format!("tcp://127.0.0.1:{port}"))
            .await
            .unwrap();
        let head = zeromq::ZmqMessage::from(vec![2u8, b'T', 1, 0, 0, 0]);
        sock.send(head).await.unwrap();
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    });
    ", a client stuck on an unread reply".to_string()
}

/// A Foxglove client that subscribes to every channel; it reads them all, or
/// none (a stuck client).
fn foxglove_client(port: u16, read: bool, stop: &std::sync::atomic::AtomicBool) -> String {
    use futures_util::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::{client::IntoClientRequest, Message};
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut req = format!("ws://127.0.0.1:{port}")
            .into_client_request()
            .unwrap();
        req.headers_mut()
            .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        let (mut ws, _) = tokio_tungstenite::connect_async(req).await.unwrap();
        let (mut messages, mut bytes) = (0u64, 0u64);
        let mut subscribed = false;
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            if subscribed && !read {
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
            let Ok(Some(Ok(msg))) =
                tokio::time::timeout(Duration::from_millis(100), ws.next()).await
            else {
                continue;
            };
            match msg {
                Message::Text(t) => {
                    let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap_or_default();
                    if v["op"] == "advertise" {
                        let subs: Vec<serde_json::Value> = v["channels"]
                            .as_array()
                            .into_iter()
                            .flatten()
                            .map(|c| serde_json::json!({"id": c["id"], "channelId": c["id"]}))
                            .collect();
                        let sub = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                        ws.send(Message::Text(sub.to_string().into()))
                            .await
                            .unwrap();
                        subscribed = true;
                    }
                }
                Message::Binary(b) => {
                    messages += 1;
                    bytes += b.len() as u64;
                }
                _ => {}
            }
        }
        if read {
            format!(", Foxglove client got {messages} messages, {bytes} bytes")
        } else {
            ", a Foxglove client subscribed and never reading".to_string()
        }
    })
}
