//! Every prompt through the loop's own pipeline (its request, `update`, the
//! frame the loop draws) on ratatui's `TestBackend`: readable without colour
//! at 80×24, its title and key line whole at 60 columns (the box alone: the
//! screen itself needs 80), its bar hint short enough for 60.

use super::super::operator::Request;
use super::super::state::App;
use super::super::update::AppEvent;
use super::super::{Console, Feeds};
use crate::dialogue::events::ProxyAnswer;
use crate::dialogue::questions::Allowed;
use crate::dialogue::Question;
use crate::session::operators::{RepairReview, StoppedRun, TreeReview};
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::backend::TestBackend;
use ratatui::style::Color;
use ratatui::Terminal;

/// `events` through the loop's pipeline, then the frame it draws.
fn through_the_loop(app: &mut App, w: u16, h: u16, events: Vec<AppEvent>) -> Terminal<TestBackend> {
    let mut terminal = Terminal::new(TestBackend::new(w, h)).unwrap();
    let mut feeds = Feeds::default();
    let mut console = Console::new(&mut terminal, app, &mut feeds, None);
    assert!(!console.handle(events), "the console stays open");
    console.draw().unwrap();
    terminal
}

/// The open prompt's box alone, `w` columns wide and as tall as it asks.
fn the_box(app: &App, w: u16) -> Terminal<TestBackend> {
    let area = ratatui::layout::Rect::new(0, 0, w, 40);
    let h = super::height(app, area);
    let mut terminal = Terminal::new(TestBackend::new(w, h)).unwrap();
    terminal.draw(|f| super::draw(f, app, f.area())).unwrap();
    terminal
}

/// The open prompt's box alone in a `w`×`h` area, as tall as it asks there.
fn box_in(app: &App, w: u16, h: u16) -> Terminal<TestBackend> {
    let area = ratatui::layout::Rect::new(0, 0, w, h);
    let rows = super::height(app, area);
    let mut terminal = Terminal::new(TestBackend::new(w, rows)).unwrap();
    terminal.draw(|f| super::draw(f, app, f.area())).unwrap();
    terminal
}

fn rows(t: &Terminal<TestBackend>) -> Vec<String> {
    let b = t.backend().buffer();
    (0..b.area.height)
        .map(|y| (0..b.area.width).map(|x| b[(x, y)].symbol()).collect())
        .collect()
}

/// Cells with a colour of their own (NO_COLOR allows none).
fn coloured(t: &Terminal<TestBackend>) -> usize {
    let b = t.backend().buffer();
    b.content()
        .iter()
        .filter(|c| c.fg != Color::Reset || c.bg != Color::Reset)
        .count()
}

fn key(c: KeyCode) -> AppEvent {
    AppEvent::Key(KeyEvent::new(c, KeyModifiers::NONE))
}

/// One case: its name, the request that opens it, the keys typed into it,
/// and the key line it must show whole at 60 columns.
struct Case {
    name: &'static str,
    request: Request,
    keys: Vec<AppEvent>,
    keys_line: &'static str,
}

/// The smoothie's banana step, as the running tree has it (a Selector).
const BANANA: &str = r#"<Selector name="banana_or_staff">
  <Sequence>
    <Condition ID="IsBananaAvailable" name="banana available"/>
    <RetryUntilSuccessful num_attempts="3">
      <Sequence>
        <Action ID="PutOneBananaInBlender" name="put one banana in the blender"/>
        <Condition ID="IsBananaInBlender" name="banana in the blender"/>
      </Sequence>
    </RetryUntilSuccessful>
  </Sequence>
  <Action ID="InformStaffProblem" name="ask staff: banana"/>
</Selector>"#;

/// Its repair: a kiwi in its place, written with Fallback.
const KIWI: &str = r#"<Fallback name="banana_or_staff">
  <Sequence>
    <Condition ID="IsKiwiAvailable" name="kiwi available"/>
    <RetryUntilSuccessful num_attempts="3">
      <Sequence>
        <Action ID="PutOneKiwiInBlender" name="put one kiwi in the blender"/>
        <Condition ID="IsKiwiInBlender" name="kiwi in the blender"/>
      </Sequence>
    </RetryUntilSuccessful>
  </Sequence>
  <Action ID="InformStaffProblem" name="ask staff: banana"/>
</Fallback>"#;

fn xml_lines(xml: &str) -> Vec<String> {
    xml.lines().map(str::to_string).collect()
}

