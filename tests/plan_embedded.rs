//! The offline smoothie session of `make demo`, headless: the embedded
//! SmolLM2-135M plans in steps mode, the two expert-facts experts (the robot's
//! spec, the recipe) answer what their facts say, the operator answers the rest
//! from the example answers, and the planned tree runs on sim-aloha, where
//! the step of a missing banana is repaired with a kiwi.

use moa_e2e_tests::built;
use std::path::Path;
use std::process::Command;

fn events(stdout: &str) -> Vec<serde_json::Value> {
    stdout
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .collect()
}

/// The tea over a kitchen's fifteen actions (`unseen/tea-kitchen.toml`), eight
/// of them another task's or unwanted, none with a count: the model decides on
/// none, the tea's recipe answers what it names, the operator's answers file
/// the rest in one batch with the guesses preselected; the tree leaves every
/// distractor out and is the reference.
#[test]
fn the_offline_planner_leaves_out_the_steps_the_tea_does_not_need() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(built("moa-console"))
        .current_dir(dir.path())
        .env("XDG_STATE_HOME", dir.path())
        .env("XDG_DATA_HOME", dir.path())
        .args([
            "plan",
            "--json",
            "--instruction",
            "Make a cup of tea with two sugars",
        ])
        .arg("--config")
        .arg(root.join("examples/sessions/unseen/tea-kitchen.toml"))
        .arg("--answers")
        .arg(root.join("examples/sessions/unseen/tea-answers.toml"))
        .arg("--out")
        .arg(dir.path().join("plans"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ev = events(&stdout);
    let of = |name: &'static str| ev.iter().filter(move |e| e["event"] == name);
    // One operator batch in the inclusion turn, of inclusion questions only,
    // none of them one the recipe answered (kettle, sugar: yes; milk, honey: no).
    let pending: Vec<_> = of("OPERATOR_PENDING").filter(|p| p["turn"] == 1).collect();
    assert_eq!(pending.len(), 1, "{pending:?}");
    let asked: Vec<&str> = pending[0]["questions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|q| {
            q["allowed"]["action"]
                .as_str()
                .expect("an inclusion question")
        })
        .collect();
    for answered in ["FillKettle", "AddSugarCube", "AddMilk", "AddHoneySpoon"] {
        assert!(
            !asked.contains(&answered),
            "{answered} reached the operator: {asked:?}"
        );
    }
    assert!(
        asked.contains(&"AddLemonSlice"),
        "the guest's lemon is the operator's: {asked:?}"
    );
    let by_recipe = of("ANSWER")
        .filter(|a| a["turn"] == 1 && a["by"] == "recipe")
        .count();
    assert_eq!(
        by_recipe + asked.len(),
        15,
        "each of the fifteen step actions asked once"
    );
    let done = of("DONE").next().expect("a DONE event");
    let path = done["tree"].as_str().unwrap();
    let xml = std::fs::read_to_string(path).unwrap();
    for left_out in [
        "AddMilk",
        "AddHoneySpoon",
        "ToastBread",
        "CrackEgg",
        "WipeCounter",
        "OpenFridge",
        "WaterPlant",
        "FoldTowel",
        "AddLemonSlice",
    ] {
        assert!(
            !xml.contains(&format!("<Action ID=\"{left_out}\"")),
            "{left_out} stayed:\n{xml}"
        );
    }
    let ted = Command::new(built("moa-console"))
        .args(["eval", "ted", path])
        .arg(root.join("examples/trees/unseen/tea.xml"))
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&ted.stdout);
    let n: f64 = said
        .rsplit("normalized ")
        .next()
        .and_then(|x| x.trim().parse().ok())
        .unwrap_or_else(|| panic!("no N-TED in {said}"));
    assert!(n <= 0.30, "N-TED {n} to the reference tea:\n{xml}");
}

/// The action IDs of a session file's vocabulary, or of a tree.
fn action_ids(text: &str, marker: &str, end: char) -> std::collections::BTreeSet<String> {
    text.split(marker)
        .skip(1)
        .filter_map(|s| s.split(end).next())
        .filter(|a| *a != "InformStaffProblem")
        .map(str::to_string)
        .collect()
}

