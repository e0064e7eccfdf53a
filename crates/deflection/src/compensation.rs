//! The joint-stiffness deflection model, Eq. 6 of the paper:
//!
//! dX = L_a · J · K⁻¹ · (Jᵀ·W + H(q, 0))
//!
//! with W the wrench the robot exerts **on the workpiece**, at the TCP, in the **base** frame.
//! With that sign, dX is the **compensation**: the offset added to the CAD path (Eq. 12,
//! P_BP = P_CAD + dP). The physical **deflection** of the TCP under load is its negative.

use nalgebra::{Matrix3, Rotation3, Vector3, Vector6};

use crate::kinematics::{Configuration, IkError, Joints};
use crate::model::RobotModel;
use crate::pose::{KukaPose, l_a, rotation_to_abc};

/// A force and a torque, both acting at the TCP: force in N, torque in N·m. Which frame the
/// components are in is carried alongside (see [`ProcessWrench`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Wrench {
    /// Force, N.
    pub force: Vector3<f64>,
    /// Torque about the TCP, N·m.
    pub torque: Vector3<f64>,
}

impl Wrench {
    /// A wrench from force (N) and torque (N·m) components.
    pub fn new(force: [f64; 3], torque: [f64; 3]) -> Self {
        Self {
            force: Vector3::from(force),
            torque: Vector3::from(torque),
        }
    }

    /// The stacked 6-vector [F; M].
    pub fn to_vector(&self) -> Vector6<f64> {
        Vector6::new(
            self.force.x,
            self.force.y,
            self.force.z,
            self.torque.x,
            self.torque.y,
            self.torque.z,
        )
    }

    /// The same wrench with components expressed in another frame, `r` rotating the current
    /// frame's components into the new one (same reference point).
    pub fn rotated(&self, r: &Rotation3<f64>) -> Self {
        Self {
            force: r * self.force,
            torque: r * self.torque,
        }
    }
}

impl std::ops::Add for Wrench {
    type Output = Wrench;
    fn add(self, o: Wrench) -> Wrench {
        Wrench {
            force: self.force + o.force,
            torque: self.torque + o.torque,
        }
    }
}

impl std::ops::Mul<f64> for Wrench {
    type Output = Wrench;
    fn mul(self, k: f64) -> Wrench {
        Wrench {
            force: self.force * k,
            torque: self.torque * k,
        }
    }
}

/// The frame a process wrench's components are given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WrenchFrame {
    /// The tool (TCP) frame: z into the workpiece (on the paper's seam x points against
    /// travel); rotates with the tool.
    #[default]
    Tool,
    /// The robot base frame.
    Base,
    /// The seam frame at the TCP (see [`seam_frame`]): t along travel (the path tangent made
    /// normal to the tool axis), l = n × t across the seam, n along the tool axis into the
    /// workpiece (tool z). Components in the order (t, l, n). It follows the travel direction
    /// while the tool may keep its orientation about its own axis.
    Seam,
}

/// Why a seam-frame wrench cannot be turned into base components at a pose.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SeamFrameError {
    /// The wrench is given in the seam frame but no travel direction was given.
    #[error("the wrench is given in the seam frame, which needs the travel direction at the pose")]
    NoTravel,
    /// The travel direction is not finite or (nearly) parallel to the tool axis.
    #[error(
        "the travel direction ({:.4}, {:.4}, {:.4}) is not finite or runs along the tool axis: the seam frame is undefined",
        .travel[0], .travel[1], .travel[2]
    )]
    Degenerate {
        /// The travel direction given (base frame).
        travel: [f64; 3],
    },
}

/// The seam frame at a TCP (base frame), as a rotation whose columns are t, l, n:
///
/// - n = the tool's z axis (into the workpiece), the third column of `tool_rotation`;
/// - t = `travel` with its component along n removed, normalised (the direction of travel in
///   the plane normal to the tool axis);
/// - l = n × t (across the seam).
///
/// `travel` is any vector along the direction of travel (base frame; its length does not
/// matter). `None` when it is not finite or lies within 1e-6 rad of the tool axis.
pub fn seam_frame(tool_rotation: &Rotation3<f64>, travel: &Vector3<f64>) -> Option<Rotation3<f64>> {
    let n = tool_rotation.matrix().column(2).into_owned();
    let norm = travel.norm();
    if !(norm.is_finite() && norm > 0.0) {
        return None;
    }
    let along = travel / norm;
    let t = along - n * along.dot(&n);
    let tn = t.norm();
    if tn.is_nan() || tn <= 1e-6 {
        return None;
    }
    let t = t / tn;
    let l = n.cross(&t);
    Some(Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
        t, l, n,
    ])))
}