/// Three steps the planner could not decide, its guess on each.
fn include_questions() -> Vec<Question> {
    [
        ("AddMilk", "pour milk into the cup", false),
        ("AddSugarCube", "drop one sugar cube into the cup", true),
        ("ToastBread", "toast a slice of bread", false),
    ]
    .into_iter()
    .map(|(action, what, guess)| Question {
        allowed: Some(Allowed::Include {
            action: action.into(),
            guess,
        }),
        ..Question::new(
            format!("include.{action}"),
            format!("Is this step needed: {what} ({action})?"),
        )
    })
    .collect()
}

#[test]
fn the_steps_checklist_starts_at_the_guess_and_sends_every_toggle_at_once() {
    use super::super::operator::Reply;
    use super::{Component, KeyOut, Steps};
    let mut steps = Steps::new(1, include_questions());
    assert_eq!(steps.keep, vec![false, true, false], "the guess is ticked");
    let press = |s: &mut Steps, c: KeyCode| s.key(&KeyEvent::new(c, KeyModifiers::NONE), &[]);
    // Tick the milk, untick the sugar, then send: one reply for all three.
    assert!(matches!(
        press(&mut steps, KeyCode::Char(' ')),
        KeyOut::Taken
    ));
    press(&mut steps, KeyCode::Down);
    press(&mut steps, KeyCode::Char(' '));
    let KeyOut::Reply(Reply::Answers(sent)) = press(&mut steps, KeyCode::Enter) else {
        panic!("Enter sends the checklist");
    };
    let words: Vec<_> = sent.iter().map(|a| a.as_deref()).collect();
    assert_eq!(words, vec![Some("yes"), Some("no"), Some("no")]);
    // `a` ticks every step, `n` none.
    press(&mut steps, KeyCode::Char('a'));
    assert_eq!(steps.keep, vec![true; 3]);
    press(&mut steps, KeyCode::Char('n'));
    assert_eq!(steps.keep, vec![false; 3]);
}

fn cases() -> Vec<Case> {
    let q = |l: &str, t: &str| Question::new(l, t);
    let speed = Question {
        allowed: Some(Allowed::Choice {
            choices: vec!["low".into(), "high".into()],
        }),
        ..q("Q2", "Which blender speed should be used?")
    };
    let proxy = |l: &str, by: &str, t: &str| ProxyAnswer {
        label: l.into(),
        question: format!("question {l}?"),
        by: by.into(),
        text: t.into(),
    };
    let run = |cannot: Option<&str>| StoppedRun {
        session: "s-test".into(),
        summary: "2 of 5 steps done, stopped at 12.3 s in PutOneStrawberryInBlender".into(),
        cannot_continue: cannot.map(str::to_string),
        tree: None,
    };
    let repair = RepairReview {
        round: 1,
        failure: "banana_or_staff failed before any attempt (IsBananaAvailable does not hold)"
            .into(),
        path: "banana_or_staff".into(),
        old: xml_lines(BANANA),
        new: xml_lines(KIWI),
        estimate_old: Some(0.344),
        estimate_new: Some(0.41),
        version: 5,
        tree: "plans/s-test/v5.xml".into(),
        caution: None,
    };
    let planned = |below: bool| TreeReview {
        version: 2,
        path: "plans/s-test/v2.xml".into(),
        estimate: Some(if below { 0.02 } else { 0.344 }),
        below_estimate: below,
    };
    let typed = |s: &str| s.chars().map(|c| key(KeyCode::Char(c))).collect::<Vec<_>>();
    vec![
        Case {
            name: "answers",
            request: Request::Answers {
                turn: 2,
                questions: vec![q("Q1", "Which fruit replaces the kiwi?"), speed],
            },
            keys: typed("banana"),
            keys_line: " turn 2: your answers ",
        },
        Case {
            name: "proxies",
            request: Request::Confirm {
                turn: 1,
                proxies: vec![
                    proxy("Q2", "robot", "Yes, it has the CloseBlenderLid skill."),
                    proxy("Q1", "smoothie", "Two strawberries."),
                ],
            },
            keys: vec![key(KeyCode::Down), key(KeyCode::Char('r'))],
            keys_line: "a accept · r reject · e edit · A all · Enter send",
        },
        Case {
            name: "steps",
            request: Request::Include {
                turn: 1,
                questions: include_questions(),
            },
            keys: vec![key(KeyCode::Down), key(KeyCode::Char(' '))],
            keys_line: "Space toggle · a all · n none · Enter keep",
        },
        Case {
            name: "review",
            request: Request::ReviewTree {
                turn: 2,
                review: Some(planned(false)),
            },
            keys: Vec::new(),
            keys_line: "y run · a ask again · n decline · t tree",
        },
        Case {
            name: "review_below",
            request: Request::ReviewTree {
                turn: 2,
                review: Some(planned(true)),
            },
            keys: Vec::new(),
            keys_line: "⚠ below exec.min_estimate: only y runs it anyway",
        },
        Case {
            name: "review_unestimated",
            request: Request::ReviewTree {
                turn: 2,
                review: None,
            },
            keys: Vec::new(),
            keys_line: "Enter keep · a ask again · t tree",
        },
        Case {
            name: "review_note",
            request: Request::ReviewTree {
                turn: 2,
                review: Some(planned(false)),
            },
            keys: [key(KeyCode::Char('a'))]
                .into_iter()
                .chain(typed("two bananas"))
                .collect(),
            keys_line: "your note for another round (Enter sends, Esc cancels):",
        },
        Case {
            name: "accept",
            request: Request::AcceptTree(TreeReview {
                version: 2,
                path: "plans/s-test/final.xml".into(),
                estimate: Some(0.344),
                below_estimate: true,
            }),
            keys: Vec::new(),
            keys_line: "y run it on the robot · n decline · t show the tree",
        },
        Case {
            name: "repair",
            request: Request::Repair(repair.clone()),
            keys: Vec::new(),
            keys_line: "k keep · e note · s stop · t tree",
        },
        Case {
            name: "repair_folded",
            request: Request::Repair(repair.clone()),
            keys: vec![key(KeyCode::Char('t'))],
            keys_line: "k keep · e note · s stop · t diff",
        },
        Case {
            name: "repair_note",
            request: Request::Repair(repair),
            keys: vec![key(KeyCode::Char('e')), key(KeyCode::Char('n'))],
            keys_line: "your note for another round (Enter sends, Esc back):",
        },
        Case {
            name: "resume",
            request: Request::Restart(run(None)),
            keys: Vec::new(),
            keys_line: "c go on · r restart · n leave · t tree",
        },
        Case {
            name: "resume_cannot_continue",
            request: Request::Restart(run(Some("the checkpoint is gone"))),
            keys: Vec::new(),
            keys_line: "r run it again from the first step · n leave it",
        },
    ]
}

