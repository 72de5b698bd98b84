//! checker-vlm: a condition checker that asks a vision-language model, through the
//! host's `llm` service, whether a condition holds, from the camera images taken
//! just before and just after the last action (the paper's VLM judge). The console
//! holds the model's settings and keys (`[models.NAME]`) and records every exchange;
//! this plugin builds the question, encodes the images as PNG and reads the verdict.

use base64::engine::general_purpose::STANDARD as BASE64;
use base64::Engine as _;
use minijinja::{context, Environment};
use moa_plugin_api::*;
use serde::Deserialize;
use std::collections::BTreeMap;

const PROMPT: &str = include_str!("../../../prompts/check_condition.j2");

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    /// `[models.NAME]` of the session: a model that takes images.
    model: String,
    /// Which cameras to send (default: every image of the observation).
    #[serde(default)]
    cameras: Vec<String>,
    /// What each condition ID means, for the prompt.
    #[serde(default)]
    descriptions: BTreeMap<String, String>,
    temperature: Option<f64>,
}

pub struct VlmChecker {
    config: Config,
    host: Host,
    env: Environment<'static>,
}

#[derive(Debug, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Said {
    Holds,
    DoesNotHold,
    Uncertain,
}

#[derive(Debug, Deserialize)]
struct VerdictReply {
    verdict: Said,
    #[serde(default)]
    reason: String,
}

fn schema() -> serde_json::Value {
    serde_json::json!({
        "type": "object",
        "properties": {
            "verdict": {"type": "string", "enum": ["holds", "does_not_hold", "uncertain"]},
            "reason": {"type": "string"}
        },
        "required": ["verdict", "reason"],
        "additionalProperties": false
    })
}

impl VlmChecker {
    pub fn new(setup: &Setup, host: Host) -> Result<VlmChecker, PluginError> {
        let config: Config = serde_json::from_str(&setup.config_json).map_err(|e| {
            PluginError::invalid_config(format!("[{}] of checker-vlm: {e}", setup.instance))
        })?;
        let mut env = Environment::new();
        env.set_undefined_behavior(minijinja::UndefinedBehavior::Strict);
        env.add_template("check", PROMPT)
            .map_err(|e| PluginError::backend(format!("built-in template: {e}")))?;
        Ok(VlmChecker { config, host, env })
    }

    /// The images to send from one observation, in the configured camera order.
    fn images<'o>(&self, obs: &'o Observation, which: &str) -> Result<Vec<&'o Image>, PluginError> {
        if self.config.cameras.is_empty() {
            if obs.images.is_empty() {
                return Err(PluginError::invalid_input(format!(
                    "the {which} observation has no images (does the robot have cameras?)"
                )));
            }
            return Ok(obs.images.iter().collect());
        }
        self.config
            .cameras
            .iter()
            .map(|c| {
                obs.images
                    .iter()
                    .find(|i| i.camera.as_str() == c)
                    .ok_or_else(|| {
                        let have: Vec<&str> =
                            obs.images.iter().map(|i| i.camera.as_str()).collect();
                        PluginError::invalid_input(format!(
                            "the {which} observation has no camera {c:?} (it has {have:?})"
                        ))
                    })
            })
            .collect()
    }

    /// The `llm` request for one check (text, then before images, then after).
    pub fn request(&self, req: &CheckRequest) -> Result<serde_json::Value, PluginError> {
        let after = self.images(&req.after, "after")?;
        let mut shown: Vec<&Image> = Vec::new();
        if req.action_between {
            shown.extend(self.images(&req.before, "before")?);
        }
        shown.extend(&after);
        let ports: Vec<serde_json::Value> = req
            .ports
            .iter()
            .map(|p| serde_json::json!({"key": p.0.as_str(), "value": p.1.as_str()}))
            .collect();
        let cameras: Vec<&str> = after.iter().map(|i| i.camera.as_str()).collect();
        let text = self
            .env
            .get_template("check")
            .and_then(|t| {
                t.render(context! {
                    action_between => req.action_between,
                    per_side => after.len(),
                    cameras => cameras.join(", "),
                    predicate => req.predicate_id.as_str(),
                    description => self.config.descriptions.get(req.predicate_id.as_str()),
                    node_name => req.node_name.as_str(),
                    ports => ports,
                })
            })
            .map_err(|e| PluginError::backend(format!("check template: {e:#}")))?;
        let mut parts = vec![serde_json::json!({"type": "text", "text": text})];
        for image in shown {
            parts.push(serde_json::json!({
                "type": "image",
                "mime": "image/png",
                "base64": BASE64.encode(png_of(image)?),
            }));
        }
        let mut body = serde_json::json!({
            "messages": [{"role": "user", "parts": parts}],
            "json_schema": schema(),
        });
        if let Some(t) = self.config.temperature {
            body["temperature"] = serde_json::json!(t);
        }
        Ok(body)
    }
}

