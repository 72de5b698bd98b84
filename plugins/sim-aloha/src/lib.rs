//! sim-aloha: a simulated bimanual tabletop (ALOHA joint order, 50 Hz, three
//! cameras) with the smoothie and cocktail scenes. It provides a robot driver, a
//! simulated-skill policy backend and a ground-truth condition checker.

mod checker;
mod render;
mod robot;
mod skills;
mod world;

pub use checker::GroundTruth;
pub use robot::{SimRobot, HOME};
pub use skills::{SkillPolicy, DEFAULT_SUCCESS};

use moa_plugin_api::{PluginError, Setup};

/// The instance's config table; unknown keys are refused by name.
fn parse_config<T: serde::de::DeserializeOwned>(setup: &Setup) -> Result<T, PluginError> {
    let text = if setup.config_json.trim().is_empty() {
        "{}"
    } else {
        setup.config_json.as_str()
    };
    serde_json::from_str(text)
        .map_err(|e| PluginError::invalid_config(format!("[{}] of sim-aloha: {e}", setup.instance)))
}

moa_plugin_api::export_plugin! {
    name: "sim-aloha",
    description: "simulated bimanual tabletop: robot, skill policies (Table IV rates), ground-truth checker",
    config_example: r#"[robot]
plugin = "sim-aloha"
config = { world = "default", rate_hz = 50.0, fruit = { strawberry = 4, banana = 3, kiwi = 2 } }

[policies.sim]
plugin = "sim-aloha"
config = { horizon = 10, success = { PutOneStrawberryInBlender = 0.3 } }

[checker]
plugin = "sim-aloha"
config = { flip_probability = 0.0, uncertain_probability = 0.0 }"#,
    robot: SimRobot::new,
    policy: SkillPolicy::new,
    checker: GroundTruth::new,
}

#[cfg(test)]
mod tests {
    use super::*;
    use moa_plugin_api::abi_stable::std_types::RVec;
    use moa_plugin_api::testing::FakeHost;
    use moa_plugin_api::{ActionRequest, CheckRequest, Checker, Policy, Robot, Verdict};

    fn setup(world: &str, extra: &str) -> Setup {
        Setup {
            instance: "t".into(),
            config_json: format!("{{\"world\": \"{world}\"{extra}}}").into(),
            seed: 1,
            base_dir: ".".into(),
            run: "unit".into(),
        }
    }

