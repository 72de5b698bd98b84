//! The vx300s arms of the rig as screws (product of exponentials), their
//! forward kinematics and a damped-least-squares inverse, on nalgebra.
//!
//! The screws are the MJCF's joints (vx300s_left.xml: every body's `pos`,
//! every joint's axis, no body rotated), in the arm's base frame at the zero
//! pose; the right arm's base is the left's turned by the MJCF's 3.1416 about
//! z. The tool frame is `gripper_link`'s frame moved `tool` metres along its
//! x axis (the fingers' direction). `tests/robot.rs` checks these against
//! MuJoCo's own kinematics of the rig.

use nalgebra::{
    Isometry3, Matrix3, Matrix6, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6,
};

/// Each arm joint's range in the MJCF (waist … wrist_rotate).
pub const JOINT_MIN: [f64; 6] = [-3.14158, -1.85005, -1.76278, -3.14158, -1.8675, -3.14158];
pub const JOINT_MAX: [f64; 6] = [3.14158, 1.25664, 1.6057, 3.14158, 2.23402, 3.14158];

/// Where `gripper_link`'s origin is at the zero pose, in the base frame
/// (the MJCF's body offsets added up: 0.079 + 0.04805 up to the shoulder,
/// 0.05955 / 0.3 to the elbow, 0.2 + 0.1 + 0.069744 along the forearm).
const GRIPPER_LINK: [f64; 3] = [0.429294, 0.0, 0.42705];

/// The arms' bases in the world (the table's frame): x = ∓0.469, y = 0.5.
pub const LEFT_BASE: [f64; 3] = [-0.469, 0.5, 0.0];
pub const RIGHT_BASE: [f64; 3] = [0.469, 0.5, 0.0];
/// The right base's yaw in the MJCF (`euler="0 0 3.1416"`): its literal,
/// not π, so that these kinematics are MuJoCo's to the last bit.
#[allow(clippy::approx_constant)]
pub const RIGHT_YAW: f64 = 3.1416;

#[derive(Debug, Clone)]
pub struct Arm {
    base: Isometry3<f64>,
    /// (ω, v) of each joint's screw in the base frame.
    screws: [(Vector3<f64>, Vector3<f64>); 6],
    /// The tool frame at the zero pose, in the base frame.
    home: Isometry3<f64>,
}

/// How far an inverse solution is from its target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Residual {
    pub position_m: f64,
    pub angle_rad: f64,
}

impl Arm {
    /// An arm standing at `base` turned by `yaw`, with its tool frame `tool`
    /// metres past `gripper_link` along the fingers.
    pub fn new(base: [f64; 3], yaw: f64, tool: f64) -> Arm {
        // (axis, a point on it) at the zero pose: waist, shoulder, elbow,
        // forearm_roll, wrist_angle, wrist_rotate.
        let joints: [([f64; 3], [f64; 3]); 6] = [
            ([0.0, 0.0, 1.0], [0.0, 0.0, 0.0]),
            ([0.0, 1.0, 0.0], [0.0, 0.0, 0.12705]),
            ([0.0, 1.0, 0.0], [0.05955, 0.0, 0.42705]),
            ([1.0, 0.0, 0.0], [0.0, 0.0, 0.42705]),
            ([0.0, 1.0, 0.0], [0.35955, 0.0, 0.42705]),
            ([1.0, 0.0, 0.0], [0.0, 0.0, 0.42705]),
        ];
        let screws = joints.map(|(w, p)| {
            let w = Vector3::from(w);
            (w, -w.cross(&Vector3::from(p)))
        });
        let home = Isometry3::from_parts(
            Translation3::new(GRIPPER_LINK[0] + tool, GRIPPER_LINK[1], GRIPPER_LINK[2]),
            UnitQuaternion::identity(),
        );
        Arm {
            base: Isometry3::from_parts(
                Translation3::from(Vector3::from(base)),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
            ),
            screws,
            home,
        }
    }

    pub fn left(tool: f64) -> Arm {
        Arm::new(LEFT_BASE, 0.0, tool)
    }

    pub fn right(tool: f64) -> Arm {
        Arm::new(RIGHT_BASE, RIGHT_YAW, tool)
    }

    /// The base's position in the world.
    pub fn base(&self) -> Vector3<f64> {
        self.base.translation.vector
    }

    pub fn base_yaw(&self) -> f64 {
        self.base.rotation.euler_angles().2
    }

    /// The tool frame in the world for joints `q`.
    pub fn fk(&self, q: &[f64; 6]) -> Isometry3<f64> {
        let mut t = self.base;
        for ((w, v), &th) in self.screws.iter().zip(q) {
            t *= exp_twist(w, v, th);
        }
        t * self.home
    }

