//! The end panel: how the session ended (its `SESSION_ENDED`), over the
//! views until the operator closes it — the result and exit code, the steps
//! handed to staff, the repairs kept, each step planned against verified
//! (the rows the headless trace prints, from the session's ledger), and the
//! files written; scrolled when longer than the screen.

use super::super::robot::Robot;
use super::super::state::{App, EndPanel};
use super::fit;
use crate::session::SessionEnded;
use ratatui::layout::Rect;
use ratatui::style::{Color, Modifier};
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Clear, Paragraph};
use ratatui::Frame;

/// The session's last event arrived: the panel opens on it, and the log
/// says how the session ended and where the robot is, in the panel's words.
pub fn open(app: &mut App, e: &SessionEnded) {
    app.end = Some(EndPanel {
        ended: e.clone(),
        open: true,
        scroll: 0,
    });
    let said = format!("session ended: {} · {}", head(e), robot(app));
    app.log_line(crate::text::printable(&said).into_owned());
}

/// `SUCCESS after 46.7 s · exit code 0` (`· 2 runs`).
fn head(e: &SessionEnded) -> String {
    let mut head = e.result.clone();
    if let Some(t) = e.sim_time_s {
        head += &format!(" after {t:.1} s");
    }
    head += &format!(" · exit code {}", e.exit);
    if e.runs > 1 {
        head += &format!(" · {} runs", e.runs);
    }
    head
}

/// The robot's state in the top line's words (`Robot::short`, one source).
fn robot(app: &App) -> String {
    format!("robot {}", Robot::of(app).short())
}

/// The panel's lines as drawn: the robot's state under the result.
fn shown(app: &App, e: &SessionEnded) -> Vec<String> {
    let mut v = lines(e);
    v.insert(1, robot(app));
    v
}

/// `line` broken into lines of at most `width` characters, after its commas
/// where it can (a part of a list, as `Kiwi 0 of 1,`, stays whole), else at
/// its spaces; the lines after the first indented two more than it. Only a
/// word longer than a whole line is cut.
pub fn wrap(line: &str, width: usize) -> Vec<String> {
    if line.chars().count() <= width || width < 8 {
        return vec![fit(line, width)];
    }
    let len = |s: &str| s.chars().count();
    let indent = len(line) - len(line.trim_start_matches(' '));
    let more = " ".repeat(indent + 2);
    let mut out: Vec<String> = Vec::new();
    let mut cur = " ".repeat(indent);
    let fresh = |cur: &str| cur.trim().is_empty();
    for part in line.trim_start_matches(' ').split_inclusive(", ") {
        let part = part.trim_end();
        let gap = usize::from(!fresh(&cur));
        if !fresh(&cur) && len(&cur) + gap + len(part) > width {
            out.push(std::mem::replace(&mut cur, more.clone()));
        }
        if len(&cur) + usize::from(!fresh(&cur)) + len(part) <= width {
            if !fresh(&cur) {
                cur.push(' ');
            }
            cur.push_str(part);
            continue;
        }
        // A part longer than a line: at its spaces.
        for word in part.split(' ').filter(|w| !w.is_empty()) {
            if !fresh(&cur) && len(&cur) + 1 + len(word) > width {
                out.push(std::mem::replace(&mut cur, more.clone()));
            }
            if !fresh(&cur) {
                cur.push(' ');
            }
            cur.push_str(word);
        }
    }
    out.push(cur);
    out.into_iter().map(|l| fit(&l, width)).collect()
}

/// The panel's lines, each fact once.
pub fn lines(e: &SessionEnded) -> Vec<String> {
    let safe = |s: &str| crate::text::printable(s).into_owned();
    let mut v = vec![safe(&head(e))];
    if let Some(err) = &e.error {
        v.push(safe(err));
    }
    // What the end line says after the result, a part a line (none cut).
    let owed = e.owed_parts();
    if owed.is_empty() && !e.steps.is_empty() {
        v.push("every step verified".into());
    }
    v.extend(owed.iter().map(|p| safe(p.as_str())));
    v.push(String::new());
    // The count is the owed line's; here each hand-off with its alert.
    v.push(match e.staff {
        0 => crate::session::ending::handed_to_staff(0),
        _ => "handed to staff, step by step:".into(),
    });
    for h in &e.handed_to_staff {
        v.push(safe(&format!(
            "  {} — \"{}\" at {:.1} s{}",
            h.step.as_deref().unwrap_or("(step not found)"),
            h.alert,
            h.t,
            if e.runs > 1 {
                format!(", run {}", h.run)
            } else {
                String::new()
            }
        )));
    }
    v.push(format!("repairs kept: {}", e.repairs_kept));
    if !e.steps.is_empty() {
        v.push(String::new());
        v.push("steps, planned against verified:".into());
        for r in &e.steps {
            let mark = if r.unmet() { "✗" } else { "✔" };
            v.push(safe(&format!("  {mark} {}", r.line())));
        }
    }
    let files = e.file_lines();
    if !files.is_empty() {
        v.push(String::new());
        v.push("files:".into());
        v.extend(files.iter().map(|f| safe(&format!("  {f}"))));
    }
    v
}

