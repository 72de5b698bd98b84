//! A Groot2 server for a live run: BT.CPP's `Groot2Publisher` protocol (REP on
//! the port, PUB on the next), so Groot2 and the terminal monitors that speak it
//! (btview) watch a moa-console session as they watch a BT.CPP executor, and,
//! when the operator allows it, set breakpoints and inject results.

pub mod layout;
pub mod models;
pub mod protocol;
mod server;
pub mod zmtp;

pub use server::{MAX_CLIENTS, MAX_SUBSCRIPTIONS, MAX_TOPIC};

use crate::bt::engine::NodeEvent;
use crate::bt::engine::{HookVerdict, Status, TickHooks, Tree};
use crate::bt::known_leaves::KnownLeaves;
use crate::bt::Document;
use crate::exec::{ExecEvent, Observer, RunItem};
use server::Shared;
use std::net::SocketAddr;
use std::sync::Arc;

/// BT.CPP's port (REP; PUB on 1668).
pub const DEFAULT_PORT: u16 = 1667;

#[derive(Debug, thiserror::Error)]
pub enum Groot2Error {
    #[error("Groot2 server: cannot listen on {0}: {1}")]
    Bind(SocketAddr, String),
    #[error("Groot2 server: {0} leaves no port + 1 for the publisher")]
    Port(SocketAddr),
    #[error("Groot2 server: {0}")]
    Runtime(String),
    #[error("Groot2 server: the tree has {0} nodes; the protocol addresses at most 65,535")]
    TooLarge(usize),
}

/// What the server lets its clients do.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Options {
    /// Breakpoints and replace hooks (`--groot2-hooks`); off, HOOK_INSERT is
    /// answered with an error saying how to turn them on.
    pub hooks: bool,
}

/// A running server. Dropping it closes its sockets.
pub struct Groot2 {
    shared: Arc<Shared>,
    _sockets: server::Sockets,
}

impl Groot2 {
    /// Binds REP on `addr` and PUB on its port + 1. Until a tree is published,
    /// FULLTREE answers an empty tree.
    pub fn start(addr: SocketAddr, options: Options) -> Result<Groot2, Groot2Error> {
        let mut empty = protocol::State::new("<root BTCPP_format=\"4\"/>\n".into(), Vec::new());
        empty.allow_hooks(options.hooks);
        let shared = Arc::new(Shared::new(empty));
        let sockets = server::start(addr, shared.clone())?;
        tracing::info!(%addr, "Groot2 server listening");
        Ok(Groot2 {
            shared,
            _sockets: sockets,
        })
    }

    /// Serves the tree of `snapshot` from now on: a new tree id (clients
    /// refetch), its XML, all statuses IDLE, no hooks. The sockets stay as they
    /// are.
    pub fn publish(&self, snapshot: &layout::Snapshot) -> Result<(), Groot2Error> {
        let nodes: usize = snapshot.instances.iter().map(|i| i.nodes.len()).sum();
        if nodes > u16::MAX as usize {
            return Err(Groot2Error::TooLarge(nodes));
        }
        let mut state = self.shared.lock();
        state.replace_tree(
            snapshot.xml.clone(),
            snapshot.instances.clone(),
            snapshot.ids.clone(),
        );
        self.shared.rearm(&state);
        Ok(())
    }

    /// What the run feeds: statuses, recorded transitions, blackboards.
    pub fn observer(&self) -> Box<dyn Observer> {
        self.watch(None)
    }

    /// As `observer`; a repair's tree is served from the swap on (a new tree
    /// id: clients refetch), its models listing `registered`.
    pub fn watch(&self, registered: Option<KnownLeaves>) -> Box<dyn Observer> {
        Box::new(Feed {
            shared: self.shared.clone(),
            dirty: true,
            registered,
        })
    }

    /// The breakpoints and replace hooks clients set, for the tree's ticks.
    pub fn hooks(&self) -> Arc<dyn TickHooks> {
        Arc::new(Hooks {
            shared: self.shared.clone(),
        })
    }
}

struct Feed {
    shared: Arc<Shared>,
    /// A blackboard entry changed since the last snapshot.
    dirty: bool,
    registered: Option<KnownLeaves>,
}

impl Observer for Feed {
    fn started(&mut self, _tree: &Tree) {
        self.dirty = true;
    }

    fn swapped(&mut self, doc: &Document, tree: &Tree, carried: &[(u32, u32)]) {
        let snapshot = layout::Snapshot::of(doc, tree, self.registered.as_ref());
        let mut state = self.shared.lock();
        let before = state.statuses();
        state.replace_tree(snapshot.xml, snapshot.instances, snapshot.ids);
        // A node outside the repair shows what it showed (a finished step
        // "was SUCCESS"), and whatever the tree now says of it (the resume
        // point's ancestors RUNNING); the replacement starts IDLE.
        for &(from, to) in carried {
            if let Some(&code) = before.get(&from) {
                state.set_code(to, code);
            }
            match tree.status(to) {
                Some(Status::Idle) | None => {}
                Some(s) => state.set_code(to, protocol::status_code(s)),
            }
        }
        self.shared.rearm(&state);
        self.dirty = true;
    }

    fn item(&mut self, item: &RunItem) {
        let RunItem::Exec(stamped) = item else { return };
        match &stamped.event {
            ExecEvent::Node(NodeEvent::Transition { uid, from, to, .. }) => {
                self.shared.lock().transition(*uid, *from, *to);
            }
            ExecEvent::Node(NodeEvent::BlackboardWrite { .. }) => self.dirty = true,
            _ => {}
        }
    }

    fn ticked(&mut self, tree: &Tree) {
        if !std::mem::take(&mut self.dirty) {
            return;
        }
        // Snapshot outside the lock: the server thread may be replying.
        let roots: Vec<Option<u32>> = self
            .shared
            .lock()
            .instances()
            .iter()
            .map(|i| i.nodes.first().copied())
            .collect();
        let snapshots: Vec<_> = roots
            .iter()
            .map(|r| r.map(|uid| tree.local_entries(uid)).unwrap_or_default())
            .collect();
        let mut state = self.shared.lock();
        for (i, entries) in snapshots.into_iter().enumerate() {
            state.set_blackboard(i, entries);
        }
    }
}

struct Hooks {
    shared: Arc<Shared>,
}

impl Hooks {
    fn run(&self, uid: u32, position: u8) -> HookVerdict {
        let mut state = self.shared.lock();
        if state.expire_hooks() {
            self.shared.rearm(&state);
            return HookVerdict::Go;
        }
        let verdict = state.run_hook(uid, position);
        let reached = !state.reached.is_empty();
        self.shared.rearm(&state);
        drop(state);
        if reached {
            self.shared.reached.notify_one();
        }
        verdict
    }
}

impl TickHooks for Hooks {
    fn armed(&self) -> bool {
        self.shared.armed.load(std::sync::atomic::Ordering::Acquire)
    }

    fn before(&self, uid: u32) -> HookVerdict {
        self.run(uid, 0)
    }

    fn after(&self, uid: u32, _status: Status) -> HookVerdict {
        self.run(uid, 1)
    }

    fn take_notes(&self) -> Vec<crate::bt::engine::HookNote> {
        self.shared.lock().take_notes()
    }

    fn release_hold(&self, uid: u32, why: &str) {
        let mut state = self.shared.lock();
        state.release(uid, why);
        self.shared.rearm(&state);
    }
}
