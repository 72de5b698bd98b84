//! The OpenAI-compatible provider against a real local inference server:
//! llama.cpp's `llama-server` (build 11434, `make llama-server`) serving
//! SmolLM2-135M on 127.0.0.1. Whole `plan` sessions in steps mode (with an LLM
//! expert in the cascade) and in XML mode, the planner's grammars as the
//! server parses them, and what the server sends back: replies and their
//! usage, its error bodies, its context-length error, its 503 while loading,
//! a wrong key, and a client timeout.

use moa_console::dialogue::planner::{questions_grammar, tree_grammar};
use moa_console::dialogue::steps;
use moa_console::dialogue::vocabulary::{Entry, Vocabulary};
use moa_console::llm::{Constraint, LlmError, OpenAi, Provider, Request, RetryPolicy};
use moa_e2e_tests::{built, console_in, json_lines, plugin_dir, target_dir};
use serde_json::Value;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The GGUF `make models` unpacks (llama.cpp reads its Q4_1 as it is).
fn gguf() -> PathBuf {
    let p = target_dir().join("models/smollm2/SmolLM2-135M-Instruct.Q4_1.gguf");
    assert!(p.exists(), "{} is missing: run `make models`", p.display());
    p
}

/// A llama-server child on a free port of 127.0.0.1, killed when dropped
/// (a failing test's unwinding included).
struct LlamaServer {
    child: Child,
    url: String,
    log: tempfile::NamedTempFile,
}

impl LlamaServer {
    /// Started with the model, 2 threads, one slot of `ctx` tokens, and
    /// `extra`; not yet waited for.
    fn spawn(ctx: u32, extra: &[&str]) -> LlamaServer {
        let bin = target_dir().join("llama-server");
        assert!(
            bin.exists(),
            "{} is missing: run `make llama-server` (make test does)",
            bin.display()
        );
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let log = tempfile::NamedTempFile::new().unwrap();
        // One open file for both streams (two would overwrite each other).
        let out = log.reopen().unwrap();
        let child = Command::new(bin)
            .arg("-m")
            .arg(gguf())
            .args(["--host", "127.0.0.1", "--port", &port.to_string()])
            .args([
                "-c",
                &ctx.to_string(),
                "-np",
                "1",
                "-t",
                "2",
                "-a",
                "smollm2",
            ])
            .args(extra)
            .stdin(Stdio::null())
            .stdout(out.try_clone().unwrap())
            .stderr(out)
            .spawn()
            .unwrap();
        LlamaServer {
            child,
            url: format!("http://127.0.0.1:{port}"),
            log,
        }
    }

    fn start(ctx: u32, extra: &[&str]) -> LlamaServer {
        let mut s = LlamaServer::spawn(ctx, extra);
        s.wait_ready();
        s
    }

    /// Until `/health` answers 200 (60 s at most; the log's end if not).
    fn wait_ready(&mut self) {
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(60) {
            if let Some(status) = self.child.try_wait().unwrap() {
                panic!("llama-server exited ({status}):\n{}", self.log_tail());
            }
            if health(&self.url) == Some(200) {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!("llama-server not ready in 60 s:\n{}", self.log_tail());
    }

    fn log_tail(&self) -> String {
        let log = std::fs::read_to_string(self.log.path()).unwrap_or_default();
        let lines: Vec<&str> = log.lines().collect();
        lines[lines.len().saturating_sub(30)..].join("\n")
    }

    /// The provider as a session's `[models.NAME]` would build it.
    fn provider(&self, constraint: Constraint, timeout: Duration, retries: u32) -> OpenAi {
        let mut p = OpenAi::new(
            "local",
            &format!("{}/v1", self.url),
            "smollm2",
            None,
            timeout,
        )
        .unwrap();
        p.temperature = Some(0.0);
        p.constraint = constraint;
        p.retry = RetryPolicy {
            retries,
            backoff: Duration::from_millis(100),
        };
        p
    }
}

impl Drop for LlamaServer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `GET /health`'s status, or None while nothing answers.
fn health(url: &str) -> Option<u16> {
    let addr = url.strip_prefix("http://")?;
    let mut s = TcpStream::connect(addr).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(2))).ok()?;
    write!(s, "GET /health HTTP/1.0\r\nHost: {addr}\r\n\r\n").ok()?;
    let mut head = String::new();
    s.read_to_string(&mut head).ok()?;
    head.split_whitespace().nth(1)?.parse().ok()
}

fn ask(text: &str, max_tokens: u32, grammar: Option<String>) -> Request {
    let mut r = Request::user(text);
    r.max_tokens = Some(max_tokens);
    r.grammar = grammar;
    r
}

