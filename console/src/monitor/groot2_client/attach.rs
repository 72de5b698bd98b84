//! Attached to an executor: a thread of its own polls it (one request in
//! flight, never faster than it answers, at least once a second so BT.CPP
//! keeps our hooks), turns its answers into execution events, serves the
//! views' requests between polls, and on the way out removes the hooks it set
//! and stops the recording it started. An executor that goes away is said in
//! one line and retried with capped exponential backoff; when it answers
//! again its tree is fetched again and a new run starts.

use super::track::Tracker;
use super::wire::{Req, Sub};
use super::{letter, ClientError};
use crate::exec::Stamped;
use crate::monitor::remote::{BlackboardEntry, HookInfo, HookMode, HookPosition, RemoteExecutor};
use std::collections::{BTreeSet, HashMap};
use std::net::{SocketAddr, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// BT.CPP keeps at most this many recorded transitions between two polls;
/// a reply this long may have lost some, and a STATUS fills them in.
const RECORD_CAP: usize = 1000;
/// The first wait before trying a silent executor again.
const FIRST_RETRY: Duration = Duration::from_millis(500);

/// How to attach.
#[derive(Debug, Clone)]
pub struct Options {
    pub host: String,
    pub port: u16,
    /// Polls a second (1-50; default 20): a poll waits for its answer, so
    /// a slower executor is polled as fast as it answers.
    pub rate_hz: f64,
    /// How long one request may wait for its reply.
    pub timeout: Duration,
    /// The longest wait between two tries of an executor that went away.
    pub retry_max: Duration,
    /// Ask for the executor's recorded transitions (exact, with its times)
    /// rather than compare statuses between polls.
    pub record: bool,
}

impl Options {
    pub const MIN_RATE: f64 = 1.0;
    pub const MAX_RATE: f64 = 50.0;

    pub fn new(host: &str, port: u16) -> Options {
        Options {
            host: host.to_string(),
            port,
            rate_hz: 20.0,
            timeout: Duration::from_secs(2),
            retry_max: Duration::from_secs(8),
            record: true,
        }
    }

    /// "HOST:PORT", as every line about the executor names it.
    pub fn executor(&self) -> String {
        if self.host.contains(':') {
            format!("[{}]:{}", self.host, self.port)
        } else {
            format!("{}:{}", self.host, self.port)
        }
    }

    fn resolve(&self, port: u16) -> Result<SocketAddr, ClientError> {
        (self.host.as_str(), port)
            .to_socket_addrs()
            .map_err(|e| ClientError::Io(format!("cannot resolve {}: {e}", self.host)))?
            .next()
            .ok_or_else(|| ClientError::Io(format!("{} has no address", self.host)))
    }
}

/// What the attached executor gives the views.
#[derive(Debug, Clone, PartialEq)]
pub enum Feed {
    /// An execution event, stamped with the client's clock (seconds since
    /// attaching; recorded transitions by the executor's own times).
    Exec(Stamped),
    /// One line for the operator: the executor went away, came back, or sent
    /// something the client refused.
    Notice(String),
}

/// An attached executor: its events, and what else it may be asked.
pub struct Attached {
    pub feed: Receiver<Feed>,
    pub remote: Remote,
}

type Answer<T> = Sender<Result<T, String>>;

enum Cmd {
    Blackboard(String, Answer<Vec<BlackboardEntry>>),
    SetHook(u16, HookPosition, HookMode, Answer<()>),
    RemoveHook(u16, HookPosition, Answer<()>),
    Resume(u16, HookPosition, Answer<()>),
    ResumeAll(Answer<()>),
    Hooks(Answer<Vec<HookInfo>>),
    RemoveAll(Answer<()>),
    Stop,
}

/// The attached executor's requests ([`RemoteExecutor`]); dropping it (or
/// [`Remote::close`]) detaches: our hooks removed, the recording stopped.
pub struct Remote {
    tx: Sender<Cmd>,
    held: Arc<Mutex<Option<u16>>>,
    answered: Arc<AtomicBool>,
    executor: String,
    /// A request's own timeout and then some: the thread may be mid-poll.
    wait: Duration,
    thread: Option<JoinHandle<()>>,
}

/// Attaches to the executor `options` names: the thread starts at once and
/// keeps trying until it answers (a Notice says it does not).
pub fn attach(options: Options) -> Attached {
    let mut options = options;
    options.rate_hz = options.rate_hz.clamp(Options::MIN_RATE, Options::MAX_RATE);
    let (feed_tx, feed) = mpsc::channel();
    let (tx, rx) = mpsc::channel();
    let held = Arc::new(Mutex::new(None));
    let answered = Arc::new(AtomicBool::new(false));
    let executor = options.executor();
    let wait = options.timeout * 3 + Duration::from_secs(1);
    let poller = Poller {
        executor: executor.clone(),
        out: feed_tx,
        cmds: rx,
        held: held.clone(),
        answered: answered.clone(),
        clock: Instant::now(),
        link: None,
        ours: HashMap::new(),
        holding: BTreeSet::new(),
        down: None,
        stop: false,
        options,
    };
    let thread = std::thread::Builder::new()
        .name("groot2-attach".into())
        .spawn(move || poller.run())
        .ok();
    Attached {
        feed,
        remote: Remote {
            tx,
            held,
            answered,
            executor,
            wait,
            thread,
        },
    }
}

/// One look at the executor: its tree (RUN_STARTED) and every node's status
/// now as transitions from IDLE (`attach --once`).
pub fn snapshot(options: &Options) -> Result<Vec<Stamped>, ClientError> {
    let addr = options.resolve(options.port)?;
    let mut req = Req::connect(addr, options.timeout)?;
    let tree = req.ask(letter::FULLTREE, None, options.timeout)?;
    let mut tracker = Tracker::new(super::node_table(&tree.payload, &options.executor())?);
    tracker.main = super::main_tree(&tree.payload);
    let status = req.ask(letter::STATUS, None, options.timeout)?;
    let mut out = vec![tracker.started(&options.executor(), 0.0)];
    tracker.status(&super::statuses(&status.payload)?, 0.0, &mut out);
    Ok(out)
}

impl Remote {
    /// The executor answered at least once since attaching.
    pub fn answered(&self) -> bool {
        self.answered.load(Ordering::Acquire)
    }

    /// "HOST:PORT".
    pub fn executor(&self) -> &str {
        &self.executor
    }

    /// Every hook the executor holds removed (REMOVE_ALL_HOOKS), ours and
    /// anyone else's.
    pub fn remove_all_hooks(&mut self) -> Result<(), String> {
        self.ask(Cmd::RemoveAll)
    }

    /// Detaches: the hooks we set removed, the recording stopped, the last
    /// RUN_ENDED sent; waits for the thread (its requests' timeouts at most).
    pub fn close(mut self) {
        self.shut();
    }

    fn shut(&mut self) {
        let _ = self.tx.send(Cmd::Stop);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }

    fn ask<T>(&self, make: impl FnOnce(Answer<T>) -> Cmd) -> Result<T, String> {
        let (tx, rx) = mpsc::channel();
        self.tx
            .send(make(tx))
            .map_err(|_| format!("executor at {}: detached", self.executor))?;
        match rx.recv_timeout(self.wait) {
            Ok(r) => r,
            Err(_) => Err(format!("executor at {}: no answer in time", self.executor)),
        }
    }
}

impl Drop for Remote {
    fn drop(&mut self) {
        self.shut();
    }
}

impl RemoteExecutor for Remote {
    fn blackboard(&mut self, instance: &str) -> Result<Vec<BlackboardEntry>, String> {
        let instance = instance.to_string();
        self.ask(|a| Cmd::Blackboard(instance, a))
    }

    fn set_hook(&mut self, uid: u16, position: HookPosition, mode: HookMode) -> Result<(), String> {
        self.ask(|a| Cmd::SetHook(uid, position, mode, a))
    }

    fn remove_hook(&mut self, uid: u16, position: HookPosition) -> Result<(), String> {
        self.ask(|a| Cmd::RemoveHook(uid, position, a))
    }

    fn resume(&mut self, uid: u16, position: HookPosition) -> Result<(), String> {
        self.ask(|a| Cmd::Resume(uid, position, a))
    }

    fn resume_all(&mut self) -> Result<(), String> {
        self.ask(Cmd::ResumeAll)
    }

    fn hooks(&mut self) -> Result<Vec<HookInfo>, String> {
        self.ask(Cmd::Hooks)
    }

    fn held_at(&mut self) -> Option<u16> {
        *self.held.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// A live connection and the tree it serves.
struct Link {
    req: Req,
    sub: Option<Sub>,
    tree_id: [u8; 16],
    tracker: Tracker,
    /// The client's time recording started, when the executor records.
    recording: Option<f64>,
}

/// An outage: since when it is said, and the wait before the next try.
struct Down {
    retry: Duration,
}

struct Poller {
    options: Options,
    executor: String,
    out: Sender<Feed>,
    cmds: Receiver<Cmd>,
    held: Arc<Mutex<Option<u16>>>,
    answered: Arc<AtomicBool>,
    clock: Instant,
    link: Option<Link>,
    /// The hooks we set on the tree now served.
    ours: HashMap<(u16, HookPosition), HookMode>,
    /// Breakpoints the publisher said were reached and we did not resume.
    holding: BTreeSet<u16>,
    down: Option<Down>,
    stop: bool,
}

impl Poller {
    fn now(&self) -> f64 {
        self.clock.elapsed().as_secs_f64()
    }

    fn send(&self, f: Feed) {
        let _ = self.out.send(f);
    }

    fn run(mut self) {
        let period = Duration::from_secs_f64(1.0 / self.options.rate_hz);
        let mut next = Instant::now();
        while !self.stop {
            if self.link.is_none() {
                if let Err(e) = self.open(None) {
                    let wait = self.went_away(&e);
                    self.serve_until(Instant::now() + wait);
                    continue;
                }
            }
            if let Err(e) = self.poll() {
                let wait = self.went_away(&e);
                self.serve_until(Instant::now() + wait);
                continue;
            }
            next = (next + period).max(Instant::now());
            self.serve_until(next);
        }
        self.detach();
    }

    /// The link dropped for `e`: its run ended, one line said per outage,
    /// and how long to wait before the next try.
    fn went_away(&mut self, e: &ClientError) -> Duration {
        if let Some(mut link) = self.link.take() {
            let ended = link.tracker.ended(true, self.now());
            self.send(Feed::Exec(ended));
        }
        self.set_held();
        let retry = match &self.down {
            Some(d) => (d.retry * 2).min(self.options.retry_max),
            None => FIRST_RETRY.min(self.options.retry_max),
        };
        if self.down.is_none() {
            let what = if e.silent() { " not answering" } else { "" };
            self.send(Feed::Notice(format!(
                "executor at {}{what}: {e}; retrying in {} s",
                self.executor,
                secs(retry)
            )));
        }
        tracing::debug!(executor = %self.executor, "Groot2 attach: {e}");
        self.down = Some(Down { retry });
        retry
    }

    /// Connects (or reuses `req`), fetches the tree, starts the recording,
    /// reads every status and starts a run.
    fn open(&mut self, req: Option<Req>) -> Result<(), ClientError> {
        let timeout = self.options.timeout;
        let mut req = match req {
            Some(r) => r,
            None => Req::connect(self.options.resolve(self.options.port)?, timeout)?,
        };
        let tree = req.ask(letter::FULLTREE, None, timeout)?;
        let mut tracker = Tracker::new(super::node_table(&tree.payload, &self.executor)?);
        tracker.main = super::main_tree(&tree.payload);
        let recording = if self.options.record {
            match req.ask(letter::TOGGLE_RECORDING, Some(b"start"), timeout) {
                Ok(_) => Some(self.now()),
                Err(e) if e.gone() => return Err(e),
                Err(_) => None,
            }
        } else {
            None
        };
        let status = req.ask(letter::STATUS, None, timeout)?;
        let statuses = super::statuses(&status.payload)?;
        let same_tree = self.link.as_ref().map(|l| l.tree_id) == Some(tree.tree_id);
        if !same_tree {
            self.ours.clear();
        }
        self.holding.clear();
        let sub = match self.options.resolve(self.options.port.wrapping_add(1)) {
            Ok(a) => Sub::connect(a, timeout)
                .map_err(|e| tracing::warn!("Groot2 attach: no publisher at port + 1: {e}"))
                .ok(),
            Err(_) => None,
        };
        let t = self.now();
        let mut events = vec![tracker.started(&self.executor, t)];
        tracker.status(&statuses, t, &mut events);
        for e in events {
            self.send(Feed::Exec(e));
        }
        if self.down.take().is_some() && self.answered.load(Ordering::Acquire) {
            self.send(Feed::Notice(format!(
                "executor at {} answering again",
                self.executor
            )));
        }
        self.answered.store(true, Ordering::Release);
        self.link = Some(Link {
            req,
            sub,
            tree_id: tree.tree_id,
            tracker,
            recording,
        });
        self.set_held();
        Ok(())
    }

    /// One poll: the recorded transitions (or the statuses), a new tree
    /// fetched when the reply's tree id changed, the publisher read.
    fn poll(&mut self) -> Result<(), ClientError> {
        let timeout = self.options.timeout;
        let now = self.now();
        let Some(link) = self.link.as_mut() else {
            return Ok(());
        };
        let mut events = Vec::new();
        let reply = match link.recording {
            Some(start) => {
                let r = link.req.ask(letter::GET_TRANSITIONS, None, timeout)?;
                let records = super::transitions(&r.payload)?;
                if r.tree_id == link.tree_id {
                    link.tracker.recorded(&records, start, &mut events);
                    if records.len() >= RECORD_CAP {
                        let s = link.req.ask(letter::STATUS, None, timeout)?;
                        link.tracker
                            .status(&super::statuses(&s.payload)?, now, &mut events);
                    }
                }
                r
            }
            None => {
                let r = link.req.ask(letter::STATUS, None, timeout)?;
                if r.tree_id == link.tree_id {
                    link.tracker
                        .status(&super::statuses(&r.payload)?, now, &mut events);
                }
                r
            }
        };
        for e in events {
            self.send(Feed::Exec(e));
        }
        self.read_publisher();
        if reply.tree_id != self.link.as_ref().map_or([0; 16], |l| l.tree_id) {
            // A new tree: this run ends, the new one is fetched.
            let Some(mut link) = self.link.take() else {
                return Ok(());
            };
            let ended = link.tracker.ended(false, self.now());
            self.send(Feed::Exec(ended));
            self.ours.clear();
            return self.open(Some(link.req));
        }
        Ok(())
    }

    /// BREAKPOINT_REACHED messages since the last poll.
    fn read_publisher(&mut self) {
        let Some(link) = self.link.as_mut() else {
            return;
        };
        let Some(sub) = link.sub.as_mut() else {
            return;
        };
        match sub.drain(256) {
            Ok(messages) => {
                for m in messages {
                    let Some(uid) = reached(&m) else { continue };
                    // A replace hook is "reached" too, and holds nothing.
                    let replaces = self
                        .ours
                        .get(&(uid, HookPosition::Before))
                        .or_else(|| self.ours.get(&(uid, HookPosition::After)))
                        .is_some_and(|m| matches!(m, HookMode::Replace(_)));
                    if !replaces {
                        self.holding.insert(uid);
                    }
                }
            }
            Err(e) => {
                tracing::warn!("Groot2 attach: the publisher at port + 1: {e}");
                link.sub = None;
            }
        }
        self.set_held();
    }

    fn set_held(&self) {
        let first = if self.link.is_some() {
            self.holding.iter().next().copied()
        } else {
            None
        };
        *self.held.lock().unwrap_or_else(|p| p.into_inner()) = first;
    }

    /// Serves requests until `deadline` (or a stop).
    fn serve_until(&mut self, deadline: Instant) {
        while !self.stop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.cmds.recv_timeout(left) {
                Ok(cmd) => self.serve(cmd),
                Err(RecvTimeoutError::Timeout) => return,
                Err(RecvTimeoutError::Disconnected) => self.stop = true,
            }
        }
    }

    /// One request of the views, answered as one line on error.
    fn serve(&mut self, cmd: Cmd) {
        match cmd {
            Cmd::Stop => self.stop = true,
            Cmd::Blackboard(instance, a) => {
                let _ = a.send(self.blackboard(&instance));
            }
            Cmd::SetHook(uid, position, mode, a) => {
                let json = super::hook_json(uid, position, mode);
                let r = self.request(letter::HOOK_INSERT, Some(json.as_bytes()));
                if r.is_ok() {
                    self.ours.insert((uid, position), mode);
                }
                let _ = a.send(r.map(drop));
            }
            Cmd::RemoveHook(uid, position, a) => {
                let json = super::remove_json(uid, position);
                let r = self.request(letter::HOOK_REMOVE, Some(json.as_bytes()));
                if r.is_ok() {
                    self.ours.remove(&(uid, position));
                    self.holding.remove(&uid);
                    self.set_held();
                }
                let _ = a.send(r.map(drop));
            }
            Cmd::Resume(uid, position, a) => {
                let _ = a.send(self.resume(uid, position));
            }
            Cmd::ResumeAll(a) => {
                let held: Vec<u16> = self.holding.iter().copied().collect();
                let r = held.into_iter().try_for_each(|uid| {
                    let position = self.position_of(uid);
                    self.resume(uid, position)
                });
                let _ = a.send(r);
            }
            Cmd::Hooks(a) => {
                let r = self
                    .request(letter::HOOKS_DUMP, None)
                    .and_then(|p| super::hooks(&p).map_err(|e| self.said(&e)));
                let _ = a.send(r);
            }
            Cmd::RemoveAll(a) => {
                let r = self.request(letter::REMOVE_ALL_HOOKS, None);
                if r.is_ok() {
                    self.ours.clear();
                    self.holding.clear();
                    self.set_held();
                }
                let _ = a.send(r.map(drop));
            }
        }
    }

    /// Where our hook on `uid` sits (BT.CPP places every hook before).
    fn position_of(&self, uid: u16) -> HookPosition {
        if self.ours.contains_key(&(uid, HookPosition::After))
            && !self.ours.contains_key(&(uid, HookPosition::Before))
        {
            HookPosition::After
        } else {
            HookPosition::Before
        }
    }

    fn resume(&mut self, uid: u16, position: HookPosition) -> Result<(), String> {
        let json = super::unlock_json(uid, position);
        self.request(letter::BREAKPOINT_UNLOCK, Some(json.as_bytes()))?;
        self.holding.remove(&uid);
        self.set_held();
        Ok(())
    }

    fn blackboard(&mut self, instance: &str) -> Result<Vec<BlackboardEntry>, String> {
        if instance.contains(';') || instance.len() > 4096 {
            return Err(format!(
                "executor at {}: {:?} is no tree instance name",
                self.executor,
                super::shown(instance.as_bytes())
            ));
        }
        let payload = self.request(letter::BLACKBOARD, Some(instance.as_bytes()))?;
        let all = super::blackboard(&payload).map_err(|e| self.said(&e))?;
        let entries = match all.get(instance) {
            Some(serde_json::Value::Object(m)) => m
                .iter()
                .map(|(k, v)| BlackboardEntry {
                    key: super::shown(k.as_bytes()),
                    value: v.clone(),
                })
                .collect(),
            _ => Vec::new(),
        };
        Ok(entries)
    }

    fn said(&self, e: &ClientError) -> String {
        format!("executor at {}: {e}", self.executor)
    }

    /// One request on the live link: its payload, or one line. A link that
    /// failed is dropped (the next poll says so and retries).
    fn request(&mut self, letter: u8, payload: Option<&[u8]>) -> Result<Vec<u8>, String> {
        let timeout = self.options.timeout;
        let Some(link) = self.link.as_mut() else {
            return Err(format!("executor at {} not answering", self.executor));
        };
        match link.req.ask(letter, payload, timeout) {
            Ok(r) => Ok(r.payload),
            Err(e) => {
                if e.gone() {
                    self.went_away(&e);
                }
                Err(self.said(&e))
            }
        }
    }

    /// On the way out: our hooks removed (a link made again for it if it
    /// dropped), the recording stopped, the run ended.
    fn detach(&mut self) {
        let timeout = self.options.timeout;
        if self.link.is_none() && !self.ours.is_empty() {
            if let Ok(addr) = self.options.resolve(self.options.port) {
                if let Ok(req) = Req::connect(addr, timeout) {
                    self.link_only(req);
                }
            }
        }
        let Some(mut link) = self.link.take() else {
            return;
        };
        for (uid, position) in std::mem::take(&mut self.ours).into_keys() {
            let json = super::remove_json(uid, position);
            if let Err(e) = link
                .req
                .ask(letter::HOOK_REMOVE, Some(json.as_bytes()), timeout)
            {
                tracing::warn!("Groot2 attach: removing our hook on {uid}: {e}");
                if e.gone() {
                    break;
                }
            }
        }
        if link.recording.is_some() {
            let _ = link
                .req
                .ask(letter::TOGGLE_RECORDING, Some(b"stop"), timeout);
        }
        if !link.tracker.rows.is_empty() {
            let ended = link.tracker.ended(true, self.now());
            self.send(Feed::Exec(ended));
        }
        *self.held.lock().unwrap_or_else(|p| p.into_inner()) = None;
    }

    /// A link for the way out only: no tree, no events.
    fn link_only(&mut self, req: Req) {
        self.link = Some(Link {
            req,
            sub: None,
            tree_id: [0; 16],
            tracker: Tracker::new(Vec::new()),
            recording: None,
        });
    }
}

/// A BREAKPOINT_REACHED message's uid: a header whose type is `N`, then the
/// uid in decimal.
fn reached(parts: &[Vec<u8>]) -> Option<u16> {
    let [head, uid] = parts else { return None };
    if head.get(1) != Some(&letter::BREAKPOINT_REACHED) || uid.len() > 5 {
        return None;
    }
    std::str::from_utf8(uid).ok()?.trim().parse().ok()
}

fn secs(d: Duration) -> String {
    let s = d.as_secs_f64();
    if s.fract() == 0.0 {
        format!("{s:.0}")
    } else {
        format!("{s:.1}")
    }
}
