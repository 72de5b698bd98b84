use super::*;

const XML: &str = r#"<root BTCPP_format="4">
    <BehaviorTree ID="MainTree" _fullpath="">
        <Sequence name="seq" _uid="1">
            <SubTree ID="Go" _fullpath="Go::2" _uid="2"/>
            <A1 name="grab" _uid="4"/>
        </Sequence>
    </BehaviorTree>
    <BehaviorTree ID="Go" _fullpath="Go::2">
        <AlwaysSuccess name="AlwaysSuccess" _uid="3"/>
    </BehaviorTree>
    <TreeNodesModel><Action ID="A1"/></TreeNodesModel>
</root>"#;

/// A `.btlog` of `xml` with `records` (µs offset, uid, status).
fn btlog(xml: &str, records: &[(u64, u16, u8)]) -> Vec<u8> {
    let mut d = b"BTCPP4-FileLogger2\x01".to_vec();
    d.extend((xml.len() as u32).to_le_bytes());
    d.extend(xml.as_bytes());
    d.extend(1_700_000_000_000_000u64.to_le_bytes());
    for (t, uid, s) in records {
        d.extend(&t.to_le_bytes()[..6]);
        d.extend(uid.to_le_bytes());
        d.push(*s);
    }
    d
}

fn transitions(events: &[Stamped]) -> Vec<(u32, Status, Status)> {
    events
        .iter()
        .filter_map(|s| match &s.event {
            ExecEvent::Node(NodeEvent::Transition { uid, from, to, .. }) => {
                Some((*uid, *from, *to))
            }
            _ => None,
        })
        .collect()
}

fn write(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = dir.path().join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn a_btlog_reads_as_a_run_with_the_tree_of_its_xml() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        &dir,
        "run.btlog",
        &btlog(
            XML,
            &[(0, 1, 1), (10, 3, 2), (2_500_000, 1, 2), (2_500_001, 1, 0)],
        ),
    );
    let events = read(&p).unwrap();
    let ExecEvent::RunStarted { nodes, .. } = &events[0].event else {
        panic!("{events:?}")
    };
    let shape: Vec<_> = nodes
        .iter()
        .map(|n| (n.uid, n.parent, n.kind, n.id.as_str(), n.name.as_deref()))
        .collect();
    assert_eq!(
        shape,
        [
            (1, None, Category::Control, "Sequence", Some("seq")),
            (2, Some(1), Category::SubTree, "Go", None),
            (3, Some(2), Category::Action, "AlwaysSuccess", None),
            (4, Some(1), Category::Action, "A1", Some("grab")),
        ]
    );
    use Status::*;
    assert_eq!(
        transitions(&events),
        [
            (1, Idle, Running),
            (3, Idle, Success),
            (1, Running, Success),
            (1, Success, Idle)
        ]
    );
    assert_eq!(events[3].t, 2.5);
    assert!(matches!(
        events.last().unwrap().event,
        ExecEvent::RunEnded {
            status: Success,
            ..
        }
    ));
}

#[test]
fn hostile_btlogs_are_one_line_errors_naming_the_file_and_where() {
    let dir = tempfile::tempdir().unwrap();
    let good = btlog(XML, &[(0, 1, 1)]);
    let mut huge = good.clone();
    huge[19..23].copy_from_slice(&u32::MAX.to_le_bytes());
    let mut longer = good.clone();
    longer[19..23].copy_from_slice(&(XML.len() as u32 + 100).to_le_bytes());
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "short",
            good[..10].to_vec(),
            "shorter than a FileLogger2 header",
        ),
        (
            "magic",
            b"BTCPP3-FileLogger2\x01\0\0\0\0".to_vec(),
            "byte 0: not a FileLogger2 log",
        ),
        (
            "huge",
            huge,
            "byte 19: the tree XML declares 4294967295 bytes; at most",
        ),
        ("longer", longer, "byte 19: the tree XML declares"),
        (
            "cut",
            good[..good.len() - 4].to_vec(),
            "truncated: a transition of 5 bytes",
        ),
        (
            "uid",
            btlog(XML, &[(0, 1, 1), (5, 77, 2)]),
            "transition 2: uid 77 is not in the tree",
        ),
        (
            "status",
            btlog(XML, &[(0, 1, 9)]),
            "status 9 is not a BT.CPP status",
        ),
        (
            "xml",
            btlog("<root><BehaviorTree", &[]),
            "the tree XML at byte 23",
        ),
        (
            "nouid",
            btlog(
                "<root><BehaviorTree ID=\"T\"><A/></BehaviorTree></root>",
                &[],
            ),
            "<A> has no _uid",
        ),
    ];
    for (name, bytes, says) in cases {
        let p = write(&dir, &format!("{name}.btlog"), &bytes);
        let e = read(&p)
            .err()
            .unwrap_or_else(|| panic!("{name}: read"))
            .to_string();
        assert!(e.starts_with(&p.display().to_string()), "{name}: {e}");
        assert!(e.contains(says), "{name}: {e}");
        assert!(!e.contains('\n'), "{name}: {e}");
    }
    let p = write(&dir, "uid.btlog", &btlog(XML, &[(0, 1, 1), (5, 77, 2)]));
    let e = read(&p).unwrap_err().to_string();
    assert!(
        e.contains(&format!("byte {}: transition 2", 23 + XML.len() + 8 + 9)),
        "{e}"
    );
}

#[test]
fn a_database_reads_a_run_per_session_and_refuses_what_is_not_one() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("runs.db3");
    let db = rusqlite::Connection::open(&p).unwrap();
    for sql in super::super::btlog::SCHEMA {
        db.execute_batch(sql).unwrap();
    }
    for session in 1..=2 {
        db.execute(
            "INSERT INTO Definitions (date, xml_tree) VALUES ('now', ?)",
            [XML],
        )
        .unwrap();
        for (k, (uid, s)) in [(1, 1), (4, 3), (1, 3)].iter().enumerate() {
            db.execute(
                "INSERT INTO Transitions VALUES (?, ?, ?, 0, ?, '')",
                rusqlite::params![session * 10_000_000 + k as i64 * 500_000, session, uid, s],
            )
            .unwrap();
        }
    }
    let events = read(&p).unwrap();
    let starts = events
        .iter()
        .filter(|e| matches!(e.event, ExecEvent::RunStarted { .. }))
        .count();
    assert_eq!(starts, 2);
    assert_eq!(transitions(&events).len(), 6);
    assert_eq!(events[3].t, 1.0, "{events:?}");
    db.execute(
        "INSERT INTO Transitions VALUES (90000000, 2, 99, 0, 1, '')",
        [],
    )
    .unwrap();
    let e = read(&p).unwrap_err().to_string();
    assert!(
        e.contains("Transitions row timestamp 90000000 (session_id 2): uid 99 is not in the tree"),
        "{e}"
    );
    let other = write(
        &dir,
        "other.db3",
        b"not sqlite at all, just text padding it out to a page",
    );
    let e = read(&other).unwrap_err().to_string();
    assert!(
        e.starts_with(&other.display().to_string()) && !e.contains('\n'),
        "{e}"
    );
}
