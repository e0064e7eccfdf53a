//! Forward and inverse kinematics and the geometric Jacobian.
//!
//! Joint values `q` are the controller's axis values A1..A6 in **radians**. Cartesian
//! transforms are in the robot **base** frame, translations in **metres**.

use nalgebra::{
    Isometry3, Matrix3, Matrix6, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6,
};

use crate::model::{Joint, RobotModel};
use crate::pose::{KukaPose, wrap_pi};

/// Joint values A1..A6, radians.
pub type Joints = Vector6<f64>;

/// Shoulder configuration: where the wrist centre is relative to axis 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shoulder {
    /// A1 = -atan2(y_w, x_w): the arm faces the wrist centre.
    #[default]
    Front,
    /// A1 = -atan2(y_w, x_w) + 180°: the arm reaches over backwards.
    Back,
}

/// Elbow configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Elbow {
    /// A3 ≥ atan2(D4, L34) (≈ -3.07° on the KR500).
    #[default]
    Up,
    /// A3 < atan2(D4, L34).
    Down,
}

/// Wrist configuration: the sign of A5.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Wrist {
    /// A5 > 0.
    #[default]
    Positive,
    /// A5 < 0 (the flipped wrist: A5 negated, 180° added to A4 and A6).
    Negative,
}

/// One of the eight inverse-kinematics solutions. The default (front, elbow up, A5 > 0) is the
/// one of the paper's experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct Configuration {
    /// Shoulder: front or back.
    pub shoulder: Shoulder,
    /// Elbow: up or down.
    pub elbow: Elbow,
    /// Wrist: sign of A5.
    pub wrist: Wrist,
}

impl Configuration {
    /// All eight configurations.
    pub fn all() -> [Configuration; 8] {
        let mut out = [Configuration::default(); 8];
        let mut k = 0;
        for shoulder in [Shoulder::Front, Shoulder::Back] {
            for elbow in [Elbow::Up, Elbow::Down] {
                for wrist in [Wrist::Positive, Wrist::Negative] {
                    out[k] = Configuration {
                        shoulder,
                        elbow,
                        wrist,
                    };
                    k += 1;
                }
            }
        }
        out
    }
}

impl std::fmt::Display for Configuration {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}, elbow {}, A5 {}",
            match self.shoulder {
                Shoulder::Front => "front",
                Shoulder::Back => "back",
            },
            match self.elbow {
                Elbow::Up => "up",
                Elbow::Down => "down",
            },
            match self.wrist {
                Wrist::Positive => "> 0",
                Wrist::Negative => "< 0",
            }
        )
    }
}

/// Why a pose has no inverse-kinematics solution in the requested configuration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    /// The wrist centre is out of the arm's reach.
    #[error(
        "pose x={:.3} y={:.3} z={:.3} mm A={:.3} B={:.3} C={:.3}°: unreachable, the wrist centre is {distance_mm:.1} mm from axis 2 and the arm reaches {min_mm:.1}..{max_mm:.1} mm",
        .pose.x, .pose.y, .pose.z, .pose.a, .pose.b, .pose.c
    )]
    Unreachable {
        /// The requested TCP pose (base frame).
        pose: KukaPose,
        /// Distance from the axis-2 centre to the wrist centre, mm.
        distance_mm: f64,
        /// Smallest reachable distance, mm.
        min_mm: f64,
        /// Largest reachable distance, mm.
        max_mm: f64,
    },
    /// The wrist centre lies on axis 1: A1 is undefined.
    #[error(
        "pose x={:.3} y={:.3} z={:.3} mm A={:.3} B={:.3} C={:.3}°: shoulder singularity, the wrist centre is on axis 1",
        .pose.x, .pose.y, .pose.z, .pose.a, .pose.b, .pose.c
    )]
    ShoulderSingular {
        /// The requested TCP pose (base frame).
        pose: KukaPose,
    },
    /// A5 = 0: axes 4 and 6 are aligned, A4 and A6 are not separable.
    #[error(
        "pose x={:.3} y={:.3} z={:.3} mm A={:.3} B={:.3} C={:.3}°: wrist singularity, A5 = {a5_deg:.4}° (|A5| must exceed {limit_deg}°)",
        .pose.x, .pose.y, .pose.z, .pose.a, .pose.b, .pose.c
    )]
    WristSingular {
        /// The requested TCP pose (base frame).
        pose: KukaPose,
        /// The A5 value found, degrees.
        a5_deg: f64,
        /// The threshold, degrees.
        limit_deg: f64,
    },
    /// A non-finite value in the pose.
    #[error("pose has a non-finite value: {0:?}")]
    NotFinite(KukaPose),
}