pub fn draw(f: &mut Frame, app: &App, area: Rect) {
    let Some(p) = app.end.as_ref().filter(|p| p.open) else {
        return;
    };
    let w = area.width.min(110);
    let width = w.saturating_sub(2) as usize;
    let all: Vec<String> = shown(app, &p.ended)
        .iter()
        .flat_map(|l| wrap(l, width))
        .collect();
    let h = (all.len() as u16 + 3).min(area.height);
    let r = Rect::new(area.x + (area.width - w) / 2, area.y, w, h);
    let inner = h.saturating_sub(3) as usize;
    let top = p.scroll.min(all.len().saturating_sub(inner));
    let more = all.len() > inner;
    let mut shown: Vec<Line> = all
        .iter()
        .skip(top)
        .take(inner)
        .enumerate()
        .map(|(i, l)| {
            let l = Line::from(l.clone());
            if i + top == 0 {
                l.style(super::accent(app, Color::Cyan))
            } else {
                l
            }
        })
        .collect();
    let hint = if more {
        format!(
            "lines {}–{} of {} · ↑↓ PgUp PgDn scroll · Esc close (e opens) · q quit",
            top + 1,
            top + inner.min(all.len()),
            all.len()
        )
    } else {
        "Esc close (e opens it again) · q quit".to_string()
    };
    shown
        .push(Line::from(fit(&hint, width)).style(
            ratatui::style::Style::default().add_modifier(Modifier::DIM | Modifier::ITALIC),
        ));
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(shown).block(
            Block::default()
                .borders(Borders::ALL)
                .title(" session ended "),
        ),
        r,
    );
}

#[cfg(test)]
pub(in crate::ui::tui) mod tests {
    use super::super::super::state::App;
    use super::super::super::update::{update, AppEvent};
    use crate::session::ending::{Files, HandOff, StepRow};
    use crate::session::event::{SessionEvent, SessionStatus, StreamHeader};
    use crate::session::{Event, SessionEnded, STREAM_VERSION};
    use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
    use ratatui::backend::TestBackend;
    use ratatui::Terminal;

    fn step(id: &str, planned: u32, verified: u32, attempts: u32, staff: u32) -> StepRow {
        StepRow {
            step: id.into(),
            name: id.into(),
            planned,
            verified,
            attempts,
            staff,
            replaced_by: Vec::new(),
        }
    }

    /// The smoothie of seed 1: the first strawberry handed to staff.
    fn ended() -> SessionEnded {
        let dir = "plans/s-test";
        SessionEnded {
            result: "SUCCESS".into(),
            exit: 0,
            runs: 1,
            sim_time_s: Some(42.56),
            staff: 1,
            handed_to_staff: vec![HandOff {
                step: Some("PutOneStrawberryInBlender".into()),
                alert: "ask staff: strawberry".into(),
                run: 1,
                t: 8.94,
            }],
            repairs_kept: 0,
            steps: vec![
                step("PutOneStrawberryInBlender", 2, 1, 4, 1),
                step("PutOneBananaInBlender", 2, 2, 3, 0),
                step("PutOneKiwiInBlender", 1, 1, 2, 0),
                step("CloseBlenderLid", 1, 1, 1, 0),
                step("SwitchBlenderOn", 1, 1, 1, 0),
                step("SwitchBlenderOff", 1, 1, 1, 0),
            ],
            files: Files {
                out_dir: Some(dir.into()),
                trees: vec![
                    format!("{dir}/v1.xml"),
                    format!("{dir}/v2.xml"),
                    format!("{dir}/final.xml"),
                ],
                recordings: vec!["run.mcap".into()],
            },
            error: None,
        }
    }

    /// A session ended as the runner ends one: its status said (executed,
    /// after its run), then `SESSION_ENDED`, then the console's closing line.
    pub(in crate::ui::tui) fn app() -> App {
        let status = Event::Session(SessionEvent::SessionStatus {
            session: "s-test".into(),
            status: SessionStatus::Executed,
            rho: None,
            tree: None,
        });
        ended_after(Some(status))
    }