#[test]
fn every_prompt_reads_without_colour_and_fits_sixty_columns() {
    for case in cases() {
        let name = case.name;
        let events: Vec<AppEvent> = [AppEvent::Request(case.request.clone())]
            .into_iter()
            .chain(case.keys.clone())
            .collect();
        // NO_COLOR: the whole screen, through the loop, has no colour at all;
        // with colour, the prompt's title has some.
        let mut plain = App::new("Make a smoothie", false, false);
        let screen = through_the_loop(&mut plain, 80, 24, events.clone());
        assert_eq!(coloured(&screen), 0, "{name}: NO_COLOR has no colour");
        let prompt = plain.prompt.as_ref().expect("the prompt is open");
        let title = prompt.component().title(80);
        assert!(
            rows(&screen).iter().any(|r| r.contains(title.trim())),
            "{name}: {title:?} whole at 80 columns\n{}",
            rows(&screen).join("\n")
        );
        let mut colour = App::new("Make a smoothie", true, false);
        let screen = through_the_loop(&mut colour, 80, 24, events);
        assert!(coloured(&screen) > 0, "{name}: colour where it is allowed");

        // 60 columns: the title and the key line whole, the bar's hint short.
        let boxed = the_box(&plain, 60);
        let text = rows(&boxed);
        let title = prompt.component().title(60);
        assert!(
            text[0].contains(&title),
            "{name}: the title {title:?} whole at 60 columns\n{}",
            text.join("\n")
        );
        assert!(
            text.iter().any(|r| r.contains(case.keys_line)),
            "{name}: {:?} whole at 60 columns\n{}",
            case.keys_line,
            text.join("\n")
        );
        let hint = prompt.component().hint();
        assert!(hint.chars().count() <= 60, "{name}: {hint}");
        assert_eq!(coloured(&boxed), 0, "{name}");
        insta::assert_snapshot!(format!("{name}_60"), text.join("\n"));
    }
}

#[test]
fn a_prompt_in_full_at_eighty_columns_keeps_its_long_key_line() {
    let mut app = App::new("Make a smoothie", false, false);
    let repair = cases().into_iter().find(|c| c.name == "repair").unwrap();
    let screen = through_the_loop(&mut app, 80, 24, vec![AppEvent::Request(repair.request)]);
    let text = rows(&screen).join("\n");
    assert!(
        text.contains("k keep it and go on · e another round with a note · s stop · t tree"),
        "{text}"
    );
    let boxed = rows(&the_box(&app, 60)).join("\n");
    assert!(!boxed.contains("k keep it and go on"), "{boxed}");
}

