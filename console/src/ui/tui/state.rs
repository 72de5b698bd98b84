//! Everything the console shows, built from the session's events and the
//! operator's keys. Plain data: `update` changes it, the views draw it.

pub use super::prompts::Prompt;
use crate::bt::engine::{NodeInfo, Status};
use crate::bt::render::Marks;
use crate::dialogue::AnswerStatus;
use crate::session::SessionStatus;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    Dialogue,
    Tree,
    Plugins,
    Log,
}

impl View {
    pub const ALL: [View; 4] = [View::Dialogue, View::Tree, View::Plugins, View::Log];

    pub fn title(self) -> &'static str {
        match self {
            View::Dialogue => "1 Dialogue",
            View::Tree => "2 Tree",
            View::Plugins => "3 Plugins",
            View::Log => "4 Log",
        }
    }
}

/// One expert's part in a question.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Part {
    Answered,
    Abstained,
    Dropped(String),
    Failed,
}

#[derive(Debug, Clone, Default)]
pub struct QuestionRow {
    pub label: String,
    pub text: String,
    /// Per expert in cascade order (absent: the cascade ended before it).
    pub parts: BTreeMap<String, Part>,
    /// Who answered, the text, its status.
    pub answer: Option<(String, String, AnswerStatus)>,
}

#[derive(Debug, Clone, Default)]
pub struct TurnRows {
    pub turn: u32,
    pub rows: Vec<QuestionRow>,
    pub rho: Option<f64>,
    pub expert_calls: usize,
}

/// What the tree view shows of one tree.
#[derive(Debug, Clone, Default)]
pub struct Shown {
    pub version: u32,
    pub nodes: Vec<NodeInfo>,
    pub marks: Option<Marks>,
    pub changed: BTreeSet<u32>,
}

/// The tree as drafted, updated and executed.
#[derive(Debug, Clone, Default)]
pub struct TreeState {
    pub version: u32,
    pub nodes: Vec<NodeInfo>,
    pub marks: Option<Marks>,
    /// Lines that are new in this version (labels not in the previous one).
    pub changed: BTreeSet<u32>,
    /// While a failed step is repaired: the running tree as shown, which the
    /// round's trees and the swapped-in one are compared with, and which
    /// comes back when no repair is kept.
    pub before_repair: Option<Shown>,
    /// Nodes estimated below the threshold: uid → p.
    pub weak: BTreeMap<u32, f64>,
    /// Every node's estimate: uid → p.
    pub p: BTreeMap<u32, f64>,
    pub estimate: Option<(f64, f64)>,
    pub folded: BTreeSet<u32>,
    pub selected: usize,
    pub scroll: usize,
    /// Keep the running node in view.
    pub follow: bool,
    /// The tree alone, without the execution panel.
    pub zoom: bool,
    /// Active nodes only: running or ticked lately (not IDLE), and their ancestors.
    pub active: bool,
    pub running: Option<u32>,
    /// Each version's `TREE` as it came: version → (turn, the planner's
    /// fixes of output that did not load), to say where versions come from.
    pub versions: BTreeMap<u32, (u32, u32)>,
}

