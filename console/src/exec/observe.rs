//! Watchers of a run from outside the session (Groot2, BT.CPP's log files,
//! Foxglove): they see what the run emits and the tree after each tick. They
//! are called on the control loop's thread, so they must not block.

use super::RunItem;
use crate::bt::engine::Tree;

pub trait Observer: Send {
    /// The tree a run is about to tick (first, and again after a new tree).
    fn started(&mut self, _tree: &Tree) {}
    /// Each item the run emits, as it is emitted.
    fn item(&mut self, _item: &RunItem) {}
    /// After each tick, with the tree as the tick left it.
    fn ticked(&mut self, _tree: &Tree) {}
    /// The run ended (however it ended): flush what is buffered.
    fn finished(&mut self) {}
}
