//! Tests of `operators.rs`.

use super::stdin::read_json_line_from;
use super::*;
use crate::dialogue::Question;

#[test]
fn an_answer_outside_its_question_is_an_error_naming_the_entry() {
    use crate::dialogue::questions::Allowed;
    let mut op = FileOperator(
        toml::from_str("[answers]\nspeed = \"as fast as it goes\"\n\"*\" = \"Two.\"\n").unwrap(),
    );
    let speed = Question {
        allowed: Some(Allowed::Choice {
            choices: vec!["low".into(), "high".into()],
        }),
        ..Question::new("Q1", "Which blender speed should be used?")
    };
    let e = op.answer(1, &speed).unwrap_err();
    assert_eq!(
        e,
        "answers file: [answers] \"speed\" = \"as fast as it goes\" does not answer Q1 (\"Which blender speed should be used?\"): the answer names none of low, high; allowed: one of: low, high"
    );
    let count = Question {
        allowed: Some(Allowed::Count { max: 99 }),
        ..Question::new("Q2", "How many kiwi pieces?")
    };
    assert_eq!(op.answer(1, &count).unwrap().as_deref(), Some("Two."));
}

#[test]
fn an_answers_file_that_is_not_one_is_refused_in_one_line_with_its_place() {
    let dir = std::env::temp_dir().join(format!("moa-answers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("answers.toml");
    std::fs::write(&path, "[answers]\nQ1 = \"high\"\nQ2 = [3]\n").unwrap();
    let path = path.display().to_string();
    let e = FileOperator::load(&path).err().unwrap();
    assert_eq!(
        e,
        format!("not an answers file: {path}:3:6: answers.Q2: an answer: text, or a number where a choice or a count is asked")
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_line_without_end_is_refused_after_its_bound() {
    let mut zeros = std::io::BufReader::new(std::io::repeat(0));
    let e = read_json_line_from(&mut zeros).unwrap_err();
    assert_eq!(
        e,
        "stdin: a line is over 1024 KiB; an answer is one JSON line"
    );
    let mut ok = std::io::Cursor::new(b"{\"accept\": true}\nrest".to_vec());
    assert_eq!(read_json_line_from(&mut ok).unwrap()["accept"], true);
    let mut bad = std::io::Cursor::new(b"\x1b[2Jnope\n".to_vec());
    let e = read_json_line_from(&mut bad).unwrap_err();
    assert!(e.ends_with("\\u{1b}[2Jnope"), "{e}");
}

/// `speed = 3` used to be refused as "invalid type: integer": a number is
/// read as its digits, and checked as typed text would be.
#[test]
fn a_number_answers_a_choice_or_a_count_in_a_file_and_on_stdin() {
    use crate::dialogue::questions::Allowed;
    let mut op =
        FileOperator(toml::from_str("[answers]\nspeed = 3\nkiwi = 2\nwait = 2.5\n").unwrap());
    let speed = Question {
        allowed: Some(Allowed::Choice {
            choices: vec!["1".into(), "2".into(), "3".into()],
        }),
        ..Question::new("Q1", "Which blender speed should be used?")
    };
    assert_eq!(op.answer(1, &speed).unwrap().as_deref(), Some("3"));
    let count = Question {
        allowed: Some(Allowed::Count { max: 1 }),
        ..Question::new("Q2", "How many kiwi pieces?")
    };
    // Checked as text is: 2 is over this question's bound.
    let e = op.answer(1, &count).unwrap_err();
    assert!(e.contains("\"kiwi\" = \"2\" does not answer Q2"), "{e}");
    let wait = Question::new("Q3", "How long should it wait?");
    assert_eq!(op.answer(1, &wait).unwrap().as_deref(), Some("2.5"));

    let line = |s: &str| serde_json::from_str::<serde_json::Value>(s).unwrap();
    let text = super::stdin::answer_text;
    assert_eq!(
        text(&line(r#"{"label":"Q1","text":3}"#)).as_deref(),
        Some("3")
    );
    assert_eq!(
        text(&line(r#"{"label":"Q1","text":"high"}"#)).as_deref(),
        Some("high")
    );
    assert_eq!(text(&line(r#"{"label":"Q1","text":null}"#)), None);
    assert_eq!(text(&line(r#"{"label":"Q1","text":[3]}"#)), None);
}

#[test]
fn an_answers_files_plain_accept_does_not_keep_a_risky_repair_and_says_which_word_does() {
    let review = |caution: Option<&str>| RepairReview {
        round: 1,
        failure: "banana_or_staff failed".into(),
        path: "banana_or_staff".into(),
        old: Vec::new(),
        new: Vec::new(),
        estimate_old: Some(0.344),
        estimate_new: Some(0.0),
        version: 5,
        tree: "v5.xml".into(),
        caution: caution.map(str::to_string),
    };
    let file = |word: &str| {
        FileOperator(toml::from_str(&format!("[recovery]\ndecision = \"{word}\"\n")).unwrap())
    };
    let risky = review(Some("it lowers the estimate 0.344 → 0.000"));
    match file("accept").decide_repair(&risky).unwrap() {
        RepairChoice::Decline(why) => assert_eq!(
            why,
            "it lowers the estimate 0.344 → 0.000, and the answers file's [recovery] decision = \"accept\" does not keep that (decision = \"accept_risky\" does)"
        ),
        other => panic!("{other:?}"),
    }
    assert_eq!(
        file("accept_risky").decide_repair(&risky).unwrap(),
        RepairChoice::Keep
    );
    // A repair with nothing to caution about: either word keeps it.
    for word in ["accept", "accept_risky"] {
        assert_eq!(
            file(word).decide_repair(&review(None)).unwrap(),
            RepairChoice::Keep
        );
    }
    assert_eq!(
        file("stop").decide_repair(&risky).unwrap(),
        RepairChoice::Stop
    );
    let e = toml::from_str::<AnswersFile>("[recovery]\ndecision = \"keep\"\n").unwrap_err();
    assert!(e.to_string().contains("accept_risky"), "{e}");
}
