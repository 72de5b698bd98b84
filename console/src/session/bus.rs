//! The session's event bus: every event gets the next sequence number and goes
//! to each subscriber's channel in that order. Emitting never blocks: a
//! complete subscriber (JSON lines, the store) has an unbounded queue; a display
//! subscriber (the TUI) has a bounded one, and when it lags its updates are
//! dropped and counted, so a stuck view costs display updates, never a control
//! period.

use super::event::Event;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Instant;

/// `event` without the registered secrets: read back from its JSON line with
/// every secret replaced, when the line holds one (a server that echoed the
/// key in an error, a plugin's payload).
fn redacted(event: Event) -> Event {
    if !crate::secrets::any() {
        return event;
    }
    let line = event.to_json_line();
    match crate::secrets::redact(&line) {
        std::borrow::Cow::Borrowed(_) => event,
        std::borrow::Cow::Owned(clean) => Event::from_json_line(&clean).unwrap_or_else(|e| {
            Event::warning(
                None,
                format!("an event that held a secret was withheld: {e}"),
            )
        }),
    }
}

/// An event with its place in the session's stream.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequenced {
    pub seq: u64,
    pub event: Event,
}

enum Tx {
    Complete(mpsc::Sender<Arc<Sequenced>>),
    Display(mpsc::SyncSender<Arc<Sequenced>>),
    /// Every event, but those `droppable` says are only for display are
    /// dropped (and counted) while `backlog` events wait already.
    Lossy {
        tx: mpsc::Sender<Arc<Sequenced>>,
        backlog: Arc<AtomicUsize>,
        bound: usize,
        droppable: fn(&Event) -> bool,
    },
}

struct Subscriber {
    name: String,
    tx: Tx,
    dropped: Arc<AtomicU64>,
}

/// What a subscriber reads.
pub struct Subscription {
    pub rx: mpsc::Receiver<Arc<Sequenced>>,
    dropped: Arc<AtomicU64>,
    /// A lossy subscription's events waiting, which its reader takes down.
    backlog: Option<Arc<AtomicUsize>>,
}

impl Subscription {
    /// Events that did not reach this subscriber because its queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// The next event, waiting at most `timeout` (a lossy subscription's
    /// backlog counts it as taken).
    pub fn recv_timeout(
        &self,
        timeout: std::time::Duration,
    ) -> Result<Arc<Sequenced>, mpsc::RecvTimeoutError> {
        let r = self.rx.recv_timeout(timeout);
        if let (Ok(_), Some(b)) = (&r, &self.backlog) {
            b.fetch_sub(1, Ordering::Relaxed);
        }
        r
    }
}

struct Inner {
    seq: u64,
    subscribers: Vec<Subscriber>,
}

pub struct Bus {
    inner: Mutex<Inner>,
    t0: Instant,
}

impl Default for Bus {
    fn default() -> Self {
        Bus {
            inner: Mutex::new(Inner {
                seq: 0,
                subscribers: Vec::new(),
            }),
            t0: Instant::now(),
        }
    }
}

