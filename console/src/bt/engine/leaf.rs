//! The leaf contract: the execution layer (policies, checkers) and the dry run
//! implement [`Leaf`]; the engine calls it with BT.CPP StatefulActionNode timing.

use super::blackboard::Blackboard;
use super::Status;
use crate::bt::schema::{blackboard_key, LeafKind};
use crate::bt::Span;
use std::time::Duration;

/// What a leaf is told about its node when it is created.
#[derive(Debug, Clone, Copy)]
pub struct LeafSpec<'a> {
    pub uid: u32,
    pub id: &'a str,
    /// The `name` attribute, if any.
    pub name: Option<&'a str>,
    pub kind: LeafKind,
    /// Port attributes as written (`{key}` references unresolved).
    pub ports: &'a [(String, String)],
    pub span: Span,
}

impl LeafSpec<'_> {
    /// The `name` attribute, else the ID.
    pub fn display_name(&self) -> &str {
        self.name.unwrap_or(self.id)
    }
}

/// What a leaf may use while it runs.
pub struct LeafCtx<'a> {
    /// Its node's uid (read with [`LeafCtx::uid`]: its ports are found by it).
    pub(super) uid: u32,
    /// The engine's clock, read when the leaf first asks for the time: most
    /// calls (a condition, a leaf that just succeeds) never do.
    pub(super) clock: &'a dyn super::Clock,
    pub(super) now: std::cell::OnceCell<Duration>,
    /// The tree's nodes, its own at `uid - 1`: looked up only when the leaf
    /// asks for a port (a tick of a leaf that reads none touches nothing of it).
    pub(super) infos: &'a [super::NodeInfo],
    pub(super) blackboard: &'a mut Blackboard,
    pub(super) scope: usize,
    /// Why an output was refused: the call then fails with it. Boxed, so that
    /// "nothing refused" is one null word to set and test on every call.
    #[allow(clippy::box_collection)] // a thin pointer, on purpose
    pub(super) refused: Option<Box<String>>,
}

impl LeafCtx<'_> {
    /// The uid of the node this call is for.
    pub fn uid(&self) -> u32 {
        self.uid
    }

    fn ports(&self) -> &[(String, String)] {
        self.infos
            .get((self.uid as usize).wrapping_sub(1))
            .map_or(&[], |n| &n.ports[..])
    }

    /// The engine's time at this call (the same value however often asked).
    pub fn now(&self) -> Duration {
        *self.now.get_or_init(|| self.clock.now())
    }

    /// An input port: a literal, or the blackboard entry a `{key}` names.
    pub fn input(&self, port: &str) -> Option<String> {
        let (_, raw) = self.ports().iter().find(|(k, _)| k == port)?;
        match blackboard_key(raw) {
            Some("=") => self
                .blackboard
                .get(self.scope, port)
                .map(|v| v.into_owned()),
            Some(key) => self.blackboard.get(self.scope, key).map(|v| v.into_owned()),
            None => Some(raw.clone()),
        }
    }

    /// Writes an output port; a port that is not a `{key}` reference is ignored
    /// (BT.CPP refuses literals on output ports at load time). A value past the
    /// blackboard's bounds is not written, and the leaf's call fails with why.
    pub fn set_output(&mut self, port: &str, value: impl Into<String>) -> bool {
        let Some((_, raw)) = self.ports().iter().find(|(k, _)| k == port) else {
            return false;
        };
        let key = match blackboard_key(raw) {
            Some("=") => port.to_string(),
            Some(key) => key.to_string(),
            None => return false,
        };
        match self.blackboard.try_set(self.scope, &key, value.into()) {
            Ok(()) => true,
            Err(why) => {
                self.refused
                    .get_or_insert_with(|| Box::new(format!("output port [{port}]: {why}")));
                false
            }
        }
    }
}

/// Why a leaf's call failed. One thin pointer, so that a call's
/// `Result<Status, LeafError>` is 16 bytes, not 24.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
#[allow(clippy::box_collection)] // a thin pointer, on purpose
pub struct LeafError(Box<String>);

impl LeafError {
    pub fn new(message: impl Into<String>) -> Self {
        LeafError(Box::new(message.into()))
    }

    pub fn message(&self) -> &str {
        &self.0
    }
}

impl From<String> for LeafError {
    fn from(message: String) -> Self {
        LeafError::new(message)
    }
}

/// One leaf instance. `start` is called when the node is IDLE, `tick` while it is
/// RUNNING, `halt` only when a RUNNING node is interrupted. Conditions get `start`
/// on every tick they receive (they are re-evaluated, never resumed), unless they
/// returned RUNNING.
pub trait Leaf: Send {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError>;
    fn tick(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError>;
    fn halt(&mut self, ctx: &mut LeafCtx<'_>);
}

/// Creates the leaf of every leaf node when a tree is built.
pub trait LeafFactory {
    fn create(&mut self, spec: &LeafSpec<'_>) -> Result<Box<dyn Leaf>, LeafError>;
}

impl<F> LeafFactory for F
where
    F: FnMut(&LeafSpec<'_>) -> Result<Box<dyn Leaf>, LeafError>,
{
    fn create(&mut self, spec: &LeafSpec<'_>) -> Result<Box<dyn Leaf>, LeafError> {
        self(spec)
    }
}