/// The banana step's repair prompt opened on `app`'s running smoothie, as
/// the screens' table (`tests/screens.rs`) draws it.
pub(in crate::ui::tui) fn open_repair(app: &mut App) {
    let smoothie = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/trees/smoothie.xml"),
    )
    .unwrap();
    app.tree.before_repair = Some(super::super::state::Shown {
        version: 4,
        nodes: crate::bt::tree_nodes(&smoothie, "smoothie.xml").unwrap(),
        marks: None,
        changed: Default::default(),
    });
    let repair = cases().into_iter().find(|c| c.name == "repair").unwrap();
    super::super::update::update(app, AppEvent::Request(repair.request));
    assert!(app.prompt.is_some());
}

/// The repair prompt on a running smoothie: the banana step's ancestors, the
/// step and its repair as a tree diff (the Selector written as Fallback is the
/// same node), its counts; one that lowers the estimate asks for K and says
/// why. At 80×24, 120×40 and 60×20.
#[test]
fn a_repair_is_a_tree_diff_and_a_worse_one_takes_a_second_key() {
    let smoothie = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/trees/smoothie.xml"),
    )
    .unwrap();
    let running = crate::bt::tree_nodes(&smoothie, "smoothie.xml").unwrap();
    let review = match cases()
        .into_iter()
        .find(|c| c.name == "repair")
        .unwrap()
        .request
    {
        Request::Repair(r) => r,
        _ => unreachable!(),
    };
    // The session's judgement of it, as the session hands it over.
    let worse = RepairReview {
        estimate_new: Some(0.0),
        caution: crate::session::recovery::diff::caution(
            &crate::session::recovery::diff::diff(&review.old, &review.new),
            review.estimate_old,
            Some(0.0),
        ),
        ..review.clone()
    };
    assert!(review.caution.is_none() && worse.caution.is_some());
    for (w, h) in [(80, 24), (120, 40), (60, 20)] {
        for (name, r, keys) in [
            ("repair_diff", review.clone(), Vec::new()),
            // Risky: the warning and K from the start, before any k.
            ("repair_worse", worse.clone(), Vec::new()),
            // k on it keeps nothing and says why again.
            (
                "repair_worse_k",
                worse.clone(),
                vec![key(KeyCode::Char('k'))],
            ),
        ] {
            let mut app = App::new("Make a smoothie", false, false);
            app.tree.before_repair = Some(super::super::state::Shown {
                version: 4,
                nodes: running.clone(),
                marks: None,
                changed: Default::default(),
            });
            let events = [AppEvent::Request(Request::Repair(r))]
                .into_iter()
                .chain(keys)
                .collect();
            let screen = through_the_loop(&mut app, w, h, events);
            // Below 80×24 the console shows its compact screen: the prompt's
            // box alone, in the rows it would have.
            let screen = if w < 80 { box_in(&app, w, h) } else { screen };
            let text = rows(&screen).join("\n");
            assert!(app.prompt.is_some(), "{name}: one k does not keep it");
            assert!(text.contains("+3 / −3 nodes"), "{name} {w}×{h}\n{text}");
            if h >= 24 || name == "repair_diff" {
                assert!(
                    text.contains("add_bananas"),
                    "{name}: the ancestors\n{text}"
                );
                assert!(text.contains("− "), "{name}\n{text}");
                assert!(text.contains("+ "), "{name}\n{text}");
            }
            if name != "repair_diff" {
                assert!(
                    text.contains("lowers the estimate 0.344 → 0.000"),
                    "{name} {w}×{h}\n{text}"
                );
                assert!(text.contains("K keep"), "{name} {w}×{h}\n{text}");
                assert!(!text.contains("k keep"), "{name} {w}×{h}\n{text}");
            }
            assert_eq!(
                text.contains("⚠ only K keeps it: it lowers"),
                name == "repair_worse_k",
                "{name} {w}×{h}\n{text}"
            );
            insta::assert_snapshot!(format!("{name}_{w}x{h}"), text);
        }
    }
    // K keeps the worse one; k alone kept nothing.
    let mut app = App::new("Make a smoothie", false, false);
    let keys = vec![
        AppEvent::Request(Request::Repair(worse)),
        key(KeyCode::Char('k')),
        key(KeyCode::Char('K')),
    ];
    through_the_loop(&mut app, 80, 24, keys);
    assert!(app.prompt.is_none(), "K keeps it");
    // A repair that does not lower the estimate is kept with one k.
    let mut app = App::new("Make a smoothie", false, false);
    let keys = vec![
        AppEvent::Request(Request::Repair(review)),
        key(KeyCode::Char('k')),
    ];
    through_the_loop(&mut app, 80, 24, keys);
    assert!(app.prompt.is_none(), "k keeps it");
}