/// |A5| below this (radians) is a wrist singularity for the inverse kinematics.
pub const WRIST_SINGULARITY_RAD: f64 = 1e-6;

#[inline]
fn dh(j: &Joint, q: f64) -> Isometry3<f64> {
    let theta = j.theta_sign * q + j.theta_offset;
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta);
    let twist = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), j.alpha);
    // Rz(theta) Tz(d) Tx(a) Rx(alpha)
    let trans = rot * Vector3::new(j.a, 0.0, j.d);
    Isometry3::from_parts(Translation3::from(trans), rot * twist)
}

impl RobotModel {
    /// The DH frames 1..6 in the base frame (frame 6 is the flange), metres.
    pub fn frames(&self, q: &Joints) -> [Isometry3<f64>; 6] {
        let mut out = [Isometry3::identity(); 6];
        let mut t = Isometry3::identity();
        for (i, j) in self.joints.iter().enumerate() {
            t *= dh(j, q[i]);
            out[i] = t;
        }
        out
    }

    /// The flange pose in the base frame, metres.
    pub fn flange(&self, q: &Joints) -> Isometry3<f64> {
        self.frames(q)[5]
    }

    /// Forward kinematics: the TCP (tool frame) pose in the base frame, metres.
    pub fn forward(&self, q: &Joints) -> Isometry3<f64> {
        self.flange(q) * self.tool
    }

    /// Forward kinematics as a KUKA pose (mm, degrees), base frame.
    pub fn forward_pose(&self, q: &Joints) -> KukaPose {
        KukaPose::from_isometry(&self.forward(q))
    }

    /// Closed-form inverse kinematics of a TCP pose (base frame, metres) in one configuration.
    /// A4 and A6 are wrapped to (-180°, 180°].
    pub fn inverse(&self, tcp: &Isometry3<f64>, cfg: Configuration) -> Result<Joints, IkError> {
        let pose = || KukaPose::from_isometry(tcp);
        let v = tcp.translation.vector;
        if !(v.iter().all(|x| x.is_finite()) && tcp.rotation.coords.iter().all(|x| x.is_finite())) {
            return Err(IkError::NotFinite(pose()));
        }
        let j = &self.joints;
        let flange = tcp * self.tool.inverse();
        let rf = flange.rotation.to_rotation_matrix();
        let wrist = flange.translation.vector - rf.matrix().column(2) * j[5].d;

        // Axis 1.
        let rho = (wrist.x * wrist.x + wrist.y * wrist.y).sqrt();
        if rho < 1e-9 {
            return Err(IkError::ShoulderSingular { pose: pose() });
        }
        let mut theta1 = wrist.y.atan2(wrist.x);
        if cfg.shoulder == Shoulder::Back {
            theta1 += std::f64::consts::PI;
        }
        let q1 = wrap_pi((theta1 - j[0].theta_offset) * j[0].theta_sign);

        // Wrist centre in frame 1: a planar two-link problem in its x-y plane.
        let t1 = dh(&j[0], q1);
        let w1 = t1.inverse_transform_point(&wrist.into());
        // Wrist centre in frame 2 is Rz(theta3) * v with v constant.
        let v = Vector3::new(j[2].a, -j[2].alpha.sin() * j[3].d, 0.0);
        let lv = v.norm();
        let beta = v.y.atan2(v.x);
        let a2 = j[1].a;
        let r2 = w1.x * w1.x + w1.y * w1.y;
        let c = (r2 - a2 * a2 - lv * lv) / (2.0 * a2 * lv);
        if !(-1.0..=1.0).contains(&c) {
            return Err(IkError::Unreachable {
                pose: pose(),
                distance_mm: r2.sqrt() * 1e3,
                min_mm: (a2 - lv).abs() * 1e3,
                max_mm: (a2 + lv) * 1e3,
            });
        }
        let gamma = match cfg.elbow {
            Elbow::Up => c.acos(),
            Elbow::Down => -c.acos(),
        };
        let theta3 = gamma - beta;
        let theta2 = w1.y.atan2(w1.x) - (lv * gamma.sin()).atan2(a2 + lv * gamma.cos());
        let q2 = wrap_pi((theta2 - j[1].theta_offset) * j[1].theta_sign);
        let q3 = wrap_pi((theta3 - j[2].theta_offset) * j[2].theta_sign);

        // Wrist: R36 = Rz(theta4) Ry(-theta5) Rz(theta6) for alpha4 = +90°, alpha5 = -90°.
        let t3 = t1 * dh(&j[1], q2) * dh(&j[2], q3);
        let r36: Matrix3<f64> = t3.rotation.to_rotation_matrix().matrix().transpose() * rf.matrix();
        let s5 = (r36[(0, 2)].powi(2) + r36[(1, 2)].powi(2)).sqrt();
        let (theta4, theta5, theta6) = match cfg.wrist {
            Wrist::Positive => (
                (-r36[(1, 2)]).atan2(-r36[(0, 2)]),
                s5.atan2(r36[(2, 2)]),
                (-r36[(2, 1)]).atan2(r36[(2, 0)]),
            ),
            Wrist::Negative => (
                r36[(1, 2)].atan2(r36[(0, 2)]),
                (-s5).atan2(r36[(2, 2)]),
                r36[(2, 1)].atan2(-r36[(2, 0)]),
            ),
        };
        let q5 = (theta5 - j[4].theta_offset) * j[4].theta_sign;
        if s5 < WRIST_SINGULARITY_RAD {
            return Err(IkError::WristSingular {
                pose: pose(),
                a5_deg: q5.to_degrees(),
                limit_deg: WRIST_SINGULARITY_RAD.to_degrees(),
            });
        }
        let q4 = wrap_pi((theta4 - j[3].theta_offset) * j[3].theta_sign);
        let q6 = wrap_pi((theta6 - j[5].theta_offset) * j[5].theta_sign);
        Ok(Joints::new(q1, q2, q3, q4, wrap_pi(q5), q6))
    }