/// Two of `make bench-planner`'s tasks (docs/benchmarks.md): the cat's meal,
/// whose ten actions no expert knows (the operator's one batch decides), and the
/// buffer plate, whose protocol answers most inclusion questions and the
/// pipette's volume. Each vocabulary is at least twice what the task needs,
/// with distractors with and without a count or a wait; the tree leaves every
/// distractor out, the operator is asked about inclusion once per turn at most,
/// and the plan is within N-TED 0.30 of the reference.
#[test]
fn bench_tasks_plan_with_their_distractors_left_out() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for (task, instruction, expert) in [
        ("cat", "Feed the cat", None),
        (
            "pipetting",
            "Fill eight wells of the plate with buffer and seal it",
            Some("protocol"),
        ),
    ] {
        let config = root.join(format!("examples/sessions/unseen/{task}.toml"));
        let reference = root.join(format!("examples/trees/unseen/{task}.xml"));
        let vocabulary = action_ids(
            &std::fs::read_to_string(&config).unwrap(),
            "[vocabulary.actions.",
            ']',
        );
        let wanted = action_ids(
            &std::fs::read_to_string(&reference).unwrap(),
            "<Action ID=\"",
            '"',
        );
        let distractors: Vec<&String> =
            vocabulary.iter().filter(|a| !wanted.contains(*a)).collect();
        assert!(
            vocabulary.len() >= 2 * wanted.len(),
            "{task}: {} actions for {} needed",
            vocabulary.len(),
            wanted.len()
        );
        let dir = tempfile::tempdir().unwrap();
        let out = Command::new(built("moa-console"))
            .current_dir(dir.path())
            .env("XDG_STATE_HOME", dir.path())
            .env("XDG_DATA_HOME", dir.path())
            .args(["plan", "--json", "--instruction", instruction, "--config"])
            .arg(&config)
            .arg("--answers")
            .arg(root.join(format!("examples/sessions/unseen/{task}-answers.toml")))
            .arg("--out")
            .arg(dir.path().join("plans"))
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{task}: {stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let ev = events(&stdout);
        let of = |name: &'static str| ev.iter().filter(move |e| e["event"] == name);
        let mut batches = std::collections::BTreeMap::<u64, usize>::new();
        for p in of("OPERATOR_PENDING") {
            let inclusion = p["questions"]
                .as_array()
                .unwrap()
                .iter()
                .any(|q| q["allowed"]["kind"] == "include");
            if inclusion {
                *batches.entry(p["turn"].as_u64().unwrap()).or_default() += 1;
            }
        }
        assert!(
            batches.values().all(|&n| n == 1) && !batches.is_empty(),
            "{task}: inclusion batches per turn {batches:?}"
        );
        if let Some(expert) = expert {
            let proxied = of("ANSWER").filter(|a| a["by"] == expert).count();
            assert!(proxied > 0, "{task}: {expert} answered nothing");
        }
        let done = of("DONE").next().expect("a DONE event");
        let path = done["tree"].as_str().unwrap();
        let xml = std::fs::read_to_string(path).unwrap();
        for left_out in &distractors {
            assert!(
                !xml.contains(&format!("<Action ID=\"{left_out}\"")),
                "{task}: {left_out} stayed:\n{xml}"
            );
        }
        for kept in &wanted {
            assert!(
                xml.contains(&format!("<Action ID=\"{kept}\"")),
                "{task}: {kept} was left out:\n{xml}"
            );
        }
        let ted = Command::new(built("moa-console"))
            .args(["eval", "ted", "--json", path])
            .arg(&reference)
            .output()
            .unwrap();
        let n = serde_json::from_slice::<serde_json::Value>(&ted.stdout).unwrap()["normalized"]
            .as_f64()
            .unwrap();
        assert!(n <= 0.30, "{task}: N-TED {n} to the reference:\n{xml}");
    }
}

