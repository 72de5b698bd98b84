//! The smoothie tabletop on the rig (scenes/smoothie.xml), its state checker
//! and the scripted policy: the scene as its MJCF builds it, every condition
//! read from the simulated state (a state set by hand holds; one just
//! outside does not), every skill doing its work on a noiseless table,
//! gym-aloha's two tasks by their own success, attempts that fail for
//! physical reasons once there is noise, and the arms' kinematics against
//! MuJoCo's.

use moa_plugin_api::abi_stable::std_types::RVec;
use moa_plugin_api::testing::FakeHost;
use moa_plugin_api::{
    ActionRequest, CheckRequest, Checker, ErrorKind, Observation, Policy, Robot, Setup, Verdict,
};
use moa_plugin_mujoco_aloha::kinematics::Arm;
use moa_plugin_mujoco_aloha::tabletop::Scene;
use moa_plugin_mujoco_aloha::{MujocoRobot, ScriptedPolicy, StateChecker};

fn setup(config: &str, seed: u64) -> Setup {
    Setup {
        instance: "t".into(),
        config_json: config.into(),
        seed,
        base_dir: ".".into(),
        run: "tabletop".into(),
    }
}

fn robot(config: &str, seed: u64) -> MujocoRobot {
    MujocoRobot::new(&setup(config, seed), FakeHost::new().host()).unwrap_or_else(|e| panic!("{e}"))
}