    /// The configuration joint values `q` (radians) are in: the one whose inverse kinematics
    /// of `q`'s TCP pose gives `q` back (every joint compared modulo 360°, within 1e-6 rad).
    /// `None` for non-finite values or where no configuration gives `q` back (a singularity:
    /// A5 = 0, the wrist centre on axis 1, the arm stretched). Eight inverse kinematics: for a
    /// session start, not for every cycle.
    pub fn configuration_of(&self, q: &Joints) -> Option<Configuration> {
        if !q.iter().all(|v| v.is_finite()) {
            return None;
        }
        let tcp = self.forward(q);
        let mut best: Option<(f64, Configuration)> = None;
        for cfg in Configuration::all() {
            if let Ok(s) = self.inverse(&tcp, cfg) {
                let d = (0..6)
                    .map(|i| wrap_pi(s[i] - q[i]).abs())
                    .fold(0.0, f64::max);
                if best.is_none_or(|(b, _)| d < b) {
                    best = Some((d, cfg));
                }
            }
        }
        best.filter(|(d, _)| *d < 1e-6).map(|(_, c)| c)
    }

    /// Inverse kinematics of a KUKA pose (mm, degrees, base frame).
    pub fn inverse_pose(&self, pose: &KukaPose, cfg: Configuration) -> Result<Joints, IkError> {
        if !pose.is_finite() {
            return Err(IkError::NotFinite(*pose));
        }
        self.inverse(&pose.to_isometry(), cfg)
    }

    /// Geometric Jacobian at the TCP in the base frame: rows vx, vy, vz (m/rad) and
    /// wx, wy, wz (rad/rad); column i is the derivative with respect to axis value A(i+1).
    pub fn jacobian(&self, q: &Joints) -> Matrix6<f64> {
        self.jacobian_of_frames(&self.frames(q))
    }

    /// [`RobotModel::jacobian`] from the DH frames of [`RobotModel::frames`] (for a caller
    /// that needs the frames too: one forward kinematics instead of two).
    pub fn jacobian_of_frames(&self, frames: &[Isometry3<f64>; 6]) -> Matrix6<f64> {
        let tcp = (frames[5] * self.tool).translation.vector;
        let mut jac = Matrix6::zeros();
        let mut z = Vector3::z();
        let mut o = Vector3::zeros();
        for (i, (joint, frame)) in self.joints.iter().zip(frames).enumerate() {
            let s = joint.theta_sign;
            let lin = z.cross(&(tcp - o)) * s;
            let ang = z * s;
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&ang);
            z = frame.rotation * Vector3::z();
            o = frame.translation.vector;
        }
        jac
    }

    /// Rotation of the TCP (tool frame) in the base frame.
    pub fn tool_rotation(&self, q: &Joints) -> Rotation3<f64> {
        self.forward(q).rotation.to_rotation_matrix()
    }
}
