//! policy-openpi against openpi's own server module (PyPI openpi-server 0.1.0)
//! serving a test policy that checks what it receives (ALOHA state f64[14],
//! three uint8 [3, 224, 224] cameras, the prompt) and answers a chunk made from
//! the state. Then servers that answer late, raise, or die mid-node: the node
//! fails with the reason, no late reply is applied, the robot holds.

use moa_e2e_tests::{exec_in, plugin_dir};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const POLICY: &str = r#"
import os, sys, time
import numpy as np
from openpi_server.websocket_policy_server import WebsocketPolicyServer

mode, port = sys.argv[1], int(sys.argv[2])

class TestPolicy:
    calls = 0
    def infer(self, obs):
        TestPolicy.calls += 1
        state = obs["state"]
        assert state.dtype == np.float64 and state.shape == (14,), (state.dtype, state.shape)
        assert sorted(obs["images"]) == ["cam_high", "cam_left_wrist", "cam_right_wrist"], list(obs["images"])
        for name, img in obs["images"].items():
            assert img.dtype == np.uint8 and img.shape == (3, 224, 224), (name, img.dtype, img.shape)
        assert obs["prompt"] == "wave hello", obs["prompt"]
        if TestPolicy.calls == 2:
            if mode == "late":
                time.sleep(3)
            elif mode == "raise":
                raise ValueError("the test policy refuses")
            elif mode == "die":
                os._exit(3)
        rows = np.arange(1, 11)[:, None] * 0.001
        return {"actions": (state[None, :] + rows).astype(np.float32)}

    def reset(self):
        pass

WebsocketPolicyServer(TestPolicy(), host="127.0.0.1", port=port, metadata={"reset_pose": [0, -1.5, 1.5, 0, 0, 0]}).serve_forever()
"#;

struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn python() -> String {
    std::env::var("MOA_BTCPP_PYTHON")
        .expect("MOA_BTCPP_PYTHON: the reference venv's python (make test sets it)")
}

/// Starts the server on a free port and waits for /healthz.
fn serve(dir: &Path, mode: &str) -> (Server, u16) {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    (serve_on(dir, mode, port), port)
}

/// Starts the server on `port` and waits until it accepts connections.
fn serve_on(dir: &Path, mode: &str, port: u16) -> Server {
    let script = dir.join("policy_server.py");
    std::fs::write(&script, POLICY).unwrap();
    let child = Command::new(python())
        .arg(&script)
        .arg(mode)
        .arg(port.to_string())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("python");
    let server = Server(child);
    let t0 = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the openpi server did not start"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    server
}

const TREE: &str = r#"<root BTCPP_format="4" main_tree_to_execute="T">
  <BehaviorTree ID="T">
    <Action ID="Wave" name="wave"/>
  </BehaviorTree>
  <TreeNodesModel><Action ID="Wave"/></TreeNodesModel>
</root>"#;

fn session(port: u16, log: &Path) -> String {
    format!(
        r#"
default_policy = "pi"
[robot]
plugin = "sim-aloha"
config = {{ world = "openpi-{port}", command_log = {:?} }}
[policies.pi]
plugin = "policy-openpi"
config = {{ url = "ws://127.0.0.1:{port}", timeout_s = 1.0, reconnects = 1, backoff_s = 0.1 }}
[actions.Wave]
instruction = "wave hello"
budget_s = 0.5
[exec]
prefetch_rows = 4
"#,
        log.display().to_string()
    )
}

