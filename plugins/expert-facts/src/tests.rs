use super::*;
use moa_plugin_api::testing::FakeHost;
use std::sync::OnceLock;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn model_dir() -> PathBuf {
    let d = root().join("target/models/all-MiniLM-L6-v2");
    assert!(
        d.join("model.safetensors").exists(),
        "{} is missing: run `make models`",
        d.display()
    );
    d
}

fn facts(name: &str) -> Vec<Fact> {
    facts::load(&root().join(format!("examples/facts/{name}.toml"))).unwrap()
}

/// One expert per facts file, built once (embedding the forms takes a moment).
fn expert(name: &str) -> &'static FactsExpert {
    static RECIPE: OnceLock<FactsExpert> = OnceLock::new();
    static ROBOT: OnceLock<FactsExpert> = OnceLock::new();
    let cell = if name == "smoothie-recipe" {
        &RECIPE
    } else {
        &ROBOT
    };
    cell.get_or_init(|| {
        let e = Embedder::load(&model_dir()).unwrap();
        FactsExpert::with(name.into(), facts(name), e, DEFAULT_THRESHOLD).unwrap()
    })
}

#[derive(Deserialize)]
struct Labelled {
    q: Vec<Item>,
}

#[derive(Deserialize)]
struct Item {
    facts: String,
    text: String,
    expect: String,
}

/// (precision, recall) at `t` over the labelled set, from each question's match.
fn score(items: &[(Item, Match, String)], t: f32) -> (f64, f64, usize, usize, usize) {
    let (mut tp, mut fp, mut fneg) = (0, 0, 0);
    for (item, m, fact) in items {
        let answered = m.similarity >= t;
        match (answered, item.expect.as_str()) {
            (true, e) if e == fact => tp += 1,
            (true, _) => fp += 1,
            (false, "none") => {}
            (false, _) => fneg += 1,
        }
    }
    let p = if tp + fp == 0 {
        1.0
    } else {
        tp as f64 / (tp + fp) as f64
    };
    let r = if tp + fneg == 0 {
        1.0
    } else {
        tp as f64 / (tp + fneg) as f64
    };
    (p, r, tp, fp, fneg)
}

/// The table behind DEFAULT_THRESHOLD (printed with --nocapture), and a guard
/// that the default keeps what docs/benchmarks.md says of it.
#[test]
fn precision_and_recall_of_answer_or_abstain_on_the_labelled_questions() {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("eval/questions.toml"))
            .unwrap();
    let labelled: Labelled = toml::from_str(&text).unwrap();
    let n = labelled.q.len();
    let mut items = Vec::new();
    for item in labelled.q {
        let e = expert(&item.facts);
        assert!(
            item.expect == "none" || e.facts().iter().any(|f| f.id == item.expect),
            "{}: no fact '{}'",
            item.text,
            item.expect
        );
        let m = e.closest(&item.text).unwrap();
        let fact = e.facts()[m.fact].id.clone();
        items.push((item, m, fact));
    }
    println!("{n} labelled questions\n\n| threshold | precision | recall | right | wrong | missed |\n|---:|---:|---:|---:|---:|---:|");
    for k in 10..=19 {
        let t = k as f32 * 0.05;
        let (p, r, tp, fp, fneg) = score(&items, t);
        println!("| {t:.2} | {p:.2} | {r:.2} | {tp} | {fp} | {fneg} |");
    }
    for (item, m, fact) in &items {
        println!(
            "{:.3} {:<14} {:<14} {}",
            m.similarity, item.expect, fact, item.text
        );
    }
    let (p, r, ..) = score(&items, DEFAULT_THRESHOLD);
    assert_eq!(p, 1.0, "a wrong answer at the default threshold");
    assert!(r >= 0.85, "recall {r:.2} at the default threshold");
}

fn question(label: &str, text: &str) -> Question {
    Question {
        label: label.into(),
        text: text.into(),
    }
}

#[test]
fn a_question_outside_the_facts_is_forwarded_with_its_text_unchanged() {
    let e = expert("smoothie-recipe");
    let qs = vec![
        question("Q1", "How many strawberries go into the smoothie?"),
        question(
            "Q2",
            "Which blender speed should be used, low, medium or high?",
        ),
    ];
    let reply = e.reply(&qs).unwrap();
    // The host's own reading of the reply: Q1 answered from the fact, Q2 forwarded as asked.
    let residual: Vec<moa_console::dialogue::Question> = qs
        .iter()
        .map(|q| moa_console::dialogue::Question::new(q.label.to_string(), q.text.to_string()))
        .collect();
    let (answers, rest, notes) = moa_console::dialogue::apply_reply("recipe", &residual, &reply);
    assert!(!notes.unparseable, "{reply}");
    assert_eq!(answers.len(), 1, "{reply}");
    assert_eq!(answers[0].text, "Two strawberries.");
    assert_eq!(rest, residual[1..]);
    assert!(
        reply.contains("c) Output of questions not answered\nQ2: Which blender speed should be used, low, medium or high?\n"),
        "{reply}"
    );
}

