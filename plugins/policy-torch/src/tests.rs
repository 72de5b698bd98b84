use super::*;
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixture")
        .join(name)
}

/// The committed network sampled here with the committed noise gives the chunk
/// diffusers' own schedulers gave in PyTorch (fixture/make_fixture.py).
#[test]
fn the_fixture_samples_what_pytorch_sampled_for_the_same_noise() {
    let model = Model::load(
        &fixture("dp_fixture.pt"),
        &fixture("dp_fixture.json"),
        crate::DEFAULT_MAX_MODEL_MB,
    )
    .unwrap();
    let reference: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("dp_reference.json")).unwrap())
            .unwrap();
    let states: Vec<Vec<f64>> = serde_json::from_value(reference["states"].clone()).unwrap();
    for case in reference["cases"].as_array().unwrap() {
        let kind: Scheduler = serde_json::from_value(case["scheduler"].clone()).unwrap();
        let steps = case["inference_steps"].as_u64().unwrap() as usize;
        let timesteps: Vec<usize> = serde_json::from_value(case["timesteps"].clone()).unwrap();
        assert_eq!(model.schedule.timesteps(steps), timesteps, "{kind:?}");
        let mut noise: VecDeque<Vec<f32>> = serde_json::from_value(case["noise"].clone()).unwrap();
        let want: Vec<f64> = serde_json::from_value(case["chunk"].clone()).unwrap();
        let got = model
            .sample(&states, kind, steps, &mut || {
                noise.pop_front().expect("noise runs out")
            })
            .unwrap();
        assert!(noise.is_empty(), "{kind:?}: {} draws unused", noise.len());
        assert_eq!(got.len(), want.len());
        let worst = got
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-4, "{kind:?}: off by {worst}");
    }
}

#[test]
fn a_missing_or_wrong_checkpoint_is_refused_in_one_line_at_load() {
    let dir = std::env::temp_dir().join(format!("policy-torch-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let e = Model::load(
        &dir.join("none.pt"),
        &fixture("dp_fixture.json"),
        crate::DEFAULT_MAX_MODEL_MB,
    )
    .err()
    .unwrap();
    assert!(e.ends_with("none.pt: no such file"), "{e}");
    let garbage = dir.join("garbage.pt");
    std::fs::write(&garbage, b"not a model").unwrap();
    let e = Model::load(
        &garbage,
        &fixture("dp_fixture.json"),
        crate::DEFAULT_MAX_MODEL_MB,
    )
    .err()
    .unwrap();
    assert!(e.contains("garbage.pt: not a TorchScript archive"), "{e}");
    assert!(!e.contains('\n'), "{e}");
    // Stats and network disagree on the action size: found by the dry run.
    let mut ck: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("dp_fixture.json")).unwrap())
            .unwrap();
    ck["action_dim"] = 7.into();
    ck["stats"]["action"]["min"] = serde_json::json!(vec![0.0; 7]);
    ck["stats"]["action"]["max"] = serde_json::json!(vec![1.0; 7]);
    let wrong = dir.join("wrong.json");
    std::fs::write(&wrong, ck.to_string()).unwrap();
    let e = Model::load(
        &fixture("dp_fixture.pt"),
        &wrong,
        crate::DEFAULT_MAX_MODEL_MB,
    )
    .err()
    .unwrap();
    assert!(e.contains("dp_fixture.pt: "), "{e}");
    assert!(
        e.ends_with("RuntimeError: Given groups=1, weight of size [32, 14, 5], expected input[1, 7, 16] to have 14 channels, but got 7 channels instead"),
        "{e}"
    );
    assert!(!e.contains('\n'), "{e}");
    ck["n_action_steps"] = 64.into();
    std::fs::write(&wrong, ck.to_string()).unwrap();
    let e = Model::load(
        &fixture("dp_fixture.pt"),
        &wrong,
        crate::DEFAULT_MAX_MODEL_MB,
    )
    .err()
    .unwrap();
    assert!(e.contains("does not fit in horizon 16"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_archive_that_unpacks_past_the_bound_is_refused_before_libtorch_reads_it() {
    let unpacked = crate::check_archive(&fixture("dp_fixture.pt"), 16).unwrap();
    assert!(unpacked > 1 << 10, "{unpacked}");
    let e = Model::load(&fixture("dp_fixture.pt"), &fixture("dp_fixture.json"), 0)
        .err()
        .unwrap();
    assert!(
        e.contains("dp_fixture.pt: the archive unpacks to ") && e.contains("over max_model_mb = 0"),
        "{e}"
    );
}

/// Through the exported module: two chunks of the 8 executed rows drive the
/// fake robot; the same seed takes it to the same place, another seed elsewhere.
#[test]
fn the_harness_runs_the_policy_and_a_seed_repeats_it() {
    use moa_plugin_api::testing::{self, FakeRobot, Harness};
    let h = Harness::new(crate::root_module());
    let config = format!(
        r#"{{"model": {:?}, "checkpoint": {:?}, "inference_steps": 4}}"#,
        fixture("dp_fixture.pt").display().to_string(),
        fixture("dp_fixture.json").display().to_string()
    );
    let end = |seed: u64| {
        let mut setup = testing::setup("dp", &config);
        setup.seed = seed;
        let mut policy = h.policy(setup).unwrap();
        let mut robot = FakeRobot::new(testing::aloha());
        let request = testing::action_request("Wave", &robot.info);
        let run = h.run_action(&mut policy, request, &mut robot, 16).unwrap();
        assert_eq!((run.steps, run.rows), (2, 16), "{run:?}");
        let q = robot.observe().joints.to_vec();
        assert!(q.iter().all(|v| v.is_finite()));
        q
    };
    assert_eq!(end(3), end(3));
    assert_ne!(end(3), end(4));
}
