//! The template driven as the console drives it: through its exported root
//! module, the console's entry points and panic guard, with the host's chunk
//! rule, on a fake ALOHA (moa-plugin-api's test kit, feature `testing`).

use moa_plugin_api::testing::{self, FakeRobot, Harness};
use moa_plugin_api::{ErrorKind, Verdict};

#[test]
fn the_manifest_names_the_plugin_and_its_kinds() {
    let h = Harness::new(moa_plugin_template::root_module());
    let m = h.manifest().unwrap();
    assert_eq!(m.name.as_str(), "template");
    assert_eq!(m.api_version.as_str(), moa_plugin_api::API_VERSION);
    assert_eq!(m.kinds.len(), 2, "a policy and a checker");
}

#[test]
fn hold_still_holds_for_its_time_then_says_done() {
    let h = Harness::new(moa_plugin_template::root_module());
    let mut policy = h
        .policy(testing::setup("hold", r#"{"hold_s": 0.1}"#))
        .unwrap();
    let mut robot = FakeRobot::new(testing::aloha());
    robot.joints[0] = 0.25;
    let request = testing::action_request("HoldStill", &robot.info);
    let run = h
        .run_action(&mut policy, request, &mut robot, 1000)
        .unwrap();
    // One row per 20 ms period: at 0, 20, …, 100 ms; done at 100 ms.
    assert!(run.done);
    assert_eq!((run.steps, run.rows), (6, 6));
    assert!(robot
        .commands
        .iter()
        .all(|row| row[0] == 0.25 && row.len() == 14));
}

#[test]
fn a_bad_config_is_refused_through_the_guard_in_one_line() {
    let h = Harness::new(moa_plugin_template::root_module());
    let e = h
        .policy(testing::setup("hold", r#"{"hold": 1}"#))
        .err()
        .unwrap();
    assert_eq!(e.kind, ErrorKind::InvalidConfig);
    assert!(e.message.contains("unknown field `hold`"), "{e}");
    // Robots are not provided: the console is told so.
    let e = h.robot(testing::setup("robot", "")).err().unwrap();
    assert_eq!(e.kind, ErrorKind::NotProvided);
}

#[test]
fn the_checker_sees_a_changed_image() {
    let h = Harness::new(moa_plugin_template::root_module());
    let mut checker = h.checker(testing::setup("moved", "")).unwrap();
    let info = testing::aloha();
    let before = testing::observation(&info);
    let mut after = testing::observation(&info);
    after.images[0].data[0] = 255;
    let mut changed = after.clone();
    for b in changed.images[0].data.iter_mut() {
        *b = 0;
    }
    // One pixel of 900k changed: below the threshold.
    let barely = h
        .check(
            &mut checker,
            testing::check_request("IsMoved", before.clone(), after),
        )
        .unwrap();
    assert_eq!(barely.verdict, Verdict::DoesNotHold, "{}", barely.reason);
    let moved = h
        .check(
            &mut checker,
            testing::check_request("IsMoved", before, changed),
        )
        .unwrap();
    assert_eq!(moved.verdict, Verdict::Holds, "{}", moved.reason);
    assert!(moa_plugin_api::rules::condition_succeeds(moved.verdict));
}