#[test]
fn the_offline_session_asks_the_cascade_and_runs_the_tree_it_planned() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for model in [
        "target/models/smollm2/SmolLM2-135M-Instruct.Q4_1.gguf",
        "target/models/all-MiniLM-L6-v2/model.safetensors",
    ] {
        assert!(
            root.join(model).exists(),
            "{model} is missing: run `make models`"
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(built("moa-console"))
        .current_dir(dir.path())
        .env("XDG_STATE_HOME", dir.path())
        .env("XDG_DATA_HOME", dir.path())
        .args([
            "run",
            "--json",
            "--no-record",
            "--instruction",
            "Make a smoothie",
        ])
        .arg(root.join("examples/sessions/demo.toml"))
        .arg("--answers")
        .arg(root.join("examples/sessions/demo-answers.toml"))
        .arg("--out")
        .arg(dir.path().join("plans"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    let ev = events(&stdout);
    let of = |name: &'static str| ev.iter().filter(move |e| e["event"] == name);

    // A turn with a proxy answer and an operator question; the robot expert
    // forwards what its spec does not say, the recipe answers the quantities.
    let turns: Vec<_> = of("TURN").collect();
    assert!(
        turns.iter().any(|t| {
            let (q, p) = (
                t["questions"].as_u64().unwrap(),
                t["proxy"].as_u64().unwrap(),
            );
            p >= 1 && q > p
        }),
        "no turn with both a proxy answer and an operator question: {turns:?}"
    );
    // The model decides on no step, so the first turn asks of each of the six
    // whether the smoothie needs it: the recipe answers all six (the operator
    // is asked none); then every open parameter in the second turn, one
    // operator round, not one per parameter.
    assert_eq!(turns.len(), 2, "{turns:?}");
    assert_eq!(turns[0]["questions"], 6, "{turns:?}");
    assert_eq!(turns[0]["proxy"], 6, "{turns:?}");
    assert_eq!(turns[1]["questions"], 5, "{turns:?}");
    assert!(
        of("OPERATOR_PENDING").all(|p| p["turn"] == 2),
        "the operator is asked nothing in the inclusion turn"
    );
    // The speed question says what it allows.
    assert!(
        of("QUESTION")
            .any(|q| q["allowed"]["choices"] == serde_json::json!(["low", "medium", "high"])),
        "the speed question carries its choices"
    );
    // Each live model call is announced before it ends, under the same number.
    let mut started = std::collections::BTreeSet::new();
    for e in &ev {
        match e["event"].as_str() {
            Some("LLM_CALL_STARTED") => assert!(started.insert(e["call"].as_u64().unwrap())),
            Some("LLM_CALL") => assert!(
                started.contains(&e["call"].as_u64().unwrap()),
                "LLM_CALL {e} without its start"
            ),
            _ => {}
        }
    }
    assert!(!started.is_empty());
    let answers: Vec<_> = of("ANSWER").collect();
    assert!(answers.iter().any(|a| a["by"] == "recipe"), "{answers:?}");
    assert!(answers.iter().any(|a| a["by"] == "operator"), "{answers:?}");
    assert!(
        of("EXPERT_REPLIED")
            .any(|e| e["expert"] == "robot" && e["answered"].as_array().unwrap().is_empty()),
        "the robot expert abstains on recipe questions"
    );

    // The final tree has every fruit the recipe's answers call for, as many times.
    let done = of("DONE").next().expect("a DONE event");
    let path = done["tree"].as_str().unwrap();
    let xml = std::fs::read_to_string(path).unwrap();
    for (fruit, n) in [("Strawberry", 2), ("Banana", 2), ("Kiwi", 1)] {
        let repeat = format!("<Repeat name=\"PutOne{fruit}InBlender x{n}\" num_cycles=\"{n}\">");
        assert!(xml.contains(&repeat), "{repeat} missing:\n{xml}");
    }
    assert!(
        xml.contains("delay_msec=\"10000\""),
        "the recipe's 10 s blend:\n{xml}"
    );
    let check = Command::new(built("moa-console"))
        .args(["bt", "check", path])
        .output()
        .unwrap();
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stdout)
    );

    // And that tree ran on sim-aloha.
    let started = of("RUN_STARTED").next().expect("the planned tree runs");
    assert_eq!(started["tree"], done["tree"]);
    let ended = of("RUN_ENDED").next().expect("the run ends");
    assert_eq!(ended["status"], "SUCCESS", "{stdout}");
    assert!(of("ACTION_ENDED").any(|a| a["id"] == "PutOneKiwiInBlender"));

    // The counter holds one banana piece of the recipe's two: the second
    // banana's step fails before any attempt, the embedded planner puts a kiwi
    // in its place, the answers file keeps it, and the run goes on there
    // without redoing the strawberries.
    let at = |name: &str| ev.iter().position(|e| e["event"] == name);
    let started = at("RECOVERY_STARTED").expect("a recovery");
    let failure = &ev[started]["failure"];
    assert_eq!(
        failure["path"], "PutOneBananaInBlender_or_staff",
        "{failure}"
    );
    assert_eq!(failure["checks"][0]["condition"], "IsBananaAvailable");
    assert!(
        failure["attempts"].as_array().unwrap().is_empty(),
        "{failure}"
    );
    let decided = at("RECOVERY_DECIDED").unwrap();
    assert_eq!(ev[decided]["decision"], "accept", "{}", ev[decided]);
    assert_eq!(
        ev[decided]["round"], 1,
        "rounds count from 1, as the screens do"
    );
    let resumed = at("RUN_RESUMED").unwrap();
    let r = &ev[resumed];
    assert_eq!(r["version"], ev[decided]["version"]);
    assert_eq!(
        r["at"]["path"], "PutOneKiwiInBlender for PutOneBananaInBlender",
        "{r}"
    );
    let after = &ev[resumed..];
    let starts = |id: &str| {
        after
            .iter()
            .filter(|e| e["event"] == "ACTION_STARTED" && e["id"] == id)
            .count()
    };
    assert_eq!(
        starts("PutOneStrawberryInBlender"),
        0,
        "nothing done is redone"
    );
    assert_eq!(starts("PutOneBananaInBlender"), 0);
    assert!(
        starts("PutOneKiwiInBlender") >= 2,
        "the repair's kiwi and the recipe's"
    );
}

/// The planner model as `make models` leaves it.
fn smol_gguf() -> std::path::PathBuf {
    let gguf = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../target/models/smollm2/SmolLM2-135M-Instruct.Q4_1.gguf");
    assert!(
        gguf.exists(),
        "{} is missing: run `make models`",
        gguf.display()
    );
    gguf
}

/// The embedded model's prefix cache changes no reply: three calls that share a
/// preamble (the second keeps it, the third starts from it) answer as a fresh
/// model answers each.
#[test]
fn replies_with_the_prefix_cache_equal_a_fresh_models() {
    use moa_console::llm::{Embedded, Provider, Request};
    let gguf = smol_gguf();
    let preamble = "A robot plans the steps of a task. Does the task need the step?\n\
        Task: \"Make toast\". Step: PutBreadInToaster (put bread in). Needed: yes\n\
        Task: \"Boil an egg\". Step: AddSalt (add salt). Needed: no\n";
    let ask = |step: &str, grammar: Option<&str>| {
        let mut r = Request::user(format!(
            "{preamble}Task: \"Make tea\". Step: {step}. Needed:"
        ));
        r.grammar = grammar.map(str::to_string);
        r.max_tokens = Some(12);
        r
    };
    let calls = [
        ask(
            "FillKettle (fill the kettle)",
            Some("start: \" yes\" | \" no\"\n"),
        ),
        ask("AddSalt (add salt)", Some("start: \" yes\" | \" no\"\n")),
        ask("StirCup (stir the cup)", None),
    ];
    let cached = Embedded::load("planner", &gguf, 64).unwrap();
    for (k, req) in calls.iter().enumerate() {
        let fresh = Embedded::load("planner", &gguf, 64).unwrap();
        let reply = cached.complete(req).unwrap();
        assert_eq!(reply.text, fresh.complete(req).unwrap().text, "call {k}");
        // When the first token came: within the call.
        let first = reply.first_token_ms.expect("the embedded model says");
        assert!(
            first > 0.0 && first <= reply.latency_ms,
            "call {k}: {first} ms"
        );
    }
    // A reply that could not fit the model's positions is refused before it starts.
    let mut long = ask("StirCup (stir the cup)", None);
    long.max_tokens = Some(5_000);
    let err = cached.complete(&long).unwrap_err().to_string();
    assert!(
        err.contains("more than the model's 4096 positions"),
        "{err}"
    );
}

/// A fresh machine: two loaders at once (the tests of this file, a console and
/// a test) both re-quantize the model; each gets a whole copy, neither fails.
#[test]
fn two_loaders_that_re_quantize_at_once_both_get_a_whole_model() {
    use moa_console::llm::Embedded;
    let gguf = smol_gguf();
    let dir = tempfile::tempdir().unwrap();
    let fresh = dir.path().join("SmolLM2-135M-Instruct.Q4_1.gguf");
    std::fs::copy(&gguf, &fresh).unwrap();
    let loads: Vec<_> = (0..2)
        .map(|_| {
            let f = fresh.clone();
            std::thread::spawn(move || Embedded::load("planner", &f, 16).map(drop))
        })
        .collect();
    for l in loads {
        l.join().unwrap().unwrap();
    }
    let left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.contains("partial"))
        .collect();
    assert!(left.is_empty(), "half files left: {left:?}");
    Embedded::load("planner", &fresh, 16).unwrap();
}

