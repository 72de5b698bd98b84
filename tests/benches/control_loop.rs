//! Control-loop period jitter (p50/p99/max) of `exec` at 50 Hz in real time on
//! sim-aloha, and the host's overhead per plugin call (worker-thread round trip)
//! next to the same call made directly on the plugin's Rust type.
//!
//! `make bench-exec` (MOA_BENCH_SECONDS sets the real-time run, default 60).

use moa_console::exec::{Executor, SessionConfig, StopHandle};
use moa_console::plugins::{load_dirs, Worker};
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
        .unwrap_or(60.0);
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

    // Jitter: the loop paced by the wall clock for `seconds`.
    let mut config = SessionConfig::parse(SESSION, "bench.toml").unwrap();
    config.plugin_dirs = vec![dir];
    let doc = moa_console::bt::parse_document(TREE, "bench.xml").unwrap();
    let mut ex = Executor::prepare(&doc, &config, &registry, 0, 1.0).unwrap();
    let stop = StopHandle::new();
    {
        let stop = stop.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_secs_f64(seconds));
            stop.stop();
        });
    }
    let summary = ex.run(&registry, &stop, &mut |_| {}).unwrap();
    let s = &summary.loop_stats;
    println!(
        "control loop, {seconds} s at 50 Hz in real time: {} periods, {:.3} Hz; jitter p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        s.periods, s.rate_hz, s.jitter_p50_ms, s.jitter_p99_ms, s.jitter_max_ms
    );
}
