//! Our Groot2 server against BT.CPP's own `Groot2Publisher` (behaviortreepy):
//! the same trees, ticked with the same leaf scripts, asked the same requests
//! over ZeroMQ. FULLTREE is compared as canonical XML (uids, paths, attributes,
//! models), STATUS, BLACKBOARD, HOOKS_DUMP and the error replies byte for byte,
//! recorded transitions as (uid, status).

use moa_console::bt::engine::{build_tree, BuildOptions, ManualClock, Tree};
use moa_console::bt::known_leaves::KnownLeaves;
use moa_console::bt::schema::LeafKind;
use moa_console::exec::{ExecEvent, Observer, RunItem};
use moa_console::monitor::btlog::FileLogger2;
use moa_console::monitor::groot2::layout::Snapshot;
use moa_console::monitor::groot2::{Groot2, Options};
use moa_e2e_tests::groot2::{raw, Client};
use moa_e2e_tests::{reference_python, run_driver, Case, CaseFactory, ACTIONS, CONDITIONS};
use std::collections::BTreeMap;

const MAIN_AND_SUBTREES: &str = r#"<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="seq">
      <Script code="count := 7; label := 'hello'"/>
      <SubTree ID="Go" target="{count}"/>
      <A0 _skipIf="count == 0"/>
      <SubTree ID="Go" name="second" _autoremap="true"/>
      <Fallback _onSuccess="done := true">
        <C0/>
        <A1/>
      </Fallback>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="Go">
    <ReactiveSequence>
      <C1/>
      <SubTree ID="Deep"/>
      <Script code="local := 3.5"/>
    </ReactiveSequence>
  </BehaviorTree>
  <BehaviorTree ID="Deep">
    <RetryUntilSuccessful num_attempts="2">
      <A2/>
    </RetryUntilSuccessful>
  </BehaviorTree>
</root>"#;

const BUILTIN_PORTS: &str = r#"<root BTCPP_format="4">
  <BehaviorTree ID="Ports">
    <Parallel success_count="2" failure_count="1">
      <Repeat num_cycles="2"><A0/></Repeat>
      <Timeout msec="500"><ForceSuccess><A1/></ForceSuccess></Timeout>
      <Precondition if="true" else="FAILURE"><AlwaysSuccess/></Precondition>
      <Switch2 variable="1" case_1="1" case_2="2"><A2/><A3/><AlwaysFailure/></Switch2>
    </Parallel>
  </BehaviorTree>
</root>"#;

fn cases() -> Vec<(Case, &'static str)> {
    let case = |xml: &str, scripts: &[(u32, &[&str])], ticks| Case {
        xml: xml.to_string(),
        scripts: scripts
            .iter()
            .map(|(u, s)| (*u, s.iter().map(|x| x.to_string()).collect()))
            .collect(),
        ticks,
        blackboard: false,
    };
    vec![
        (
            case(
                MAIN_AND_SUBTREES,
                &[(8, &["F", "S"]), (13, &["F"]), (14, &["R", "S"])],
                6,
            ),
            "MainTree;nobody",
        ),
        (
            case(BUILTIN_PORTS, &[(3, &["R", "S"]), (6, &["R", "S"])], 5),
            "Ports",
        ),
    ]
}

fn registered() -> KnownLeaves {
    KnownLeaves::from_ids(
        ACTIONS
            .iter()
            .map(|a| (a.to_string(), Some(LeafKind::Action)))
            .chain(
                CONDITIONS
                    .iter()
                    .map(|c| (c.to_string(), Some(LeafKind::Condition))),
            ),
    )
}

fn our_tree(case: &Case) -> (moa_console::bt::Document, Tree) {
    let doc = moa_console::bt::parse_document(&case.xml, "case.xml").expect("case parses");
    let known = registered();
    let opts = BuildOptions {
        known_leaves: Some(&known),
        clock: Box::new(ManualClock::new()),
    };
    let (tree, _) = build_tree(&doc, &mut CaseFactory(case), opts).expect("case builds");
    (doc, tree)
}