impl Bus {
    pub fn new() -> Arc<Bus> {
        Arc::new(Bus::default())
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn add(&self, name: &str, tx: Tx, dropped: Arc<AtomicU64>) {
        self.lock().subscribers.push(Subscriber {
            name: name.to_string(),
            tx,
            dropped,
        });
    }

    /// Every event, in order (the store, a recording).
    pub fn subscribe_complete(&self, name: &str) -> Subscription {
        let (tx, rx) = mpsc::channel();
        let dropped = Arc::new(AtomicU64::new(0));
        self.add(name, Tx::Complete(tx), dropped.clone());
        Subscription {
            rx,
            dropped,
            backlog: None,
        }
    }

    /// Every event, in order, except that while `bound` of them wait (a
    /// reader slower than the run: stdout into a slow pipe), those
    /// `droppable` says are for display only are dropped and counted: the
    /// queue stays bounded, the control loop never waits, and what matters
    /// (prompts, outcomes, verdicts, the dialogue) always comes. Read it with
    /// [`Subscription::recv_timeout`].
    pub fn subscribe_lossy(
        &self,
        name: &str,
        bound: usize,
        droppable: fn(&Event) -> bool,
    ) -> Subscription {
        let (tx, rx) = mpsc::channel();
        let dropped = Arc::new(AtomicU64::new(0));
        let backlog = Arc::new(AtomicUsize::new(0));
        self.add(
            name,
            Tx::Lossy {
                tx,
                backlog: backlog.clone(),
                bound,
                droppable,
            },
            dropped.clone(),
        );
        Subscription {
            rx,
            dropped,
            backlog: Some(backlog),
        }
    }

    /// Events for a view: at most `capacity` waiting; past that they are dropped
    /// and counted.
    pub fn subscribe_display(&self, name: &str, capacity: usize) -> Subscription {
        let (tx, rx) = mpsc::sync_channel(capacity.max(1));
        let dropped = Arc::new(AtomicU64::new(0));
        self.add(name, Tx::Display(tx), dropped.clone());
        Subscription {
            rx,
            dropped,
            backlog: None,
        }
    }

    /// Sends `event` to every subscriber, with the session's secrets
    /// redacted first (no subscriber, the store, a recording or a monitor,
    /// ever sees a key a server echoed); returns its sequence number.
    pub fn emit(&self, event: impl Into<Event>) -> u64 {
        let event = redacted(event.into());
        let mut inner = self.lock();
        inner.seq += 1;
        let e = Arc::new(Sequenced {
            seq: inner.seq,
            event,
        });
        inner.subscribers.retain(|s| match &s.tx {
            // A subscriber that hung up is removed.
            Tx::Complete(tx) => tx.send(e.clone()).is_ok(),
            Tx::Display(tx) => match tx.try_send(e.clone()) {
                Ok(()) => true,
                Err(mpsc::TrySendError::Full(_)) => {
                    s.dropped.fetch_add(1, Ordering::Relaxed);
                    true
                }
                Err(mpsc::TrySendError::Disconnected(_)) => false,
            },
            Tx::Lossy {
                tx,
                backlog,
                bound,
                droppable,
            } => {
                if backlog.load(Ordering::Relaxed) >= *bound && droppable(&e.event) {
                    s.dropped.fetch_add(1, Ordering::Relaxed);
                    return true;
                }
                backlog.fetch_add(1, Ordering::Relaxed);
                tx.send(e.clone()).is_ok()
            }
        });
        inner.seq
    }

    /// Ends every subscription (their readers see the channel close after the
    /// events already sent).
    pub fn close(&self) {
        let mut inner = self.lock();
        for s in &inner.subscribers {
            let d = s.dropped.load(Ordering::Relaxed);
            if d > 0 {
                tracing::info!(subscriber = %s.name, dropped = d, "display updates dropped");
            }
        }
        inner.subscribers.clear();
    }

    /// Seconds since the bus was made (the plan-time clock of plugin events).
    pub fn elapsed_s(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lossy_subscriber_loses_only_display_events_and_counts_them() {
        let bus = Bus::new();
        let is_plugin = |e: &Event| matches!(e, Event::Plugin(_));
        let sub = bus.subscribe_lossy("slow", 3, is_plugin);
        let plugin = || {
            Event::Plugin(crate::plugins::PluginEvent {
                t: 0.0,
                plugin: "p".into(),
                instance: Some("i".into()),
                uid: None,
                kind: "k".into(),
                payload: serde_json::Value::Null,
                seq: 0,
            })
        };
        for _ in 0..10 {
            bus.emit(plugin());
        }
        bus.emit(Event::warning(None, "kept"));
        bus.emit(Event::warning(None, "kept too"));
        bus.close();
        let mut got = Vec::new();
        while let Ok(e) = sub.recv_timeout(std::time::Duration::from_millis(10)) {
            got.push(e.event.clone());
        }
        assert_eq!(got.len(), 5, "{got:?}");
        assert_eq!(sub.dropped(), 7);
        assert!(matches!(got[3], Event::Warning(_)) && matches!(got[4], Event::Warning(_)));
        // Once read, the backlog makes room again.
        let bus = Bus::new();
        let sub = bus.subscribe_lossy("slow", 1, is_plugin);
        bus.emit(plugin());
        sub.recv_timeout(std::time::Duration::from_millis(10))
            .unwrap();
        bus.emit(plugin());
        assert!(sub
            .recv_timeout(std::time::Duration::from_millis(10))
            .is_ok());
        assert_eq!(sub.dropped(), 0);
    }

    #[test]
    fn complete_subscribers_get_everything_in_order_and_a_full_display_drops() {
        let bus = Bus::new();
        let all = bus.subscribe_complete("all");
        let view = bus.subscribe_display("view", 2);
        for k in 0..5 {
            bus.emit(Event::warning(None, format!("w{k}")));
        }
        bus.close();
        let got: Vec<u64> = all.rx.iter().map(|e| e.seq).collect();
        assert_eq!(got, vec![1, 2, 3, 4, 5]);
        let shown: Vec<u64> = view.rx.iter().map(|e| e.seq).collect();
        assert_eq!(shown, vec![1, 2]);
        assert_eq!(view.dropped(), 3);
    }
}
