//! The store as a subscriber: a thread writes the session's events to SQLite in
//! batches (one transaction per batch), in stream order. A caller that must not
//! go on before an event is durable (a dialogue answer) waits for its sequence
//! number to be committed.

use super::bus::{Bus, Sequenced};
use super::store::Store;
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;

/// Events written per transaction at most: a long execution's burst is cut into
/// commits that keep a durable wait short.
const BATCH: usize = 512;

#[derive(Default)]
struct State {
    committed: u64,
    error: Option<String>,
    finished: bool,
}

pub struct Recorder {
    state: Arc<(Mutex<State>, Condvar)>,
    thread: Option<JoinHandle<()>>,
}

impl Recorder {
    /// Subscribes to `bus` and records every event under `session`.
    pub fn start(bus: &Bus, store: Arc<Store>, session: &str) -> Result<Recorder, String> {
        let stream = store.new_stream(session).map_err(|e| e.to_string())?;
        let sub = bus.subscribe_complete("session store");
        let state: Arc<(Mutex<State>, Condvar)> = Arc::default();
        let (st, id) = (state.clone(), session.to_string());
        let thread = std::thread::Builder::new()
            .name("session store".into())
            .spawn(move || {
                while let Ok(first) = sub.rx.recv() {
                    let mut batch: Vec<Arc<Sequenced>> = vec![first];
                    while batch.len() < BATCH {
                        match sub.rx.try_recv() {
                            Ok(e) => batch.push(e),
                            Err(_) => break,
                        }
                    }
                    let rows: Vec<(u64, &super::Event)> =
                        batch.iter().map(|s| (s.seq, &s.event)).collect();
                    let r = store.write_events(&id, stream, &rows);
                    let (m, cv) = &*st;
                    let mut s = m.lock().unwrap_or_else(|e| e.into_inner());
                    match r {
                        Ok(()) => s.committed = batch.last().map_or(s.committed, |e| e.seq),
                        Err(e) => {
                            tracing::error!("session store: {e}");
                            s.error.get_or_insert(e.to_string());
                        }
                    }
                    cv.notify_all();
                }
                let (m, cv) = &*st;
                m.lock().unwrap_or_else(|e| e.into_inner()).finished = true;
                cv.notify_all();
            })
            .map_err(|e| format!("cannot start the session store's thread: {e}"))?;
        Ok(Recorder {
            state,
            thread: Some(thread),
        })
    }

    /// Waits on this recorder from another thread (the control loop's).
    pub fn waiter(&self) -> Waiter {
        Waiter(self.state.clone())
    }

    /// Returns once event `seq` is committed, or the store's error.
    pub fn wait(&self, seq: u64) -> Result<(), String> {
        self.waiter().wait(seq)
    }

    /// Waits for everything sent so far (the bus must be closed first).
    pub fn finish(mut self) -> Result<(), String> {
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        let (m, _) = &*self.state;
        let s = m.lock().unwrap_or_else(|e| e.into_inner());
        match &s.error {
            Some(e) => Err(e.clone()),
            None => Ok(()),
        }
    }
}

/// A recorder's commits, awaited from any thread.
#[derive(Clone)]
pub struct Waiter(Arc<(Mutex<State>, Condvar)>);

impl Waiter {
    /// Returns once event `seq` is committed, or the store's error.
    pub fn wait(&self, seq: u64) -> Result<(), String> {
        let (m, cv) = &*self.0;
        let mut s = m.lock().unwrap_or_else(|e| e.into_inner());
        loop {
            if let Some(e) = &s.error {
                return Err(e.clone());
            }
            if s.committed >= seq {
                return Ok(());
            }
            if s.finished {
                return Err(format!(
                    "the session store stopped before event {seq} was written"
                ));
            }
            s = cv.wait(s).unwrap_or_else(|e| e.into_inner());
        }
    }
}
