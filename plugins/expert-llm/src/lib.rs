//! expert-llm: an expert agent backed by one of the console's models. Each
//! instance has a title, its prerequisites P_k (a file, or a robot platform spec
//! rendered into one) and a model name; it asks the model through the host's
//! `llm` service with the shared #Process template and returns the reply as is
//! (the console parses it and enforces the partition).

use minijinja::{context, Environment};
use moa_plugin_api::*;
use serde::Deserialize;
use std::path::{Path, PathBuf};

const PROCESS: &str = include_str!("../../../prompts/process.j2");
const ROBOT: &str = include_str!("../../../prompts/prerequisites/robot.j2");

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    /// "Robot Expert", "Task Domain Expert", "Commonsense Expert".
    title: String,
    /// `[models.NAME]` of the session.
    model: String,
    /// A file holding P_k.
    prerequisites: Option<PathBuf>,
    /// A robot platform spec (TOML) rendered into P_k.
    platform: Option<PathBuf>,
    temperature: Option<f64>,
}

pub struct LlmExpert {
    title: String,
    model: String,
    prerequisites: String,
    temperature: Option<f64>,
    host: Host,
    env: Environment<'static>,
}

fn read(base: &str, p: &Path) -> Result<String, PluginError> {
    let path = if p.is_relative() {
        Path::new(base).join(p)
    } else {
        p.to_path_buf()
    };
    std::fs::read_to_string(&path)
        .map_err(|e| PluginError::invalid_config(format!("cannot read {}: {e}", path.display())))
}

impl LlmExpert {
    pub fn new(setup: &Setup, host: Host) -> Result<LlmExpert, PluginError> {
        let c: Config = serde_json::from_str(&setup.config_json).map_err(|e| {
            PluginError::invalid_config(format!("[{}] of expert-llm: {e}", setup.instance))
        })?;
        let mut env = Environment::new();
        env.set_undefined_behavior(minijinja::UndefinedBehavior::Strict);
        env.add_template("process", PROCESS)
            .and_then(|_| env.add_template("robot", ROBOT))
            .map_err(|e| PluginError::backend(format!("built-in template: {e}")))?;
        let prerequisites = match (&c.prerequisites, &c.platform) {
            (Some(p), None) => read(&setup.base_dir, p)?,
            (None, Some(p)) => {
                let text = read(&setup.base_dir, p)?;
                let platform: toml::Value = toml::from_str(&text).map_err(|e| {
                    PluginError::invalid_config(moa_plugin_api::diagnostics::error_at(
                        &text,
                        &p.display().to_string(),
                        e.span(),
                        e.message(),
                    ))
                })?;
                env.get_template("robot")
                    .and_then(|t| t.render(context! { platform => platform }))
                    .map_err(|e| PluginError::invalid_config(format!("{}: {e:#}", p.display())))?
            }
            _ => {
                return Err(PluginError::invalid_config(format!(
                    "[{}] of expert-llm: give exactly one of `prerequisites` (a file) or `platform` (a robot spec)",
                    setup.instance
                )))
            }
        };
        Ok(LlmExpert {
            title: c.title,
            model: c.model,
            prerequisites,
            temperature: c.temperature,
            host,
            env,
        })
    }

    pub fn prompt(&self, req: &ExpertRequest) -> Result<String, PluginError> {
        let questions: Vec<serde_json::Value> = req
            .questions
            .iter()
            .map(|q| serde_json::json!({"label": q.label.as_str(), "text": q.text.as_str()}))
            .collect();
        self.env
            .get_template("process")
            .and_then(|t| {
                t.render(context! {
                    title => self.title,
                    prerequisites => self.prerequisites,
                    context => req.context.as_str(),
                    questions => questions,
                })
            })
            .map_err(|e| PluginError::backend(format!("process template: {e:#}")))
    }
}