fn smoothie(extra: &str) -> MujocoRobot {
    robot(
        &format!(r#"{{"task": "smoothie", "cameras": []{extra}}}"#),
        3,
    )
}

fn scene(o: &Observation) -> Scene {
    Scene::parse(&o.sim_state_json).unwrap()
}

/// The checker's verdict on `id` between two observations.
fn judge(id: &str, before: &Observation, after: &Observation, between: bool) -> (Verdict, String) {
    let mut c = StateChecker::new(&setup("{}", 0), FakeHost::new().host()).unwrap();
    c.supports(id).unwrap();
    let r = c
        .check(&CheckRequest {
            predicate_id: id.into(),
            node_name: id.into(),
            ports: RVec::new(),
            before: before.clone(),
            after: after.clone(),
            action_between: between,
        })
        .unwrap_or_else(|e| panic!("{id}: {e}"));
    (r.verdict, r.reason.to_string())
}

fn holds(id: &str, before: &Observation, after: &Observation) -> bool {
    let (v, reason) = judge(id, before, after, true);
    assert_ne!(v, Verdict::Uncertain, "{id}: {reason}");
    v == Verdict::Holds
}

/// Where a piece rests on the jar's floor (its centre), for a fruit's half height.
fn in_jar(s: &Scene, dx: f64, half: f64) -> [f64; 7] {
    let b = s.blender.as_ref().unwrap();
    let floor = b.jar_center[2] - b.jar_half[2];
    [
        b.jar_center[0] + dx,
        b.jar_center[1],
        floor + half + 0.001,
        1.0,
        0.0,
        0.0,
        0.0,
    ]
}

#[test]
fn the_scene_is_its_mjcfs_with_the_pieces_the_config_asks_for() {
    let mut r = smoothie(r#", "fruit": {"strawberry": 2, "banana": 1, "kiwi": 0}"#);
    r.idle(25).unwrap();
    let s = scene(&r.observe().unwrap());
    let names: Vec<&str> = s.objects.keys().map(|k| k.as_str()).collect();
    assert_eq!(names, ["banana_0", "lid", "strawberry_0", "strawberry_1"]);
    let b = s.blender.as_ref().unwrap();
    // scenes/smoothie.xml: the blender at (0, 0.56), the jar's inside 10.2 cm
    // square from 3.4 cm up to 12.4 cm, the lid seated at 12.5 cm.
    assert_eq!(b.jar_center, [0.0, 0.56, 0.079]);
    assert_eq!(b.jar_half, [0.051, 0.051, 0.045]);
    assert_eq!(b.lid_seat, [0.0, 0.56, 0.125]);
    assert_eq!(b.switch_range, [0.0, 0.04]);
    assert_eq!(b.switch_axis, [0.0, 1.0, 0.0]);
    let c = s.counter.unwrap();
    assert!(
        (c.min[0] + 0.6096).abs() < 1e-4 && (c.max[1] - 0.981).abs() < 1e-4 && c.z.abs() < 1e-9,
        "{c:?}"
    );
    // Every piece rests on the counter, near its slot.
    for (name, p) in &s.objects {
        assert!(s.on_counter(p), "{name} at {p:?}");
    }
    assert!(
        s.reward.is_none() && s.max_reward.is_none(),
        "no reward of gym-aloha's"
    );
    let e = MujocoRobot::new(
        &setup(
            r#"{"task": "smoothie", "cameras": [], "fruit": {"mango": 1}}"#,
            0,
        ),
        FakeHost::new().host(),
    )
    .err()
    .unwrap();
    assert!(
        e.message
            .contains("fruit.mango: no such fruit (the counter has strawberry, banana, kiwi)"),
        "{e}"
    );
    let e = MujocoRobot::new(
        &setup(
            r#"{"task": "smoothie", "cameras": [], "fruit": {"banana": 9}}"#,
            0,
        ),
        FakeHost::new().host(),
    )
    .err()
    .unwrap();
    assert!(
        e.message
            .contains("fruit.banana = 9: the counter has room for 3"),
        "{e}"
    );
    for (config, says) in [
        (
            r#"{"task": "smoothie", "placement_jitter_m": 0.5}"#,
            "placement_jitter_m = 0.5: give 0 to 0.03",
        ),
        (
            r#"{"task": "smoothie", "calibration_rad": -1}"#,
            "calibration_rad = -1: give 0 to 0.1",
        ),
        (
            r#"{"fruit": {"kiwi": 1}}"#,
            "fruit: only the smoothie task has fruit",
        ),
        (
            r#"{"blender_on": true}"#,
            "blender_on: only the smoothie task has a blender",
        ),
    ] {
        let e = MujocoRobot::new(&setup(config, 0), FakeHost::new().host())
            .err()
            .unwrap();
        assert_eq!(e.kind, ErrorKind::InvalidConfig);
        assert!(e.message.contains(says), "{config}: {e}");
    }
}

#[test]
fn the_seed_places_the_pieces_and_the_jitter_bounds_it() {
    let at = |seed: u64| {
        scene(
            &robot(r#"{"task": "smoothie", "cameras": []}"#, seed)
                .observe()
                .unwrap(),
        )
    };
    let (a, b) = (at(5), at(6));
    assert_eq!(a.objects, at(5).objects, "one seed, one table");
    assert_ne!(
        a.objects["kiwi_0"], b.objects["kiwi_0"],
        "another seed, another table"
    );
    for s in [&a, &b] {
        let k = s.objects["kiwi_0"];
        assert!(
            (k[0] - 0.2).abs() <= 0.01 && (k[1] - 0.47).abs() <= 0.01,
            "kiwi_0's slot ±1 cm: {k:?}"
        );
    }
}

/// Is<Fruit>InBlender: after an action, a piece of that fruit more in the
/// jar's inner volume than before; with no action, any.
fn in_blender_reads_the_jar(fruit: &str, half: f64) {
    let id = format!("Is{}{}InBlender", fruit[..1].to_uppercase(), &fruit[1..]);
    let mut r = smoothie("");
    let before = r.observe().unwrap();
    let s = scene(&before);
    r.rig_mut()
        .place(&format!("{fruit}_0"), in_jar(&s, 0.0, half))
        .unwrap();
    r.idle(25).unwrap();
    let one = r.observe().unwrap();
    assert!(scene(&one).in_jar(&scene(&one).objects[&format!("{fruit}_0")]));
    assert!(holds(&id, &before, &one), "a {fruit} put in the jar");
    let (v, reason) = judge(&id, &one, &one, false);
    assert_eq!(
        v,
        Verdict::Holds,
        "with no action between, one is in: {reason}"
    );
    assert!(reason.contains(&format!("1 {fruit}")), "{reason}");
    // Beside the jar on the table, and above its rim: not in.
    let b = s.blender.clone().unwrap();
    r.rig_mut()
        .place(
            &format!("{fruit}_1"),
            [
                b.jar_center[0] + 0.11,
                b.jar_center[1] - 0.12,
                half,
                1.0,
                0.0,
                0.0,
                0.0,
            ],
        )
        .unwrap();
    r.idle(25).unwrap();
    let beside = r.observe().unwrap();
    assert!(
        !holds(&id, &one, &beside),
        "a {fruit} dropped beside the jar"
    );
    r.rig_mut()
        .place(
            &format!("{fruit}_1"),
            [b.jar_center[0], b.jar_center[1], 0.2, 1.0, 0.0, 0.0, 0.0],
        )
        .unwrap();
    let above = r.observe().unwrap();
    assert!(!holds(&id, &one, &above), "a {fruit} held above the jar");
    // Another fruit in the jar is not this one.
    let other = if fruit == "kiwi" { "banana" } else { "kiwi" };
    let mut r = smoothie("");
    let before = r.observe().unwrap();
    r.rig_mut()
        .place(&format!("{other}_0"), in_jar(&s, 0.0, 0.016))
        .unwrap();
    r.idle(25).unwrap();
    assert!(
        !holds(&id, &before, &r.observe().unwrap()),
        "a {other} is no {fruit}"
    );
}

#[test]
fn is_strawberry_in_blender_reads_the_jar() {
    in_blender_reads_the_jar("strawberry", 0.014);
}

#[test]
fn is_banana_in_blender_reads_the_jar() {
    in_blender_reads_the_jar("banana", 0.015);
}

#[test]
fn is_kiwi_in_blender_reads_the_jar() {
    in_blender_reads_the_jar("kiwi", 0.013);
}

/// Is<Fruit>Available: a piece of that fruit on the counter (the table top,
/// not in the jar, not on the floor).
fn available_reads_the_counter(fruit: &str, half: f64) {
    let id = format!("Is{}{}Available", fruit[..1].to_uppercase(), &fruit[1..]);
    let mut r = smoothie(r#", "fruit": {"strawberry": 2, "banana": 2, "kiwi": 2}"#);
    let start = r.observe().unwrap();
    assert!(
        holds(&id, &start, &start),
        "two {fruit} pieces on the counter"
    );
    let s = scene(&start);
    // One into the jar, one onto the floor: none left.
    r.rig_mut()
        .place(&format!("{fruit}_0"), in_jar(&s, 0.02, half))
        .unwrap();
    r.rig_mut()
        .place(&format!("{fruit}_1"), [0.0, 0.1, -0.74, 1.0, 0.0, 0.0, 0.0])
        .unwrap();
    r.idle(25).unwrap();
    let gone = r.observe().unwrap();
    let (v, reason) = judge(&id, &gone, &gone, false);
    assert_eq!(v, Verdict::DoesNotHold, "{reason}");
    assert!(reason.contains(&format!("0 {fruit}")), "{reason}");
    // Back on the table, anywhere on it: available.
    r.rig_mut()
        .place(
            &format!("{fruit}_1"),
            [0.45, 0.85, half + 0.001, 1.0, 0.0, 0.0, 0.0],
        )
        .unwrap();
    r.idle(10).unwrap();
    let back = r.observe().unwrap();
    assert!(holds(&id, &gone, &back));
}

#[test]
fn is_strawberry_available_reads_the_counter() {
    available_reads_the_counter("strawberry", 0.014);
}

#[test]
fn is_banana_available_reads_the_counter() {
    available_reads_the_counter("banana", 0.015);
}

#[test]
fn is_kiwi_available_reads_the_counter() {
    available_reads_the_counter("kiwi", 0.013);
}

/// IsBlenderLidClosed: the lid on the rim, centred within what it overhangs
/// the opening, level; not off to one side, tilted, or on the table.
#[test]
fn is_blender_lid_closed_reads_the_lid() {
    let mut r = smoothie("");
    let start = r.observe().unwrap();
    assert!(
        !holds("IsBlenderLidClosed", &start, &start),
        "the lid lies on the table"
    );
    let seat = scene(&start).blender.unwrap().lid_seat;
    let mut at = |dx: f64, tilt_deg: f64| {
        let h = (tilt_deg.to_radians() / 2.0).sin_cos();
        r.rig_mut()
            .place(
                "lid",
                [seat[0] + dx, seat[1], seat[2] + 0.001, h.1, h.0, 0.0, 0.0],
            )
            .unwrap();
        r.idle(25).unwrap();
        let o = r.observe().unwrap();
        holds("IsBlenderLidClosed", &start, &o)
    };
    assert!(at(0.0, 0.0), "seated");
    assert!(
        at(0.008, 0.0),
        "8 mm off: the plate still covers the opening"
    );
    assert!(!at(0.03, 0.0), "3 cm off to the side, on the rim");
    assert!(!at(0.0, 25.0), "tilted 25° on the rim");
}

/// IsBlenderOn / IsBlenderOff: the switch's travel past three quarters, or
/// within the first quarter.
#[test]
fn is_blender_on_and_off_read_the_switch() {
    let mut r = smoothie("");
    let mut at = |x: f64| {
        r.rig_mut().set_switch(x).unwrap();
        let o = r.observe().unwrap();
        (holds("IsBlenderOn", &o, &o), holds("IsBlenderOff", &o, &o))
    };
    assert_eq!(at(0.0), (false, true), "off at the start of the travel");
    assert_eq!(at(0.04), (true, false), "on at its end");
    assert_eq!(at(0.032), (true, false));
    assert_eq!(at(0.02), (false, false), "half way is neither");
    assert_eq!(at(0.008), (false, true));
    let on = smoothie(r#", "blender_on": true"#).observe().unwrap();
    assert!(holds("IsBlenderOn", &on, &on), "blender_on starts it on");
}

/// Runs one skill to its end as the console does (a chunk, one row per
/// period) and returns the observations before and after.
fn run_skill(
    robot: &mut MujocoRobot,
    policy: &mut ScriptedPolicy,
    id: &str,
) -> Result<(Observation, Observation), String> {
    let req = ActionRequest {
        action_id: id.into(),
        node_name: id.into(),
        instruction: "".into(),
        ports: RVec::new(),
        params_json: "{}".into(),
        robot: robot.info().unwrap(),
    };
    let before = robot.observe().unwrap();
    policy.supports(id).map_err(|e| e.to_string())?;
    policy.start(&req).map_err(|e| e.to_string())?;
    let mut rows = 0;
    for _ in 0..1000 {
        let o = robot.observe().unwrap();
        let chunk = policy
            .step(&moa_plugin_api::testing::step_request(o, rows))
            .map_err(|e| e.message.to_string())?;
        for i in 0..chunk.horizon as usize {
            robot.command(chunk.row(i)).unwrap();
        }
        rows += chunk.horizon as u64;
        if chunk.done {
            policy.stop().unwrap();
            return Ok((before, robot.observe().unwrap()));
        }
    }
    panic!("{id} never finished");
}

fn policy(config: &str, seed: u64) -> ScriptedPolicy {
    ScriptedPolicy::new(&setup(config, seed), FakeHost::new().host())
        .unwrap_or_else(|e| panic!("{e}"))
}

/// With no noise anywhere every skill does its work, in the smoothie's order,
/// each verified by its condition; the arms come home after each.
#[test]
fn every_smoothie_skill_does_its_work_on_a_noiseless_table() {
    let mut r = smoothie("");
    let mut p = policy("{}", 3);
    for (action, condition) in [
        ("PutOneStrawberryInBlender", "IsStrawberryInBlender"),
        ("PutOneBananaInBlender", "IsBananaInBlender"),
        ("PutOneKiwiInBlender", "IsKiwiInBlender"),
        ("PutOneStrawberryInBlender", "IsStrawberryInBlender"),
        ("CloseBlenderLid", "IsBlenderLidClosed"),
        ("SwitchBlenderOn", "IsBlenderOn"),
        ("SwitchBlenderOff", "IsBlenderOff"),
    ] {
        let (before, after) = run_skill(&mut r, &mut p, action).unwrap();
        let (v, reason) = judge(condition, &before, &after, true);
        assert_eq!(v, Verdict::Holds, "{action}: {condition}: {reason}");
        let home = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0];
        for a in [0, 7] {
            for (j, h) in home.iter().enumerate() {
                assert!(
                    (after.joints[a + j] - h).abs() < 0.05,
                    "{action}: the arms are home: {:?}",
                    after.joints
                );
            }
        }
    }
    let s = scene(&r.observe().unwrap());
    assert_eq!(
        (
            s.count_in_jar("strawberry"),
            s.count_in_jar("banana"),
            s.count_in_jar("kiwi")
        ),
        (2, 1, 1)
    );
}

/// gym-aloha's two tasks, their success as the task defines it (the reward
/// reached 4), from gym-aloha's own start for the seed.
#[test]
fn the_gym_aloha_tasks_succeed_by_their_own_definition() {
    for (task, action, condition) in [
        ("transfer_cube", "TransferCube", "IsCubeTransferred"),
        ("insertion", "InsertPeg", "IsPegInserted"),
    ] {
        let mut r = robot(&format!(r#"{{"task": "{task}", "cameras": []}}"#), 0);
        let start = r.observe().unwrap();
        assert!(
            !holds(condition, &start, &start),
            "{task}: not at the start"
        );
        let mut p = policy("{}", 0);
        let (before, after) = run_skill(&mut r, &mut p, action).unwrap();
        let (v, reason) = judge(condition, &before, &after, true);
        assert_eq!(v, Verdict::Holds, "{task}: {reason}");
        assert_eq!(scene(&after).max_reward, Some(4), "{task}");
        // Each task's skill is for its own scene only.
        let e = run_skill(&mut smoothie(""), &mut p, action).unwrap_err();
        assert!(e.contains(&format!("not {task}")), "{e}");
    }
    let s = smoothie("").observe().unwrap();
    let mut c = StateChecker::new(&setup("{}", 0), FakeHost::new().host()).unwrap();
    let e = c
        .check(&CheckRequest {
            predicate_id: "IsCubeTransferred".into(),
            node_name: "".into(),
            ports: RVec::new(),
            before: s.clone(),
            after: s,
            action_between: false,
        })
        .unwrap_err();
    assert!(e.message.contains("IsCubeTransferred is gym-aloha's transfer_cube task's success; the scene is the smoothie task"), "{e}");
}

/// With noise (the policy's aim, the arms' calibration and jitter), attempts
/// fail by themselves, and each verdict is the state's: a kiwi counted in the
/// jar lies in its volume, a failed one lies elsewhere (missed on the
/// counter, dropped beside the jar or onto the floor).
#[test]
fn with_noise_attempts_fail_for_physical_reasons_and_the_verdicts_follow_the_state() {
    let (mut ok, mut failed) = (0, 0);
    let mut missed = Vec::new();
    for seed in 0..8 {
        let mut r = robot(
            r#"{"task": "smoothie", "cameras": [], "calibration_rad": 0.01, "jitter_rad": 0.002}"#,
            seed,
        );
        let mut p = policy(r#"{"aim_noise_m": 0.015}"#, seed);
        let (before, after) = run_skill(&mut r, &mut p, "PutOneKiwiInBlender").unwrap();
        let s = scene(&after);
        let in_jar = s.count_in_jar("kiwi");
        let held = holds("IsKiwiInBlender", &before, &after);
        assert_eq!(held, in_jar == 1, "seed {seed}");
        if held {
            ok += 1;
        } else {
            failed += 1;
            let moved: Vec<String> = s
                .pieces("kiwi")
                .map(|(n, p)| format!("{n} at ({:.3}, {:.3}, {:.3})", p[0], p[1], p[2]))
                .collect();
            missed.push(moved.join(", "));
        }
    }
    assert!(
        ok > 0 && failed > 0,
        "some attempts succeed, some fail: {ok} and {failed}: {missed:?}"
    );
    eprintln!("kiwi with noise: {ok} of 8 in the jar; the others: {missed:?}");
}

#[test]
fn a_skill_with_nothing_to_do_says_so_and_bad_config_is_refused() {
    let mut r = smoothie(r#", "fruit": {"kiwi": 0}"#);
    let mut p = policy("{}", 0);
    let e = run_skill(&mut r, &mut p, "PutOneKiwiInBlender").unwrap_err();
    assert!(
        e.contains("PutOneKiwiInBlender: no kiwi piece on the counter"),
        "{e}"
    );
    let e = run_skill(&mut r, &mut p, "AddCrushedIce").unwrap_err();
    assert!(e.contains("no scripted skill for 'AddCrushedIce'"), "{e}");
    for (config, says) in [
        (r#"{"horizon": 0}"#, "horizon = 0: give 1 to 500 rows"),
        (
            r#"{"aim_noise_m": 0.2}"#,
            "aim_noise_m = 0.2: give 0 to 0.05",
        ),
        (r#"{"aim": 0.01}"#, "unknown field `aim`"),
    ] {
        let e = ScriptedPolicy::new(&setup(config, 0), FakeHost::new().host())
            .err()
            .unwrap();
        assert_eq!(e.kind, ErrorKind::InvalidConfig);
        assert!(e.message.contains(says), "{config}: {e}");
    }
    let e = StateChecker::new(&setup(r#"{"flip": 1}"#, 0), FakeHost::new().host())
        .err()
        .unwrap();
    assert!(e.message.contains("unknown field `flip`"), "{e}");
    let c = StateChecker::new(&setup("{}", 0), FakeHost::new().host()).unwrap();
    assert!(c
        .supports("IsGlassFilled")
        .unwrap_err()
        .message
        .contains("no state predicate for 'IsGlassFilled'"));
}

/// The policy's kinematics are the rig's: its forward kinematics with the
/// fingertip as the tool give MuJoCo's fingertips over poses the arms pass
/// through.
#[test]
fn the_policys_kinematics_are_mujocos() {
    let mut r = robot(r#"{"cameras": []}"#, 0);
    let arms = [Arm::left(0.1537), Arm::right(0.1537)];
    let start = r.observe().unwrap().joints.to_vec();
    let mut worst = 0.0f64;
    for k in 0..60 {
        let s = k as f64 / 60.0 * std::f64::consts::TAU;
        let mut row = start.clone();
        for a in [0, 7] {
            row[a] = 0.5 * s.sin();
            row[a + 1] = -0.3 + 0.6 * (1.3 * s).sin();
            row[a + 2] = 0.3 + 0.5 * (0.7 * s).cos();
            row[a + 3] = (2.1 * s).sin();
            row[a + 4] = 0.8 * (1.7 * s).sin();
            row[a + 5] = 1.2 * (0.9 * s).cos();
        }
        r.command(&row).unwrap();
        let o = r.observe().unwrap();
        let tips = scene(&o).fingertips;
        for (a, tip) in [(0, tips.left), (1, tips.right)] {
            let q: [f64; 6] = std::array::from_fn(|j| o.joints[7 * a + j]);
            let p = arms[a].fk(&q).translation.vector;
            let d =
                ((p.x - tip[0]).powi(2) + (p.y - tip[1]).powi(2) + (p.z - tip[2]).powi(2)).sqrt();
            worst = worst.max(d);
        }
    }
    // The right base's yaw is the MJCF's 3.1416, not π, on both sides.
    assert!(
        worst < 1e-9,
        "the policy's fingertips are {worst} m off MuJoCo's"
    );
}
