//! Any bytes as an expert's #Process reply and as planner questions: nothing
//! panics, and the partition holds (answers only from the residual, once each,
//! the rest forwarded unchanged).
#![no_main]

use libfuzzer_sys::fuzz_target;
use moa_console::dialogue::{apply_reply, parse_questions, Question};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let mut residual = parse_questions(&text);
    residual.truncate(16);
    if residual.is_empty() {
        residual = (1..=4)
            .map(|i| Question {
                label: format!("Q{i}"),
                text: format!("question {i}"),
            })
            .collect();
    }
    let (answered, rest, _) = apply_reply("fuzz", &residual, &text);
    assert_eq!(answered.len() + rest.len(), residual.len());
    for a in &answered {
        assert!(residual.contains(&a.question));
        assert!(!rest.contains(&a.question));
    }
    for q in &rest {
        assert!(residual.contains(q));
    }
});