impl Expert for LlmExpert {
    fn answer(&mut self, req: &ExpertRequest) -> Result<ExpertReply, PluginError> {
        let mut body = serde_json::json!({
            "messages": [{"role": "user", "content": self.prompt(req)?}]
        });
        if let Some(t) = self.temperature {
            body["temperature"] = serde_json::json!(t);
        }
        let reply = self.host.llm(&self.model, &body.to_string())?;
        let v: serde_json::Value = serde_json::from_str(&reply)
            .map_err(|e| PluginError::backend(format!("the host's llm reply is not JSON: {e}")))?;
        let text = v["text"]
            .as_str()
            .ok_or_else(|| PluginError::backend("the host's llm reply has no text"))?;
        Ok(ExpertReply {
            process: text.into(),
        })
    }
}

moa_plugin_api::export_plugin! {
    name: "expert-llm",
    description: "an expert agent answering from its prerequisites with one of the session's models",
    config_example: r#"[[experts]]
name = "robot"
plugin = "expert-llm"
config = { title = "Robot Expert", model = "experts", platform = "examples/platforms/aloha.toml" }"#,
    expert: LlmExpert::new,
}

#[cfg(test)]
mod tests {
    use super::*;
    use moa_plugin_api::abi_stable::std_types::RVec;
    use moa_plugin_api::testing::FakeHost;

    /// Through the exported module and its guard, as the console calls it.
    #[test]
    fn the_harness_gets_the_models_reply_as_the_process_text() {
        use moa_plugin_api::testing::{self, Harness};
        let mut h = Harness::new(crate::root_module());
        h.host_mut().llm_reply = Some(r#"{"text": "b) Answer\nQ1: Two."}"#.into());
        let mut setup = testing::setup(
            "recipe",
            r#"{"title": "Task Domain Expert", "model": "m", "prerequisites": "../../prompts/prerequisites/smoothie.md"}"#,
        );
        setup.base_dir = env!("CARGO_MANIFEST_DIR").into();
        let mut e = h.expert(setup).unwrap();
        let reply = h
            .answer(
                &mut e,
                testing::expert_request(&["How many strawberries?"], "make a smoothie"),
            )
            .unwrap();
        assert_eq!(reply.process.as_str(), "b) Answer\nQ1: Two.");
        let sent = &h.host().recorded.lock().unwrap().llm_requests[0].1;
        assert!(
            sent.contains("2 strawberries, 2 bananas and 1 kiwi"),
            "{sent}"
        );
    }

    #[test]
    fn the_robot_prerequisites_render_from_the_platform_spec_and_the_reply_passes_through() {
        let mut host = FakeHost::new();
        host.llm_reply = Some(r#"{"text": "b) Answer\nQ1: two arms"}"#.into());
        let setup = Setup {
            instance: "robot".into(),
            config_json: r#"{"title": "Robot Expert", "model": "m", "platform": "../../examples/platforms/aloha.toml"}"#.into(),
            seed: 0,
            base_dir: env!("CARGO_MANIFEST_DIR").into(),
            run: "test".into(),
        };
        let mut e = LlmExpert::new(&setup, host.host()).unwrap();
        assert!(
            e.prerequisites.contains("Arms: 2 (left: 6 joints"),
            "{}",
            e.prerequisites
        );
        assert!(e.prerequisites.contains("- PutOneStrawberryInBlender:"));
        let req = ExpertRequest {
            questions: RVec::from(vec![Question {
                label: "Q1".into(),
                text: "How many arms?".into(),
            }]),
            context: "make a smoothie".into(),
        };
        let reply = e.answer(&req).unwrap();
        assert_eq!(reply.process.as_str(), "b) Answer\nQ1: two arms");
        let rec = host.recorded.lock().unwrap();
        let (model, body) = &rec.llm_requests[0];
        assert_eq!(model, "m");
        assert!(body.contains("Q1: How many arms?"), "{body}");
        assert!(
            body.contains("c) Output of questions not answered"),
            "{body}"
        );
    }
}
