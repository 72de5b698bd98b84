//! The real HTTP clients against scripted servers on 127.0.0.1: requests as the
//! APIs expect them, retries on 429 / 500, timeouts, garbage, and Gemini's format.

use moa_console::llm::{
    Gemini, LlmError, Message, OpenAi, Part, Provider, Request, RetryPolicy, Role,
};
use moa_e2e_tests::{completion, ScriptedServer};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Arc;
use std::time::Duration;

fn fast(p: &mut OpenAi) {
    p.retry = RetryPolicy {
        retries: 3,
        backoff: Duration::from_millis(10),
    };
}

#[test]
fn a_chat_completion_carries_model_temperature_images_and_schema() {
    let s = ScriptedServer::start(Box::new(|_, _| (200, completion("hello"), Duration::ZERO)));
    let mut p = OpenAi::new(
        "planner",
        &format!("{}/v1", s.url),
        "gpt-test",
        Some("sk-secret".into()),
        Duration::from_secs(5),
    )
    .unwrap();
    p.temperature = Some(0.0);
    let req = Request {
        messages: vec![
            Message::text(Role::System, "be brief"),
            Message {
                role: Role::User,
                parts: vec![
                    Part::Text {
                        text: "what is this?".into(),
                    },
                    Part::Image {
                        mime: "image/png".into(),
                        base64: "AAAA".into(),
                    },
                ],
            },
        ],
        max_tokens: Some(64),
        json_schema: Some(serde_json::json!({"type": "object"})),
        ..Request::default()
    };
    let r = p.complete(&req).unwrap();
    assert_eq!(r.text, "hello");
    assert_eq!(
        (r.prompt_tokens, r.completion_tokens, r.attempts),
        (Some(11), Some(7), 1)
    );
    let (path, body) = s.requests.lock().unwrap()[0].clone();
    assert_eq!(path, "/v1/chat/completions");
    assert_eq!(body["model"], "gpt-test");
    assert_eq!(body["temperature"], 0.0);
    assert_eq!(body["max_tokens"], 64);
    assert_eq!(body["messages"][0]["content"], "be brief");
    assert_eq!(
        body["messages"][1]["content"][1]["image_url"]["url"],
        "data:image/png;base64,AAAA"
    );
    assert_eq!(body["response_format"]["type"], "json_schema");
}

#[test]
fn rate_limits_and_server_errors_are_retried_then_given_up() {
    let n = Arc::new(AtomicU32::new(0));
    let k = n.clone();
    let s = ScriptedServer::start(Box::new(move |_, _| {
        match k.fetch_add(1, Ordering::SeqCst) {
            0 => (429, "{\"error\": \"slow down\"}".into(), Duration::ZERO),
            1 => (500, "oops".into(), Duration::ZERO),
            _ => (200, completion("finally"), Duration::ZERO),
        }
    }));
    let mut p = OpenAi::new("m", &s.url, "x", None, Duration::from_secs(5)).unwrap();
    fast(&mut p);
    let r = p.complete(&Request::user("hi")).unwrap();
    assert_eq!((r.text.as_str(), r.attempts), ("finally", 3));

    let s = ScriptedServer::start(Box::new(|_, _| (503, "down".into(), Duration::ZERO)));
    let mut p = OpenAi::new("m", &s.url, "x", None, Duration::from_secs(5)).unwrap();
    fast(&mut p);
    let e = p.complete(&Request::user("hi")).unwrap_err();
    assert!(matches!(e, LlmError::GaveUp { attempts: 4, .. }), "{e}");
    // The provider named once, the last attempt's error after it.
    assert_eq!(e.to_string(), "m: gave up after 4 attempts: HTTP 503: down");
    assert_eq!(s.requests.lock().unwrap().len(), 4);
}

/// A Retry-After that `Duration` cannot hold used to panic the client (and,
/// through a plugin's `host.llm`, cross the plugin boundary): ignored or clamped.
#[test]
fn a_garbled_retry_after_is_ignored_not_a_panic() {
    let n = Arc::new(AtomicU32::new(0));
    let k = n.clone();
    let s = ScriptedServer::start_with_headers(Box::new(move |_, _| {
        let asked = ["-1", "NaN", "inf"];
        match k.fetch_add(1, Ordering::SeqCst) as usize {
            i if i < asked.len() => (
                429,
                "{\"error\": \"slow down\"}".into(),
                Duration::ZERO,
                vec![("Retry-After".to_string(), asked[i].to_string())],
            ),
            _ => (200, completion("after all"), Duration::ZERO, Vec::new()),
        }
    }));
    let mut p = OpenAi::new("m", &s.url, "x", None, Duration::from_secs(5)).unwrap();
    fast(&mut p);
    let t0 = std::time::Instant::now();
    let r = p.complete(&Request::user("hi")).unwrap();
    assert_eq!((r.text.as_str(), r.attempts), ("after all", 4));
    assert!(
        t0.elapsed() < Duration::from_secs(5),
        "the backoff applied, not the header"
    );
}

/// Reply bodies used to be buffered whole (a 1 GB body took 2 GB): past 16 MiB
/// the reply is refused.
#[test]
fn an_oversized_reply_is_refused_not_buffered() {
    let s = ScriptedServer::start(Box::new(|_, _| (200, " ".repeat(17 << 20), Duration::ZERO)));
    let mut p = OpenAi::new("m", &s.url, "x", None, Duration::from_secs(20)).unwrap();
    fast(&mut p);
    let e = p.complete(&Request::user("hi")).unwrap_err().to_string();
    assert!(
        e.contains("the reply is over 16 MiB; refused unread"),
        "{e}"
    );
}