/// The process wrench: what the robot exerts on the workpiece at the TCP, with the frame of
/// its components.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ProcessWrench {
    /// The wrench (N, N·m).
    pub wrench: Wrench,
    /// The frame its components are in.
    pub frame: WrenchFrame,
}

impl ProcessWrench {
    /// The paper's FSW wrench in the tool frame: F = (-420, -150, 8000) N, M = (0, 0, -75) N·m.
    pub fn paper() -> Self {
        Self {
            wrench: Wrench::new([-420.0, -150.0, 8000.0], [0.0, 0.0, -75.0]),
            frame: WrenchFrame::Tool,
        }
    }

    /// The paper's wrench with its components in the seam frame (t, l, n): on the paper's seam
    /// the tool's x axis points against travel (the weld runs in -x with A = 0, C = 180°), so
    /// tool x = -t, tool y = -l, tool z = n, and the paper's tool-frame F = (-420, -150, 8000) N,
    /// M = (0, 0, -75) N·m is F = (420, 150, 8000) N, M = (0, 0, -75) N·m in (t, l, n): the
    /// robot pushes the workpiece 420 N forward along travel (the advance force), 150 N across,
    /// 8000 N into it, and the torque about the tool axis is -75 N·m.
    pub fn paper_seam() -> Self {
        Self {
            wrench: Wrench::new([420.0, 150.0, 8000.0], [0.0, 0.0, -75.0]),
            frame: WrenchFrame::Seam,
        }
    }

    /// The wrench in base-frame components, for a tool whose rotation in the base is
    /// `tool_rotation`, travelling along `travel` (base frame, any length; needed for the seam
    /// frame only, see [`seam_frame`]).
    pub fn in_base(
        &self,
        tool_rotation: &Rotation3<f64>,
        travel: Option<&Vector3<f64>>,
    ) -> Result<Wrench, SeamFrameError> {
        match self.frame {
            WrenchFrame::Base => Ok(self.wrench),
            WrenchFrame::Tool => Ok(self.wrench.rotated(tool_rotation)),
            WrenchFrame::Seam => {
                let travel = travel.ok_or(SeamFrameError::NoTravel)?;
                let r = seam_frame(tool_rotation, travel).ok_or(SeamFrameError::Degenerate {
                    travel: [travel.x, travel.y, travel.z],
                })?;
                Ok(self.wrench.rotated(&r))
            }
        }
    }
}

/// A small Cartesian offset: dx, dy, dz in mm, dA, dB, dC (changes of the KUKA angles) in
/// degrees, base frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct PoseOffset {
    /// mm.
    pub dx: f64,
    /// mm.
    pub dy: f64,
    /// mm.
    pub dz: f64,
    /// degrees.
    pub da: f64,
    /// degrees.
    pub db: f64,
    /// degrees.
    pub dc: f64,
}

impl PoseOffset {
    /// From the model's SI vector (m, rad) to mm and degrees.
    fn from_si(v: &Vector6<f64>) -> Self {
        Self {
            dx: v[0] * 1e3,
            dy: v[1] * 1e3,
            dz: v[2] * 1e3,
            da: v[3].to_degrees(),
            db: v[4].to_degrees(),
            dc: v[5].to_degrees(),
        }
    }

    /// The six values dx, dy, dz (mm), dA, dB, dC (degrees).
    pub fn to_array(&self) -> [f64; 6] {
        [self.dx, self.dy, self.dz, self.da, self.db, self.dc]
    }

    /// The negated offset.
    pub fn negated(&self) -> Self {
        let a = self.to_array().map(|v| -v);
        Self {
            dx: a[0],
            dy: a[1],
            dz: a[2],
            da: a[3],
            db: a[4],
            dc: a[5],
        }
    }
}

/// The compensation dX of Eq. 6: the offset to ADD to the CAD path so that the loaded robot
/// ends up on it (mm, degrees, base frame).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Compensation(pub PoseOffset);

/// The physical deflection of the TCP under load: where the loaded robot goes relative to the
/// commanded pose (mm, degrees, base frame). The negative of the [`Compensation`].
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Deflection(pub PoseOffset);

impl Compensation {
    /// The physical deflection this compensation cancels.
    pub fn deflection(&self) -> Deflection {
        Deflection(self.0.negated())
    }
}

impl Deflection {
    /// The compensation that cancels this deflection.
    pub fn compensation(&self) -> Compensation {
        Compensation(self.0.negated())
    }
}