/// The smoothie's vocabulary, trimmed: what the planner's grammars are built over.
fn vocabulary() -> Vocabulary {
    let mut put = Entry::plain(
        "PutOneStrawberryInBlender",
        "drop a strawberry into the jar",
    );
    put.count = Some("How many strawberries go into the smoothie?".into());
    Vocabulary {
        actions: vec![
            put,
            Entry::plain("SwitchBlenderOn", "start the blender"),
            Entry::plain("InformStaffProblem", "alert the staff that a step failed"),
        ],
        conditions: vec![Entry::plain("IsBlenderOn", "the blender runs")],
        staff: Some("InformStaffProblem".into()),
        ..Vocabulary::default()
    }
}

#[test]
fn the_planners_grammars_hold_on_the_server_and_replies_decode() {
    let s = LlamaServer::start(1024, &[]);
    let p = s.provider(Constraint::Grammar, Duration::from_secs(60), 0);
    let v = vocabulary();

    // A plain reply, with the usage the server counts.
    let r = p.complete(&ask("Say hello.", 8, None)).unwrap();
    assert!(!r.text.is_empty());
    assert_eq!(r.model, "smollm2");
    assert!(r.prompt_tokens.unwrap() > 5, "{r:?}");
    assert!((1..=8).contains(&r.completion_tokens.unwrap()), "{r:?}");
    assert_eq!(r.attempts, 1);

    // Each grammar the planner sends, as GBNF: the server parses it (a grammar
    // it cannot read is an HTTP 400) and the reply is in it.
    let yes_no = "start: \"yes\" | \"no\"\n".to_string();
    let r = p
        .complete(&ask(
            "Is Paris the capital of France? Answer yes or no.",
            4,
            Some(yes_no),
        ))
        .unwrap();
    assert!(["yes", "no"].contains(&r.text.as_str()), "{:?}", r.text);

    let g = steps::grammar(&v).unwrap();
    let r = p
        .complete(&ask("Plan a smoothie, one step per line.", 48, Some(g)))
        .unwrap();
    // Cut by max_tokens at worst mid-line: every whole line is a step.
    assert!(r.text.starts_with("1. "), "{:?}", r.text);
    let whole = &r.text[..r.text.rfind('\n').map_or(0, |i| i + 1)];
    let list = steps::parse(whole, &v).unwrap_or_else(|e| panic!("{e}: {:?}", r.text));
    assert_eq!(list.len(), whole.lines().count(), "{:?}", r.text);

    let r = p
        .complete(&ask(
            "Write a behavior tree for a smoothie.",
            24,
            Some(tree_grammar(&v)),
        ))
        .unwrap();
    // The grammar's fixed start, as far as 24 tokens reach.
    let head = "<root BTCPP_format=\"4\" main_tree_to_execute=\"MainTree\">\n<BehaviorTree";
    assert!(
        r.text.len() > 10 && (head.starts_with(&r.text) || r.text.starts_with(head)),
        "{:?}",
        r.text
    );
    let r = p
        .complete(&ask(
            "What do you need to know?",
            24,
            Some(questions_grammar(3)),
        ))
        .unwrap();
    assert!(
        r.text == "NONE" || r.text.starts_with("Q1: "),
        "{:?}",
        r.text
    );
    let count = steps::value_grammar(None, &steps::Param::Count, "Two, please.");
    let r = p
        .complete(&ask(
            "How many strawberries? The operator said: Two, please.",
            4,
            Some(count),
        ))
        .unwrap();
    // The answer names one count, and the grammar offers only it, as written.
    assert_eq!(r.text, "Two");

    // A JSON schema through `response_format`, the default constraint.
    let p = s.provider(Constraint::JsonSchema, Duration::from_secs(60), 0);
    let mut req = ask("Is the sky blue? Reply in JSON.", 24, None);
    req.json_schema = Some(serde_json::json!({
        "type": "object",
        "properties": {"answer": {"type": "string", "enum": ["yes", "no"]}},
        "required": ["answer"],
        "additionalProperties": false
    }));
    let r = p.complete(&req).unwrap();
    let v: Value = serde_json::from_str(&r.text).unwrap_or_else(|e| panic!("{e}: {:?}", r.text));
    assert!(v["answer"] == "yes" || v["answer"] == "no", "{v}");
}