#[test]
fn a_bad_request_is_not_retried_and_garbage_is_named() {
    let s = ScriptedServer::start(Box::new(|_, _| {
        (400, "{\"error\": \"bad model\"}".into(), Duration::ZERO)
    }));
    let mut p = OpenAi::new("m", &s.url, "x", None, Duration::from_secs(5)).unwrap();
    fast(&mut p);
    let e = p.complete(&Request::user("hi")).unwrap_err();
    assert!(e.to_string().contains("HTTP 400"), "{e}");
    assert_eq!(s.requests.lock().unwrap().len(), 1);

    let s = ScriptedServer::start(Box::new(|_, _| {
        (200, "<html>not json</html>".into(), Duration::ZERO)
    }));
    let p = OpenAi::new("m", &s.url, "x", None, Duration::from_secs(5)).unwrap();
    let e = p.complete(&Request::user("hi")).unwrap_err();
    assert!(matches!(e, LlmError::Garbled { .. }), "{e}");
    let s = ScriptedServer::start(Box::new(|_, _| {
        (200, "{\"choices\": []}".into(), Duration::ZERO)
    }));
    let p = OpenAi::new("m", &s.url, "x", None, Duration::from_secs(5)).unwrap();
    let e = p.complete(&Request::user("hi")).unwrap_err();
    assert!(
        e.to_string().contains("no choices[0].message.content"),
        "{e}"
    );
}

#[test]
fn a_slow_server_times_out_and_a_dead_one_is_a_connect_error() {
    let s = ScriptedServer::start(Box::new(|_, _| {
        (200, completion("late"), Duration::from_secs(3))
    }));
    let mut p = OpenAi::new("m", &s.url, "x", None, Duration::from_millis(200)).unwrap();
    p.retry = RetryPolicy {
        retries: 0,
        backoff: Duration::ZERO,
    };
    let e = p.complete(&Request::user("hi")).unwrap_err();
    assert!(matches!(e, LlmError::Timeout { .. }), "{e}");
    // A port nothing listens on.
    let dead = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}", dead.local_addr().unwrap());
    drop(dead);
    let mut p = OpenAi::new("m", &url, "x", None, Duration::from_secs(2)).unwrap();
    p.retry = RetryPolicy {
        retries: 0,
        backoff: Duration::ZERO,
    };
    let e = p.complete(&Request::user("hi")).unwrap_err();
    assert!(matches!(e, LlmError::Connect { .. }), "{e}");
    // Named by its origin, never by the path (or a query, where some APIs put keys).
    assert!(
        e.to_string()
            .starts_with(&format!("m: cannot connect: {url}: ")),
        "{e}"
    );
    assert!(!e.to_string().contains("/chat/completions"), "{e}");
}

#[test]
fn the_key_travels_in_a_header_and_never_in_an_error() {
    let s = ScriptedServer::start(Box::new(|_, _| {
        (401, "unauthorized".into(), Duration::ZERO)
    }));
    let p = OpenAi::new(
        "m",
        &s.url,
        "x",
        Some("sk-very-secret".into()),
        Duration::from_secs(5),
    )
    .unwrap();
    let e = p.complete(&Request::user("hi")).unwrap_err().to_string();
    assert!(!e.contains("sk-very-secret"), "{e}");
}

#[test]
fn gemini_native_generate_content() {
    let s = ScriptedServer::start(Box::new(|_, _| {
        (
            200,
            serde_json::json!({
                "candidates": [{"content": {"role": "model", "parts": [{"text": "gem"}, {"text": "ini"}]}}],
                "usageMetadata": {"promptTokenCount": 5, "candidatesTokenCount": 2},
                "modelVersion": "gemini-test-001"
            })
            .to_string(),
            Duration::ZERO,
        )
    }));
    let mut p = Gemini::new(
        "vlm",
        &format!("{}/v1beta", s.url),
        "gemini-test",
        Some("g-key".into()),
        Duration::from_secs(5),
    )
    .unwrap();
    p.temperature = Some(1.0);
    let req = Request {
        messages: vec![
            Message::text(Role::System, "judge"),
            Message {
                role: Role::User,
                parts: vec![
                    Part::Text {
                        text: "is the lid closed?".into(),
                    },
                    Part::Image {
                        mime: "image/png".into(),
                        base64: "BBBB".into(),
                    },
                ],
            },
        ],
        json_schema: Some(serde_json::json!({"type": "object"})),
        ..Request::default()
    };
    let r = p.complete(&req).unwrap();
    assert_eq!(r.text, "gemini");
    assert_eq!(r.model, "gemini-test-001");
    assert_eq!((r.prompt_tokens, r.completion_tokens), (Some(5), Some(2)));
    let (path, body) = s.requests.lock().unwrap()[0].clone();
    assert_eq!(path, "/v1beta/models/gemini-test:generateContent");
    assert_eq!(body["systemInstruction"]["parts"][0]["text"], "judge");
    assert_eq!(
        body["contents"][0]["parts"][1]["inline_data"]["data"],
        "BBBB"
    );
    assert_eq!(body["generationConfig"]["temperature"], 1.0);
    assert_eq!(
        body["generationConfig"]["responseMimeType"],
        "application/json"
    );
}
