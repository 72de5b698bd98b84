//! The robot edge: every joint target a policy produced passes here before the
//! driver sees it. Position limits and velocity bounds per joint, and the
//! gripper's place from each arm's forward kinematics (above the table, inside
//! the reach sphere), all from the platform spec; the console enforces them,
//! not the plugins.

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What a target outside a joint's limits does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum OnLimit {
    /// The target is moved onto the limit (and the clamp counted).
    #[default]
    Clamp,
    /// The node fails and the robot holds.
    Refuse,
}

#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("{file}: {message}")]
    Invalid { file: String, message: String },
    /// A TOML error, one line with its place.
    #[error("{0}")]
    Toml(String),
}

/// One joint's limits: position in [min, max], speed at most `max_velocity`
/// per second (radians, or the gripper's normalised unit).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointLimit {
    pub name: String,
    pub min: f64,
    pub max: f64,
    pub max_velocity: f64,
}

/// A revolute joint of an arm as a screw: rotation about `axis` through `point`,
/// both in the arm's base frame at the zero pose (product of exponentials).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Screw {
    pub joint: String,
    pub axis: [f64; 3],
    pub point: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmKinematics {
    /// The joint-name prefix of this arm's joints (`left_` of `left_waist`).
    pub prefix: String,
    /// Where the arm's base stands in the table frame, metres, and its yaw.
    pub base: [f64; 3],
    #[serde(default)]
    pub base_yaw: f64,
    /// The gripper's point in the base frame at the zero pose.
    pub tool: [f64; 3],
    /// The reach sphere is centred here (the shoulder), base frame.
    pub shoulder: [f64; 3],
    pub screws: Vec<Screw>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Kinematics {
    /// Height of the table plane in the table frame; the gripper stays above
    /// it by `table_margin_m`.
    pub table_z: f64,
    #[serde(default)]
    pub table_margin_m: f64,
    pub reach_m: f64,
    pub arms: Vec<ArmKinematics>,
}

/// What the edge reads of a platform spec (the rest is for the experts).
#[derive(Debug, Clone, Deserialize)]
struct SpecFile {
    #[serde(default)]
    joints: Vec<JointLimit>,
    kinematics: Option<Kinematics>,
}

/// The checks for one robot, its joints in the driver's order.
#[derive(Debug, Clone)]
pub struct Edge {
    /// The driver's joint names, in its order.
    names: Vec<String>,
    /// Per driver joint: its limit, if the spec names it.
    limits: Vec<Option<JointLimit>>,
    arms: Vec<Arm>,
    table_min_z: f64,
    reach_m: f64,
    period_s: f64,
    on_limit: OnLimit,
}

#[derive(Debug, Clone)]
struct Arm {
    name: String,
    base: Isometry3<f64>,
    shoulder: Point3<f64>,
    tool: Point3<f64>,
    /// (driver joint index, rotation axis, point on it).
    joints: Vec<(usize, Unit<Vector3<f64>>, Vector3<f64>)>,
}

/// A target the edge let through changed, or refused.
#[derive(Debug, Clone, PartialEq)]
pub enum Finding {
    Clamped {
        joint: String,
        wanted: f64,
        sent: f64,
        why: &'static str,
    },
}

impl std::fmt::Display for Finding {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Finding::Clamped {
                joint,
                wanted,
                sent,
                why,
            } => write!(f, "{joint}: {wanted:.4} clamped to {sent:.4} ({why})"),
        }
    }
}

/// The robot edge's reasons to refuse a target, one line each.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    #[error("{joint} = {wanted}: a target must be a finite number")]
    NonFinite { joint: String, wanted: f64 },
    #[error("{joint} = {wanted:.4} is outside its limits [{min:.4}, {max:.4}]")]
    Position {
        joint: String,
        wanted: f64,
        min: f64,
        max: f64,
    },
    #[error("{joint} would move at {speed:.3}/s, over its bound {bound:.3}/s")]
    Velocity {
        joint: String,
        speed: f64,
        bound: f64,
    },
    #[error("the {arm} gripper would be at z = {z:.3} m, below the table plane ({min:.3} m)")]
    BelowTable { arm: String, z: f64, min: f64 },
    #[error("the {arm} gripper would be {distance:.3} m from its shoulder, outside the reach sphere ({reach:.3} m)")]
    OutOfReach {
        arm: String,
        distance: f64,
        reach: f64,
    },
}