/// One camera image as a PNG file.
fn png_of(image: &Image) -> Result<Vec<u8>, PluginError> {
    if !image.is_consistent() {
        return Err(PluginError::invalid_input(format!(
            "camera {}: {} bytes for a {}×{} {:?} image",
            image.camera,
            image.data.len(),
            image.width,
            image.height,
            image.encoding
        )));
    }
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, image.width, image.height);
    encoder.set_color(match image.encoding {
        ImageEncoding::Rgb8 => png::ColorType::Rgb,
        ImageEncoding::Mono8 => png::ColorType::Grayscale,
    });
    encoder.set_depth(png::BitDepth::Eight);
    let fail = |e: png::EncodingError| {
        PluginError::backend(format!("camera {}: PNG encoding: {e}", image.camera))
    };
    let mut writer = encoder.write_header().map_err(fail)?;
    writer.write_image_data(&image.data).map_err(fail)?;
    writer.finish().map_err(fail)?;
    Ok(out)
}

/// The verdict in a reply: JSON, possibly inside a ```json fence.
fn parse_verdict(text: &str) -> Result<CheckReply, String> {
    let t = text.trim();
    let t = t
        .strip_prefix("```json")
        .or_else(|| t.strip_prefix("```"))
        .and_then(|r| r.trim_end().strip_suffix("```"))
        .unwrap_or(t)
        .trim();
    let v: VerdictReply = serde_json::from_str(t).map_err(|e| {
        let shown: String = text.chars().take(120).collect();
        format!("the model's reply is not a verdict ({e}): {shown:?}")
    })?;
    Ok(CheckReply {
        verdict: match v.verdict {
            Said::Holds => Verdict::Holds,
            Said::DoesNotHold => Verdict::DoesNotHold,
            Said::Uncertain => Verdict::Uncertain,
        },
        reason: v.reason.into(),
    })
}

impl Checker for VlmChecker {
    fn check(&mut self, req: &CheckRequest) -> Result<CheckReply, PluginError> {
        let body = self.request(req)?;
        let reply = self.host.llm(&self.config.model, &body.to_string())?;
        let v: serde_json::Value = serde_json::from_str(&reply)
            .map_err(|e| PluginError::backend(format!("the host's llm reply is not JSON: {e}")))?;
        let text = v["text"]
            .as_str()
            .ok_or_else(|| PluginError::backend("the host's llm reply has no text"))?;
        parse_verdict(text).map_err(|m| {
            PluginError::backend(format!("{} ({}): {m}", req.predicate_id, self.config.model))
        })
    }
}

moa_plugin_api::export_plugin! {
    name: "checker-vlm",
    description: "a condition checker asking one of the session's vision-language models from the images before and after the action",
    config_example: r#"[checkers.vlm]
plugin = "checker-vlm"
config = { model = "vlm", cameras = ["cam_high"], descriptions = { IsStrawberryInBlender = "the last strawberry landed in the jar" } }"#,
    checker: VlmChecker::new,
}

