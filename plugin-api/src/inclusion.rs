//! The planner's inclusion question, as the host writes it and an expert reads
//! it: whether the task needs one step of the robot's vocabulary ("Is this step
//! needed: drop one lemon slice into the cup (AddLemonSlice)?"). Experts see a
//! question's text only; this is the one form both sides share.

/// How every inclusion question begins.
pub const PREFIX: &str = "Is this step needed: ";

/// The inclusion question of the action `id`, described as `description`.
pub fn question(description: &str, id: &str) -> String {
    format!("{PREFIX}{} ({id})?", description.trim())
}

/// The step an inclusion question asks of: its description and its action's
/// ID; None for any other question.
pub fn step_of(text: &str) -> Option<(&str, &str)> {
    let rest = text.trim().strip_prefix(PREFIX)?.strip_suffix(")?")?;
    let (description, id) = rest.rsplit_once(" (")?;
    (!description.is_empty() && !id.is_empty()).then_some((description, id))
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_question_reads_back_as_its_step() {
        let q = super::question("drop one lemon slice into the cup", "AddLemonSlice");
        assert_eq!(
            q,
            "Is this step needed: drop one lemon slice into the cup (AddLemonSlice)?"
        );
        assert_eq!(
            super::step_of(&q),
            Some(("drop one lemon slice into the cup", "AddLemonSlice"))
        );
        assert_eq!(
            super::step_of("How many lemon slices go into the tea?"),
            None
        );
    }
}
