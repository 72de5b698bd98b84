use super::*;
use crate::monitor::groot2::zmtp;
use std::io::{Read, Write};
use std::time::Duration;

fn head(letter: u8, id: u32) -> Vec<u8> {
    let mut h = vec![PROTOCOL_ID, letter];
    h.extend_from_slice(&id.to_le_bytes());
    h.extend_from_slice(&[7; 16]);
    h
}

#[test]
fn a_reply_must_answer_its_request_and_an_error_reply_is_named_and_printable() {
    let ok = reply(b'S', 5, vec![head(b'S', 5), vec![1, 0, 1]]).unwrap();
    assert_eq!((ok.tree_id, ok.payload), ([7; 16], vec![1, 0, 1]));
    let err = reply(b'T', 1, vec![b"error".to_vec(), b"no\x1b[2Jpe".to_vec()]).unwrap_err();
    assert!(matches!(
        err,
        ClientError::Refused {
            request: "FULLTREE",
            ..
        }
    ));
    assert!(!err.to_string().contains('\x1b'), "{err}");
    let wrong_id = reply(b'S', 6, vec![head(b'S', 5)]).unwrap_err();
    assert!(
        wrong_id.to_string().contains("does not answer request 6"),
        "{wrong_id}"
    );
    let short = reply(b'S', 5, vec![vec![2, b'S']]).unwrap_err();
    assert!(short.to_string().contains("a header of 2 bytes"), "{short}");
    assert!(!short.gone() && ClientError::Timeout.gone());
}

#[test]
fn status_and_transition_buffers_are_checked_before_they_are_read() {
    assert_eq!(statuses(&[1, 0, 2, 2, 0, 12]).unwrap(), [(1, 2), (2, 12)]);
    assert!(statuses(&[1, 0])
        .unwrap_err()
        .to_string()
        .contains("3 per node"));
    let too_many = vec![0u8; 3 * (MAX_NODES + 1)];
    assert!(statuses(&too_many)
        .unwrap_err()
        .to_string()
        .contains("65535"));
    let mut rec = vec![0x10, 0x27, 0, 0, 0, 0];
    rec.extend_from_slice(&[3, 0, 1]);
    assert_eq!(
        transitions(&rec).unwrap(),
        [Recorded {
            us: 10_000,
            uid: 3,
            status: 1
        }]
    );
    assert!(transitions(&rec[..8]).is_err());
    assert_eq!(status_code(11), Some((Status::Idle, Some(Status::Running))));
    assert_eq!(status_code(10), Some((Status::Idle, None)));
    assert_eq!(status_code(5), None);
}

#[test]
fn a_blackboard_dump_reads_as_json_and_malformed_messagepack_is_named() {
    // {"MainTree": {"count": 7, "label": "hi\x1b"}, "work": nil}
    let mut b = vec![0x82, 0xa8];
    b.extend_from_slice(b"MainTree");
    b.extend_from_slice(&[0x82, 0xa5]);
    b.extend_from_slice(b"count");
    b.push(7);
    b.push(0xa5);
    b.extend_from_slice(b"label");
    b.extend_from_slice(&[0xa3, b'h', b'i', 0x1b]);
    b.push(0xa4);
    b.extend_from_slice(b"work");
    b.push(0xc0);
    let v = blackboard(&b).unwrap();
    assert_eq!(v["MainTree"]["count"], 7);
    assert_eq!(v["work"], serde_json::Value::Null);
    assert!(!v["MainTree"]["label"].as_str().unwrap().contains('\x1b'));
    // A map that declares 2^32-1 entries and ends: an error, not a 4 G allocation.
    let e = blackboard(&[0xdf, 0xff, 0xff, 0xff, 0xff]).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("BLACKBOARD: malformed MessagePack"),
        "{e}"
    );
    // Nested past the bound.
    let deep = vec![0x91; MAX_DEPTH + 8];
    assert!(matches!(
        blackboard(&deep),
        Err(ClientError::MessagePack(_))
    ));
    assert!(blackboard(&[0xa5, b'a']).is_err(), "a string cut short");
    assert!(blackboard(&[0xc0, 0xc0])
        .unwrap_err()
        .to_string()
        .contains("after the value"));
}