#[test]
fn the_servers_errors_are_one_line_and_only_the_transient_ones_retried() {
    // While the model loads the server answers 503 (or is not yet listening):
    // retried until it is ready.
    let mut s = LlamaServer::spawn(256, &["--api-key", "sk-local-test"]);
    let mut p = s.provider(Constraint::Grammar, Duration::from_secs(30), 20);
    p.api_key = Some("sk-local-test".into());
    let r = p.complete(&ask("Hi", 2, None)).unwrap();
    assert!(
        r.attempts > 1,
        "the first attempt came before the model was loaded"
    );
    s.wait_ready();

    // A prompt past the context (-c 256): HTTP 400 with the server's reason,
    // one line, not retried (a GaveUp would say it was).
    let long = "the blender runs and the lid is on the jar. ".repeat(60);
    let e = p.complete(&ask(&long, 4, None)).unwrap_err();
    let line = e.to_string();
    assert!(matches!(e, LlmError::Http { status: 400, .. }), "{line}");
    assert!(line.contains("exceed_context_size_error"), "{line}");
    assert!(line.contains("context size"), "{line}");
    assert!(!line.contains('\n'), "{line}");

    // A wrong key: 401, not retried, the key nowhere in the error.
    p.api_key = Some("sk-wrong".into());
    let e = p.complete(&ask("Hi", 2, None)).unwrap_err();
    assert!(matches!(e, LlmError::Http { status: 401, .. }), "{e}");
    assert!(!e.to_string().contains("sk-wrong"), "{e}");

    // A grammar the server cannot parse (GBNF has no rule `nothing`): its 400.
    p.api_key = Some("sk-local-test".into());
    let mut req = ask("Hi", 2, None);
    req.grammar = Some("start: nothing\n".into());
    let e = p.complete(&req).unwrap_err();
    assert!(matches!(e, LlmError::Http { status: 400, .. }), "{e}");
    // A grammar with no GBNF form never reaches the server.
    req.grammar = Some("start: /^a/\n".into());
    let e = p.complete(&req).unwrap_err().to_string();
    assert!(
        e.starts_with("local: constraint = \"grammar\": grammar line 1: /^a/: an anchor"),
        "{e}"
    );
}

#[test]
fn a_long_generation_times_out_and_the_server_serves_the_next_call() {
    let s = LlamaServer::start(512, &[]);
    let story = "Write a long story about a blender, at least a thousand words.";
    let p = s.provider(Constraint::Off, Duration::from_millis(300), 1);
    let t0 = Instant::now();
    let e = p.complete(&ask(story, 400, None)).unwrap_err();
    assert!(
        matches!(&e, LlmError::GaveUp { attempts: 2, last, .. } if matches!(**last, LlmError::Timeout { .. })),
        "{e}"
    );
    assert!(t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());
    // The abandoned generations do not wedge the server's one slot for long.
    let p = s.provider(Constraint::Off, Duration::from_secs(60), 0);
    let r = p.complete(&ask("Say hi.", 4, None)).unwrap();
    assert!(!r.text.is_empty());
}

/// A session file for `plan` against the server, in `mode`.
/// XML mode's trees are cut at 96 tokens (a tree the grammar bounds may run
/// to a thousand; a cut one is repaired, then refused): the test's time.
fn session(dir: &Path, url: &str, mode: &str, experts: bool) -> PathBuf {
    let max_tokens = if mode == "xml" { 96 } else { 32 };
    let expert = if experts {
        format!(
            "[models.experts]\nprovider = \"openai\"\nbase_url = \"{url}/v1\"\nmodel = \"smollm2\"\n\
             temperature = 0.0\nmax_tokens = 48\n\n\
             [[experts]]\nname = \"recipe\"\nplugin = \"expert-llm\"\n\
             config = {{ title = \"Task Domain Expert\", model = \"experts\", prerequisites = \"recipe.md\" }}\n\n"
        )
    } else {
        String::new()
    };
    std::fs::write(
        dir.join("recipe.md"),
        "A strawberry smoothie takes three strawberries, blended on high for 20 seconds.\n",
    )
    .unwrap();
    let text = format!(
        "plugin_dirs = [\".\"]\nstore = \"sessions.sqlite\"\n\n\
         [models.planner]\nprovider = \"openai\"\nbase_url = \"{url}/v1\"\nmodel = \"smollm2\"\n\
         constraint = \"grammar\"\ntemperature = 0.0\nmax_tokens = {max_tokens}\ntimeout_s = 300\nretries = 1\n\n\
         {expert}\
         [planner]\nmodel = \"planner\"\nmode = \"{mode}\"\nmax_turns = 3\nmax_questions = 3\nmax_repairs = 1\n\n\
         [vocabulary.actions]\nInformStaffProblem = \"alert the staff that a step failed\"\n\
         SwitchBlenderOn = \"start the blender\"\n\n\
         [vocabulary.actions.PutOneStrawberryInBlender]\n\
         description = \"pick one strawberry and drop it into the blender jar\"\n\
         verify = \"IsStrawberryInBlender\"\n\
         count = \"How many strawberries go into the smoothie?\"\n\n\
         [vocabulary.conditions]\nIsStrawberryInBlender = \"the last strawberry landed in the jar\"\n\
         IsBlenderOn = \"the blender runs\"\n"
    );
    let path = dir.join("session.toml");
    std::fs::write(&path, text).unwrap();
    std::fs::write(
        dir.join("answers.toml"),
        "[answers]\n\"*\" = \"Three, please.\"\n",
    )
    .unwrap();
    path
}

