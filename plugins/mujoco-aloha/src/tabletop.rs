//! The smoothie tabletop (`scenes/smoothie.xml`): the fruit pieces the robot
//! puts on the counter, where the blender's parts are, and what its
//! conditions mean in the simulated state. The robot publishes the state
//! ([`Scene`], its observations' `sim_state_json`); the checker and the
//! scripted policy read it back.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The scene's MJCF, kept in the repository; loaded from gym-aloha's assets
/// folder, where the files it includes are.
pub const SCENE_XML: &str = include_str!("../scenes/smoothie.xml");
/// The marker the pieces' bodies replace.
const PIECES_MARKER: &str = "<!-- pieces -->";

pub const FRUITS: [&str; 3] = ["strawberry", "banana", "kiwi"];

/// Where each fruit's pieces lie on the counter (x, y of the table's frame,
/// metres), one slot per piece: the strawberries on the left arm's side, the
/// bananas and kiwis on the right arm's, each 8 cm or more from the next so
/// that an open gripper fits between them.
pub const SLOTS: [(&str, &[(f64, f64)]); 3] = [
    (
        "strawberry",
        &[(-0.24, 0.38), (-0.15, 0.38), (-0.24, 0.48), (-0.15, 0.48)],
    ),
    ("banana", &[(0.12, 0.38), (0.2, 0.38), (0.28, 0.38)]),
    ("kiwi", &[(0.2, 0.47), (0.28, 0.47), (0.2, 0.3)]),
];

/// The pieces' half heights (their classes' sizes in the MJCF): each starts
/// resting on the table.
fn half_height(fruit: &str) -> f64 {
    match fruit {
        "strawberry" => 0.014,
        "banana" => 0.015,
        _ => 0.013,
    }
}

pub fn slots(fruit: &str) -> &'static [(f64, f64)] {
    SLOTS
        .iter()
        .find(|(f, _)| *f == fruit)
        .map(|(_, s)| *s)
        .unwrap_or(&[])
}

/// One piece's place at the start: its slot moved by up to the jitter each
/// way, turned by `yaw`.
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    pub name: String,
    pub fruit: &'static str,
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

/// The pieces of `counts` placed from the seed: slot, jitter in x and y
/// uniform in ±`jitter_m`, yaw uniform.
pub fn place(
    counts: &BTreeMap<String, u32>,
    jitter_m: f64,
    rng: &mut impl rand::Rng,
) -> Vec<Placement> {
    let mut out = Vec::new();
    for fruit in FRUITS {
        let n = counts.get(fruit).copied().unwrap_or(0) as usize;
        for (i, &(x, y)) in slots(fruit).iter().take(n).enumerate() {
            // Always draw three, so that one jitter does not shift the others' draws.
            let (dx, dy, yaw): (f64, f64, f64) = (rng.gen(), rng.gen(), rng.gen());
            out.push(Placement {
                name: format!("{fruit}_{i}"),
                fruit,
                x: x + jitter_m * (2.0 * dx - 1.0),
                y: y + jitter_m * (2.0 * dy - 1.0),
                yaw: std::f64::consts::PI * (2.0 * yaw - 1.0),
            });
        }
    }
    out
}

/// The scene's MJCF with these pieces in it, each a free body of its
/// fruit's class.
pub fn scene_xml(pieces: &[Placement]) -> String {
    let bodies: String = pieces
        .iter()
        .map(|p| {
            format!(
                "<body name=\"{n}\" pos=\"{x} {y} {z}\" euler=\"0 0 {yaw}\"><freejoint name=\"{n}\"/><geom name=\"{n}\" class=\"{f}\"/></body>\n        ",
                n = p.name,
                x = p.x,
                y = p.y,
                z = half_height(p.fruit) + 0.0005,
                yaw = p.yaw,
                f = p.fruit,
            )
        })
        .collect();
    SCENE_XML.replace(PIECES_MARKER, &bodies)
}

/// The fruit a piece's name says (`kiwi_1` → kiwi).
pub fn fruit_of(name: &str) -> Option<&'static str> {
    let stem = name.rsplit_once('_').map(|(s, _)| s).unwrap_or(name);
    FRUITS.iter().copied().find(|f| *f == stem)
}

/// The blender's fixed parts, read from the compiled model, and its switch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Blender {
    /// The jar's inner volume: centre and half sizes (its site `jar_inside`).
    pub jar_center: [f64; 3],
    pub jar_half: [f64; 3],
    /// Where the lid's centre is when it sits on the rim (site `lid_seat`).
    pub lid_seat: [f64; 3],
    /// The lid's plate: half sizes.
    pub lid_half: [f64; 3],
    /// The switch joint's position (m), its range, its knob's centre and the
    /// direction it slides on (world).
    pub switch: f64,
    pub switch_range: [f64; 2],
    pub switch_knob: [f64; 3],
    pub switch_knob_half: [f64; 3],
    pub switch_axis: [f64; 3],
}

/// The table top: x and y bounds, and its height.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Counter {
    pub min: [f64; 2],
    pub max: [f64; 2],
    pub z: f64,
}

/// The simulated state as the robot publishes it in `sim_state_json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    pub task: String,
    pub t: f64,
    /// gym-aloha's reward and success (its two tasks only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reward: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub success: Option<bool>,
    /// The highest reward since the start (the episode reached 4: ACT's and
    /// LeRobot's success).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_reward: Option<u32>,
    /// Each free body's pose: position, quaternion (w x y z).
    pub objects: BTreeMap<String, [f64; 7]>,
    pub fingertips: Fingertips,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blender: Option<Blender>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub counter: Option<Counter>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fingertips {
    pub left: [f64; 3],
    pub right: [f64; 3],
}