#[test]
fn the_plugin_refuses_a_bad_config_at_construction_in_one_line() {
    let host = FakeHost::new();
    let setup = |config: &str| Setup {
        instance: "recipe".into(),
        config_json: config.into(),
        seed: 0,
        base_dir: root().display().to_string().into(),
        run: "test".into(),
    };
    let err = |config: &str| match FactsExpert::new(&setup(config), host.host()) {
        Ok(_) => panic!("{config} was accepted"),
        Err(e) => e.message.to_string(),
    };
    let e = err(
        r#"{"title": "T", "facts": "examples/facts/nope.toml", "embeddings": "target/models/all-MiniLM-L6-v2"}"#,
    );
    assert!(e.contains("nope.toml") && !e.contains('\n'), "{e}");
    let e = err(
        r#"{"title": "T", "facts": "examples/facts/smoothie-recipe.toml", "embeddings": "target/nowhere"}"#,
    );
    assert!(
        e.contains("target/nowhere") && e.contains("make models"),
        "{e}"
    );
    let e = err(
        r#"{"title": "T", "facts": "examples/facts/smoothie-recipe.toml", "embeddings": "target/models/all-MiniLM-L6-v2", "threshold": 1.5}"#,
    );
    assert!(e.contains("threshold = 1.5"), "{e}");
    // A misspelt key of the plugin's config is told the key it is close to.
    let e = err(
        r#"{"title": "T", "facts": "examples/facts/smoothie-recipe.toml", "embeddings": "target/models/all-MiniLM-L6-v2", "treshold": 0.5}"#,
    );
    assert!(
        e.contains("unknown field `treshold` (did you mean threshold?)"),
        "{e}"
    );
    assert!(facts::parse(
        "[[facts]]\nid = \"x\"\nanswer = \"a\"\nquestions = []\n",
        "f.toml"
    )
    .unwrap_err()
    .contains("has no question"));
    // A file that is not the facts format: one line naming the place, not toml's snippet.
    let e = facts::parse("[[facts]]\nid = 3\n", "f.toml").unwrap_err();
    assert_eq!(
        e,
        "f.toml:2:6: facts.id: invalid type: integer `3`, expected a string"
    );
    // And a good one answers through the exported module's guard, as the console calls it.
    let h = moa_plugin_api::testing::Harness::new(crate::root_module());
    let mut e = h
        .expert(setup(r#"{"title": "Task Domain Expert", "facts": "examples/facts/smoothie-recipe.toml", "embeddings": "target/models/all-MiniLM-L6-v2"}"#))
        .unwrap();
    let request = moa_plugin_api::testing::expert_request(
        &["How long should the blender run, in seconds?"],
        "",
    );
    let reply = h.answer(&mut e, request).unwrap();
    assert!(
        reply.process.contains("Q1: Blend for 10 seconds"),
        "{}",
        reply.process
    );
}

#[test]
fn a_misspelt_key_in_a_facts_file_is_told_the_key_it_is_close_to() {
    let text = "[[facts]]\nid = \"a\"\nanswer = \"yes\"\nquestions = [\"q?\"]\nabuot = [\"lid\"]\n";
    let e = crate::facts::parse(text, "f.toml").unwrap_err();
    assert!(e.starts_with("f.toml:5:"), "{e}");
    assert!(
        e.contains("unknown field `abuot` (did you mean about?)"),
        "{e}"
    );
}

#[test]
fn a_recipe_answers_the_inclusion_questions_it_entails_and_forwards_the_rest() {
    let (tea, recipe) = facts::load_file(&root().join("examples/facts/tea-recipe.toml")).unwrap();
    let e = Embedder::load(&model_dir()).unwrap();
    let tea = FactsExpert::with("Task Domain Expert".into(), tea, e, DEFAULT_THRESHOLD)
        .unwrap()
        .with_recipe(recipe);
    let ask = |label: &str, description: &str, id: &str| {
        question(label, &moa_plugin_api::inclusion::question(description, id))
    };
    let qs = vec![
        ask("Q1", "fill the kettle with water", "FillKettle"),
        ask("Q2", "pour a dash of milk into the cup", "AddMilk"),
        ask("Q3", "drop one lemon slice into the cup", "AddLemonSlice"),
        ask("Q4", "put a slice of bread into the toaster", "ToastBread"),
        // `without` before `uses`: the honey is stirred in, and still left out.
        ask("Q5", "stir a spoon of honey into the cup", "AddHoneySpoon"),
    ];
    let reply = tea.reply(&qs).unwrap();
    let residual: Vec<moa_console::dialogue::Question> = qs
        .iter()
        .map(|q| moa_console::dialogue::Question::new(q.label.to_string(), q.text.to_string()))
        .collect();
    let (answers, rest, notes) = moa_console::dialogue::apply_reply("recipe", &residual, &reply);
    assert!(!notes.unparseable, "{reply}");
    let said: Vec<(&str, &str)> = answers
        .iter()
        .map(|a| (a.question.label.as_str(), a.text.as_str()))
        .collect();
    assert_eq!(
        said,
        [
            ("Q1", "Yes: the tea uses kettle."),
            ("Q2", "No: the tea is made without milk."),
            ("Q5", "No: the tea is made without honey."),
        ],
        "{reply}"
    );
    // The guest's choice and what the recipe does not name go on, as asked.
    assert_eq!(rest, [residual[2].clone(), residual[3].clone()], "{reply}");
    // An expert without a recipe (the robot's) forwards every inclusion question.
    let robot = expert("aloha-robot").reply(&qs).unwrap();
    let (answers, rest, _) = moa_console::dialogue::apply_reply("robot", &residual, &robot);
    assert!(answers.is_empty(), "{robot}");
    assert_eq!(rest, residual, "{robot}");
}

#[test]
fn a_recipe_names_a_step_in_the_steps_own_words() {
    // The smoothie's entry `strawberr` is a prefix; the answer says the word.
    let (_, recipe) =
        facts::load_file(&root().join("examples/facts/smoothie-recipe.toml")).unwrap();
    let recipe = recipe.expect("the smoothie's facts hold a recipe");
    match recipe.verdict("pick one strawberry and drop it into the blender jar") {
        facts::Verdict::Uses(x) => assert_eq!(x, "strawberry"),
        _ => panic!("the recipe uses strawberries"),
    }
    assert!(matches!(
        recipe.verdict("toast a slice of bread"),
        facts::Verdict::Silent
    ));
}
