//! The operator console on the real binary in a pseudo-terminal (80×24,
//! NO_COLOR): a smoothie session against the scripted LLM server and sim-aloha.
//! The operator rejects one proxy answer, edits another, types the answers the
//! planner asks for, accepts the tree and watches it run; the screen is resized
//! mid-run; the stop key halts the robot within one control period; a hang-up
//! leaves the session resumable; quitting gives back echo and canonical mode.
//! Tests wait for text on the screen, never a blind sleep.

#![cfg(unix)]

use moa_console::session::{Event, Store};
use moa_e2e_tests::{console_line, open_pty, plugin_dir, smoothie, ScriptedServer, TestPty};
use portable_pty::{Child, MasterPty, PtySize};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn session_file(dir: &Path, url: &str) -> PathBuf {
    smoothie::run_config(dir, url, "")
}

struct Console {
    master: Box<dyn MasterPty + Send>,
    writer: Box<dyn Write + Send>,
    child: Box<dyn Child + Send + Sync>,
    screen: Arc<Mutex<vt100::Parser>>,
    bytes: Arc<Mutex<usize>>,
    /// Set to let the reader go (and with it the last copy of the pty's
    /// master) at its next read: the terminal closes as a terminal emulator's does.
    hang_up: Arc<AtomicBool>,
}

impl Console {
    /// `sh -c 'moa-console ARGS; stty -a'`: after the console, the terminal's modes.
    fn start(dir: &Path, args: &[&str]) -> Console {
        let TestPty {
            master,
            writer,
            mut reader,
            child,
        } = open_pty(
            dir,
            &format!("{}; echo \"EXIT=$?\"; stty -a", console_line(args)),
        );
        let screen = Arc::new(Mutex::new(vt100::Parser::new(24, 80, 0)));
        let bytes = Arc::new(Mutex::new(0usize));
        let hang_up = Arc::new(AtomicBool::new(false));
        let (s, b, h) = (screen.clone(), bytes.clone(), hang_up.clone());
        std::thread::spawn(move || {
            let mut buf = [0u8; 8192];
            while let Ok(n) = reader.read(&mut buf) {
                if n == 0 || h.load(std::sync::atomic::Ordering::SeqCst) {
                    break;
                }
                s.lock().unwrap().process(&buf[..n]);
                *b.lock().unwrap() += n;
            }
        });
        Console {
            master,
            writer,
            child,
            screen,
            bytes,
            hang_up,
        }
    }

    fn text(&self) -> String {
        self.screen.lock().unwrap().screen().contents()
    }