#[derive(Debug, serde::Deserialize, PartialEq)]
struct Seen {
    fulltree: String,
    status: Vec<String>,
    transitions: Vec<(u16, u8)>,
    blackboard: String,
    hooks: String,
    /// Insert a replace hook before uid 1, dump, remove it, remove it again, a BLACKBOARD
    /// request with no payload. (4.8.2 dumps and removes only pre-tick hooks,
    /// and unlocking a missing breakpoint is no error there; unit tests pin
    /// 4.10's behaviour for both.)
    hook_replies: (Vec<String>, String, Vec<String>, Vec<String>, Vec<String>),
    unknown: Vec<String>,
    bad_header: Vec<String>,
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// Our server, asked what the driver asks BT.CPP's; the run logged to `btlog`.
fn ask_ours(case: &Case, names: &str, port: u16, btlog: &std::path::Path) -> Seen {
    let (doc, mut tree) = our_tree(case);
    // Hooks on: the comparison inserts and removes one.
    let server = Groot2::start(([127, 0, 0, 1], port).into(), Options { hooks: true })
        .expect("server starts");
    let snapshot = Snapshot::of(&doc, &tree, Some(&registered()));
    server.publish(&snapshot).expect("tree published");
    let mut log = FileLogger2::create(btlog, &snapshot).expect("log opens");
    let mut feed = server.observer();
    feed.started(&tree);
    let mut client = Client::connect(port);
    let fulltree = String::from_utf8(client.ask(b'T', None)[1].clone()).expect("utf-8");
    let mut status = vec![hex(&client.ask(b'S', None)[1])];
    client.ask(b'r', Some(b"start"));
    for _ in 0..case.ticks {
        let s = tree.tick_exactly_once().expect("ticks");
        let events: Vec<_> = tree.drain_events().collect();
        for e in events {
            let item = RunItem::exec(0.0, ExecEvent::Node(tree.describe(&e)));
            feed.item(&item);
            log.item(&item);
        }
        feed.ticked(&tree);
        status.push(hex(&client.ask(b'S', None)[1]));
        if s.is_completed() {
            break;
        }
    }
    log.finished();
    let data = client.ask(b't', None)[1].clone();
    let transitions = data
        .chunks(9)
        .map(|r| (u16::from_le_bytes([r[6], r[7]]), r[8]))
        .collect();
    let text = |f: Vec<Vec<u8>>| {
        f.into_iter()
            .map(|x| String::from_utf8_lossy(&x).into_owned())
            .collect()
    };
    Seen {
        fulltree,
        status,
        transitions,
        blackboard: hex(&client.ask(b'B', Some(names.as_bytes()))[1]),
        hooks: String::from_utf8_lossy(&client.ask(b'D', None)[1]).into_owned(),
        hook_replies: {
            let hook = br#"{"enabled":true,"uid":1,"mode":1,"once":false,"desired_status":"FAILURE","position":0}"#;
            let hexes = |f: Vec<Vec<u8>>| f.iter().map(|x| hex(x)).collect();
            (
                hexes(client.ask(b'I', Some(hook))),
                String::from_utf8_lossy(&client.ask(b'D', None)[1]).into_owned(),
                hexes(client.ask(b'R', Some(br#"{"uid":1,"position":0}"#))),
                text(client.ask(b'R', Some(br#"{"uid":1,"position":0}"#))),
                text(client.ask(b'B', None)),
            )
        },
        unknown: text(client.ask(b'Z', None)),
        bad_header: text(client.ask_raw(vec![vec![2, b'T', 0, 0, 0]])),
    }
}

/// An XML element, canonical: attributes sorted, text dropped, children in order.
#[derive(Debug, PartialEq, Eq, Clone)]
struct El {
    name: String,
    attrs: BTreeMap<String, String>,
    children: Vec<El>,
}

fn canonical(xml: &str) -> El {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(xml);
    let mut stack = vec![El {
        name: "#doc".into(),
        attrs: BTreeMap::new(),
        children: vec![],
    }];
    let element = |e: &quick_xml::events::BytesStart<'_>| El {
        name: String::from_utf8_lossy(e.name().as_ref()).into_owned(),
        attrs: e
            .attributes()
            .map(|a| {
                let a = a.expect("attribute");
                (
                    String::from_utf8_lossy(a.key.as_ref()).into_owned(),
                    a.unescape_value().expect("value").into_owned(),
                )
            })
            .collect(),
        children: vec![],
    };
    loop {
        match reader.read_event().expect("well-formed XML") {
            Event::Start(e) => stack.push(element(&e)),
            Event::Empty(e) => {
                let el = element(&e);
                stack.last_mut().expect("parent").children.push(el);
            }
            Event::End(_) => {
                let done = stack.pop().expect("open element");
                stack.last_mut().expect("parent").children.push(done);
            }
            Event::Eof => break,
            _ => {}
        }
    }
    stack.pop().expect("document")
}

/// Splits off the `<TreeNodesModel>`; the models by ID, each one's ports sorted
/// by name (BT.CPP writes them in hash order).
fn split_models(mut doc: El) -> (El, BTreeMap<String, El>) {
    let root = &mut doc.children[0];
    let at = root
        .children
        .iter()
        .position(|c| c.name == "TreeNodesModel")
        .expect("a TreeNodesModel");
    let models = root.children.remove(at);
    let by_id = models
        .children
        .into_iter()
        .map(|mut m| {
            m.children
                .sort_by(|a, b| a.attrs.get("name").cmp(&b.attrs.get("name")));
            (m.attrs["ID"].clone(), m)
        })
        .collect();
    (doc, by_id)
}

/// A `.btlog`: (magic and protocol bytes, tree XML, (uid, status) per
/// transition, their µs offsets).
type BtLog = (Vec<u8>, String, Vec<(u16, u8)>, Vec<u64>);

fn read_btlog(path: &std::path::Path) -> BtLog {
    let d = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let n = i32::from_le_bytes(d[19..23].try_into().expect("4 bytes")) as usize;
    let xml = String::from_utf8(d[23..23 + n].to_vec()).expect("utf-8 XML");
    let rest = &d[31 + n..];
    assert_eq!(
        rest.len() % 9,
        0,
        "{}: transitions are 9 bytes each",
        path.display()
    );
    let recs: Vec<&[u8]> = rest.chunks(9).collect();
    let at = |r: &[u8]| {
        let mut t = [0u8; 8];
        t[..6].copy_from_slice(&r[..6]);
        u64::from_le_bytes(t)
    };
    (
        d[..19].to_vec(),
        xml,
        recs.iter()
            .map(|r| (u16::from_le_bytes([r[6], r[7]]), r[8]))
            .collect(),
        recs.iter().map(|r| at(r)).collect(),
    )
}

#[test]
fn our_groot2_replies_and_btlog_equal_btcpp_publisher_and_file_logger() {
    let Some(py) = reference_python() else { return };
    // Ports far from Groot2's own, one pair per case on each side.
    let base = 17_000 + (std::process::id() % 1000) as u16 * 8;
    let cases = cases();
    let dir = tempfile::tempdir().expect("temp dir");
    let log = |side: &str, i: usize| dir.path().join(format!("{side}-{i}.btlog"));
    let request = serde_json::json!({
        "actions": ACTIONS, "conditions": CONDITIONS, "port": base,
        "cases": cases.iter().enumerate().map(|(i, (c, names))| {
            let mut v = serde_json::to_value(c).expect("case");
            v["blackboards"] = serde_json::json!(names);
            v["btlog"] = serde_json::json!(log("theirs", i));
            v
        }).collect::<Vec<_>>(),
    });
    #[derive(serde::Deserialize)]
    struct Reply {
        results: Vec<Seen>,
    }
    let theirs: Reply = run_driver(&py, "btcpp/groot2_driver.py", &request);
    for (i, ((case, names), theirs)) in cases.iter().zip(theirs.results).enumerate() {
        let ours = ask_ours(case, names, base + 100 + 2 * i as u16, &log("ours", i));
        let (our_log, their_log) = (read_btlog(&log("ours", i)), read_btlog(&log("theirs", i)));
        assert_eq!(our_log.0, their_log.0, "case {i}: .btlog headers differ");
        assert_eq!(
            split_models(canonical(&our_log.1)).0,
            split_models(canonical(&their_log.1)).0,
            "case {i}: .btlog trees differ"
        );
        assert_eq!(
            our_log.2, their_log.2,
            "case {i}: .btlog transitions differ"
        );
        assert!(
            our_log.3.windows(2).all(|w| w[0] <= w[1]),
            "case {i}: .btlog time goes back"
        );
        let (our_tree, our_models) = split_models(canonical(&ours.fulltree));
        let (their_tree, mut their_models) = split_models(canonical(&theirs.fulltree));
        assert_eq!(our_tree, their_tree, "case {i}: FULLTREE trees differ");
        // Port descriptions are BT.CPP's prose and left out of ours.
        for m in their_models.values_mut() {
            for p in &mut m.children {
                p.children.clear();
            }
        }
        // What 4.10 has that behaviortreepy's 4.8.2 has not: TryCatch, the
        // SequenceStar alias, and untyped Loop queues.
        let mut ours_cmp = our_models.clone();
        ours_cmp.remove("TryCatch");
        ours_cmp.remove("SequenceStar");
        for id in ["LoopBool", "LoopDouble", "LoopInt", "LoopString"] {
            for m in [ours_cmp.get_mut(id), their_models.get_mut(id)]
                .into_iter()
                .flatten()
            {
                for p in &mut m.children {
                    if p.attrs.get("name").map(String::as_str) == Some("queue") {
                        p.attrs.remove("type");
                    }
                }
            }
        }
        assert_eq!(ours_cmp, their_models, "case {i}: TreeNodesModel differs");
        assert_eq!(
            ours.status, theirs.status,
            "case {i}: STATUS buffers differ"
        );
        assert_eq!(
            ours.transitions, theirs.transitions,
            "case {i}: recorded transitions differ"
        );
        assert_eq!(
            ours.blackboard, theirs.blackboard,
            "case {i}: BLACKBOARD dumps differ"
        );
        assert_eq!(ours.hooks, theirs.hooks, "case {i}: HOOKS_DUMP differs");
        // The reply headers carry each server's own tree id: compare the rest.
        let strip = |v: &[String]| -> Vec<String> {
            v.iter()
                .map(|f| f.get(..12).unwrap_or(f).to_string())
                .collect()
        };
        let (o, t) = (&ours.hook_replies, &theirs.hook_replies);
        assert_eq!(
            strip(&o.0),
            strip(&t.0),
            "case {i}: HOOK_INSERT reply differs"
        );
        assert_eq!(o.1, t.1, "case {i}: HOOKS_DUMP after an insert differs");
        assert_eq!(
            strip(&o.2),
            strip(&t.2),
            "case {i}: HOOK_REMOVE reply differs"
        );
        assert_eq!((&o.3, &o.4), (&t.3, &t.4), "case {i}: error replies differ");
        assert_eq!(
            ours.unknown, theirs.unknown,
            "case {i}: unknown-request reply differs"
        );
        assert_eq!(
            ours.bad_header, theirs.bad_header,
            "case {i}: bad-header reply differs"
        );
    }
}

#[test]
fn a_new_tree_gets_a_new_id_on_the_same_sockets() {
    let (case, _) = &cases()[0];
    let (other, _) = &cases()[1];
    let port = 19_000 + (std::process::id() % 1000) as u16 * 2;
    let server =
        Groot2::start(([127, 0, 0, 1], port).into(), Options::default()).expect("server starts");
    let (doc, tree) = our_tree(case);
    server
        .publish(&Snapshot::of(&doc, &tree, None))
        .expect("published");
    let mut client = Client::connect(port);
    let first = client.ask(b'T', None);
    let (doc2, tree2) = our_tree(other);
    server
        .publish(&Snapshot::of(&doc2, &tree2, None))
        .expect("published again");
    let second = client.ask(b'T', None);
    assert_ne!(first[0][6..], second[0][6..], "the tree id changed");
    assert_ne!(first[1], second[1], "the new tree is served");
    assert!(String::from_utf8_lossy(&second[1]).contains("ID=\"Ports\""));
}

#[test]
fn a_client_declaring_a_huge_frame_is_dropped_and_the_server_goes_on() {
    use std::io::{Read, Write};
    let (case, _) = &cases()[0];
    let port = 19_500 + (std::process::id() % 1000) as u16 * 2;
    let server =
        Groot2::start(([127, 0, 0, 1], port).into(), Options::default()).expect("server starts");
    let (doc, tree) = our_tree(case);
    server
        .publish(&Snapshot::of(&doc, &tree, None))
        .expect("published");
    // A ZMTP greeting, then a frame that says it is 2^64 − 1 bytes long.
    let mut raw = std::net::TcpStream::connect(("127.0.0.1", port)).expect("connects");
    let mut hostile = vec![0xff, 0, 0, 0, 0, 0, 0, 0, 1, 0x7f, 3, 0];
    hostile.resize(64, 0);
    hostile.push(0x02);
    hostile.extend_from_slice(&u64::MAX.to_be_bytes());
    raw.write_all(&hostile).expect("sent");
    raw.set_read_timeout(Some(std::time::Duration::from_secs(5)))
        .expect("timeout");
    let mut buf = [0u8; 4096];
    let mut closed = false;
    for _ in 0..20 {
        match raw.read(&mut buf) {
            Ok(0) | Err(_) => {
                closed = true;
                break;
            }
            Ok(_) => {}
        }
    }
    assert!(closed, "the hostile client's connection was closed");
    let mut client = Client::connect(port);
    assert_eq!(client.ask(b'S', None).len(), 2, "another client is served");
}

/// A repair swaps a new tree in during the run: the Groot2 server serves it
/// under a new tree id from then on, the `.btlog` goes on in a file of its own
/// with the new tree, and the `.btdb` appends a session with it.
#[test]
fn a_repaired_tree_is_served_and_logged_from_the_swap_on() {
    use moa_console::monitor::btlog::SqliteLogger;
    let (case, _) = &cases()[0];
    let (other, _) = &cases()[1];
    let port = 21_000 + (std::process::id() % 1000) as u16 * 2;
    let dir = tempfile::tempdir().expect("dir");
    let server =
        Groot2::start(([127, 0, 0, 1], port).into(), Options::default()).expect("server starts");
    let (doc, tree) = our_tree(case);
    let snapshot = Snapshot::of(&doc, &tree, Some(&registered()));
    server.publish(&snapshot).expect("published");
    let btlog = dir.path().join("run.btlog");
    let btdb = dir.path().join("runs.btdb");
    let mut watchers: Vec<Box<dyn Observer>> = vec![
        server.watch(Some(registered())),
        Box::new(
            FileLogger2::with_repairs(&btlog, &snapshot, Some(registered()), false).expect("btlog"),
        ),
        Box::new(
            SqliteLogger::with_repairs(&btdb, &tree, &snapshot, Some(registered()), false)
                .expect("btdb"),
        ),
    ];
    for w in &mut watchers {
        w.started(&tree);
    }
    let mut client = Client::connect(port);
    let first = client.ask(b'T', None);
    let (doc2, tree2) = our_tree(other);
    for w in &mut watchers {
        // Another tree: nothing carried over.
        w.swapped(&doc2, &tree2, &[]);
    }
    let second = client.ask(b'T', None);
    assert_ne!(first[0][6..], second[0][6..], "the tree id changed");
    let served = String::from_utf8_lossy(&second[1]).to_string();
    assert!(served.contains("ID=\"Ports\""), "{served}");
    for w in &mut watchers {
        w.finished();
    }
    let repaired = dir.path().join("run.repair1.btlog");
    let xml_of = |p: &std::path::Path| {
        let d = std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let n = i32::from_le_bytes(d[19..23].try_into().expect("4 bytes")) as usize;
        String::from_utf8_lossy(&d[23..23 + n]).to_string()
    };
    assert_eq!(
        xml_of(&btlog),
        snapshot.xml,
        "the run's file keeps its tree"
    );
    assert_eq!(
        xml_of(&repaired),
        served,
        "the repair's file has the tree Groot2 serves"
    );
    let db = rusqlite::Connection::open(&btdb).expect("database");
    let trees: Vec<String> = db
        .prepare("SELECT xml_tree FROM Definitions ORDER BY session_id")
        .and_then(|mut s| s.query_map([], |r| r.get(0))?.collect())
        .expect("definitions");
    assert_eq!(trees, [snapshot.xml.clone(), served], "a session per tree");
}

/// pyzmq (libzmq, the reference ZeroMQ) as Groot2's client: its REQ is
/// answered, and its SUB on the publisher hears BREAKPOINT_REACHED when the
/// tree reaches a breakpoint it set.
#[test]
fn libzmq_req_and_sub_peers_are_served_and_told_of_a_reached_breakpoint() {
    use moa_console::bt::engine::HookVerdict;
    use std::io::BufRead;
    let Some(py) = reference_python() else { return };
    let (case, _) = &cases()[0];
    let port = 22_000 + (std::process::id() % 1000) as u16 * 2;
    let server = Groot2::start(([127, 0, 0, 1], port).into(), Options { hooks: true })
        .expect("server starts");
    let (doc, tree) = our_tree(case);
    server
        .publish(&Snapshot::of(&doc, &tree, None))
        .expect("published");
    let hooks = server.hooks();
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("btcpp/groot2_peer.py");
    let mut peer = std::process::Command::new(&py)
        .arg(script)
        .arg(port.to_string())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("python runs");
    let mut out = std::io::BufReader::new(peer.stdout.take().expect("stdout"));
    let mut line = String::new();
    out.read_line(&mut line).expect("a line");
    assert_eq!(line.trim(), "ready", "the peer asked and subscribed");
    // The tick asks the hook the peer set before uid 2: the tree holds there.
    assert!(hooks.armed());
    assert_eq!(hooks.before(2), HookVerdict::Hold);
    line.clear();
    out.read_line(&mut line).expect("a line");
    assert!(peer.wait().expect("peer ends").success());
    let seen: serde_json::Value = serde_json::from_str(&line).expect("JSON");
    let frames = |k: &str| -> Vec<Vec<u8>> {
        seen[k]
            .as_array()
            .unwrap_or_else(|| panic!("{k}: {seen}"))
            .iter()
            .map(|h| {
                let h = h.as_str().expect("hex");
                (0..h.len())
                    .step_by(2)
                    .map(|i| u8::from_str_radix(&h[i..i + 2], 16).expect("hex"))
                    .collect()
            })
            .collect()
    };
    let head = |f: &[Vec<u8>]| f[0][..6].to_vec();
    let fulltree = frames("fulltree");
    assert_eq!(head(&fulltree), [2, b'T', 0x44, 0x33, 0x22, 0x11]);
    assert!(String::from_utf8_lossy(&fulltree[1]).contains("_uid=\"2\""));
    assert_eq!(frames("status")[1].len() % 3, 0, "3 bytes per node");
    assert_eq!(frames("insert").len(), 1, "HOOK_INSERT: a header only");
    let dump: serde_json::Value =
        serde_json::from_slice(&frames("dump")[1]).expect("HOOKS_DUMP is JSON");
    assert_eq!(dump[0]["uid"], 2);
    let reached = frames("reached");
    assert_eq!(
        (reached[0][..2].to_vec(), reached[1].clone()),
        (vec![2, b'N'], b"2".to_vec()),
        "BREAKPOINT_REACHED: the header, then the uid as text"
    );
}

/// Reads until the peer closes (EOF or reset) within 5 s.
fn closed(s: &mut std::net::TcpStream) -> bool {
    use std::io::Read;
    s.set_read_timeout(Some(std::time::Duration::from_secs(5)))
        .expect("timeout");
    let mut buf = [0u8; 256];
    loop {
        match s.read(&mut buf) {
            Ok(0) => return true,
            Ok(_) => {}
            Err(e) => {
                return !matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                )
            }
        }
    }
}

/// A STATUS request on a fresh raw connection: its reply, or None if the
/// server closed the connection.
fn raw_status(port: u16) -> Option<Vec<u8>> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).ok()?;
    let mut hello = raw::greeting();
    hello.extend(raw::ready("REQ"));
    hello.extend(raw::request(&[&[2, b'S', 1, 0, 0, 0]]));
    s.write_all(&hello).ok()?;
    s.set_read_timeout(Some(std::time::Duration::from_secs(5)))
        .expect("timeout");
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    // Greeting (64), READY, then the reply's delimiter and header frames.
    while got.len() < 64 + 30 + 2 + 24 {
        match s.read(&mut buf) {
            Ok(0) | Err(_) => return None,
            Ok(n) => got.extend_from_slice(&buf[..n]),
        }
    }
    Some(got)
}

#[test]
fn clients_past_the_most_at_once_are_refused_until_one_leaves() {
    use moa_console::monitor::groot2::MAX_CLIENTS;
    use std::io::Read;
    let (case, _) = &cases()[0];
    let port = 23_000 + (std::process::id() % 1000) as u16 * 2;
    let server =
        Groot2::start(([127, 0, 0, 1], port).into(), Options::default()).expect("server starts");
    let (doc, tree) = our_tree(case);
    server
        .publish(&Snapshot::of(&doc, &tree, None))
        .expect("published");
    // The most at once, on both ports, each greeted back (so accepted).
    let mut held: Vec<std::net::TcpStream> = (0..MAX_CLIENTS)
        .map(|k| {
            let (p, t) = if k % 2 == 0 {
                (port, "REQ")
            } else {
                (port + 1, "SUB")
            };
            let mut s = raw::connect(p, t);
            let mut greeting = [0u8; 64];
            s.read_exact(&mut greeting).expect("greeted");
            s
        })
        .collect();
    let mut one_more = std::net::TcpStream::connect(("127.0.0.1", port)).expect("connects");
    assert!(closed(&mut one_more), "one client past the most is closed");
    assert!(raw_status(port).is_none(), "and so is the next");
    drop(held.pop());
    // The server sees the departure when it reads: a moment.
    let t0 = std::time::Instant::now();
    while raw_status(port).is_none() {
        assert!(
            t0.elapsed().as_secs() < 10,
            "a client is served once one left"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

#[test]
fn a_client_of_the_wrong_socket_type_or_silent_after_connecting_is_closed() {
    let (case, _) = &cases()[0];
    let port = 23_500 + (std::process::id() % 1000) as u16 * 2;
    let server =
        Groot2::start(([127, 0, 0, 1], port).into(), Options::default()).expect("server starts");
    let (doc, tree) = our_tree(case);
    server
        .publish(&Snapshot::of(&doc, &tree, None))
        .expect("published");
    let mut wrong = raw::connect(port, "PUB");
    assert!(closed(&mut wrong), "a PUB cannot talk to REP");
    let mut wrong = raw::connect(port + 1, "REQ");
    assert!(closed(&mut wrong), "a REQ cannot talk to PUB");
    // Connected, then nothing: closed after the handshake's 5 s.
    let mut silent = std::net::TcpStream::connect(("127.0.0.1", port)).expect("connects");
    silent
        .set_read_timeout(Some(std::time::Duration::from_secs(15)))
        .expect("timeout");
    let mut buf = [0u8; 256];
    let mut got = 0;
    loop {
        use std::io::Read;
        match silent.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) => panic!("the silent client was not closed: {e}"),
        }
    }
    assert!(got >= 64, "it was greeted before it was closed");
    let mut client = Client::connect(port);
    assert_eq!(client.ask(b'S', None).len(), 2, "another client is served");
}

/// Our client (`attach`) against our own server: the node table it builds
/// from our FULLTREE is the tree's, and the transitions it prints are the
/// ones the tree made, in order.
#[test]
fn our_attach_client_follows_our_own_server() {
    use moa_console::monitor::groot2_client::{self as attach, Feed};
    let (case, _) = &cases()[0];
    let port = 19_200 + (std::process::id() % 1000) as u16 * 2;
    let server =
        Groot2::start(([127, 0, 0, 1], port).into(), Options::default()).expect("server starts");
    let (doc, mut tree) = our_tree(case);
    server
        .publish(&Snapshot::of(&doc, &tree, Some(&registered())))
        .expect("published");
    let mut feed = server.observer();
    feed.started(&tree);
    let mut options = attach::Options::new("127.0.0.1", port);
    options.rate_hz = 50.0;
    let attached = attach::attach(options);
    let first = attached
        .feed
        .recv_timeout(std::time::Duration::from_secs(10));
    let Ok(Feed::Exec(started)) = first else {
        panic!("{first:?}")
    };
    let ExecEvent::RunStarted { nodes, .. } = &started.event else {
        panic!("{started:?}")
    };
    let ids: Vec<(u32, String)> = nodes.iter().map(|n| (n.uid, n.id.clone())).collect();
    let want: Vec<(u32, String)> = tree.infos().iter().map(|n| (n.uid, n.id.clone())).collect();
    assert_eq!(ids, want, "the node table is the tree's");
    let mut made = Vec::new();
    for _ in 0..case.ticks {
        let s = tree.tick_exactly_once().expect("ticks");
        let events: Vec<_> = tree.drain_events().collect();
        for e in events {
            let e = tree.describe(&e);
            if let moa_console::bt::engine::NodeEvent::Transition { uid, to, .. } = &e {
                made.push((*uid, *to));
            }
            feed.item(&RunItem::exec(0.0, ExecEvent::Node(e)));
        }
        feed.ticked(&tree);
        if s.is_completed() {
            break;
        }
    }
    let mut seen = Vec::new();
    let t0 = std::time::Instant::now();
    while seen.len() < made.len() && t0.elapsed() < std::time::Duration::from_secs(10) {
        if let Ok(Feed::Exec(s)) = attached
            .feed
            .recv_timeout(std::time::Duration::from_millis(100))
        {
            if let ExecEvent::Node(moa_console::bt::engine::NodeEvent::Transition {
                uid, to, ..
            }) = s.event
            {
                seen.push((uid, to));
            }
        }
    }
    assert!(made.len() > 5, "{made:?}");
    assert_eq!(seen, made, "the tree's own transitions, in order");
    attached.remote.close();
}