    /// One robot instance drives through a command log at a time: a second
    /// (another session, another console) is refused, and is free once the
    /// first is gone.
    #[test]
    fn a_command_log_is_driven_by_one_robot_at_a_time() {
        let host = FakeHost::new();
        let dir = std::env::temp_dir().join(format!("sim-aloha-claim-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = format!(
            ", \"command_log\": {:?}",
            dir.join("motors.jsonl").display().to_string()
        );
        let first = SimRobot::new(&setup("a", &log), host.host()).unwrap();
        let e = SimRobot::new(&setup("b", &log), host.host()).err().unwrap();
        assert!(
            e.message.contains("the robot is held by process")
                && e.message.contains("one robot instance drives it at a time"),
            "{}",
            e.message
        );
        drop(first);
        assert!(SimRobot::new(&setup("c", &log), host.host()).is_ok());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Two runs in one process, both on the world named "default": each
    /// robot's skills move its own world's fruit.
    #[test]
    fn two_runs_with_the_same_world_name_do_not_share_it() {
        let host = FakeHost::new();
        let of_run = |run: &str, extra: &str| Setup {
            run: run.into(),
            ..setup("default", extra)
        };
        let sure = ", \"success\": {\"PutOneStrawberryInBlender\": 1.0}";
        let mut robot_a = SimRobot::new(&of_run("a", ""), host.host()).unwrap();
        let mut policy_a = SkillPolicy::new(&of_run("a", sure), host.host()).unwrap();
        let mut robot_b = SimRobot::new(&of_run("b", ""), host.host()).unwrap();
        run_skill(&mut robot_a, &mut policy_a, "PutOneStrawberryInBlender");
        let in_blender = |r: &mut SimRobot| -> serde_json::Value {
            let s: serde_json::Value =
                serde_json::from_str(&r.observe().unwrap().sim_state_json).unwrap();
            s["blender"].clone()
        };
        assert_eq!(in_blender(&mut robot_a)["strawberry"], 1);
        assert_eq!(
            in_blender(&mut robot_b)["strawberry"],
            serde_json::Value::Null
        );
        // The world goes with its robot.
        drop(robot_a);
        let e = policy_a.start(&moa_plugin_api::testing::action_request(
            "CloseBlenderLid",
            &robot_b.info().unwrap(),
        ));
        assert!(e
            .unwrap_err()
            .message
            .contains("no sim-aloha world 'default'"));
    }

    /// Runs one skill to its end the way the console does: a chunk, one row per period.
    fn run_skill(robot: &mut SimRobot, policy: &mut SkillPolicy, id: &str) {
        let req = ActionRequest {
            action_id: id.into(),
            node_name: id.into(),
            instruction: "".into(),
            ports: RVec::new(),
            params_json: "{}".into(),
            robot: robot.info().unwrap(),
        };
        policy.start(&req).unwrap();
        let mut rows = 0;
        for _ in 0..1000 {
            let request = moa_plugin_api::testing::step_request(robot.observe().unwrap(), rows);
            let chunk = policy.step(&request).unwrap();
            for i in 0..chunk.horizon as usize {
                robot.command(chunk.row(i)).unwrap();
            }
            rows += chunk.horizon as u64;
            if chunk.done {
                policy.stop().unwrap();
                return;
            }
        }
        panic!("{id} never finished");
    }

    /// Through the exported module and its guard, as the console calls it: the
    /// blender's speed port is checked at start.
    #[test]
    fn the_harness_runs_a_skill_and_refuses_a_speed_the_blender_lacks() {
        use moa_plugin_api::testing::{self, FakeRobot, Harness};
        let h = Harness::new(crate::root_module());
        assert_eq!(h.manifest().unwrap().kinds.len(), 3);
        let _robot = h.robot(setup("harness-speed", "")).unwrap();
        let mut policy = h.policy(setup("harness-speed", "")).unwrap();
        let mut robot = FakeRobot::new(testing::aloha());
        let mut request = testing::action_request("SwitchBlenderOn", &robot.info);
        request.ports = testing::ports(&[("speed", "turbo")]);
        let e = h
            .run_action(&mut policy, request.clone(), &mut robot, 1000)
            .unwrap_err();
        assert!(
            e.contains("the blender has no speed 'turbo' (it has low, medium, high)"),
            "{e}"
        );
        request.ports = testing::ports(&[("speed", "high")]);
        let run = h
            .run_action(&mut policy, request, &mut robot, 1000)
            .unwrap();
        assert!(run.done && run.rows > 50, "{run:?}");
    }

    #[test]
    fn a_successful_pick_moves_a_strawberry_and_the_pixels_show_it() {
        let host = FakeHost::new();
        let mut robot = SimRobot::new(&setup("unit-pick", ""), host.host()).unwrap();
        let info = robot.info().unwrap();
        assert_eq!(info.dof(), 14);
        assert_eq!(info.joint_names[6].as_str(), "left_gripper");
        assert_eq!(info.rate_hz, 50.0);
        let mut policy = SkillPolicy::new(
            &setup(
                "unit-pick",
                ", \"success\": {\"PutOneStrawberryInBlender\": 1.0}",
            ),
            host.host(),
        )
        .unwrap();
        // The checker reads the scene from the observations: it takes no world.
        let checker_setup = Setup {
            run: "unit".into(),
            config_json: "{}".into(),
            ..setup("unit-pick", "")
        };
        let mut checker = GroundTruth::new(&checker_setup, host.host()).unwrap();
        let before = robot.observe().unwrap();
        run_skill(&mut robot, &mut policy, "PutOneStrawberryInBlender");
        let after = robot.observe().unwrap();
        assert!(
            after.timestamp_s > 2.9,
            "the skill took its time: {}",
            after.timestamp_s
        );
        let verdict = checker
            .check(&CheckRequest {
                predicate_id: "IsStrawberryInBlender".into(),
                node_name: "".into(),
                ports: RVec::new(),
                before: before.clone(),
                after: after.clone(),
                action_between: true,
            })
            .unwrap();
        assert_eq!(verdict.verdict, Verdict::Holds, "{}", verdict.reason);
        let (a, b) = (
            before.image("cam_high").unwrap(),
            after.image("cam_high").unwrap(),
        );
        assert!(a.is_consistent() && b.is_consistent());
        assert_ne!(a.data, b.data, "the top camera sees the change");
    }

    #[test]
    fn a_failed_attempt_leaves_the_scene_as_it_was() {
        let host = FakeHost::new();
        let mut robot = SimRobot::new(&setup("unit-miss", ""), host.host()).unwrap();
        let mut policy = SkillPolicy::new(
            &setup("unit-miss", ", \"success\": {\"CloseBlenderLid\": 0.0}"),
            host.host(),
        )
        .unwrap();
        let before = robot.observe().unwrap();
        run_skill(&mut robot, &mut policy, "CloseBlenderLid");
        let after = robot.observe().unwrap();
        assert_eq!(before.sim_state_json, after.sim_state_json);
    }

    #[test]
    fn bad_config_and_unknown_skills_are_named() {
        let host = FakeHost::new();
        let e = SimRobot::new(
            &setup("unit-bad", ", \"fruit\": {\"mango\": 1}"),
            host.host(),
        )
        .err()
        .unwrap();
        assert!(e.message.contains("fruit.mango: unknown fruit"), "{e}");
        let e = SkillPolicy::new(&setup("unit-bad", ", \"horizn\": 3"), host.host())
            .err()
            .unwrap();
        assert!(e.message.contains("unknown field `horizn`"), "{e}");
        let mut robot = SimRobot::new(&setup("unit-bad", ""), host.host()).unwrap();
        let mut policy = SkillPolicy::new(&setup("unit-bad", ""), host.host()).unwrap();
        let req = ActionRequest {
            action_id: "FlyAway".into(),
            node_name: "".into(),
            instruction: "".into(),
            ports: RVec::new(),
            params_json: "{}".into(),
            robot: robot.info().unwrap(),
        };
        let e = policy.start(&req).unwrap_err();
        assert!(e.message.contains("no skill for 'FlyAway'"), "{e}");
        assert!(robot.command(&[0.0; 3]).is_err());
    }
}
