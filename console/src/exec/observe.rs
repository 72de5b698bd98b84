//! Watchers of a run from outside the session (Groot2, BT.CPP's log files,
//! Foxglove): they see what the run emits and the tree after each tick. They
//! are called on the control loop's thread, so they must not block.

use super::RunItem;
use crate::bt::engine::Tree;
use crate::bt::Document;

pub trait Observer: Send {
    /// The tree a run is about to tick (first, and again after a new tree).
    fn started(&mut self, _tree: &Tree) {}
    /// Each item the run emits, as it is emitted.
    fn item(&mut self, _item: &RunItem) {}
    /// After each tick, with the tree as the tick left it.
    fn ticked(&mut self, _tree: &Tree) {}
    /// A repair swapped `tree` (built from `doc`) in for the running one: its
    /// uids from now on (before the run's `RUN_RESUMED`). `carried`: (old uid,
    /// new uid) of each node outside the replaced subtree, which kept its
    /// state.
    fn swapped(&mut self, _doc: &Document, _tree: &Tree, _carried: &[(u32, u32)]) {}
    /// The run ended (however it ended): flush what is buffered.
    fn finished(&mut self) {}
}

/// What the robot saw and was told, for a monitor that shows it (Foxglove).
/// Called on the control loop's thread with the rig locked: copy what is
/// needed, drop what cannot keep up, never wait.
pub trait RobotTap: Send + Sync {
    /// The robot's joint and camera names, once before the run.
    fn robot(&self, _joint_names: &[String], _cameras: &[String]) {}
    /// An observation a policy or a checker was given (`t`: the run's clock).
    fn observed(&self, _t: f64, _obs: &moa_plugin_api::Observation) {}
    /// A target row the driver was sent.
    fn commanded(&self, _t: f64, _target: &[f64]) {}
}

/// A camera frame as JPEG (quality 80): `data` row-major, 1 byte a pixel when
/// `mono`, else 3 (RGB).
pub fn jpeg(width: u32, height: u32, mono: bool, data: &[u8]) -> Result<Vec<u8>, String> {
    let w = u16::try_from(width).map_err(|_| format!("{width} px wide is more than JPEG holds"))?;
    let h =
        u16::try_from(height).map_err(|_| format!("{height} px high is more than JPEG holds"))?;
    let color = if mono {
        jpeg_encoder::ColorType::Luma
    } else {
        jpeg_encoder::ColorType::Rgb
    };
    let mut out = Vec::new();
    jpeg_encoder::Encoder::new(&mut out, 80)
        .encode(data, w, h, color)
        .map_err(|e| e.to_string())?;
    Ok(out)
}
