//! The watchdog of a real-time run: when the driver got no command for two
//! control periods (the loop stalled: a plugin call, a slow machine), it tells
//! the robot to hold, from its own thread, whatever the loop is doing.

use crate::plugins::Poster;
use moa_plugin_api::RobotBox;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread;
use std::time::{Duration, Instant};

/// When the driver was last fed, as nanoseconds since the feed was made.
#[derive(Debug)]
pub struct Feed {
    epoch: Instant,
    last_ns: AtomicU64,
}

impl Default for Feed {
    fn default() -> Self {
        Feed {
            epoch: Instant::now(),
            last_ns: AtomicU64::new(0),
        }
    }
}

impl Feed {
    pub fn feed(&self) {
        let ns = u64::try_from(self.epoch.elapsed().as_nanos()).unwrap_or(u64::MAX);
        self.last_ns.store(ns, Ordering::SeqCst);
    }

    fn since(&self) -> Duration {
        let now = self.epoch.elapsed();
        now.saturating_sub(Duration::from_nanos(self.last_ns.load(Ordering::SeqCst)))
    }
}

/// Runs until dropped.
pub struct Watchdog {
    quit: Arc<AtomicBool>,
    holds: Arc<AtomicU64>,
    thread: Option<thread::JoinHandle<()>>,
}

impl Watchdog {
    /// Watches `feed`; past `2 × period` without a command it posts one
    /// `safe_stop` to the robot's thread, and again only after the next feed.
    pub fn start(feed: Arc<Feed>, robot: Poster<RobotBox>, period: Duration) -> Watchdog {
        let quit = Arc::new(AtomicBool::new(false));
        let holds = Arc::new(AtomicU64::new(0));
        let (q, h) = (quit.clone(), holds.clone());
        feed.feed();
        let thread = thread::Builder::new()
            .name("watchdog".into())
            .spawn(move || {
                let mut armed = true;
                while !q.load(Ordering::SeqCst) {
                    thread::sleep(period / 4);
                    let quiet = feed.since() > period * 2;
                    if quiet && armed {
                        armed = false;
                        h.fetch_add(1, Ordering::SeqCst);
                        tracing::warn!(
                            ?period,
                            "watchdog: no command for two periods, the robot holds"
                        );
                        robot.post(|r| {
                            if let Err(e) = r.safe_stop().into_result() {
                                tracing::error!("watchdog hold: robot safe stop failed: {e}");
                            }
                        });
                    } else if !quiet {
                        armed = true;
                    }
                }
            })
            .ok();
        Watchdog {
            quit,
            holds,
            thread,
        }
    }

    /// How many times it held the robot.
    pub fn holds(&self) -> u64 {
        self.holds.load(Ordering::SeqCst)
    }
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        self.quit.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
