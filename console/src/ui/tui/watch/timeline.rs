//! A replay's timeline: the file's execution events, a place among their
//! transitions, steps and jumps by transition or time, and play at 1×, 4× or
//! max. A step back restores the statuses exactly: from the nearest
//! checkpoint before it (at most `CHECKPOINTS` of them, so memory stays
//! bounded whatever the file's length), the events after it applied again.

use super::model::{Live, Tr};
use super::state::{Place, Watch, RECENT};
use crate::exec::{ExecEvent, Stamped};

/// The most checkpoints one replay keeps.
pub const CHECKPOINTS: usize = 64;
/// Transitions between two checkpoints at least.
const EVERY: usize = 256;
/// Transitions a tick of `max` play applies.
pub const MAX_STEP: usize = 50;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Speed {
    X1,
    X4,
    Max,
}

impl Speed {
    pub fn label(self) -> &'static str {
        match self {
            Speed::X1 => "1×",
            Speed::X4 => "4×",
            Speed::Max => "max",
        }
    }
}

pub struct Timeline {
    events: Vec<Stamped>,
    /// Each event's time on the replay's clock (runs follow one another).
    times: Vec<f64>,
    /// The event index of each transition.
    at: Vec<usize>,
    /// (transitions applied, the state then).
    checkpoints: Vec<(usize, Live)>,
    /// Transitions applied.
    pub k: usize,
    pub clock: f64,
    pub playing: bool,
    pub speed: Speed,
}

fn is_transition(s: &Stamped) -> bool {
    matches!(
        s.event,
        ExecEvent::Node(crate::bt::engine::NodeEvent::Transition { .. })
    )
}

impl Timeline {
    /// The file's events, with `watch` put at its start.
    pub fn new(events: Vec<Stamped>, watch: &mut Watch) -> Timeline {
        let mut times = Vec::with_capacity(events.len());
        let (mut offset, mut last) = (0.0, 0.0);
        for s in &events {
            if matches!(s.event, ExecEvent::RunStarted { .. }) {
                offset = last;
            }
            last = (offset + s.t).max(last);
            times.push(last);
        }
        let at: Vec<usize> = (0..events.len())
            .filter(|i| is_transition(&events[*i]))
            .collect();
        let every = EVERY.max(at.len() / CHECKPOINTS + 1);
        let mut t = Timeline {
            events,
            times,
            at,
            checkpoints: Vec::new(),
            k: 0,
            clock: 0.0,
            playing: false,
            speed: Speed::X1,
        };
        let mut live = Live::default();
        for i in 0..t.cut(0) {
            live.apply(&t.events[i], t.times[i]);
        }
        for k in 0..=t.at.len() {
            if k % every == 0 {
                t.checkpoints.push((k, live.clone()));
            }
            for i in t.span(k, k + 1) {
                live.apply(&t.events[i], t.times[i]);
            }
        }
        t.seek(watch, 0);
        t
    }

    /// Transitions in the file.
    pub fn len(&self) -> usize {
        self.at.len()
    }

    pub fn is_empty(&self) -> bool {
        self.at.is_empty()
    }

    /// The event index where the state of `k` transitions ends: up to, not
    /// with, the next transition (all events after the last).
    fn cut(&self, k: usize) -> usize {
        self.at.get(k).copied().unwrap_or(self.events.len())
    }

    fn span(&self, from: usize, to: usize) -> std::ops::Range<usize> {
        self.cut(from)..self.cut(to.max(from))
    }

    /// The time of transition `k` (the last applied), 0 before the first.
    pub fn time_of(&self, k: usize) -> f64 {
        match k {
            0 => 0.0,
            k => self.times[self.at[k.min(self.at.len()) - 1]],
        }
    }

    /// The replay's end on its clock.
    pub fn end_time(&self) -> f64 {
        self.times.last().copied().unwrap_or(0.0)
    }

    /// `watch` as it was after the first `k` transitions.
    pub fn seek(&mut self, watch: &mut Watch, k: usize) {
        let k = k.min(self.at.len());
        let from = if k >= self.k && watch.live.marks.is_some() {
            self.k
        } else {
            let (ck, live) = self
                .checkpoints
                .iter()
                .rev()
                .find(|(ck, _)| *ck <= k)
                .cloned()
                .unwrap_or_default();
            watch.live = live;
            ck
        };
        for i in self.span(from, k) {
            watch.live.apply(&self.events[i], self.times[i]);
        }
        // The pane's transitions: the newest before this place.
        watch.recent = self.at[k.saturating_sub(RECENT)..k]
            .iter()
            .filter_map(|&i| tr(&self.events[i], self.times[i]))
            .collect();
        self.k = k;
        self.clock = self.time_of(k);
        self.show(watch);
    }

    /// To the last transition at or before time `t` (the clock at `t`).
    pub fn seek_time(&mut self, watch: &mut Watch, t: f64) {
        let t = t.clamp(0.0, self.end_time());
        let k = self.at.partition_point(|&i| self.times[i] <= t);
        self.seek(watch, k);
        self.clock = t;
        self.show(watch);
    }

    /// A tick of play, `dt` seconds of the wall clock.
    pub fn tick(&mut self, watch: &mut Watch, dt: f64) {
        if !self.playing {
            return;
        }
        match self.speed {
            Speed::Max => self.seek(watch, self.k + MAX_STEP),
            s => {
                let x = if s == Speed::X4 { 4.0 } else { 1.0 };
                self.seek_time(watch, self.clock + dt * x);
            }
        }
        if self.k == self.at.len() && self.clock >= self.end_time() {
            self.playing = false;
            self.show(watch);
        }
    }

    /// The header's place and the clock running times are measured to.
    pub fn show(&self, watch: &mut Watch) {
        watch.clock = self.clock;
        watch.place = Some(Place {
            k: self.k,
            n: self.at.len(),
            t: self.clock,
            playing: self.playing,
            speed: self.speed.label(),
        });
    }
}

fn tr(s: &Stamped, t: f64) -> Option<Tr> {
    match s.event {
        ExecEvent::Node(crate::bt::engine::NodeEvent::Transition { uid, from, to, .. }) => {
            Some(Tr { t, uid, from, to })
        }
        _ => None,
    }
}