fn plan(dir: &Path, session: &Path) -> (std::process::Output, Vec<Value>) {
    let out = console_in(dir)
        .args([
            "plan",
            "--json",
            "--instruction",
            "Make a strawberry smoothie",
        ])
        .args(["--answers", "answers.toml", "--out", "plans", "--config"])
        .arg(session)
        .output()
        .unwrap();
    let ev = json_lines(&out.stdout);
    (out, ev)
}

/// `moa-console bt check` accepts the planned tree.
fn assert_loads(tree: &Path) {
    let check = Command::new(built("moa-console"))
        .args(["bt", "check"])
        .arg(tree)
        .output()
        .unwrap();
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stdout)
    );
}

fn exchanges(dir: &Path, session: &str) -> Vec<Value> {
    let export = console_in(dir)
        .args(["sessions", "export", session, "--store", "sessions.sqlite"])
        .output()
        .unwrap();
    let v: Value = serde_json::from_slice(&export.stdout).unwrap();
    v["exchanges"].as_array().unwrap().clone()
}

#[test]
fn plan_in_steps_mode_against_llama_server_with_an_llm_expert() {
    let s = LlamaServer::start(2048, &[]);
    let dir = plugin_dir(&["expert-llm"]);
    let session = session(dir.path(), &s.url, "steps", true);
    let (out, ev) = plan(dir.path(), &session);
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let of = |k: &str| ev.iter().filter(|e| e["event"] == k).collect::<Vec<_>>();
    // One yes-or-no call per step action (the staff alert is no step), each
    // answered under the grammar the server enforces.
    let calls = of("LLM_CALL");
    assert!(calls.iter().all(|c| c["error"].is_null()), "{calls:?}");
    let done = of("DONE")[0].clone();
    let tree = dir.path().join(done["tree"].as_str().unwrap());
    assert_loads(&tree);
    let xml = std::fs::read_to_string(&tree).unwrap();
    assert!(
        xml.contains("<Action ID=\"PutOneStrawberryInBlender\""),
        "{xml}"
    );
    let ex = exchanges(dir.path(), done["session"].as_str().unwrap());
    let decisions: Vec<&str> = ex
        .iter()
        .filter(|x| x["request"]["grammar"] == "start: \"yes\" | \"no\"\n")
        .map(|x| x["reply"]["text"].as_str().unwrap())
        .collect();
    assert_eq!(decisions.len(), 2, "{ex:?}");
    assert!(
        decisions.iter().all(|d| ["yes", "no"].contains(d)),
        "{decisions:?}"
    );
    // The count question went to the expert first: it answered or abstained
    // (a 135M model's #Process text may not parse), then the operator if not.
    let asked = of("EXPERT_ASKED");
    assert!(!asked.is_empty(), "{ev:?}");
    let replied = of("EXPERT_REPLIED");
    assert_eq!(replied.len(), asked.len());
    for r in &replied {
        assert_eq!(r["expert"], "recipe");
        assert!(r["failed"].is_null() || r["failed"] == false, "{r}");
    }
    let answers = of("ANSWER");
    assert!(!answers.is_empty());
    assert!(
        answers
            .iter()
            .all(|a| a["by"] == "recipe" || a["by"] == "operator"),
        "{answers:?}"
    );
    assert!(ex
        .iter()
        .any(|x| x["request"]["messages"][0]["parts"][0]["text"]
            .as_str()
            .is_some_and(|t| t.contains("Task Domain Expert"))));
}

#[test]
fn plan_in_xml_mode_against_llama_server_loads_or_fails_in_one_line() {
    let s = LlamaServer::start(2048, &[]);
    let dir = tempfile::tempdir().unwrap();
    let session = session(dir.path(), &s.url, "xml", false);
    let (out, ev) = plan(dir.path(), &session);
    let of = |k: &str| ev.iter().filter(|e| e["event"] == k).collect::<Vec<_>>();
    let first = of("LLM_CALL");
    assert_eq!(first[0]["purpose"], "generate", "{ev:?}");
    if out.status.success() {
        let done = of("DONE")[0].clone();
        let tree = dir.path().join(done["tree"].as_str().unwrap());
        assert_loads(&tree);
    } else {
        // A tree that the grammar allowed but the validator refused, repaired
        // max_repairs times: exit 1, the reason in one error line.
        assert_eq!(
            out.status.code(),
            Some(1),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let ended = of("SESSION_ENDED");
        assert_eq!(ended.len(), 1, "{ev:?}");
        assert!(!of("PLANNER_REPAIR").is_empty(), "{ev:?}");
    }
}