#[test]
fn hooks_round_trip_through_the_json_bt_cpp_reads_and_writes() {
    let json = hook_json(4, HookPosition::Before, HookMode::Replace(Status::Failure));
    let dumped = format!(
        "[{json}, {}]",
        hook_json(2, HookPosition::Before, HookMode::Breakpoint)
    );
    let got = hooks(dumped.as_bytes()).unwrap();
    assert_eq!(got[0].uid, 4);
    assert_eq!(got[0].mode, HookMode::Replace(Status::Failure));
    assert!(got[0].enabled && !got[0].once);
    assert_eq!(got[1].mode, HookMode::Breakpoint);
    assert!(hooks(b"{}").is_err());
    assert!(hooks(br#"[{"uid": 70000}]"#)
        .unwrap_err()
        .to_string()
        .contains("hook 0"));
    let unlock: serde_json::Value =
        serde_json::from_str(&unlock_json(2, HookPosition::After)).unwrap();
    assert_eq!(unlock["position"], 1);
    assert_eq!(unlock["remove_when_done"], false);
}

const FULLTREE: &str = r#"<root BTCPP_format="4">
  <BehaviorTree ID="Main" _fullpath="">
    <Sequence name="Sequence" _uid="1">
      <SubTree ID="Go" _fullpath="Go::2" _uid="2"/>
      <AlwaysSuccess name="done" _uid="4"/>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="Go" _fullpath="Go::2">
    <Wait name="wait" _uid="3"/>
  </BehaviorTree>
</root>"#;

#[test]
fn a_fulltree_gives_the_node_table_with_subtrees_inlined_and_text_printable() {
    let rows = node_table(FULLTREE.as_bytes(), "127.0.0.1:1667").unwrap();
    let table: Vec<(u32, Option<u32>, &str)> = rows
        .iter()
        .map(|r| (r.uid, r.parent, r.id.as_str()))
        .collect();
    assert_eq!(
        table,
        [
            (1, None, "Sequence"),
            (2, Some(1), "Go"),
            (3, Some(2), "Wait"),
            (4, Some(1), "AlwaysSuccess")
        ]
    );
    // A name with a bidi override is refused by name, and said printably.
    let hostile = FULLTREE.replace("name=\"done\"", "name=\"done&#x202E;txt\"");
    let e = node_table(hostile.as_bytes(), "h:1")
        .unwrap_err()
        .to_string();
    assert!(e.contains("U+202E") && !e.contains('\u{202E}'), "{e}");
    let e = node_table(
        b"<root><BehaviorTree ID=\"x\"><A/></BehaviorTree></root>",
        "h:1",
    )
    .unwrap_err();
    assert!(e.to_string().contains("has no _uid"), "{e}");
    assert!(node_table(&[0xff, 0xfe], "h:1")
        .unwrap_err()
        .to_string()
        .contains("UTF-8"));
    // The main tree is the one at the empty path, wherever it stands.
    assert_eq!(main_tree(FULLTREE.as_bytes()).as_deref(), Some("Main"));
    let go_first = FULLTREE.replace(
        "<BehaviorTree ID=\"Main\" _fullpath=\"\">",
        "<BehaviorTree ID=\"Go\" _fullpath=\"Go::9\"><Wait _uid=\"9\"/></BehaviorTree>\n  <BehaviorTree ID=\"Main\" _fullpath=\"\">",
    );
    assert_ne!(go_first, FULLTREE);
    assert_eq!(main_tree(go_first.as_bytes()).as_deref(), Some("Main"));
    assert_eq!(main_tree(b"<root/>"), None);
}

/// A REP peer that greets, then answers the first request with `reply`.
fn hostile(reply: Vec<u8>) -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = l.local_addr().unwrap().port();
    std::thread::spawn(move || {
        let (mut s, _) = l.accept().unwrap();
        let mut hello = zmtp::greeting().to_vec();
        zmtp::encode_ready(&mut hello, b"REP");
        s.write_all(&hello).unwrap();
        let mut buf = [0u8; 512];
        let _ = s.read(&mut buf);
        let _ = s.write_all(&reply);
        std::thread::sleep(Duration::from_secs(2));
    });
    port
}

#[test]
fn a_peer_that_declares_a_huge_frame_is_refused_before_it_is_stored() {
    // A frame of 2^40 bytes declared, 1 KiB sent.
    let mut wire = vec![0x02];
    wire.extend_from_slice(&(1u64 << 40).to_be_bytes());
    wire.extend_from_slice(&[0; 1024]);
    let port = hostile(wire);
    let addr = std::net::SocketAddr::from(([127, 0, 0, 1], port));
    let mut req = wire::Req::connect(addr, Duration::from_secs(2)).unwrap();
    let e = req.ask(b'T', None, Duration::from_secs(2)).unwrap_err();
    assert!(
        matches!(e, ClientError::Zmtp(zmtp::ZmtpError::FrameSize { .. })),
        "{e}"
    );
    assert!(e.gone());
    assert!(req.held() < 64 << 10, "held {}", req.held());
}

#[test]
fn a_peer_that_never_answers_times_out() {
    let port = hostile(Vec::new());
    let addr = std::net::SocketAddr::from(([127, 0, 0, 1], port));
    let mut req = wire::Req::connect(addr, Duration::from_secs(2)).unwrap();
    let t = std::time::Instant::now();
    let e = req.ask(b'S', None, Duration::from_millis(300)).unwrap_err();
    assert!(
        matches!(e, ClientError::Timeout | ClientError::Io(_)),
        "{e}"
    );
    assert!(t.elapsed() < Duration::from_secs(2));
}
