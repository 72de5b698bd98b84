//! The prompt templates (`prompts/` of the workspace, compiled in), each
//! replaceable by a file of the same name in a directory.

use minijinja::Environment;
use std::path::Path;

pub const TEMPLATES: [(&str, &str); 12] = [
    (
        "generate_bt.j2",
        include_str!("../../../prompts/generate_bt.j2"),
    ),
    (
        "analyze_uncertainty.j2",
        include_str!("../../../prompts/analyze_uncertainty.j2"),
    ),
    (
        "update_bt.j2",
        include_str!("../../../prompts/update_bt.j2"),
    ),
    (
        "repair_bt.j2",
        include_str!("../../../prompts/repair_bt.j2"),
    ),
    (
        "repair_failure.j2",
        include_str!("../../../prompts/repair_failure.j2"),
    ),
    ("process.j2", include_str!("../../../prompts/process.j2")),
    (
        "steps_vocabulary.j2",
        include_str!("../../../prompts/steps_vocabulary.j2"),
    ),
    (
        "include_step.j2",
        include_str!("../../../prompts/include_step.j2"),
    ),
    (
        "replace_step.j2",
        include_str!("../../../prompts/replace_step.j2"),
    ),
    (
        "update_steps.j2",
        include_str!("../../../prompts/update_steps.j2"),
    ),
    (
        "extract_value.j2",
        include_str!("../../../prompts/extract_value.j2"),
    ),
    (
        "prerequisites/robot.j2",
        include_str!("../../../prompts/prerequisites/robot.j2"),
    ),
];

pub struct Prompts {
    env: Environment<'static>,
}

#[derive(Debug, thiserror::Error)]
#[error("prompt {name}: {message}")]
pub struct PromptError {
    pub name: String,
    pub message: String,
}

impl Prompts {
    pub fn load(dir: Option<&Path>) -> Result<Prompts, PromptError> {
        let mut env = Environment::new();
        env.set_undefined_behavior(minijinja::UndefinedBehavior::Strict);
        env.set_trim_blocks(false);
        for (name, default) in TEMPLATES {
            let text = match dir.map(|d| d.join(name)).filter(|p| p.exists()) {
                Some(p) => std::fs::read_to_string(&p).map_err(|e| PromptError {
                    name: p.display().to_string(),
                    message: e.to_string(),
                })?,
                None => default.to_string(),
            };
            env.add_template_owned(name.to_string(), text)
                .map_err(|e| PromptError {
                    name: name.into(),
                    message: e.to_string(),
                })?;
        }
        Ok(Prompts { env })
    }

    pub fn render(&self, name: &str, ctx: minijinja::Value) -> Result<String, PromptError> {
        let err = |e: minijinja::Error| PromptError {
            name: name.into(),
            message: format!("{e:#}"),
        };
        self.env
            .get_template(name)
            .map_err(err)?
            .render(ctx)
            .map_err(err)
    }
}