impl Edge {
    /// Reads the spec and matches its joints to the driver's names.
    pub fn load(
        path: &Path,
        joint_names: &[String],
        rate_hz: f64,
        on_limit: OnLimit,
    ) -> Result<Edge, SpecError> {
        let file = path.display().to_string();
        let text = crate::input::read_text(path).map_err(|e| SpecError::Invalid {
            file: file.clone(),
            message: e.reason(),
        })?;
        let spec: SpecFile = toml::from_str(&text)
            .map_err(|e| SpecError::Toml(crate::input::toml_error(&text, &file, &e)))?;
        Edge::new(
            &file,
            spec.joints,
            spec.kinematics,
            joint_names,
            rate_hz,
            on_limit,
        )
    }

    pub fn new(
        file: &str,
        joints: Vec<JointLimit>,
        kinematics: Option<Kinematics>,
        joint_names: &[String],
        rate_hz: f64,
        on_limit: OnLimit,
    ) -> Result<Edge, SpecError> {
        let invalid = |message: String| SpecError::Invalid {
            file: file.into(),
            message,
        };
        let mut limits = vec![None; joint_names.len()];
        for l in joints {
            if !(l.min.is_finite() && l.max.is_finite() && l.min <= l.max) {
                return Err(invalid(format!(
                    "joints.{}: min {} and max {} must be finite with min ≤ max",
                    l.name, l.min, l.max
                )));
            }
            if !(l.max_velocity.is_finite() && l.max_velocity > 0.0) {
                return Err(invalid(format!(
                    "joints.{}: max_velocity {} must be positive",
                    l.name, l.max_velocity
                )));
            }
            let Some(i) = joint_names.iter().position(|n| *n == l.name) else {
                return Err(invalid(format!(
                    "joints.{}: the robot has no such joint (it has {})",
                    l.name,
                    joint_names.join(", ")
                )));
            };
            limits[i] = Some(l);
        }
        let (mut arms, mut table_min_z, mut reach_m) =
            (Vec::new(), f64::NEG_INFINITY, f64::INFINITY);
        if let Some(k) = kinematics {
            if !(k.table_z.is_finite() && k.table_margin_m.is_finite()) {
                return Err(invalid("kinematics.table_z must be finite".into()));
            }
            if !(k.reach_m.is_finite() && k.reach_m > 0.0) {
                return Err(invalid(format!(
                    "kinematics.reach_m = {}: must be positive",
                    k.reach_m
                )));
            }
            table_min_z = k.table_z + k.table_margin_m;
            reach_m = k.reach_m;
            for a in k.arms {
                let mut joints = Vec::new();
                for s in &a.screws {
                    let name = format!("{}{}", a.prefix, s.joint);
                    let Some(i) = joint_names.iter().position(|n| *n == name) else {
                        return Err(invalid(format!(
                            "kinematics: arm {}: the robot has no joint {name}",
                            a.prefix
                        )));
                    };
                    let axis = Vector3::from(s.axis);
                    if !(axis.norm() > 1e-9 && axis.iter().chain(&s.point).all(|v| v.is_finite())) {
                        return Err(invalid(format!(
                            "kinematics: {name}: the axis must be a finite non-zero vector"
                        )));
                    }
                    joints.push((i, Unit::new_normalize(axis), Vector3::from(s.point)));
                }
                arms.push(Arm {
                    name: a.prefix.trim_end_matches('_').to_string(),
                    base: Isometry3::from_parts(
                        Translation3::from(Vector3::from(a.base)),
                        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a.base_yaw),
                    ),
                    shoulder: Point3::from(a.shoulder),
                    tool: Point3::from(a.tool),
                    joints,
                });
            }
        }
        Ok(Edge {
            names: joint_names.to_vec(),
            limits,
            arms,
            table_min_z,
            reach_m,
            period_s: 1.0 / rate_hz,
            on_limit,
        })
    }

    /// The limits a robot declares itself (no kinematics): what the edge
    /// enforces when the session names no platform spec.
    pub fn declared(
        robot: &str,
        bounds: &[moa_plugin_api::JointBound],
        joint_names: &[String],
        rate_hz: f64,
        on_limit: OnLimit,
    ) -> Result<Edge, SpecError> {
        let joints = bounds
            .iter()
            .map(|b| JointLimit {
                name: b.name.to_string(),
                min: b.min,
                max: b.max,
                max_velocity: b.max_velocity,
            })
            .collect();
        Edge::new(
            &format!("robot '{robot}' declared limits"),
            joints,
            None,
            joint_names,
            rate_hz,
            on_limit,
        )
    }

    /// The gripper's point of `a` for joint positions `q`, in the table frame,
    /// and its distance from the arm's shoulder.
    fn tool_point(a: &Arm, q: &[f64]) -> (Point3<f64>, f64) {
        let mut t = Isometry3::identity();
        for (i, axis, point) in &a.joints {
            let theta = q.get(*i).copied().unwrap_or(0.0);
            // Rotation about an axis through `point`.
            let about = Translation3::from(*point)
                * UnitQuaternion::from_axis_angle(axis, theta)
                * Translation3::from(-*point);
            t *= about;
        }
        let tool = t * a.tool;
        (a.base * tool, (tool - a.shoulder).norm())
    }

    /// Each arm's name, gripper point (table frame) and distance from its shoulder.
    pub fn tool_points(&self, q: &[f64]) -> Vec<(String, Point3<f64>, f64)> {
        self.arms
            .iter()
            .map(|a| {
                let (p, d) = Self::tool_point(a, q);
                (a.name.clone(), p, d)
            })
            .collect()
    }

    /// Checks one row against the limits, from `last` (the target sent the
    /// period before). Returns the row to send and what was clamped, or why it
    /// is refused.
    pub fn filter(&self, row: &[f64], last: &[f64]) -> Result<(Vec<f64>, Vec<Finding>), Refusal> {
        // In every mode: NaN.clamp() is NaN, and no bound holds against it.
        finite(row, |i| self.names.get(i).cloned())?;
        let mut out = row.to_vec();
        let mut found = Vec::new();
        for (i, limit) in self.limits.iter().enumerate() {
            let Some(l) = limit else { continue };
            let wanted = out[i];
            if !(l.min..=l.max).contains(&wanted) {
                if self.on_limit == OnLimit::Refuse {
                    return Err(Refusal::Position {
                        joint: l.name.clone(),
                        wanted,
                        min: l.min,
                        max: l.max,
                    });
                }
                out[i] = wanted.clamp(l.min, l.max);
                found.push(Finding::Clamped {
                    joint: l.name.clone(),
                    wanted,
                    sent: out[i],
                    why: "position limit",
                });
            }
            if let Some(&from) = last.get(i) {
                let step = l.max_velocity * self.period_s;
                let delta = out[i] - from;
                if delta.abs() > step * (1.0 + 1e-9) {
                    if self.on_limit == OnLimit::Refuse {
                        return Err(Refusal::Velocity {
                            joint: l.name.clone(),
                            speed: delta.abs() / self.period_s,
                            bound: l.max_velocity,
                        });
                    }
                    let sent = from + delta.clamp(-step, step);
                    found.push(Finding::Clamped {
                        joint: l.name.clone(),
                        wanted: out[i],
                        sent,
                        why: "velocity bound",
                    });
                    out[i] = sent;
                }
            }
        }
        // Whatever the clamps made of it, a pose that puts a gripper in the
        // table or out of reach is never sent.
        // Per tick: no allocation unless a pose is refused.
        for a in &self.arms {
            let (p, distance) = Self::tool_point(a, &out);
            if p.z < self.table_min_z {
                return Err(Refusal::BelowTable {
                    arm: a.name.clone(),
                    z: p.z,
                    min: self.table_min_z,
                });
            }
            if distance > self.reach_m {
                return Err(Refusal::OutOfReach {
                    arm: a.name.clone(),
                    distance,
                    reach: self.reach_m,
                });
            }
        }
        Ok((out, found))
    }
}