impl TreeState {
    /// Where tree `v` came from, in words ("updated after turn 1"; ", fixed
    /// once to load" when the planner had to fix its output before it loaded).
    pub fn origin(&self, v: u32) -> String {
        let Some(&(turn, repairs)) = self.versions.get(&v) else {
            return "made before this screen opened".into();
        };
        let made = match turn {
            0 => "the planner's draft".to_string(),
            t if t < crate::session::recovery::ROUND_TURNS => {
                format!("updated after turn {t}")
            }
            t => {
                let round = crate::session::recovery::turn_words(t);
                // A round records its proposal first, then the tree it is spliced into.
                if self.versions.range(..v).any(|(_, o)| o.0 == t) {
                    format!("{round}: its proposal spliced into the running tree")
                } else {
                    format!("{round}: the planner's proposal for the failed step, alone")
                }
            }
        };
        match repairs {
            0 => made,
            1 => format!("{made}, fixed once to load"),
            n => format!("{made}, fixed {n} times to load"),
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct ActionNow {
    pub uid: u32,
    pub id: String,
    pub name: String,
    pub policy: String,
    pub instruction: String,
    pub budget_s: f64,
    pub started_t: f64,
    pub attempt: Option<(i32, i32)>,
    pub cycle: Option<(i32, i32)>,
}

#[derive(Debug, Clone, Default)]
pub struct ExecPanel {
    pub action: Option<ActionNow>,
    pub t: f64,
    pub rate_hz: Option<f64>,
    pub jitter_p99_ms: Option<f64>,
    /// (condition, verdict, reason, checker)
    pub last_verdict: Option<(String, String, String, String)>,
    /// This run's per-node tallies (a condition's verdicts: held, not).
    pub tallies: crate::exec::record::Tallies,
    pub status: Option<Status>,
    pub robot: Option<String>,
    /// A monitor's breakpoint holds the run: (node id, who set it).
    pub paused: Option<(String, String)>,
    /// A monitor may change results in this run (its hooks are allowed).
    pub hooks_by: Option<String>,
    /// Results a monitor's hooks gave, by node and result.
    pub replaced: std::collections::HashMap<(u32, crate::bt::engine::Status), u32>,
    /// The operator's stop took effect this long after the request (`STOPPED`).
    pub stopped_ms: Option<f64>,
    /// The tick's time when `t` was last told: the run's clock between its events.
    pub t_seen: Option<Instant>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Alert {
    pub text: String,
    pub acked: bool,
}

#[derive(Debug, Clone)]
pub struct App {
    pub view: View,
    pub session: Option<String>,
    pub instruction: String,
    /// Where a resumed session stood (`RESUMED`'s step).
    pub resumed: Option<String>,
    pub status: Option<SessionStatus>,
    /// Experts in cascade order, as they first replied.
    pub experts: Vec<String>,
    pub turns: Vec<TurnRows>,
    /// Earlier turns are folded to one line unless opened.
    pub open_turns: BTreeSet<u32>,
    pub prompt: Option<Prompt>,
    /// This session's answers, for Up/Down in an input.
    pub history: Vec<String>,
    pub tree: TreeState,
    pub exec: ExecPanel,
    pub plugins: Vec<String>,
    pub alerts: Vec<Alert>,
    pub log: VecDeque<String>,
    /// Log lines scrolled back from the newest (0: follow).
    pub log_scroll: usize,
    pub help: bool,
    pub confirm_quit: bool,
    /// The session thread ended (with this line).
    pub finished: Option<String>,
    /// How the session ended (its `SESSION_ENDED`), shown as the end panel.
    pub end: Option<EndPanel>,
    pub executing: bool,
    pub stop_requested: bool,
    /// Display updates the bus dropped because the screen lagged.
    pub dropped: u64,
    pub colour: bool,
    pub bell: bool,
    /// Something changed since the last frame.
    pub dirty: bool,
    /// Reviewing a recording: (events shown, events in all, playing).
    pub review: Option<(usize, usize, bool)>,
    /// The sessions browser, when that is what is shown.
    pub browse: Option<Browse>,
    /// The model calls under way (live: refreshed each tick with their tokens).
    pub calls: Vec<crate::calls::CallView>,
    /// The session's model calls so far: each live call's number (1, 2, …)
    /// and the seconds the finished ones took, so the progress line counts up
    /// across the planner's several calls instead of restarting with each.
    pub call_tally: CallTally,
    /// The expert of the cascade being asked now, the labels, since when
    /// (the last tick's time when it was asked).
    pub asking: Option<(String, Vec<String>, Option<Instant>)>,
    /// The time of the last tick: what the views measure durations to. The
    /// loop reads the clock; nothing else does.
    pub now: Option<Instant>,
    /// The pace a simulated run is watched at (0: max).
    pub speed: f64,
    /// The run's time scale once it started (0: the simulated clock).
    pub time_scale: Option<f64>,
    /// The monitors and recordings on (`groot2 :1667`, `mcap run.mcap`).
    pub monitors: Vec<String>,
    /// Files the session said it wrote (recordings).
    pub files: Vec<String>,
    /// The screen is below the smallest layout: the fallback is shown, and a
    /// prompt's keys wait until it is answerable on screen.
    pub small: bool,
    /// Search, the log's filter, a recording's marks.
    pub nav: super::nav::Nav,
}

/// The end panel: the session's last event, whether it is open, and how far
/// it is scrolled.
#[derive(Debug, Clone)]
pub struct EndPanel {
    pub ended: crate::session::SessionEnded,
    pub open: bool,
    pub scroll: usize,
}

/// The model calls counted across the session (see `App::call_tally`).
#[derive(Debug, Clone, Default)]
pub struct CallTally {
    pub started: u32,
    /// Each call in flight and its number; a call leaves when it ends.
    pub numbers: std::collections::BTreeMap<u64, u32>,
    pub finished_s: f64,
}

/// The stored sessions (newest first) and the one selected.
#[derive(Debug, Clone)]
pub struct Browse {
    pub rows: Vec<crate::session::SessionRow>,
    pub selected: usize,
}

/// Lines kept in the log pane.
pub const LOG_LINES: usize = 500;

impl App {
    pub fn new(instruction: &str, colour: bool, bell: bool) -> App {
        App {
            view: View::Dialogue,
            session: None,
            instruction: instruction.to_string(),
            resumed: None,
            status: None,
            experts: Vec::new(),
            turns: Vec::new(),
            open_turns: BTreeSet::new(),
            prompt: None,
            history: Vec::new(),
            tree: TreeState {
                follow: true,
                ..TreeState::default()
            },
            exec: ExecPanel::default(),
            plugins: Vec::new(),
            alerts: Vec::new(),
            log: VecDeque::new(),
            log_scroll: 0,
            help: false,
            confirm_quit: false,
            finished: None,
            end: None,
            executing: false,
            stop_requested: false,
            dropped: 0,
            colour,
            bell,
            dirty: true,
            review: None,
            browse: None,
            calls: Vec::new(),
            call_tally: CallTally::default(),
            asking: None,
            now: None,
            speed: 0.0,
            time_scale: None,
            monitors: Vec::new(),
            files: Vec::new(),
            small: false,
            nav: Default::default(),
        }
    }

    pub fn log_line(&mut self, line: String) {
        if self.log.len() == LOG_LINES {
            self.log.pop_front();
        }
        self.log.push_back(line);
    }

    pub fn unacked_alerts(&self) -> impl Iterator<Item = &Alert> {
        self.alerts.iter().filter(|a| !a.acked)
    }

    /// How long since `then`, by the last tick (zero before the first).
    pub fn since(&self, then: Option<Instant>) -> std::time::Duration {
        match (then, self.now) {
            (Some(then), Some(now)) => now.saturating_duration_since(then),
            _ => std::time::Duration::ZERO,
        }
    }
}