    fn wait_for(&self, what: &str) -> String {
        let t0 = Instant::now();
        loop {
            let text = self.text();
            if text.contains(what) {
                return text;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "`{what}` never appeared; the screen:\n{text}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn keys(&mut self, s: &str) {
        self.writer.write_all(s.as_bytes()).unwrap();
        self.writer.flush().unwrap();
        // The console reads keys as they come; a short gap keeps them apart.
        std::thread::sleep(Duration::from_millis(60));
    }

    /// `q` until the shell says the console exited (a key that lands while the
    /// console is busy redrawing on a loaded machine is pressed again).
    fn quit(&mut self) -> String {
        for press in 0..20 {
            if press > 0 {
                eprintln!("q pressed again ({press}): the console had not quit yet");
            }
            self.keys("q");
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_millis(1500) {
                let text = self.text();
                if text.contains("EXIT=") {
                    return text;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        panic!("the console did not quit; the screen:\n{}", self.text());
    }

    fn resize(&mut self, rows: u16, cols: u16) {
        self.master
            .resize(PtySize {
                rows,
                cols,
                pixel_width: 0,
                pixel_height: 0,
            })
            .unwrap();
        self.screen
            .lock()
            .unwrap()
            .screen_mut()
            .set_size(rows, cols);
    }
}

const ENTER: &str = "\r";
const CTRL_W: &str = "\x17";
const CTRL_S: &str = "\x13";
const DOWN: &str = "\x1b[B";

/// The smoothie dialogue by keys: Q2's robot answer rejected, Q1's edited, the
/// operator answers Q2 and Q4, up to the planned tree's one review screen.
fn drive_dialogue(c: &mut Console) {
    c.wait_for("confirm the experts' answers");
    c.keys("r");
    c.keys(DOWN);
    c.keys("e");
    c.keys(CTRL_W);
    c.keys(CTRL_W);
    c.keys("Three");
    c.keys(ENTER);
    let s = c.wait_for("edited [smoothie]: Three");
    assert!(s.contains("reject [robot]"), "{s}");
    c.keys(ENTER);
    c.wait_for("your answers");
    c.keys("yes it can");
    c.keys(ENTER);
    c.keys("the tall glass");
    c.keys(ENTER);
    // The planner is done: its tree on one screen with its estimate, the
    // keys to run it, send it back or decline it (the caller's).
    c.wait_for("the tree as planned");
    c.wait_for("tree v2 · estimate 0.344");
    c.wait_for("n decline");
}

fn setup() -> (tempfile::TempDir, ScriptedServer, PathBuf) {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let server = ScriptedServer::start(smoothie::respond(Arc::new(AtomicBool::new(false))));
    let session = session_file(dir.path(), &server.url);
    (dir, server, session)
}

/// The smoothie session's arguments after `run SESSION`, at the keyboard and headless.
const SMOOTHIE: [&str; 5] = [
    "--instruction",
    "Make a smoothie",
    "--seed",
    "2",
    "--no-record",
];

/// `run SESSION --instruction "Make a smoothie" --seed 2 --no-record EXTRA…` at the keyboard.
fn smoothie_run(dir: &Path, session: &Path, extra: &[&str]) -> Console {
    let cfg = session.display().to_string();
    let mut args = vec!["run", &cfg];
    args.extend_from_slice(&SMOOTHIE);
    args.extend_from_slice(extra);
    Console::start(dir, &args)
}

fn only_session(dir: &Path) -> (Store, String) {
    let store = Store::open(&dir.join("sessions.sqlite")).unwrap();
    let id = store.sessions().unwrap()[0].id.clone();
    (store, id)
}

#[test]
fn an_operator_runs_a_smoothie_session_from_the_keyboard() {
    let (dir, _server, session) = setup();
    let mut c = smoothie_run(dir.path(), &session, &[]);
    drive_dialogue(&mut c);
    let s = c.wait_for("weakest: ");
    assert!(!s.contains("accept the tree?"), "one screen, not two: {s}");
    // The tree before it runs, with the weakest node flagged.
    c.keys("t");
    c.wait_for("⚠ nodes below 0.50");
    c.keys("y");
    c.wait_for("execution");
    // A simulated run is watched in the robot's own time; > speeds it up to max.
    c.wait_for("sim 1×");
    c.keys(">>");
    c.wait_for("sim max");
    // Resized mid-run: the views are laid out again.
    c.resize(30, 100);
    let s = c.wait_for("run ended: SUCCESS");
    assert!(s.contains("q quit"), "{s}");
    let steady = *c.bytes.lock().unwrap();
    let s = c.quit();
    assert!(s.contains("EXIT=0"), "{s}");
    // stty after the console: echo and canonical mode are back.
    let modes = c.wait_for("icanon");
    assert!(modes.contains(" echo ") || modes.contains(" echo\n"), "{s}");
    assert!(
        !modes.contains("-icanon") && !modes.contains("-echo "),
        "{modes}"
    );
    assert!(c.child.wait().unwrap().success());
    // Light on the link: the whole session drew a few hundred KB at most.
    assert!(steady < 2_000_000, "{steady} bytes written");
    let (store, id) = only_session(dir.path());
    let answers = store.answers(&id).unwrap();
    let find = |label: &str, by: &str| {
        answers
            .iter()
            .find(|a| a.label == label && a.by == by)
            .unwrap_or_else(|| panic!("no answer {label} by {by}: {answers:?}"))
            .clone()
    };
    assert_eq!(find("Q2", "robot").status, "rejected");
    assert_eq!(find("Q2", "operator").text, "yes it can");
    assert_eq!(find("Q1", "smoothie").status, "edited");
    assert_eq!(find("Q1", "smoothie").text, "Three");
    assert_eq!(find("Q4", "operator").text, "the tall glass");
    assert_eq!(store.session(&id).unwrap().status, "executed");
}

fn exec_events(store: &Store, id: &str) -> Vec<Event> {
    store.events(id).unwrap()
}

#[test]
fn the_stop_key_halts_the_robot_and_a_hang_up_leaves_the_session_resumable() {
    let (dir, _server, session) = setup();
    // Real time, so the run is still going when the stop key comes.
    let mut c = smoothie_run(dir.path(), &session, &["--time-scale", "1"]);
    drive_dialogue(&mut c);
    c.keys("y");
    c.wait_for("▶ put one strawberry");
    c.keys(CTRL_S);
    c.wait_for("stopped by the operator");
    let s = c.quit();
    assert!(s.contains("EXIT=130"), "{s}");
    let (store, id) = only_session(dir.path());
    let stopped = exec_events(&store, &id)
        .into_iter()
        .find_map(|e| match e {
            Event::Exec(s) => match s.event {
                moa_console::exec::ExecEvent::Stopped { latency_ms } => Some(latency_ms),
                _ => None,
            },
            _ => None,
        })
        .expect("a STOPPED event");
    // One control period is 20 ms; slack for a loaded 2-core machine.
    assert!(
        stopped <= 50.0,
        "the robot stopped {stopped} ms after the key"
    );
    assert_eq!(store.session(&id).unwrap().status, "stopped");

    // A hang-up during the run: the robot is stopped, the session resumable.
    let (dir, _server, session) = setup();
    let mut c = smoothie_run(dir.path(), &session, &["--time-scale", "1"]);
    drive_dialogue(&mut c);
    c.keys("y");
    c.wait_for("▶ put one strawberry");
    let pid = c.child.process_id().expect("a pid");
    // The console is the shell's child: signal it, as sshd's hang-up would.
    let out = std::process::Command::new("pkill")
        .args(["-HUP", "-P", &pid.to_string(), "moa-console"])
        .status()
        .unwrap();
    assert!(out.success());
    // 128 + SIGHUP, with the signal named.
    c.wait_for("EXIT=129");
    c.wait_for("stopped by SIGHUP: the robot was stopped and the session left resumable");
    let (store, id) = only_session(dir.path());
    assert_eq!(store.session(&id).unwrap().status, "stopped");
    assert!(store.execution_interrupted(&id).is_ok());
}

/// The same outcome gives the same exit status in both frontends: a tree the
/// operator declines is 5 from the keyboard and from an answers file.
#[test]
fn a_declined_tree_exits_5_in_the_console_and_headless() {
    let (dir, _server, session) = setup();
    let mut c = smoothie_run(dir.path(), &session, &[]);
    drive_dialogue(&mut c);
    c.keys("n");
    c.wait_for("not executed: declined");
    let s = c.quit();
    assert!(s.contains("EXIT=5"), "{s}");
    let (store, id) = only_session(dir.path());
    assert_eq!(store.session(&id).unwrap().status, "declined");
    drop(store);

    std::fs::write(
        dir.path().join("answers.toml"),
        "[answers]\ncup = \"the tall glass\"\n[run]\naccept = false\n",
    )
    .unwrap();
    let cfg = session.display().to_string();
    let out = moa_e2e_tests::console_in(dir.path())
        .args(["run", &cfg])
        .args(SMOOTHIE)
        .args(["--answers", "answers.toml"])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(5),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The terminal itself goes (a closed SSH connection, `tmux kill-server`): the
/// pty's master is closed mid-run, so the console can no longer draw. The
/// robot is safe-stopped before the process goes: the motors' log ends on the
/// safe stop, not on a command.
#[test]
fn a_terminal_that_goes_away_mid_run_leaves_the_robot_safe_stopped() {
    let (dir, _server, session) = setup();
    let text = std::fs::read_to_string(&session).unwrap();
    let with_log = text.replacen(
        "rate_hz = 50.0,",
        "rate_hz = 50.0, command_log = \"motors.jsonl\",",
        1,
    );
    assert_ne!(
        text, with_log,
        "the session's robot has a rate_hz to extend"
    );
    std::fs::write(&session, with_log).unwrap();
    let mut c = smoothie_run(dir.path(), &session, &["--time-scale", "1"]);
    drive_dialogue(&mut c);
    c.keys("y");
    c.wait_for("▶ put one strawberry");
    let shell = c.child.process_id().expect("a pid");
    let out = std::process::Command::new("pgrep")
        .args(["-P", &shell.to_string(), "moa-console"])
        .output()
        .unwrap();
    let console: u32 = String::from_utf8_lossy(&out.stdout)
        .trim()
        .parse()
        .expect("the console is the shell's child");
    let Console {
        master,
        writer,
        mut child,
        hang_up,
        ..
    } = c;
    drop(writer);
    drop(master);
    // The running tree redraws the screen often: the reader's next read
    // returns and it lets the master's last copy go.
    hang_up.store(true, std::sync::atomic::Ordering::SeqCst);
    let _ = child.wait();
    // The console is no longer the test's grandchild once the shell is gone:
    // it is gone when /proc says so (or only its zombie is left).
    let t0 = Instant::now();
    loop {
        let state = std::fs::read_to_string(format!("/proc/{console}/stat")).unwrap_or_default();
        let gone = state.is_empty()
            || state
                .rsplit(')')
                .next()
                .is_some_and(|s| s.trim_start().starts_with('Z'));
        if gone {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the console is still running 30 s after its terminal went"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let log = std::fs::read_to_string(dir.path().join("motors.jsonl")).unwrap();
    let last = log.lines().last().expect("the robot was driven");
    let last: serde_json::Value = serde_json::from_str(last).unwrap();
    assert_eq!(last["safe_stop"], true, "the motors' last line: {last}");
}

/// A smoothie run at the keyboard, stopped by `stop` in its second
/// strawberry (every skill sure to succeed), then resumed with `run --resume`
/// in the console: the operator is told what was done, goes on with `c`, and
/// the run ends without a strawberry done twice (the motors' log witnesses).
fn stop_then_go_on(stop: fn(&mut Console), server: ScriptedServer, banana_success: f64) {
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let session = moa_e2e_tests::recovery::session(dir.path(), &server.url, banana_success);
    let text = std::fs::read_to_string(&session).unwrap().replacen(
        "rate_hz = 50.0,",
        "rate_hz = 50.0, command_log = \"motors.jsonl\", world_file = \"table.json\",",
        1,
    );
    std::fs::write(&session, text).unwrap();
    let mut c = smoothie_run(dir.path(), &session, &["--time-scale", "1"]);
    drive_dialogue(&mut c);
    c.keys("y");
    stop(&mut c);
    c.wait_for("EXIT=");
    let (store, id) = only_session(dir.path());
    assert!(
        store.execution_interrupted(&id).unwrap(),
        "the run did not end"
    );
    drop(store);
    let cfg = session.display().to_string();
    let mut c = Console::start(
        dir.path(),
        &[
            "run",
            &cfg,
            "--resume",
            &id,
            "--time-scale",
            "0",
            "--speed",
            "max",
        ],
    );
    // The prompt is drawn top to bottom: its key line comes last.
    c.wait_for("the run did not end");
    let s = c.wait_for("c go on");
    assert!(
        s.contains("verified so far:") && s.contains("IsStrawberryInBlender ×"),
        "{s}"
    );
    assert!(s.contains("c go on"), "{s}");
    c.keys("c");
    if banana_success >= 1.0 {
        // The failed step's repair is offered again (the round's confirmed
        // answer stands: it is not asked again), and kept.
        let s = c.wait_for("k keep it and go on");
        assert!(!s.contains("confirm the experts' answers"), "{s}");
        c.keys("k");
    }
    let s = c.wait_for("run ended: SUCCESS");
    assert!(!s.contains("accept the tree?"), "{s}");
    let s = c.quit();
    assert!(s.contains("EXIT=0"), "{s}");
    assert_eq!(
        moa_e2e_tests::strawberries_put(dir.path()),
        2,
        "two strawberries in all, none twice"
    );
}

/// Waits for the second strawberry (cycle 2 of 2) to start.
fn second_strawberry(c: &mut Console) {
    c.wait_for("cycle 2/2");
}

#[test]
fn a_run_quit_with_q_goes_on_from_its_stop_when_resumed_in_the_console() {
    let server = moa_e2e_tests::recovery::server();
    stop_then_go_on(
        |c| {
            second_strawberry(c);
            c.keys("q");
            c.wait_for("quit? y: stop the robot");
            c.keys("y");
        },
        server,
        0.999,
    );
}

#[test]
fn a_run_stopped_with_ctrl_s_goes_on_from_its_stop_when_resumed_in_the_console() {
    let server = moa_e2e_tests::recovery::server();
    stop_then_go_on(
        |c| {
            second_strawberry(c);
            c.keys(CTRL_S);
            c.wait_for("stopped by the operator");
            let _ = c.quit();
        },
        server,
        0.999,
    );
}

#[test]
fn a_run_stopped_in_its_repair_prompt_goes_on_at_the_failed_step_when_resumed() {
    let server = moa_e2e_tests::recovery::server();
    stop_then_go_on(
        |c| {
            // No banana: its step fails for good; the round's proxy answer is
            // confirmed, and the repair is offered.
            c.wait_for("repair round 1: confirm the experts' answers");
            c.keys(ENTER);
            // The repair prompt's own key line: the confirmation's title
            // names the round too.
            c.wait_for("k keep it and go on");
            c.keys("s");
            c.wait_for("stopped by the operator");
            let _ = c.quit();
        },
        server,
        1.0,
    );
}

/// From the sessions browser (`moa-console` alone): a session whose run was
/// stopped in a repair prompt (headless, its answers file said stop) is
/// resumed with `r`; the operator is told what the run did, goes on with `c`,
/// keeps the repair, and the run ends without a strawberry done twice.
#[test]
fn a_stopped_run_goes_on_from_the_sessions_browser() {
    let server = moa_e2e_tests::recovery::server();
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let session = moa_e2e_tests::recovery::session(dir.path(), &server.url, 1.0);
    // The default store, which the browser lists.
    let text = std::fs::read_to_string(&session).unwrap();
    let text = text
        .replacen("store = \"sessions.sqlite\"\n", "", 1)
        .replacen(
            "rate_hz = 50.0,",
            "rate_hz = 50.0, command_log = \"motors.jsonl\", world_file = \"table.json\",",
            1,
        );
    assert!(!text.contains("store ="), "the fixture names its store");
    std::fs::write(&session, text).unwrap();
    stop_headless_in_the_repair_prompt(dir.path(), &session, Some(&dir.path().join("data")));
    let mut c = Console::start(dir.path(), &[]);
    c.wait_for("r resume");
    c.keys("r");
    // The prompt is drawn top to bottom: its key line comes last.
    c.wait_for("the run did not end");
    let s = c.wait_for("c go on");
    assert!(
        s.contains("in PutOneBananaInBlender") || s.contains("after "),
        "{s}"
    );
    c.keys("c");
    let s = c.wait_for("k keep it and go on");
    assert!(!s.contains("accept the tree?"), "{s}");
    c.keys("k");
    c.wait_for("run ended: SUCCESS");
    let s = c.quit();
    assert!(s.contains("EXIT=0"), "{s}");
    assert_eq!(
        moa_e2e_tests::strawberries_put(dir.path()),
        2,
        "two strawberries in all, none twice"
    );
}

/// Runs `session` headless in `dir` (the data dir `data` where given) with
/// answers that say stop in the repair prompt: it exits 130.
fn stop_headless_in_the_repair_prompt(dir: &Path, session: &Path, data: Option<&Path>) {
    std::fs::write(
        dir.join("stop.toml"),
        "[answers]\ncup = \"the tall glass\"\n[recovery]\ndecision = \"stop\"\n",
    )
    .unwrap();
    let mut run = moa_e2e_tests::console_in(dir);
    if let Some(data) = data {
        run.env("XDG_DATA_HOME", data);
    }
    let first = run
        .args([
            "run",
            &session.display().to_string(),
            "--json",
            "--no-record",
        ])
        .args(["--instruction", "Make a smoothie", "--answers", "stop.toml"])
        .output()
        .unwrap();
    assert_eq!(
        first.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
}

/// A session whose run was stopped in its repair prompt, headless (its
/// answers file said stop, after two strawberries), in `dir`'s own store; its
/// config and id.
fn stopped_in_a_repair_prompt(dir: &Path, url: &str) -> (PathBuf, String) {
    let session = moa_e2e_tests::recovery::session(dir, url, 1.0);
    let text = std::fs::read_to_string(&session).unwrap().replacen(
        "rate_hz = 50.0,",
        "rate_hz = 50.0, command_log = \"motors.jsonl\", world_file = \"table.json\",",
        1,
    );
    std::fs::write(&session, text).unwrap();
    stop_headless_in_the_repair_prompt(dir, &session, None);
    assert_eq!(moa_e2e_tests::strawberries_put(dir), 2);
    let (store, id) = only_session(dir);
    assert!(store.execution_interrupted(&id).unwrap());
    (session, id)
}

/// `run SESSION --resume ID` in the console, as fast as the robot goes.
fn resumed_in_the_console(dir: &Path, session: &Path, id: &str) -> Console {
    let cfg = session.display().to_string();
    let args = [
        "run",
        &cfg,
        "--resume",
        id,
        "--time-scale",
        "0",
        "--speed",
        "max",
    ];
    Console::start(dir, &args)
}

/// The session's RUN_STARTED events: whether each goes on with a stopped run.
fn runs_started(store: &Store, id: &str) -> Vec<bool> {
    exec_events(store, id)
        .into_iter()
        .filter_map(|e| match e {
            Event::Exec(s) => match s.event {
                moa_console::exec::ExecEvent::RunStarted { continues, .. } => {
                    Some(continues.is_some())
                }
                _ => None,
            },
            _ => None,
        })
        .collect()
}

/// `r` in the resume prompt: the tree runs again from its first step (two
/// more strawberries in the motors' log, as a fresh run puts them), on the
/// operator's word, without the tree being accepted again.
#[test]
fn a_stopped_run_restarts_from_its_first_step_with_r_in_the_console() {
    let server = moa_e2e_tests::recovery::server();
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let (session, id) = stopped_in_a_repair_prompt(dir.path(), &server.url);
    let mut c = resumed_in_the_console(dir.path(), &session, &id);
    // The prompt is drawn top to bottom: its key line comes last.
    c.wait_for("the run did not end");
    let s = c.wait_for("r restart");
    assert!(s.contains("r restart"), "{s}");
    c.keys("r");
    // Run again, it meets the missing banana again: its repair is kept.
    let t0 = Instant::now();
    loop {
        let s = c.text();
        // The repair prompt's key line (a round's confirmation and the
        // dialogue name the round too).
        if s.contains("k keep it and go on") {
            break;
        }
        if s.contains("confirm the experts' answers") {
            c.keys(ENTER);
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no repair prompt; the screen:\n{s}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(!c.text().contains("accept the tree?"));
    c.keys("k");
    c.wait_for("run ended: SUCCESS");
    let s = c.quit();
    assert!(s.contains("EXIT=0"), "{s}");
    assert_eq!(
        moa_e2e_tests::strawberries_put(dir.path()),
        4,
        "two strawberries before the stop, two more from the first step"
    );
    let (store, _) = only_session(dir.path());
    assert_eq!(runs_started(&store, &id), [false, false], "a fresh run");
    assert_eq!(store.session(&id).unwrap().status, "executed");
}

/// `n` in the resume prompt: nothing moves, the console exits 5 saying the
/// run was left as it was, and the session stays resumable: a later resume
/// asks again.
#[test]
fn a_stopped_run_left_with_n_in_the_console_stays_resumable() {
    let server = moa_e2e_tests::recovery::server();
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let (session, id) = stopped_in_a_repair_prompt(dir.path(), &server.url);
    let motors = std::fs::read(dir.path().join("motors.jsonl")).unwrap();
    let mut c = resumed_in_the_console(dir.path(), &session, &id);
    // The prompt is drawn top to bottom: its key line comes last.
    c.wait_for("the run did not end");
    let s = c.wait_for("n leave");
    assert!(s.contains("n leave"), "{s}");
    c.keys("n");
    c.wait_for("was left as it was");
    let s = c.quit();
    assert!(s.contains("EXIT=5"), "{s}");
    assert!(c.child.wait().is_ok());
    assert_eq!(
        std::fs::read(dir.path().join("motors.jsonl")).unwrap(),
        motors,
        "the robot was not driven"
    );
    let (store, _) = only_session(dir.path());
    assert_eq!(runs_started(&store, &id), [false], "no run started");
    assert_eq!(store.session(&id).unwrap().status, "stopped");
    assert!(store.execution_interrupted(&id).unwrap());
    drop(store);
    // Resumed again, it is asked again.
    let mut c = resumed_in_the_console(dir.path(), &session, &id);
    // The prompt is drawn top to bottom: its key line comes last.
    c.wait_for("the run did not end");
    let s = c.wait_for("c go on");
    assert!(s.contains("c go on"), "{s}");
    c.keys("n");
    c.wait_for("was left as it was");
    let s = c.quit();
    assert!(s.contains("EXIT=5"), "{s}");
}

/// `replay FILE.btlog` of a run BT.CPP's own FileLogger2 recorded
/// (behaviortreepy), on the watch screen at 80×24 NO_COLOR: a step to
/// transition k shows, node by node, the statuses the log recorded by then
/// (IDLE nodes what they were last), and a step back the ones before.
#[test]
fn a_btcpp_log_replays_on_the_watch_screen_step_by_step() {
    let Some(py) = moa_e2e_tests::reference_python() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let btlog = dir.path().join("ref.btlog");
    let xml = r#"<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="seq">
      <Script code="count := 2"/>
      <SubTree ID="Go"/>
      <Fallback><C0/><A1 name="grab"/></Fallback>
      <Inverter><AlwaysFailure/></Inverter>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="Go">
    <RetryUntilSuccessful num_attempts="3"><A0/></RetryUntilSuccessful>
  </BehaviorTree>
</root>"#;
    let request = serde_json::json!({
        "actions": moa_e2e_tests::ACTIONS, "conditions": moa_e2e_tests::CONDITIONS,
        "xml": xml, "ticks": 30,
        "scripts": {"5": ["R", "F", "R", "S"], "7": ["F"], "8": ["R", "R", "S"]},
        "btlog": btlog, "db3": dir.path().join("ref.db3"),
    });
    #[derive(serde::Deserialize)]
    struct Recorded {
        transitions: Vec<(u32, u8)>,
    }
    let theirs: Recorded = moa_e2e_tests::run_driver(&py, "btcpp/log_driver.py", &request);
    let n = theirs.transitions.len();
    let mut c = Console::start(dir.path(), &["replay", "ref.btlog"]);
    c.wait_for(&format!("transition 0 of {n},"));
    // Each node's line by its label, in uid order.
    let labels = [
        "seq (Sequence)",
        "■ Script",
        "▣ Go",
        "RetryUntilSuccessful",
        "■ A0",
        "Fallback",
        "◆ C0",
        "grab (A1)",
        "Inverter",
        "AlwaysFailure",
    ];
    let check = |c: &Console, k: usize| {
        let screen = c.wait_for(&format!("transition {k} of {n},"));
        let (mut now, mut last) = ([0u8; 11], [0u8; 11]);
        for &(uid, s) in &theirs.transitions[..k] {
            now[uid as usize] = s;
            if s != 0 {
                last[uid as usize] = s;
            }
        }
        for (i, label) in labels.iter().enumerate() {
            let uid = i + 1;
            let line = screen
                .lines()
                .find(|l| l.contains(label))
                .unwrap_or_else(|| panic!("no line for {label}:\n{screen}"));
            let (mark, words) = match (now[uid], last[uid]) {
                (1, _) => ('●', "● RUNNING".to_string()),
                (2, _) => ('✔', "✔ SUCCESS".into()),
                (3, _) => ('✘', "✘ FAILURE".into()),
                (0, 0) => (' ', String::new()),
                (0, l) => (
                    ' ',
                    format!(
                        "(last time: {})",
                        ["", "RUNNING", "SUCCESS", "FAILURE"][l as usize]
                    ),
                ),
                (s, _) => panic!("status {s}"),
            };
            let first = line.chars().nth(1).unwrap_or(' ');
            assert_eq!(first, mark, "uid {uid} at {k}: {line}\n{screen}");
            assert!(
                line.contains(&words),
                "uid {uid} at {k}: `{words}`: {line}\n{screen}"
            );
            if words.is_empty() {
                assert!(
                    !line.contains("RUNNING") && !line.contains("last time"),
                    "{line}"
                );
            }
        }
    };
    let k = n / 2;
    for _ in 0..k {
        c.keys("\x1b[C");
    }
    check(&c, k);
    c.keys("\x1b[D");
    check(&c, k - 1);
    c.keys("\x1b[F"); // End
    check(&c, n);
    let text = c.quit();
    assert!(text.contains("EXIT=0"), "{text}");
}