    /// The header, `status` when one is said, then the end.
    fn ended_after(status: Option<Event>) -> App {
        let mut app = App::new("Make a smoothie", false, false);
        let header = Event::Stream(StreamHeader {
            version: STREAM_VERSION,
            command: "run".into(),
            session: Some("s-test".into()),
        });
        let e = ended();
        let line = format!("run ended: {}", e.end_line());
        let end = Event::Session(SessionEvent::SessionEnded(e));
        for ev in std::iter::once(header).chain(status).chain([end]) {
            update(&mut app, AppEvent::Session(ev));
        }
        update(&mut app, AppEvent::End(line));
        app
    }

    fn top_line(app: &App) -> String {
        let t = screen(app, 80, 24);
        (0..80)
            .map(|x| t.backend().buffer()[(x, 0)].symbol())
            .collect()
    }

    /// After the end the top line says how the session stands, as the panel
    /// does: its last status, or "ended" where none was said (a session that
    /// ended before it was opened, as a resume refused because another
    /// console has it), never "starting".
    #[test]
    fn after_the_end_the_top_line_never_says_starting() {
        let top = top_line(&app());
        assert!(top.contains("○ idle  executed "), "{top}");
        let top = top_line(&ended_after(None));
        assert!(top.contains("○ idle  ended "), "{top}");
        assert!(!top.contains("starting"), "{top}");
        // Before any end, nothing said yet reads "starting".
        let top = top_line(&App::new("Make a smoothie", false, false));
        assert!(top.contains("starting"), "{top}");
    }

    fn screen(app: &App, w: u16, h: u16) -> Terminal<TestBackend> {
        let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
        t.draw(|f| super::super::draw(f, app)).unwrap();
        t
    }

    fn press(app: &mut App, code: KeyCode) {
        update(app, AppEvent::Key(KeyEvent::new(code, KeyModifiers::NONE)));
    }

    #[test]
    fn the_end_panel_opens_when_the_session_ends_and_scrolls_when_long() {
        let mut app = app();
        for (w, h) in [(80, 24), (120, 40), (60, 20)] {
            insta::assert_snapshot!(format!("end_panel_{w}x{h}"), screen(&app, w, h).backend());
        }
        let text = format!("{:?}", screen(&app, 120, 40).backend());
        for fact in [
            "SUCCESS after 42.6 s · exit code 0",
            "1 step handed to staff (PutOneStrawberryInBlender)",
            "PutOneStrawberryInBlender 1 of 2 verified",
            "repairs kept: 0",
            "PutOneStrawberryInBlender: 1 of 2 verified (4 attempts), 1 handed to staff",
            "plans/s-test/final.xml",
            "recording run.mcap",
        ] {
            assert!(text.contains(fact), "{fact} is not on the panel:\n{text}");
        }
        // Longer than 80×24: the last lines come into view by scrolling.
        press(&mut app, KeyCode::End);
        insta::assert_snapshot!("end_panel_scrolled_80x24", screen(&app, 80, 24).backend());
        // Esc closes it, `e` opens it again; q then quits at once.
        press(&mut app, KeyCode::Esc);
        assert!(!app.end.as_ref().unwrap().open);
        press(&mut app, KeyCode::Char('e'));
        assert!(app.end.as_ref().unwrap().open);
        let quit = update(
            &mut app,
            AppEvent::Key(KeyEvent::new(KeyCode::Char('q'), KeyModifiers::NONE)),
        );
        assert!(quit.contains(&super::super::super::update::Command::Quit));
    }

    /// The alert line counts alerts and the panel counts hand-offs as steps,
    /// each named: three alerts (one of them the staff's) are not read as
    /// three steps handed to staff.
    #[test]
    fn alerts_are_counted_as_alerts_and_hand_offs_as_steps() {
        let mut app = app();
        let exec = |event| AppEvent::Session(Event::Exec(crate::exec::Stamped { t: 9.0, event }));
        update(
            &mut app,
            exec(crate::exec::ExecEvent::OperatorAlert {
                uid: 7,
                name: "ask staff: strawberry".into(),
            }),
        );
        for error in ["gripper timeout", "camera lost"] {
            update(
                &mut app,
                exec(crate::exec::ExecEvent::PluginFault {
                    uid: 3,
                    error: error.into(),
                }),
            );
        }
        for (w, h) in [(80, 24), (120, 40)] {
            let t = screen(&app, w, h);
            let rows: Vec<String> = (0..h)
                .map(|y| {
                    (0..w)
                        .map(|x| t.backend().buffer()[(x, y)].symbol())
                        .collect()
                })
                .collect();
            let alert = rows
                .iter()
                .find(|r| r.starts_with("! "))
                .expect("an alert line");
            assert!(alert.contains("· 3 alerts · ! all"), "{w}×{h}: {alert}");
            assert!(!alert.contains("more"), "{w}×{h}: {alert}");
            let panel = rows.join("\n");
            assert!(
                panel.contains("1 step handed to staff (PutOneStrawberryInBlender)"),
                "{panel}"
            );
            assert!(!panel.contains("handed to staff: 1"), "{panel}");
        }
    }

