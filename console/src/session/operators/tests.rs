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