/// The Q8_0 copy the embedded provider loads (it re-quantizes the file
/// once), opened: its GGUF header and the file positioned after it.
fn read_q8() -> (candle_core::quantized::gguf_file::Content, std::fs::File) {
    let gguf = smol_gguf();
    moa_console::llm::Embedded::load("planner", &gguf, 1).unwrap();
    let mut f =
        std::fs::File::open(gguf.with_file_name("SmolLM2-135M-Instruct.Q8_0.gguf")).unwrap();
    let ct = candle_core::quantized::gguf_file::Content::read(&mut f).unwrap();
    (ct, f)
}

/// The first of the highest logits: greedy decoding's pick.
fn argmax(l: &[f32]) -> u32 {
    l.iter()
        .enumerate()
        .fold((0, f32::MIN), |a, (i, &x)| if x > a.1 { (i, x) } else { a })
        .0 as u32
}

/// Panics unless `got` is `want` bit for bit, naming the first difference
/// (not 49,152 values).
fn same_bits(got: &[f32], want: &[f32], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    let differ: Vec<usize> = (0..got.len())
        .filter(|&i| got[i].to_bits() != want[i].to_bits())
        .collect();
    if let Some(&i) = differ.first() {
        panic!(
            "{what}: {} of {} values differ, the first at {i}: {} against {}",
            differ.len(),
            got.len(),
            got[i],
            want[i]
        );
    }
}

/// The largest difference between two logit vectors, and where.
fn worst(got: &[f32], want: &[f32]) -> (f32, usize) {
    got.iter()
        .zip(want)
        .enumerate()
        .fold((0.0, 0), |(w, at), (i, (a, b))| {
            let d = (a - b).abs();
            if d > w || d.is_nan() {
                (d, i)
            } else {
                (w, at)
            }
        })
}