    fn rows(t: &Terminal<TestBackend>) -> Vec<String> {
        let area = t.backend().buffer().area;
        (0..area.height)
            .map(|y| {
                (0..area.width)
                    .map(|x| t.backend().buffer()[(x, y)].symbol())
                    .collect()
            })
            .collect()
    }

    /// The panel says where the robot is in the top line's words (after a
    /// stop and after a normal end), and the log's last line says the end
    /// with the same result, exit code and robot state.
    #[test]
    fn the_end_panel_and_the_log_state_the_robot_as_the_top_line_does() {
        let mut stopped = App::new("Make a smoothie", false, false);
        let x = |event| AppEvent::Session(Event::Exec(crate::exec::Stamped { t: 4.8, event }));
        update(
            &mut stopped,
            x(crate::exec::ExecEvent::Stopped { latency_ms: 0.7 }),
        );
        let mut e = ended();
        e.result = "stopped".into();
        e.exit = 130;
        e.sim_time_s = Some(4.8);
        update(
            &mut stopped,
            AppEvent::Session(Event::Session(SessionEvent::SessionEnded(e))),
        );
        for (app, robot, head) in [
            (
                &stopped,
                "■ safe-stopped 0.7 ms after the request",
                "stopped after 4.8 s · exit code 130",
            ),
            (&app(), "○ idle", "SUCCESS after 42.6 s · exit code 0"),
        ] {
            let r = rows(&screen(app, 120, 40));
            assert!(r[0].contains(robot), "{}", r[0]);
            assert!(r[2].contains(head), "{}", r[2]);
            assert!(r[3].contains(&format!("robot {robot}")), "{}", r[3]);
            let last = app.log.back().unwrap();
            assert_eq!(last, &format!("session ended: {head} · robot {robot}"));
        }
    }

    /// Many steps short of their count: the summary wraps over lines, each
    /// count whole on one line, at 80×24 (the panel) and at 60×20 (the
    /// compact screen's end line).
    #[test]
    fn the_summary_wraps_and_never_cuts_a_count() {
        let mut e = ended();
        e.steps = vec![
            step("PutOneStrawberryInBlender", 2, 1, 4, 1),
            step("PutOneBananaInBlender", 2, 1, 3, 0),
            step("PutOneKiwiInBlender", 1, 0, 2, 0),
            step("CloseBlenderLid", 1, 0, 1, 0),
            step("SwitchBlenderOn", 1, 0, 1, 0),
            step("SwitchBlenderOff", 1, 0, 1, 0),
        ];
        let mut app = App::new("Make a smoothie", false, false);
        let line = format!("run ended: {}", e.end_line());
        update(
            &mut app,
            AppEvent::Session(Event::Session(SessionEvent::SessionEnded(e.clone()))),
        );
        update(&mut app, AppEvent::End(line));
        for (w, h) in [(80, 24), (60, 20)] {
            let text = rows(&screen(&app, w, h)).join("\n");
            // Each count whole on one line.
            for r in e.steps.iter().filter(|r| r.unmet()) {
                let count = format!("{} {} of {}", r.step, r.verified, r.planned);
                assert!(text.contains(&count), "{w}×{h}: {count} is cut:\n{text}");
            }
            assert!(!text.contains("verified…"), "{w}×{h}:\n{text}");
            insta::assert_snapshot!(
                format!("end_panel_wrapped_{w}x{h}"),
                screen(&app, w, h).backend()
            );
        }
    }

    #[test]
    fn without_colour_the_panel_is_read_by_its_words_and_marks() {
        let app = app();
        let t = screen(&app, 120, 40);
        let cells = t.backend().buffer().content();
        assert!(cells.iter().all(|c| c.fg == ratatui::style::Color::Reset));
        let text = format!("{:?}", t.backend());
        assert!(text.contains("✗ PutOneStrawberryInBlender"), "{text}");
        assert!(text.contains("✔ PutOneBananaInBlender"), "{text}");
    }
}
