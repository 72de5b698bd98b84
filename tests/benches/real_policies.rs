//! The real policy backends, measured: (1) an openpi round trip from our client
//! next to openpi-client's own `WebsocketClientPolicy`, same server, same ALOHA
//! observation, one run; (2) a Diffusion Policy chunk on this machine's CPU by
//! denoising steps (the committed fixture); (3) control-loop jitter at 50 Hz on
//! sim-aloha with a policy that thinks 60 ms per chunk, prefetch off and on.
//!
//! `make bench-policies` (MOA_BENCH_SECONDS sets each real-time row, default 10).

use moa_e2e_tests::{exec_scaled, plugin_file, target_dir};
use moa_plugin_policy_openpi::{client::Client, wire};
use rmpv::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn python() -> String {
    std::env::var("MOA_BTCPP_PYTHON").expect("MOA_BTCPP_PYTHON: the reference venv's python")
}

const SERVER: &str = r#"
import sys
import numpy as np
from openpi_server.websocket_policy_server import WebsocketPolicyServer
class Zeros:
    def infer(self, obs):
        return {"actions": np.zeros((50, 14), dtype=np.float64)}
    def reset(self):
        pass
WebsocketPolicyServer(Zeros(), host="127.0.0.1", port=int(sys.argv[1])).serve_forever()
"#;

const PY_CLIENT: &str = r#"
import sys, time, json
import numpy as np
from openpi_client.websocket_client_policy import WebsocketClientPolicy
port, n = int(sys.argv[1]), int(sys.argv[2])
img = (np.arange(3 * 224 * 224) % 251).astype(np.uint8).reshape(3, 224, 224)
obs = {"state": np.linspace(-1, 1, 14), "images": {c: img for c in ["cam_high", "cam_left_wrist", "cam_right_wrist"]}, "prompt": "put one strawberry in the blender"}
p = WebsocketClientPolicy(host="127.0.0.1", port=port)
for _ in range(5):
    p.infer(obs)
times = []
for _ in range(n):
    t0 = time.perf_counter()
    p.infer(obs)
    times.append((time.perf_counter() - t0) * 1e3)
print(json.dumps(times))
"#;