fn log_lines(log: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn the_real_openpi_server_drives_sim_aloha_with_its_chunks() {
    let dir = plugin_dir(&["sim-aloha", "policy-openpi"]);
    let (_server, port) = serve(dir.path(), "ok");
    let log = dir.path().join("ok.jsonl");
    let run = exec_in(dir.path(), TREE, &session(port, &log), 0).unwrap();
    assert_eq!(
        run.summary.status.as_str(),
        "SUCCESS",
        "{:#?}",
        run.of("PLUGIN_FAULT")
    );
    assert!(run.of("PLUGIN_FAULT").is_empty());
    let ended = &run.of("ACTION_ENDED")[0];
    assert_eq!(ended["end"], "budget");
    // Every row sent is the server's: the state it was sent plus 0.001·(row + 1),
    // rows 4.. of each chunk after the first (asked 4 rows ahead).
    let rows: Vec<Vec<f64>> = log_lines(&log)
        .iter()
        .filter_map(|l| {
            l["command"]
                .as_array()
                .map(|r| r.iter().map(|v| v.as_f64().unwrap()).collect())
        })
        .collect();
    assert_eq!(rows.len(), 25, "0.5 s at 50 Hz");
    // sim-aloha declares its limits, and with no platform spec they bound the
    // targets: the open grippers (1.0, their maximum) stay at 1.0.
    let home = moa_plugin_sim_aloha::HOME;
    let bounds = moa_plugin_api::aloha_joint_bounds();
    for j in 0..14 {
        let want = (home[j] as f32 as f64 + 0.001).min(bounds[j].max);
        assert!(
            (rows[0][j] - want).abs() < 1e-6,
            "joint {j}: {}",
            rows[0][j]
        );
    }
}

fn fault_of(mode: &str) -> (String, Vec<serde_json::Value>, moa_e2e_tests::ExecRun) {
    let dir = plugin_dir(&["sim-aloha", "policy-openpi"]);
    let (_server, port) = serve(dir.path(), mode);
    let log = dir.path().join(format!("{mode}.jsonl"));
    let run = exec_in(dir.path(), TREE, &session(port, &log), 0).unwrap();
    assert_eq!(run.summary.status.as_str(), "FAILURE");
    let faults = run.of("PLUGIN_FAULT");
    let fault = faults[0]["error"].as_str().unwrap().to_string();
    (fault, log_lines(&log), run)
}

#[test]
fn a_late_reply_drops_the_connection_and_is_never_applied() {
    let (fault, log, run) = fault_of("late");
    assert!(
        fault.contains("no reply within 1s; the connection was dropped"),
        "{fault}"
    );
    assert_eq!(run.of("ACTION_ENDED")[0]["end"], "fault");
    // The first chunk's rows only (10 rows: 4 ahead of its end the second was
    // asked, and never came), then the robot was told to hold.
    let commands = log.iter().filter(|l| l.get("command").is_some()).count();
    assert_eq!(commands, 10, "{log:?}");
    assert_eq!(log.last().unwrap()["safe_stop"], true, "{log:?}");
}

#[test]
fn a_server_that_raises_is_shown_by_its_traceback_line() {
    let (fault, log, _) = fault_of("raise");
    assert!(
        fault.contains("the server failed: ValueError: the test policy refuses"),
        "{fault}"
    );
    assert_eq!(log.last().unwrap()["safe_stop"], true);
}

#[test]
fn a_server_that_dies_mid_node_fails_it_and_the_robot_holds() {
    let (fault, log, _) = fault_of("die");
    assert!(
        fault.starts_with("policy 'pi' step: backend error: openpi server ws://127.0.0.1:"),
        "{fault}"
    );
    assert!(
        fault.contains("reconnects failed") || fault.contains("closed") || fault.contains("broke"),
        "{fault}"
    );
    assert_eq!(log.last().unwrap()["safe_stop"], true);
}

/// The smoothie on sim-aloha with the lid closed by π0.5's client (the test
/// server) and the blender switched on by the Diffusion Policy fixture: both
/// drive the arms for their budget; the simulated world does not change under
/// them, so their conditions fail, the retries run out and the staff is told;
/// the other steps run their simulated skills, and the tree completes.
#[test]
fn the_smoothie_runs_with_openpi_on_one_node_and_diffusion_policy_on_another() {
    let dir = plugin_dir(&["sim-aloha", "policy-openpi", "policy-torch"]);
    let (_server, port) = serve(dir.path(), "ok");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let fixture = root.join("plugins/policy-torch/fixture");
    let config = format!(
        r#"
default_policy = "sim"
default_checker = "truth"
[robot]
plugin = "sim-aloha"
config = {{ world = "two-policies-{port}" }}
[policies.sim]
plugin = "sim-aloha"
config = {{ world = "two-policies-{port}" }}
[policies.pi]
plugin = "policy-openpi"
config = {{ url = "ws://127.0.0.1:{port}", timeout_s = 5.0 }}
[policies.dp]
plugin = "policy-torch"
config = {{ model = {:?}, checkpoint = {:?}, inference_steps = 4 }}
[checkers.truth]
plugin = "sim-aloha"
[actions.CloseBlenderLid]
policy = "pi"
instruction = "wave hello"
budget_s = 0.3
[actions.SwitchBlenderOn]
policy = "dp"
budget_s = 0.3
[exec]
platform = {:?}
"#,
        fixture.join("dp_fixture.pt").display().to_string(),
        fixture.join("dp_fixture.json").display().to_string(),
        root.join("examples/platforms/aloha.toml")
            .display()
            .to_string(),
    );
    let tree = std::fs::read_to_string(root.join("examples/trees/smoothie.xml")).unwrap();
    let run = exec_in(dir.path(), &tree, &config, 1).unwrap();
    assert_eq!(run.summary.status.as_str(), "SUCCESS");
    assert!(
        run.of("PLUGIN_FAULT").is_empty(),
        "{:#?}",
        run.of("PLUGIN_FAULT")
    );
    let by = |policy: &str| -> Vec<&serde_json::Value> {
        run.of("ACTION_ENDED")
            .into_iter()
            .filter(|e| e["policy"] == policy)
            .collect()
    };
    for policy in ["pi", "dp"] {
        let ended = by(policy);
        assert_eq!(ended.len(), 3, "{policy}: three attempts");
        assert!(
            ended.iter().all(|e| e["steps"].as_u64().unwrap() >= 14),
            "{policy} drove the arms: {ended:?}"
        );
    }
    let alerts: Vec<&str> = run
        .of("OPERATOR_ALERT")
        .iter()
        .map(|e| e["name"].as_str().unwrap())
        .collect();
    assert!(alerts.len() >= 2, "{alerts:?}");
}

/// A server that goes away and comes back on the same port: the step that finds
/// the connection dead fails (its node would), the next one reconnects with
/// doubling waits and is answered, and the host is told; a server that stays
/// away is given up on after the configured reconnects, in one line.
#[test]
fn a_server_that_comes_back_is_reconnected_to() {
    use moa_plugin_api::testing::{
        action_request, aloha, observation, setup, step_request, FakeHost,
    };
    use moa_plugin_api::Policy;
    let dir = tempfile::tempdir().unwrap();
    let (server, port) = serve(dir.path(), "ok");
    let host = FakeHost::new();
    let config = format!(
        r#"{{"url": "ws://127.0.0.1:{port}", "timeout_s": 2.0, "reconnects": 6, "backoff_s": 0.1}}"#
    );
    let mut pi = moa_plugin_policy_openpi::OpenPi::new(&setup("pi", &config), host.host()).unwrap();
    let robot = aloha();
    let mut request = action_request("Wave", &robot);
    request.instruction = "wave hello".into();
    pi.start(&request).unwrap();
    let step =
        |pi: &mut moa_plugin_policy_openpi::OpenPi| pi.step(&step_request(observation(&robot), 0));
    assert_eq!(step(&mut pi).unwrap().horizon, 10);

    drop(server);
    let e = step(&mut pi).unwrap_err().to_string();
    assert!(
        e.contains(&format!("openpi server ws://127.0.0.1:{port}")),
        "{e}"
    );

    // Back after a moment: the waits (0.1 + 0.2 + 0.4 + … s) outlast its start.
    let back = {
        let dir = dir.path().to_path_buf();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(300));
            serve_on(&dir, "ok", port)
        })
    };
    let chunk = step(&mut pi).unwrap();
    assert_eq!(chunk.horizon, 10);
    let logs = host.recorded.lock().unwrap().logs.clone();
    assert!(
        logs.iter()
            .any(|(_, m)| m.contains("reconnected to the openpi server")),
        "{logs:?}"
    );
    let server = back.join().unwrap();

    // Gone for good: the reconnects are spent, and the line says so.
    drop(server);
    let _ = step(&mut pi);
    let t0 = Instant::now();
    let e = step(&mut pi).unwrap_err().to_string();
    assert!(
        e.contains("the connection is lost and 6 reconnects failed"),
        "{e}"
    );
    assert!(!e.contains('\n'), "{e}");
    // 0.1 + 0.2 + … + 3.2 s of waiting, no more.
    assert!(t0.elapsed() < Duration::from_secs(10), "{:?}", t0.elapsed());
}

