//! A BT.CPP executor watched from outside (`attach`): what the console may ask
//! of it besides its transitions, which arrive as the same execution events a
//! run of our own emits. A replayed file has no executor behind it, so the
//! views offer these only when one is attached.

use crate::bt::engine::Status;

/// Before or after the node's tick, as Groot2's hooks are placed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum HookPosition {
    Before,
    After,
}

/// What a hook does when the node is reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HookMode {
    /// Hold the executor's tick at the node until it is continued.
    Breakpoint,
    /// Replace the node's result with this one (SUCCESS, FAILURE or SKIPPED).
    Replace(Status),
}

/// One hook as the executor lists it (HOOKS_DUMP).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HookInfo {
    pub uid: u16,
    pub position: HookPosition,
    pub mode: HookMode,
    pub enabled: bool,
    pub once: bool,
}

/// One blackboard entry of a tree instance, its value as the executor sent it
/// (BT.CPP sends JSON through MessagePack) and its type by JSON kind.
#[derive(Debug, Clone, PartialEq)]
pub struct BlackboardEntry {
    pub key: String,
    pub value: serde_json::Value,
}

/// The requests an attached executor answers. Each error is one line naming
/// the executor and what failed; none of them panics or waits unbounded.
pub trait RemoteExecutor: Send {
    /// The entries of a tree instance's blackboard: the main tree by its ID,
    /// a SubTree by its path (Groot2's `_fullpath`).
    fn blackboard(&mut self, instance: &str) -> Result<Vec<BlackboardEntry>, String>;
    /// Put a hook on a node (HOOK_INSERT).
    fn set_hook(&mut self, uid: u16, position: HookPosition, mode: HookMode) -> Result<(), String>;
    /// Take a node's hook off (HOOK_REMOVE).
    fn remove_hook(&mut self, uid: u16, position: HookPosition) -> Result<(), String>;
    /// Let a held breakpoint go on (BREAKPOINT_UNLOCK), keeping the hook.
    fn resume(&mut self, uid: u16, position: HookPosition) -> Result<(), String>;
    /// Let every held breakpoint go on.
    fn resume_all(&mut self) -> Result<(), String>;
    /// Every hook the executor holds (HOOKS_DUMP).
    fn hooks(&mut self) -> Result<Vec<HookInfo>, String>;
    /// The node the executor is held at, if a breakpoint holds it
    /// (BREAKPOINT_REACHED on its publisher).
    fn held_at(&mut self) -> Option<u16>;
}