struct Kill(Child);
impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn openpi_round_trip(n: usize) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("server.py"), SERVER).unwrap();
    std::fs::write(dir.path().join("client.py"), PY_CLIENT).unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let _server = Kill(
        Command::new(python())
            .arg(dir.path().join("server.py"))
            .arg(port.to_string())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let t0 = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(t0.elapsed() < Duration::from_secs(30));
        std::thread::sleep(Duration::from_millis(50));
    }
    // The same observation as the Python client's.
    let img: Vec<u8> = (0..3 * 224 * 224).map(|i| (i % 251) as u8).collect();
    let state: Vec<f64> = (0..14).map(|i| -1.0 + 2.0 * i as f64 / 13.0).collect();
    let images = ["cam_high", "cam_left_wrist", "cam_right_wrist"]
        .iter()
        .map(|c| {
            (
                Value::from(*c),
                wire::ndarray(wire::Dtype::U8, &[3, 224, 224], img.clone()),
            )
        })
        .collect();
    let obs = Value::Map(vec![
        (Value::from("state"), wire::f64_array(&state)),
        (Value::from("images"), Value::Map(images)),
        (
            Value::from("prompt"),
            Value::from("put one strawberry in the blender"),
        ),
    ]);
    let mut client = Client::new(
        &format!("ws://127.0.0.1:{port}"),
        None,
        Duration::from_secs(10),
    )
    .unwrap();
    client.connect().unwrap();
    for _ in 0..5 {
        client.infer(&obs).unwrap();
    }
    let mut ours: Vec<f64> = (0..n)
        .map(|_| {
            let t = Instant::now();
            client.infer(&obs).unwrap();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    client.close();
    let out = Command::new(python())
        .arg(dir.path().join("client.py"))
        .arg(port.to_string())
        .arg(n.to_string())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut theirs: Vec<f64> = serde_json::from_slice(&out.stdout).unwrap();
    println!("openpi round trip, 3 × [3,224,224] uint8 + state + prompt, {n} requests, loopback:");
    println!("| client | median | p90 |");
    println!("|---|---:|---:|");
    for (name, v) in [
        ("openpi_client.WebsocketClientPolicy (Python)", &mut theirs),
        ("policy-openpi (Rust)", &mut ours),
    ] {
        println!(
            "| {name} | {:.3} ms | {:.3} ms |",
            quantile(v, 0.5),
            quantile(v, 0.9)
        );
    }
}

/// One `step` of the release policy-torch plugin through the host (worker
/// thread, ABI), as an action node asks it.
fn dp_latency() {
    let dir = release_plugins(&["moa-plugin-policy-torch"]);
    let registry = moa_console::plugins::load_dirs(&[dir]);
    if let Some(f) = registry.failures.first() {
        panic!("{}: {}", f.path.display(), f.reason);
    }
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("../plugins/policy-torch/fixture");
    let robot = moa_plugin_api::testing::aloha();
    let budget = Duration::from_secs(60);
    println!("\nDiffusion Policy chunk (fixture, 358k parameters, horizon 16, 8 rows executed), one `step` through the host, DDIM, 2 threads, by denoising steps:");
    println!("| steps | median | p90 |");
    println!("|---:|---:|---:|");
    for steps in [1usize, 5, 10, 20, 50, 100] {
        let config = format!(
            r#"{{"model": {:?}, "checkpoint": {:?}, "inference_steps": {steps}, "threads": 2}}"#,
            fixture.join("dp_fixture.pt").display().to_string(),
            fixture.join("dp_fixture.json").display().to_string()
        );
        let setup = moa_plugin_api::testing::setup("dp", &config);
        let mut w = registry.new_policy("policy-torch", setup, budget).unwrap();
        let request = moa_plugin_api::testing::action_request("Think", &robot);
        w.call("start", budget, move |p| p.start(request))
            .unwrap()
            .unwrap();
        let mut times: Vec<f64> = (0..25u64)
            .map(|k| {
                let step = moa_plugin_api::testing::step_request(
                    moa_plugin_api::testing::observation(&robot),
                    k,
                );
                let t = Instant::now();
                w.call("step", budget, move |p| p.step(&step))
                    .unwrap()
                    .unwrap();
                t.elapsed().as_secs_f64() * 1e3
            })
            .skip(5)
            .collect();
        println!(
            "| {steps} | {:.2} ms | {:.2} ms |",
            quantile(&mut times, 0.5),
            quantile(&mut times, 0.9)
        );
    }
}

fn release_plugins(plugins: &[&str]) -> PathBuf {
    let dir = tempfile::tempdir().unwrap().keep();
    for p in plugins {
        let lib = target_dir().join("release").join(plugin_file(p));
        assert!(
            lib.exists(),
            "{} is missing: make bench-policies builds it",
            lib.display()
        );
        std::fs::copy(&lib, dir.join(lib.file_name().unwrap())).unwrap();
    }
    dir
}

fn jitter(seconds: f64) {
    let dir = release_plugins(&["moa-plugin-sim-aloha", "moa-plugin-fixture"]);
    let tree = r#"<root BTCPP_format="4" main_tree_to_execute="T">
  <BehaviorTree ID="T"><Action ID="Think" name="think"/></BehaviorTree>
  <TreeNodesModel><Action ID="Think"/></TreeNodesModel>
</root>"#;
    println!("\nControl loop at 50 Hz, sim-aloha, a policy thinking 60 ms per 25-row chunk, {seconds} s each:");
    println!(
        "| prefetch | cameras | periods | jitter p50 | p99 | max | held periods | watchdog holds |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|");
    // The last row is the floor: the same loop with a policy that answers at once.
    for (prefetch, (w, h), think) in [
        (0u32, (640, 480), 60),
        (10, (640, 480), 60),
        (10, (64, 48), 60),
        (10, (640, 480), 0),
    ] {
        let chunks = (seconds * 50.0 / if prefetch == 0 { 25.0 } else { 15.0 }).ceil() as u32;
        let config = format!(
            r#"
default_policy = "p"
[robot]
plugin = "sim-aloha"
config = {{ resolution = [{w}, {h}] }}
[policies.p]
plugin = "fixture"
config = {{ think_ms = {think}, horizon = 25, steps = {chunks} }}
[exec]
budget_s = {seconds}
prefetch_rows = {prefetch}
"#
        );
        let run = exec_scaled(&dir, tree, &config, 0, 1.0).unwrap();
        let s = &run.summary.loop_stats;
        let held = run.of("ACTION_ENDED")[0]["held"].as_u64().unwrap();
        println!(
            "| {} | {w}×{h} | {think} ms | {} | {:.3} ms | {:.3} ms | {:.3} ms | {held} | {} |",
            if prefetch == 0 {
                "off (ask when needed, wait)".to_string()
            } else {
                format!("{prefetch} rows ahead")
            },
            s.periods,
            s.jitter_p50_ms,
            s.jitter_p99_ms,
            s.jitter_max_ms,
            s.watchdog_holds
        );
    }
}

fn main() {
    let seconds: f64 = std::env::var("MOA_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10.0);
    let only = std::env::var("MOA_BENCH_ONLY").unwrap_or_default();
    if only.is_empty() || only == "openpi" {
        openpi_round_trip(200);
    }
    if only.is_empty() || only == "dp" {
        dp_latency();
    }
    if only.is_empty() || only == "jitter" {
        jitter(seconds);
    }
}
