//! The pace a simulated run is watched at. A run on the simulated clock (time
//! scale 0) computes the same ticks whatever this says; the loop only sleeps
//! between them so that an operator can see the tree tick: ½×, 1× (the robot's
//! own time), 4×, or as fast as the plugins answer. A frontend changes it while
//! the run goes.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The speeds a console offers, slowest first; 0 is "max" (no sleeping).
pub const SPEEDS: [f64; 4] = [0.5, 1.0, 4.0, 0.0];

/// Shared by the run and its frontend; 0 (the default) is as fast as possible.
#[derive(Clone, Debug, Default)]
pub struct WatchSpeed(Arc<AtomicU64>);

impl WatchSpeed {
    pub fn new(speed: f64) -> WatchSpeed {
        let w = WatchSpeed::default();
        w.set(speed);
        w
    }

    /// `speed` if it is one of `SPEEDS` or within (0, 100], else unchanged.
    pub fn set(&self, speed: f64) {
        if speed == 0.0 || (speed.is_finite() && speed > 0.0 && speed <= 100.0) {
            self.0.store(speed.to_bits(), Ordering::Relaxed);
        }
    }

    pub fn get(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Relaxed))
    }
}

/// The speed of `SPEEDS` after `now`, faster (`up`) or slower; the ends stay.
pub fn next_speed(now: f64, up: bool) -> f64 {
    let rank = |s: f64| if s == 0.0 { f64::INFINITY } else { s };
    let next = if up {
        SPEEDS.iter().copied().find(|s| rank(*s) > rank(now))
    } else {
        SPEEDS.iter().rev().copied().find(|s| rank(*s) < rank(now))
    };
    next.unwrap_or(now)
}

/// How a speed is written: `½×`, `1×`, `4×`, `max`.
pub fn label(speed: f64) -> String {
    if speed == 0.0 {
        "max".into()
    } else if speed == 0.5 {
        "½×".into()
    } else {
        format!("{}×", moa_plugin_api::diagnostics::number(speed))
    }
}

/// The wall-clock deadline of simulated ticks under a changeable speed.
pub(super) struct Pacer {
    speed: f64,
    deadline: Instant,
}

/// A tick later than this behind its deadline (a slow policy) restarts the
/// pacing instead of rushing to catch up.
const SLACK: Duration = Duration::from_millis(250);

impl Pacer {
    pub(super) fn new() -> Pacer {
        Pacer {
            speed: 0.0,
            deadline: Instant::now(),
        }
    }

    /// When the next tick of `period` simulated time should start, or None to
    /// go on at once.
    pub(super) fn next(&mut self, watch: &WatchSpeed, period: Duration) -> Option<Instant> {
        let speed = watch.get();
        let now = Instant::now();
        if speed != self.speed || self.deadline + SLACK < now {
            self.speed = speed;
            self.deadline = now;
        }
        if speed == 0.0 {
            return None;
        }
        self.deadline += period.div_f64(speed);
        Some(self.deadline)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speeds_step_through_the_offered_ones_and_stop_at_the_ends() {
        let w = WatchSpeed::new(1.0);
        let mut s = w.get();
        for (up, want) in [
            (true, 4.0),
            (true, 0.0),
            (true, 0.0),
            (false, 4.0),
            (false, 1.0),
            (false, 0.5),
            (false, 0.5),
        ] {
            s = next_speed(s, up);
            assert_eq!(s, want, "max is the fastest, ½× the slowest");
            w.set(s);
        }
        w.set(f64::NAN);
        w.set(-1.0);
        w.set(1e9);
        assert_eq!(w.get(), 0.5, "out-of-range speeds are not taken");
        assert_eq!(
            [label(0.5), label(1.0), label(4.0), label(0.0)],
            ["½×", "1×", "4×", "max"]
        );
    }

    #[test]
    fn a_pacer_spaces_ticks_by_period_over_speed() {
        let w = WatchSpeed::new(2.0);
        let mut p = Pacer::new();
        let period = Duration::from_millis(20);
        let a = p.next(&w, period).unwrap();
        let b = p.next(&w, period).unwrap();
        assert_eq!(b - a, Duration::from_millis(10));
        w.set(0.0);
        assert_eq!(p.next(&w, period), None);
    }
}