#[cfg(test)]
mod tests {
    use super::*;
    use moa_plugin_api::abi_stable::std_types::{RVec, Tuple2};
    use moa_plugin_api::testing::FakeHost;

    fn observation(t: f64, shade: u8) -> Observation {
        let image = |camera: &str, encoding, bytes: usize| Image {
            camera: camera.into(),
            width: 2,
            height: 2,
            encoding,
            data: RVec::from(vec![shade; 4 * bytes]),
        };
        Observation {
            timestamp_s: t,
            joints: RVec::new(),
            images: RVec::from(vec![
                image("cam_high", ImageEncoding::Rgb8, 3),
                image("cam_left_wrist", ImageEncoding::Mono8, 1),
            ]),
            sim_state_json: "".into(),
        }
    }

    fn request(action_between: bool) -> CheckRequest {
        CheckRequest {
            predicate_id: "IsStrawberryInBlender".into(),
            node_name: "strawberry in?".into(),
            ports: RVec::from(vec![Tuple2("fruit".into(), "strawberry".into())]),
            before: observation(1.0, 10),
            after: observation(2.0, 200),
            action_between,
        }
    }

    fn checker(config: &str, host: &FakeHost) -> Result<VlmChecker, PluginError> {
        let setup = Setup {
            instance: "vlm".into(),
            config_json: config.into(),
            seed: 0,
            base_dir: ".".into(),
            run: "test".into(),
        };
        VlmChecker::new(&setup, host.host())
    }

    fn decoded(part: &serde_json::Value) -> (u32, u32, png::ColorType, Vec<u8>) {
        let bytes = BASE64.decode(part["base64"].as_str().unwrap()).unwrap();
        let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        buf.truncate(info.buffer_size());
        (info.width, info.height, info.color_type, buf)
    }