/// The result of the model at one pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseAnalysis {
    /// Joint values of the pose, radians.
    pub joints: Joints,
    /// Joint-side torque Γ = Jᵀ·W + H(q, 0), N·m.
    pub joint_torque: Vector6<f64>,
    /// The compensation dX of Eq. 6.
    pub compensation: Compensation,
    /// The rotational part of the compensation before L_b: the small rotation ω = J_ω·K⁻¹·Γ
    /// (base frame, radians, a rotation vector) that, applied on the left of the CAD
    /// orientation (R = exp(ω×)·R_CAD), cancels the tool's tilt under load to first order.
    /// [`Compensation`]'s dA, dB, dC are L_b·ω, the same rotation as rates of the KUKA angles.
    pub compensation_rotation: Vector3<f64>,
}

/// Why the model cannot be evaluated at a pose.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnalysisError {
    /// No inverse kinematics in the configuration.
    #[error(transparent)]
    Ik(#[from] IkError),
    /// The process wrench cannot be put in base components (seam frame without a travel
    /// direction, or travel along the tool axis).
    #[error(transparent)]
    SeamFrame(#[from] SeamFrameError),
}

impl PoseAnalysis {
    /// The physical deflection (negative of the compensation).
    pub fn deflection(&self) -> Deflection {
        self.compensation.deflection()
    }
}

impl RobotModel {
    /// The gravity term H(q, 0) (N·m): the joint torque that holds the links against gravity.
    /// Zero when the model's gravity term is disabled or has no link masses.
    pub fn gravity_torque(&self, q: &Joints) -> Vector6<f64> {
        let mut h = Vector6::zeros();
        if !self.gravity.enabled || self.gravity.links.is_empty() {
            return h;
        }
        let frames = self.frames(q);
        for link in &self.gravity.links {
            let com = frames[link.joint] * nalgebra::Point3::from(link.com);
            // The support force the joints must provide: -m·g.
            let f = -self.gravity.acceleration * link.mass;
            let mut z = Vector3::z();
            let mut o = Vector3::zeros();
            for i in 0..=link.joint {
                let s = self.joints[i].theta_sign;
                h[i] += s * z.cross(&(com.coords - o)).dot(&f);
                z = frames[i].rotation * Vector3::z();
                o = frames[i].translation.vector;
            }
        }
        h
    }

    /// Joint torque Γ = Jᵀ·W + H(q, 0) (N·m) for a base-frame wrench `w` the robot exerts on
    /// the workpiece at the TCP.
    pub fn joint_torque(&self, q: &Joints, w: &Wrench) -> Vector6<f64> {
        self.jacobian(q).transpose() * w.to_vector() + self.gravity_torque(q)
    }

    /// Eq. 6 at joint values `q` for a base-frame wrench `w` (what the robot exerts on the
    /// workpiece at the TCP): the compensation in mm and degrees, base frame.
    pub fn compensation(&self, q: &Joints, w: &Wrench) -> Compensation {
        let jac = self.jacobian(q);
        let tau = jac.transpose() * w.to_vector() + self.gravity_torque(q);
        let dq = tau.component_div(&self.stiffness());
        let r = self.tool_rotation(q);
        let [a, b, _] = rotation_to_abc(&r);
        Compensation(PoseOffset::from_si(&(l_a(a, b) * jac * dq)))
    }

    /// The whole model at a TCP pose (mm, degrees, base frame): inverse kinematics in `cfg`,
    /// the process wrench turned into the base frame, joint torque and compensation. A wrench
    /// in the seam frame needs the travel direction: use [`RobotModel::analyse_along`].
    pub fn analyse(
        &self,
        pose: &KukaPose,
        wrench: &ProcessWrench,
        cfg: Configuration,
    ) -> Result<PoseAnalysis, AnalysisError> {
        self.analyse_along(pose, None, wrench, cfg)
    }

    /// [`RobotModel::analyse`] with the direction of travel at the pose (base frame, any
    /// length), which a wrench in the seam frame needs (tool and base frames ignore it).
    pub fn analyse_along(
        &self,
        pose: &KukaPose,
        travel: Option<&Vector3<f64>>,
        wrench: &ProcessWrench,
        cfg: Configuration,
    ) -> Result<PoseAnalysis, AnalysisError> {
        let tcp = pose.to_isometry();
        let q = self.inverse(&tcp, cfg)?;
        let w = wrench.in_base(&tcp.rotation.to_rotation_matrix(), travel)?;
        let jac = self.jacobian(&q);
        let tau = jac.transpose() * w.to_vector() + self.gravity_torque(&q);
        let dq = tau.component_div(&self.stiffness());
        let twist = jac * dq;
        let comp = l_a(pose.a.to_radians(), pose.b.to_radians()) * twist;
        Ok(PoseAnalysis {
            joints: q,
            joint_torque: tau,
            compensation: Compensation(PoseOffset::from_si(&comp)),
            compensation_rotation: Vector3::new(twist[3], twist[4], twist[5]),
        })
    }
}