    /// The space Jacobian in the world frame: column i is joint i's twist
    /// (angular over linear) at `q`.
    fn jacobian(&self, q: &[f64; 6]) -> Matrix6<f64> {
        let mut j = Matrix6::zeros();
        let mut t = self.base;
        for (i, ((w, v), &th)) in self.screws.iter().zip(q).enumerate() {
            let ws = t.rotation * w;
            let vs = t.rotation * v + t.translation.vector.cross(&ws);
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&ws);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(&vs);
            t *= exp_twist(w, v, th);
        }
        j
    }

    /// Joints that put the tool frame at `target`, found from `seed` by damped
    /// least squares (each iteration's step at most 0.2 rad a joint, inside
    /// the joints' ranges), and how far that is from the target.
    pub fn ik(&self, target: &Isometry3<f64>, seed: &[f64; 6]) -> ([f64; 6], Residual) {
        const ITERATIONS: usize = 200;
        const DAMPING: f64 = 0.01;
        let mut q = *seed;
        let mut residual = Residual {
            position_m: f64::INFINITY,
            angle_rad: f64::INFINITY,
        };
        for _ in 0..ITERATIONS {
            let t = self.fk(&q);
            let re = target.rotation * t.rotation.inverse();
            let we = re.scaled_axis();
            let p = t.translation.vector;
            let pe = target.translation.vector - p;
            residual = Residual {
                position_m: pe.norm(),
                angle_rad: we.norm(),
            };
            if residual.position_m < 1e-7 && residual.angle_rad < 1e-6 {
                break;
            }
            let twist = Vector6::new(
                we.x,
                we.y,
                we.z,
                pe.x - we.cross(&p).x,
                pe.y - we.cross(&p).y,
                pe.z - we.cross(&p).z,
            );
            let j = self.jacobian(&q);
            let jjt = j * j.transpose() + Matrix6::identity() * (DAMPING * DAMPING);
            let Some(x) = jjt.lu().solve(&twist) else {
                break;
            };
            let mut dq = j.transpose() * x;
            let largest = dq.amax();
            if largest > 0.2 {
                dq *= 0.2 / largest;
            }
            for i in 0..6 {
                q[i] = (q[i] + dq[i]).clamp(JOINT_MIN[i], JOINT_MAX[i]);
            }
        }
        (q, residual)
    }
}

/// exp([ω]θ, vθ) for a unit ω: a rotation about the screw and the
/// translation it carries.
fn exp_twist(w: &Vector3<f64>, v: &Vector3<f64>, th: f64) -> Isometry3<f64> {
    let k = w.cross_matrix();
    let g = Matrix3::identity() * th + k * (1.0 - th.cos()) + k * k * (th - th.sin());
    Isometry3::from_parts(
        Translation3::from(g * v),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_scaled_axis(w * th)),
    )
}

/// The tool pointing straight down (its x axis along −z), its y axis (the
/// fingers close along it) turned `yaw` from the world's y.
pub fn pointing_down(position: Vector3<f64>, yaw: f64) -> Isometry3<f64> {
    let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
    Isometry3::from_parts(Translation3::from(position), r)
}

/// The tool pointing along `x` (unit), its fingers closing along `y`
/// (made orthogonal to x).
pub fn frame(position: Vector3<f64>, x: Vector3<f64>, y: Vector3<f64>) -> Isometry3<f64> {
    let x = x.normalize();
    let y = (y - x * x.dot(&y)).normalize();
    let z = x.cross(&y);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::from(position),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_zero_pose_puts_the_tool_at_the_gripper_link_plus_the_tool() {
        let arm = Arm::left(0.1);
        let t = arm.fk(&[0.0; 6]);
        let p = t.translation.vector;
        assert!(
            (p - Vector3::new(-0.469 + 0.529294, 0.5, 0.42705)).norm() < 1e-12,
            "{p}"
        );
        let right = Arm::right(0.0).fk(&[0.0; 6]).translation.vector;
        assert!(
            (right - Vector3::new(0.469 - 0.429294, 0.5, 0.42705)).norm() < 1e-4,
            "{right}"
        );
    }

    #[test]
    fn the_inverse_finds_a_pose_the_forward_gives() {
        let arm = Arm::right(0.14);
        let q = [0.3, 0.1, 0.4, 0.05, 1.0, -0.2];
        let target = arm.fk(&q);
        let (found, r) = arm.ik(&target, &[0.2, 0.0, 0.3, 0.0, 1.2, 0.0]);
        assert!(r.position_m < 1e-6 && r.angle_rad < 1e-5, "{r:?}");
        let again = arm.fk(&found);
        assert!((again.translation.vector - target.translation.vector).norm() < 1e-6);
        // Straight down over a point on the table, from a seed above it.
        let down = pointing_down(Vector3::new(0.15, 0.4, 0.03), 2.8);
        let (q, r) = arm.ik(&down, &[0.3, 0.0, 0.3, 0.0, 1.2, 0.0]);
        assert!(r.position_m < 1e-6 && r.angle_rad < 1e-5, "{r:?} {q:?}");
        let x = arm.fk(&q).rotation * Vector3::x();
        assert!(
            (x + Vector3::z()).norm() < 1e-5,
            "the fingers point down: {x}"
        );
    }

    #[test]
    fn an_unreachable_target_says_how_far_it_stays() {
        let arm = Arm::left(0.14);
        let far = pointing_down(Vector3::new(0.6, 0.5, 0.02), 0.0);
        let (_, r) = arm.ik(&far, &[0.0, 0.0, 0.3, 0.0, 1.2, 0.0]);
        assert!(r.position_m > 0.05, "{r:?}");
    }
}