/// Refuses a row with a value that is not finite, naming its joint by
/// `name_of` (asked only then).
pub fn finite(row: &[f64], name_of: impl Fn(usize) -> Option<String>) -> Result<(), Refusal> {
    match row.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(Refusal::NonFinite {
            joint: name_of(i).unwrap_or_else(|| format!("joint {i}")),
            wanted: row[i],
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn aloha() -> (Edge, Vec<String>) {
        let names = moa_plugin_api::aloha_joint_names();
        let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/platforms/aloha.toml");
        (
            Edge::load(&spec, &names, 50.0, OnLimit::Clamp).unwrap(),
            names,
        )
    }

    const HOME: [f64; 14] = [
        0.0, -0.96, 1.16, 0.0, -0.3, 0.0, 1.0, 0.0, -0.96, 1.16, 0.0, -0.3, 0.0, 1.0,
    ];

    #[test]
    fn the_zero_pose_puts_the_gripper_where_the_screws_say() {
        let (edge, _) = aloha();
        let pts = edge.tool_points(&[0.0; 14]);
        let (name, p, d) = &pts[0];
        assert_eq!(name, "left");
        // vx300s at zero: the tool 0.536 m in front of the base, 0.427 m up.
        assert!((p.x - (-0.469 + 0.536494)).abs() < 1e-9, "{p}");
        assert!((p.z - (0.02 + 0.42705)).abs() < 1e-9, "{p}");
        assert!(
            (*d - (0.536494f64.powi(2) + 0.3f64.powi(2)).sqrt()).abs() < 1e-9,
            "{d}"
        );
        // The right arm faces the left one.
        assert!(
            (pts[1].1.x - (0.469 - 0.536494)).abs() < 1e-9,
            "{}",
            pts[1].1
        );
    }

    #[test]
    fn a_spec_error_is_one_line_with_its_place() {
        let dir = std::env::temp_dir().join(format!("edge-spec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bad.toml");
        std::fs::write(&path, "[[joints]]\nname = \"left_waist\"\nmin = \"low\"\n").unwrap();
        let e = Edge::load(&path, &["left_waist".into()], 50.0, OnLimit::Clamp)
            .unwrap_err()
            .to_string();
        let file = path.display().to_string();
        assert!(e.starts_with(&format!("{file}:3:7: ")), "{e}");
        assert_eq!(e.matches(&file).count(), 1, "{e}");
        assert!(!e.contains('\n'), "{e}");
        std::fs::write(
            &path,
            "[[joints]]\nname = \"left_knee\"\nmin = 0.0\nmax = 1.0\nmax_velocity = 1.0\n",
        )
        .unwrap();
        let e = Edge::load(&path, &["left_waist".into()], 50.0, OnLimit::Clamp)
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            format!("{file}: joints.left_knee: the robot has no such joint (it has left_waist)")
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_target_that_is_not_finite_is_refused_in_every_mode() {
        let (edge, _) = aloha();
        for on_limit in [OnLimit::Clamp, OnLimit::Refuse] {
            let edge = Edge {
                on_limit,
                ..edge.clone()
            };
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let mut row = HOME;
                row[3] = bad;
                let e = edge.filter(&row, &HOME).unwrap_err();
                assert!(
                    matches!(&e, Refusal::NonFinite { joint, wanted }
                        if joint == "left_forearm_roll" && wanted.to_bits() == bad.to_bits()),
                    "{on_limit:?}: {e}"
                );
            }
        }
        // A joint the spec does not name is checked too.
        let e = finite(&[0.0, f64::NAN], |_| None).unwrap_err();
        assert_eq!(
            e.to_string(),
            "joint 1 = NaN: a target must be a finite number"
        );
    }

    #[test]
    fn the_aloha_bounds_a_driver_declares_are_the_platform_specs() {
        let names = moa_plugin_api::aloha_joint_names();
        let declared = Edge::declared(
            "sim-aloha",
            &moa_plugin_api::aloha_joint_bounds(),
            &names,
            50.0,
            OnLimit::Clamp,
        )
        .unwrap();
        let (spec, _) = aloha();
        assert_eq!(declared.limits, spec.limits);
        // A declared edge bounds a wild target as the spec's does.
        let mut wild = HOME;
        wild[2] = 1e30;
        let (sent, found) = declared.filter(&wild, &HOME).unwrap();
        assert_eq!(found.len(), 2, "{found:?}");
        assert!(sent[2] < 1.7, "{sent:?}");
    }

    #[test]
    fn home_passes_and_wild_targets_are_clamped_or_refused() {
        let (edge, _) = aloha();
        let (sent, found) = edge.filter(&HOME, &HOME).unwrap();
        assert_eq!(sent, HOME.to_vec());
        assert!(found.is_empty());
        // The elbow asked 3 rad in one period: clamped to its limit, then to
        // what its speed bound allows from where it was.
        let mut wild = HOME;
        wild[2] = 3.0;
        let (sent, found) = edge.filter(&wild, &HOME).unwrap();
        assert_eq!(found.len(), 2, "{found:?}");
        let bound = edge.limits[2].as_ref().unwrap().max_velocity;
        assert!(
            (sent[2] - (1.16 + bound / 50.0)).abs() < 1e-9,
            "{}",
            sent[2]
        );
        let strict = Edge {
            on_limit: OnLimit::Refuse,
            ..edge.clone()
        };
        let e = strict.filter(&wild, &HOME).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("left_elbow = 3.0000 is outside its limits"),
            "{e}"
        );
        // Shoulder pitched down hard with the elbow straight: the gripper
        // would go into the table.
        let mut down = [0.0; 14];
        down[1] = 1.2;
        down[6] = 1.0;
        down[13] = 1.0;
        let e = edge.filter(&down, &down).unwrap_err();
        assert!(matches!(e, Refusal::BelowTable { .. }), "{e}");
    }
}