    /// Through the exported module and its guard, as the console calls it.
    #[test]
    fn the_harness_gets_the_models_verdict_and_a_bad_config_in_one_line() {
        use moa_plugin_api::testing::{self, Harness};
        let mut h = Harness::new(crate::root_module());
        h.host_mut().llm_reply = Some(
            r#"{"text": "{\"verdict\": \"does_not_hold\", \"reason\": \"the jar is empty\"}"}"#
                .into(),
        );
        let mut c = h
            .checker(testing::setup(
                "vlm",
                r#"{"model": "vlm", "cameras": ["cam_high"]}"#,
            ))
            .unwrap();
        let info = testing::aloha();
        let r = h
            .check(
                &mut c,
                testing::check_request(
                    "IsStrawberryInBlender",
                    testing::observation(&info),
                    testing::observation(&info),
                ),
            )
            .unwrap();
        assert_eq!(r.verdict, Verdict::DoesNotHold);
        assert_eq!(r.reason.as_str(), "the jar is empty");
        let e = h
            .checker(testing::setup("vlm", r#"{"modle": "vlm"}"#))
            .err()
            .unwrap();
        assert!(
            e.message.contains("modle") && !e.message.contains('\n'),
            "{e}"
        );
    }

    #[test]
    fn the_model_sees_the_condition_and_the_images_before_and_after() {
        let mut host = FakeHost::new();
        host.llm_reply = Some(
            r#"{"text": "{\"verdict\": \"holds\", \"reason\": \"a strawberry is in the jar\"}"}"#
                .into(),
        );
        let mut c = checker(
            r#"{"model": "vlm", "cameras": ["cam_high"], "descriptions": {"IsStrawberryInBlender": "the last strawberry landed in the jar"}}"#,
            &host,
        )
        .unwrap();
        let reply = c.check(&request(true)).unwrap();
        assert_eq!(reply.verdict, Verdict::Holds);
        assert_eq!(reply.reason.as_str(), "a strawberry is in the jar");
        let rec = host.recorded.lock().unwrap();
        let (model, body) = &rec.llm_requests[0];
        assert_eq!(model, "vlm");
        let body: serde_json::Value = serde_json::from_str(body).unwrap();
        let parts = body["messages"][0]["parts"].as_array().unwrap();
        assert_eq!(parts.len(), 3, "text, before, after");
        let text = parts[0]["text"].as_str().unwrap();
        assert!(
            text.contains(
                "Condition: IsStrawberryInBlender: the last strawberry landed in the jar"
            ),
            "{text}"
        );
        assert!(
            text.contains("just before the robot's last action"),
            "{text}"
        );
        assert!(text.contains("- fruit = strawberry"), "{text}");
        let (w, h, color, pixels) = decoded(&parts[1]);
        assert_eq!((w, h, color), (2, 2, png::ColorType::Rgb));
        assert_eq!(pixels, vec![10; 12], "the before image first");
        assert_eq!(decoded(&parts[2]).3, vec![200; 12], "then the after image");
        assert_eq!(
            body["json_schema"]["required"],
            serde_json::json!(["verdict", "reason"])
        );
    }

    #[test]
    fn without_an_action_only_the_scene_now_is_sent_from_every_camera() {
        let mut host = FakeHost::new();
        host.llm_reply = Some(
            r#"{"text": "```json\n{\"verdict\": \"does_not_hold\", \"reason\": \"empty\"}\n```"}"#
                .into(),
        );
        let mut c = checker(r#"{"model": "vlm"}"#, &host).unwrap();
        assert_eq!(
            c.check(&request(false)).unwrap().verdict,
            Verdict::DoesNotHold
        );
        let rec = host.recorded.lock().unwrap();
        let body: serde_json::Value = serde_json::from_str(&rec.llm_requests[0].1).unwrap();
        let parts = body["messages"][0]["parts"].as_array().unwrap();
        assert_eq!(
            parts.len(),
            3,
            "text and the two cameras of the after observation"
        );
        assert!(parts[0]["text"].as_str().unwrap().contains("No action ran"));
        let (_, _, color, pixels) = decoded(&parts[2]);
        assert_eq!((color, pixels), (png::ColorType::Grayscale, vec![200; 4]));
    }

    #[test]
    fn uncertain_is_a_verdict_and_garbage_is_an_error_naming_the_condition() {
        let mut host = FakeHost::new();
        host.llm_reply =
            Some(r#"{"text": "{\"verdict\": \"uncertain\", \"reason\": \"occluded\"}"}"#.into());
        let mut c = checker(r#"{"model": "vlm"}"#, &host).unwrap();
        assert_eq!(c.check(&request(true)).unwrap().verdict, Verdict::Uncertain);
        for garbage in [
            r#"{"text": "yes, it holds"}"#,
            r#"{"text": "{\"verdict\": \"maybe\"}"}"#,
        ] {
            host.llm_reply = Some(garbage.into());
            let mut c = checker(r#"{"model": "vlm"}"#, &host).unwrap();
            let e = c.check(&request(true)).unwrap_err();
            assert!(
                e.message
                    .contains("IsStrawberryInBlender (vlm): the model's reply is not a verdict"),
                "{}",
                e.message
            );
        }
    }

    #[test]
    fn bad_configs_cameras_and_a_missing_model_service_are_clear() {
        let host = FakeHost::new();
        let e = checker(r#"{"cameras": ["cam_high"]}"#, &host)
            .err()
            .unwrap();
        assert!(
            e.message
                .contains("[vlm] of checker-vlm: missing field `model`"),
            "{}",
            e.message
        );
        let mut c = checker(r#"{"model": "vlm", "cameras": ["cam_low"]}"#, &host).unwrap();
        let e = c.check(&request(true)).unwrap_err();
        assert!(e.message.contains("no camera \"cam_low\""), "{}", e.message);
        let mut c = checker(r#"{"model": "vlm"}"#, &host).unwrap();
        let e = c.check(&request(true)).unwrap_err();
        assert_eq!(e.kind, ErrorKind::NotConfigured, "{}", e.message);
    }
}