/// The switch counts as on past three quarters of its travel, off before a quarter.
pub const SWITCH_ON: f64 = 0.75;
pub const SWITCH_OFF: f64 = 0.25;
/// A lid sits on the rim when its centre is within this of the seat's height
/// and it is tilted less than this.
pub const LID_SEAT_Z_M: f64 = 0.004;
pub const LID_TILT_DEG: f64 = 5.0;
/// A piece lies on the counter when its centre is at most this far above
/// the table top.
pub const ON_COUNTER_Z_M: f64 = 0.04;

impl Scene {
    pub fn parse(json: &str) -> Result<Scene, String> {
        serde_json::from_str(json).map_err(|e| format!("the scene does not read: {e}"))
    }

    pub fn blender(&self) -> Result<&Blender, String> {
        self.blender.as_ref().ok_or_else(|| {
            format!(
                "the scene is gym-aloha's {} task, not the smoothie tabletop",
                self.task
            )
        })
    }

    /// The pieces of a fruit, by name, with their poses.
    pub fn pieces<'a>(
        &'a self,
        fruit: &'a str,
    ) -> impl Iterator<Item = (&'a str, &'a [f64; 7])> + 'a {
        self.objects
            .iter()
            .filter(move |(n, _)| fruit_of(n) == Some(fruit))
            .map(|(n, p)| (n.as_str(), p))
    }

    /// Whether a point lies in the jar's inner volume.
    pub fn in_jar(&self, p: &[f64; 7]) -> bool {
        let Some(b) = &self.blender else { return false };
        (0..3).all(|i| (p[i] - b.jar_center[i]).abs() <= b.jar_half[i])
    }

    /// Whether a piece lies on the counter: on the table top, within its
    /// bounds, not in the jar.
    pub fn on_counter(&self, p: &[f64; 7]) -> bool {
        let Some(c) = &self.counter else { return false };
        (0..2).all(|i| (c.min[i]..=c.max[i]).contains(&p[i]))
            && p[2] >= c.z - 0.005
            && p[2] <= c.z + ON_COUNTER_Z_M
            && !self.in_jar(p)
    }

    pub fn count_in_jar(&self, fruit: &str) -> usize {
        self.pieces(fruit).filter(|(_, p)| self.in_jar(p)).count()
    }

    pub fn count_on_counter(&self, fruit: &str) -> usize {
        self.pieces(fruit)
            .filter(|(_, p)| self.on_counter(p))
            .count()
    }

    /// How the lid sits: its centre's offset from the seat and its tilt (degrees).
    pub fn lid(&self) -> Result<([f64; 3], f64), String> {
        let b = self.blender()?;
        let p = self.objects.get("lid").ok_or("the scene has no lid")?;
        let off = [
            p[0] - b.lid_seat[0],
            p[1] - b.lid_seat[1],
            p[2] - b.lid_seat[2],
        ];
        // The plate's normal is the body's z axis: R[2][2] of the quaternion.
        let (w, x, y) = (p[3], p[4], p[5]);
        let zz = 1.0 - 2.0 * (x * x + y * y);
        let _ = w;
        Ok((off, zz.clamp(-1.0, 1.0).acos().to_degrees()))
    }

    /// Whether the lid covers the jar, seated on its rim: centred within what
    /// the plate overhangs the opening, at the seat's height, level.
    pub fn lid_closed(&self) -> Result<(bool, String), String> {
        let b = self.blender()?;
        let (off, tilt) = self.lid()?;
        let slack = [b.lid_half[0] - b.jar_half[0], b.lid_half[1] - b.jar_half[1]];
        let closed = off[0].abs() <= slack[0]
            && off[1].abs() <= slack[1]
            && off[2].abs() <= LID_SEAT_Z_M
            && tilt <= LID_TILT_DEG;
        Ok((
            closed,
            format!(
                "the lid is {:.1} cm, {:.1} cm off the jar's axis, {:.1} cm from its seat's height, tilted {tilt:.0}°",
                off[0] * 100.0,
                off[1] * 100.0,
                off[2] * 100.0
            ),
        ))
    }

    /// How far along its travel the switch is, 0 … 1.
    pub fn switch_travel(&self) -> Result<f64, String> {
        let b = self.blender()?;
        let [lo, hi] = b.switch_range;
        Ok(((b.switch - lo) / (hi - lo)).clamp(0.0, 1.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn pieces_are_placed_in_their_slots_from_the_seed() {
        let counts: BTreeMap<String, u32> =
            [("strawberry".to_string(), 2), ("kiwi".to_string(), 1)].into();
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let a = place(&counts, 0.01, &mut rng);
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        assert_eq!(a, place(&counts, 0.01, &mut rng), "the seed decides");
        let names: Vec<&str> = a.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["strawberry_0", "strawberry_1", "kiwi_0"]);
        for p in &a {
            let (x, y) =
                slots(p.fruit)[p.name.rsplit('_').next().unwrap().parse::<usize>().unwrap()];
            assert!((p.x - x).abs() <= 0.01 && (p.y - y).abs() <= 0.01, "{p:?}");
        }
        let xml = scene_xml(&a);
        assert!(xml.contains("<body name=\"kiwi_0\"") && !xml.contains(PIECES_MARKER));
        assert_eq!(fruit_of("strawberry_3"), Some("strawberry"));
        assert_eq!(fruit_of("lid"), None);
    }
}