/// A server that answers each request twice, written with `websockets` and
/// openpi-client's msgpack (openpi's own server cannot be made to).
const DOUBLE: &str = r#"
import asyncio, sys
import numpy as np
from websockets.asyncio.server import serve
from openpi_client import msgpack_numpy

port = int(sys.argv[1])
packer = msgpack_numpy.Packer()

async def handler(ws):
    await ws.send(packer.pack({}))
    n = 0
    async for msg in ws:
        obs = msgpack_numpy.unpackb(msg)
        n += 1
        rows = np.arange(1, 11)[:, None] * 0.001 * n
        reply = packer.pack({"actions": (obs["state"][None, :] + rows).astype(np.float32)})
        await ws.send(reply)
        await ws.send(reply)

def health(conn, request):
    if request.path == "/healthz":
        return conn.respond(200, "OK\n")

async def main():
    async with serve(handler, "127.0.0.1", port, process_request=health, compression=None):
        await asyncio.Future()

asyncio.run(main())
"#;

/// Two frames per request: the extra one was taken as the answer to the next
/// observation. A frame with no request outstanding drops the connection and
/// fails the node; only the first chunk's rows reached the motors.
#[test]
fn a_frame_nobody_asked_for_drops_the_connection_and_fails_the_node() {
    let dir = plugin_dir(&["sim-aloha", "policy-openpi"]);
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let script = dir.path().join("double.py");
    std::fs::write(&script, DOUBLE).unwrap();
    let _server = Server(
        Command::new(python())
            .arg(&script)
            .arg(port.to_string())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("python"),
    );
    let t0 = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the server did not start"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let log = dir.path().join("double.jsonl");
    let run = exec_in(dir.path(), TREE, &session(port, &log), 0).unwrap();
    assert_eq!(run.summary.status.as_str(), "FAILURE");
    let fault = run.of("PLUGIN_FAULT")[0]["error"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(
        fault.contains("-byte frame with no request outstanding; the connection was dropped"),
        "{fault}"
    );
    let rows: Vec<f64> = log_lines(&log)
        .iter()
        .filter_map(|l| l["command"].as_array().map(|r| r[0].as_f64().unwrap()))
        .collect();
    // Only chunk 1 (n = 1) was played, 0.001·(row + 1) over the waist's home,
    // up to when the next step (asked 4 rows ahead) found the extra frame.
    assert!((5..=10).contains(&rows.len()), "{rows:?}");
    for (i, v) in rows.iter().enumerate() {
        assert!((v - 0.001 * (i + 1) as f64).abs() < 1e-6, "row {i}: {v}");
    }
}