/// The highest logit's index and the second's.
fn top_two(l: &[f32]) -> (usize, usize) {
    let best = argmax(l) as usize;
    let second = (0..l.len())
        .filter(|&i| i != best)
        .fold(None, |m: Option<usize>, i| match m {
            Some(j) if l[j] >= l[i] => Some(j),
            _ => Some(i),
        })
        .unwrap_or(best);
    (best, second)
}

/// How far the highest logit leads the second.
fn lead(l: &[f32]) -> f32 {
    let (best, second) = top_two(l);
    l[best] - l[second]
}

/// Whether this process is a test's child (`in_child`).
fn is_child() -> bool {
    std::env::var_os("MOA_TEST_CHILD").is_some()
}

/// Starts test `name` of this binary again in a child process with `env`
/// set: what a process chooses once (a kernel's path) cannot be switched
/// inside one. [`passed`] waits for it.
fn child(name: &str, env: &[(&str, &std::ffi::OsStr)]) -> std::process::Child {
    let mut c = Command::new(std::env::current_exe().unwrap());
    c.args(["--exact", name, "--test-threads=1"])
        .env("MOA_TEST_CHILD", "1")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped());
    for (k, v) in env {
        c.env(k, v);
    }
    c.spawn().unwrap()
}

/// Panics with the child's output unless its test passed.
fn passed(child: std::process::Child, what: &str) {
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.contains("1 passed"),
        "{what}:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A prompt of `n` tokens spread over the vocabulary.
fn spread_prompt(n: u32) -> Vec<u32> {
    (0..n).map(|i| (i * 7919 + 13) % 49152).collect()
}

/// Whether candle's Q8_0 products in this process are its AVX2 kernel
/// (`vec_dot_q8_0_q8_0`, which moa-q8 matches bit for bit): the CPU has no
/// VNNI, or `MISTRALRS_FORCE_AVX2=1` keeps candle off its VNNI kernel.
fn candle_products_are_avx2() -> bool {
    let vnni = std::arch::is_x86_feature_detected!("avx512vnni")
        || std::arch::is_x86_feature_detected!("avxvnni");
    std::arch::is_x86_feature_detected!("avx2")
        && (!vnni || std::env::var_os("MISTRALRS_FORCE_AVX2").is_some_and(|v| v == "1"))
}

/// What our decoder (`moa_console::llm::llama`) shares with candle's
/// `quantized_llama` is the model, not every bit. The Q8_0 products are the
/// same (moa-q8's are candle's AVX2 kernel bit for bit: console/q8's tests),
/// but candle's attention sums in `gemm`'s order, which is the CPU's (AVX-512
/// or AVX2 micro-kernels, long sums blocked by the cache's geometry), and
/// where the CPU has VNNI candle's Q8_0 products quantize their input to Q8_K
/// instead. The 8-bit quantization before every product turns those last
/// bits into whole quantization steps: logits that span about 30 differ by
/// up to 1.3 here (docs/benchmarks.md has the measurements).
///
/// Stated, both fed the same tokens (a 150-token prompt, then 40 of candle's
/// greedy picks):
/// - the logits of a first token alone are candle's bit for bit where
///   candle's products are its AVX2 kernel (one key: the softmax is exactly
///   1 and the attention the value itself, in any order);
/// - every logit after the prompt and after each step is within `EPS` of
///   candle's;
/// - greedy decoding picks candle's token wherever candle's best leads its
///   second by more than `LEAD` (a closer race is rounding's to decide; the
///   lead itself moved by at most 0.65 here, and `EPS` alone would take a
///   lead of `2 * EPS`), which at least 25 of the 41 picks do.
///
/// Checked with candle's own choice of kernels on this CPU and, where that is
/// its VNNI kernel, at once in a child process with candle's Q8_0 products
/// kept to its AVX2 kernel (`MISTRALRS_FORCE_AVX2=1`: the path of a CPU
/// without VNNI). gemm has no such switch: its AVX2 micro-kernels run where
/// the CPU lacks AVX-512 (the test passes under `qemu-x86_64 -cpu Haswell`
/// too, docs/benchmarks.md).
#[test]
fn the_llama_decoder_gives_quantized_llamas_logits_within_eps() {
    use candle_core::{Device, Tensor};
    use candle_transformers::models::quantized_llama::ModelWeights;
    use moa_console::llm::llama::{Model, Weights};
    use std::sync::Arc;
    const EPS: f32 = 2.0;
    const LEAD: f32 = 1.0;
    // Where candle's products already are its AVX2 kernel, the child would
    // run what this process runs.
    let narrow = (!is_child() && !candle_products_are_avx2()).then(|| {
        child(
            "the_llama_decoder_gives_quantized_llamas_logits_within_eps",
            &[("MISTRALRS_FORCE_AVX2", "1".as_ref())],
        )
    });
    let (ct, mut f) = read_q8();
    let reference = ModelWeights::from_gguf(ct, &mut f, &Device::Cpu).unwrap();
    let (ct, mut f) = read_q8();
    let weights = Arc::new(Weights::from_gguf(&ct, &mut f).unwrap());
    let theirs = |m: &mut ModelWeights, tokens: &[u32], pos: usize| -> Vec<f32> {
        let x = Tensor::new(tokens, &Device::Cpu)
            .unwrap()
            .unsqueeze(0)
            .unwrap();
        m.forward(&x, pos)
            .unwrap()
            .squeeze(0)
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    };
    let ours = |m: &mut Model, tokens: &[u32]| -> Vec<f32> {
        let h = m.forward(tokens).unwrap();
        m.logits(&h, None).unwrap()
    };
    let prompt = spread_prompt(150);

    if candle_products_are_avx2() {
        let want = theirs(&mut reference.clone(), &prompt[..1], 0);
        let got = ours(&mut Model::new(weights.clone()), &prompt[..1]);
        same_bits(&got, &want, "a first token alone");
    }

    let mut theirs_m = reference.clone();
    let mut ours_m = Model::new(weights);
    let mut want = theirs(&mut theirs_m, &prompt, 0);
    let mut got = ours(&mut ours_m, &prompt);
    let (mut decided, mut largest, mut moved) = (0, 0f32, 0f32);
    for step in 0..=40 {
        let (d, at) = worst(&got, &want);
        largest = largest.max(d);
        let (best, second) = top_two(&want);
        moved = moved.max(((got[best] - got[second]) - (want[best] - want[second])).abs());
        assert!(
            d <= EPS,
            "after step {step} (0: the prompt), token {at}: {} against candle's {}",
            got[at],
            want[at]
        );
        let next = argmax(&want);
        if lead(&want) > LEAD {
            assert_eq!(argmax(&got), next, "step {step}'s pick");
            decided += 1;
        }
        if step == 40 {
            break;
        }
        want = theirs(&mut theirs_m, &[next], prompt.len() + step);
        got = ours(&mut ours_m, &[next]);
    }
    eprintln!(
        "within {largest} of candle's logits (EPS {EPS}), leads moved by {moved} at most, \
         {decided} of 41 picks led by more than LEAD"
    );
    assert!(decided >= 25, "{decided} of 41 picks led by more than LEAD");
    if let Some(narrow) = narrow {
        passed(narrow, "with candle's Q8_0 products kept to AVX2");
    }
}

/// The logits after `prompt` read at once and after each of `steps` greedy
/// steps.
fn greedy_logits(
    weights: &std::sync::Arc<moa_console::llm::llama::Weights>,
    prompt: &[u32],
    steps: usize,
) -> Vec<Vec<f32>> {
    let mut m = moa_console::llm::llama::Model::new(weights.clone());
    let mut next = prompt.to_vec();
    let mut logits = Vec::new();
    for _ in 0..=steps {
        let h = m.forward(&next).unwrap();
        logits.push(m.logits(&h, None).unwrap());
        next = vec![argmax(logits.last().unwrap())];
    }
    logits
}

/// The decoder's own guarantee, bit for bit, so that the planner's reply is
/// the same on every CPU and however the provider reads its tokens:
/// - the logits after a prompt read at once, in two parts (as the prefix
///   cache reads it) and token by token (as steps and drafts read it) are the
///   same, and so are those of 24 greedy steps after it and of a copy forked
///   half-way, and a step's allowed tokens' logits alone;
/// - on the portable kernels (`MOA_Q8_PORTABLE=1`, in a child process: the
///   path of a CPU without AVX2, plain Rust lane by lane) a 33-token prompt
///   and 3 greedy steps give the AVX2 path's bits (the child writes its
///   logits to a file, the parent compares them with its own; the portable
///   path is slow, hence the short run).
#[test]
fn the_llama_decoder_gives_itself_bit_for_bit_on_every_path() {
    use moa_console::llm::llama::{kernels, Kernels, Model, Weights};
    use std::sync::Arc;
    const NAME: &str = "the_llama_decoder_gives_itself_bit_for_bit_on_every_path";
    let (ct, mut f) = read_q8();
    let weights = Arc::new(Weights::from_gguf(&ct, &mut f).unwrap());
    let short = spread_prompt(33);
    if is_child() {
        assert_eq!(kernels(), Kernels::Portable, "MOA_Q8_PORTABLE=1");
        let bits: Vec<u8> = greedy_logits(&weights, &short, 3)
            .iter()
            .flatten()
            .flat_map(|x| x.to_bits().to_le_bytes())
            .collect();
        std::fs::write(std::env::var_os("MOA_TEST_OUT").unwrap(), bits).unwrap();
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("portable-logits");
    let portable = (kernels() == Kernels::Avx2).then(|| {
        child(
            NAME,
            &[
                ("MOA_Q8_PORTABLE", "1".as_ref()),
                ("MOA_TEST_OUT", out.as_os_str()),
            ],
        )
    });

    let ours = |m: &mut Model, tokens: &[u32]| -> Vec<f32> {
        let h = m.forward(tokens).unwrap();
        m.logits(&h, None).unwrap()
    };
    let prompt = spread_prompt(60);
    let mut at_once = Model::new(weights.clone());
    let mut last = ours(&mut at_once, &prompt);
    let mut parts = Model::new(weights.clone());
    ours(&mut parts, &prompt[..25]);
    same_bits(&ours(&mut parts, &prompt[25..]), &last, "two parts");
    let mut each = Model::new(weights.clone());
    for &t in &prompt[..prompt.len() - 1] {
        each.forward(&[t]).unwrap();
    }
    same_bits(
        &ours(&mut each, &prompt[prompt.len() - 1..]),
        &last,
        "token by token",
    );
    for step in 0..24 {
        let next = argmax(&last);
        let forked = (step == 12).then(|| at_once.fork(4).unwrap());
        let h = at_once.forward(&[next]).unwrap();
        last = at_once.logits(&h, None).unwrap();
        let mut allowed = vec![3, 198, 4_000, next, 49_151];
        allowed.sort_unstable();
        allowed.dedup();
        let expected: Vec<f32> = allowed.iter().map(|&i| last[i as usize]).collect();
        same_bits(
            &at_once.logits(&h, Some(&allowed)).unwrap(),
            &expected,
            &format!("step {step}'s allowed tokens"),
        );
        if let Some(mut forked) = forked {
            same_bits(&ours(&mut forked, &[next]), &last, "a forked copy");
        }
    }

    // No AVX2 here: the portable path is the only one.
    let Some(portable) = portable else { return };
    passed(portable, "on the portable kernels");
    let bytes = std::fs::read(&out).unwrap();
    let theirs: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_bits(u32::from_le_bytes([b[0], b[1], b[2], b[3]])))
        .collect();
    let mine = greedy_logits(&weights, &short, 3);
    let vocab = mine[0].len();
    assert_eq!(theirs.len(), mine.len() * vocab);
    for (pass, (p, a)) in theirs.chunks_exact(vocab).zip(&mine).enumerate() {
        same_bits(p, a, &format!("portable against AVX2, pass {pass}"));
    }
}

/// A drafted run read in one pass (`Model::forward_each`) gives after each of
/// its tokens the logits a step of its own gives, bit for bit; a rejected
/// draft is forgotten (`Model::truncate`) and what follows is as if it had
/// never been read.
#[test]
fn a_draft_read_in_one_pass_gives_each_steps_logits() {
    use moa_console::llm::llama::{Model, Weights};
    use std::sync::Arc;
    let (ct, mut f) = read_q8();
    let weights = Arc::new(Weights::from_gguf(&ct, &mut f).unwrap());
    let prompt: Vec<u32> = (0..90u32).map(|i| (i * 7919 + 13) % 49152).collect();

    // One token a step: the tokens and each step's logits.
    let mut stepwise = Model::new(weights.clone());
    let h = stepwise.forward(&prompt).unwrap();
    let mut logits = vec![stepwise.logits(&h, None).unwrap()];
    let mut tokens = Vec::new();
    for _ in 0..24 {
        let next = argmax(logits.last().unwrap());
        tokens.push(next);
        let h = stepwise.forward(&[next]).unwrap();
        logits.push(stepwise.logits(&h, None).unwrap());
    }

    let mut drafted = Model::new(weights);
    let h = drafted.forward(&prompt).unwrap();
    assert_eq!(drafted.logits(&h, None).unwrap(), logits[0]);
    // Tokens 0..6 in one pass: the states after each are the steps'.
    let states = drafted.forward_each(&tokens[0..6]).unwrap();
    for (i, h) in states.iter().enumerate() {
        assert_eq!(
            drafted.logits(h, None).unwrap(),
            logits[i + 1],
            "draft token {i}"
        );
    }
    // Token 6 with a wrong guess after it: the first state holds, the guess
    // is forgotten, and the next pass goes on from token 7 as the steps did.
    let wrong = (tokens[7] + 1) % 49152;
    let states = drafted.forward_each(&[tokens[6], wrong, 17]).unwrap();
    assert_eq!(drafted.logits(&states[0], None).unwrap(), logits[7]);
    drafted.truncate(drafted.len() - 2);
    assert_eq!(drafted.len(), prompt.len() + 7);
    let states = drafted.forward_each(&tokens[7..]).unwrap();
    for (i, h) in states.iter().enumerate() {
        assert_eq!(
            drafted.logits(h, None).unwrap(),
            logits[i + 8],
            "after the rejected draft, token {}",
            i + 7
        );
    }
}

/// The embedded provider's drafts (the bytes a grammar forces, read in one
/// pass and kept while greedy decoding picks them) change no reply: a tree
/// grammar with long forced runs, and one whose forced runs the model
/// tokenizes its own way, answer as one token a pass answers.
#[test]
fn drafted_replies_equal_one_token_at_a_time() {
    use moa_console::llm::{Embedded, Provider, Request};
    let gguf = smol_gguf();
    let tree = r#"start: "<root BTCPP_format=\"4\">\n  <BehaviorTree ID=\"Main\">\n    <Sequence>\n" step step+ "    </Sequence>\n  </BehaviorTree>\n</root>"
step: "      <Action ID=\"" NAME "\"/>\n"
NAME: "AddBanana" | "AddKiwi" | "PourMilk" | "BlendFruit" | "PourIntoGlass"
"#;
    let words = r#"start: "Steps:" (" " WORD ",")+ " done."
WORD: /[a-z]{2,9}/
"#;
    let ask = |text: &str, grammar: &str, max: u32| {
        let mut r = Request::user(text.to_string());
        r.grammar = Some(grammar.to_string());
        r.max_tokens = Some(max);
        r
    };
    let calls = [
        ask(
            "Write the behaviour tree that makes a smoothie from a banana and a kiwi.",
            tree,
            160,
        ),
        ask(
            "List the steps of making tea in lowercase words.",
            words,
            40,
        ),
    ];
    let drafted = Embedded::load("planner", &gguf, 64).unwrap();
    let stepwise = Embedded::load("planner", &gguf, 64)
        .unwrap()
        .with_drafts(false);
    for (k, req) in calls.iter().enumerate() {
        let want = stepwise.complete(req);
        let got = drafted.complete(req);
        match (got, want) {
            (Ok(got), Ok(want)) => {
                assert_eq!(got.text, want.text, "call {k}");
                assert_eq!(got.completion_tokens, want.completion_tokens, "call {k}");
            }
            (got, want) => assert_eq!(
                got.map(|r| r.text).map_err(|e| e.to_string()),
                want.map(|r| r.text).map_err(|e| e.to_string()),
                "call {k}"
            ),
        }
    }
}

/// The yes-or-no decision through the embedded provider says "yes" where the
/// model's own scores do, and "no" where they do: "Is Paris the capital of
/// France?" and a step question of the tea (docs/benchmarks.md). The prompt is
/// the one llama.cpp 0.3.36 (`llama-cpp-python`) reads for the same chat
/// template and the same GGUF: the grammar, the tokenization and the masking
/// are the console's, the answer the model's.
#[test]
fn the_embedded_decision_answers_yes_where_the_model_does() {
    use moa_console::llm::{Embedded, Provider, Request};
    let model = Embedded::load("planner", &smol_gguf(), 64).unwrap();
    let paris = Request::user("Is Paris the capital of France? Answer yes or no.");
    // llama.cpp's tokens for this prompt in SmolLM2's template (`assistant` is
    // `ass|istant`: the trie's greedy `assis|tan|t` made the model end its turn).
    assert_eq!(
        model.prompt_tokens(&paris),
        [
            1, 4093, 198, 4182, 7042, 260, 3575, 282, 4649, 47, 19842, 9805, 355, 787, 30, 2, 198,
            1, 520, 9531, 198
        ]
    );
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let step = std::fs::read_to_string(root.join("prompts/include_step.j2"))
        .unwrap()
        .trim_end()
        .replace("{{ instruction }}", "Make a cup of tea with two sugars")
        .replace("{{ id }}", "AddLemonSlice")
        .replace("{{ description }}", "drop one lemon slice into the cup");
    let lemon = Request::user(step);
    // The planner's grammar (`YES_NO` in dialogue/steps_planner.rs).
    let decide = |req: &Request| {
        let mut r = req.clone();
        r.grammar = Some("start: \"yes\" | \"no\"\n".into());
        r.max_tokens = Some(4);
        model.complete(&r).unwrap().text
    };
    let scores = |req: &Request| model.choice_logprobs(req, &["yes", "no"]).unwrap();
    for (name, req, want) in [("Paris", &paris, "yes"), ("the lemon", &lemon, "no")] {
        let s = scores(req);
        let by_scores = if s[0] > s[1] { "yes" } else { "no" };
        assert_eq!(by_scores, want, "{name}: the model's scores {s:?}");
        assert_eq!(decide(req), want, "{name}: the decision, scores {s:?}");
    }
    // Under " yes" | " no" (the grammar before) Paris was " no": a leading
    // space is not how the model opens its turn.
    let s = model.choice_logprobs(&paris, &[" yes", " no"]).unwrap();
    assert!(s[1] > s[0], "{s:?}");
}
