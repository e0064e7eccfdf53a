//! Poses as the KUKA controller shows them (x, y, z in mm; A, B, C in degrees) and the
//! conversions to rigid transforms in metres.
//!
//! KUKA ABC: R = Rz(A)·Ry(B)·Rx(C).

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// A Cartesian pose in the KUKA convention: position in mm, orientation as ABC in degrees,
/// R = Rz(A)·Ry(B)·Rx(C). Which frame it is in (base, tool) is said where it is used.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct KukaPose {
    /// x, mm.
    pub x: f64,
    /// y, mm.
    pub y: f64,
    /// z, mm.
    pub z: f64,
    /// A (rotation about z), degrees.
    pub a: f64,
    /// B (rotation about y), degrees.
    pub b: f64,
    /// C (rotation about x), degrees.
    pub c: f64,
}

impl KukaPose {
    /// Builds a pose from mm and degrees.
    pub const fn new(x: f64, y: f64, z: f64, a: f64, b: f64, c: f64) -> Self {
        Self { x, y, z, a, b, c }
    }

    /// The six values in the order x, y, z (mm), A, B, C (degrees).
    pub fn to_array(&self) -> [f64; 6] {
        [self.x, self.y, self.z, self.a, self.b, self.c]
    }

    /// Builds a pose from x, y, z (mm), A, B, C (degrees).
    pub fn from_array(v: [f64; 6]) -> Self {
        Self::new(v[0], v[1], v[2], v[3], v[4], v[5])
    }

    /// Whether all six values are finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }

    /// The rigid transform, translation in metres.
    pub fn to_isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.x * 1e-3, self.y * 1e-3, self.z * 1e-3),
            abc_to_rotation(
                self.a.to_radians(),
                self.b.to_radians(),
                self.c.to_radians(),
            ),
        )
    }

    /// The pose of a rigid transform (translation in metres), ABC from [`rotation_to_abc`].
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let t = iso.translation.vector * 1e3;
        let [a, b, c] = rotation_to_abc(&iso.rotation.to_rotation_matrix());
        Self::new(
            t.x,
            t.y,
            t.z,
            a.to_degrees(),
            b.to_degrees(),
            c.to_degrees(),
        )
    }
}

/// Rotation R = Rz(a)·Ry(b)·Rx(c), angles in radians.
pub fn abc_to_rotation(a: f64, b: f64, c: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), b)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), c)
}

/// KUKA ABC angles (radians) of a rotation, R = Rz(A)·Ry(B)·Rx(C), with B in [-90°, 90°].
///
/// At the gimbal lock (B = ±90°, e.g. the KR500 home pose) only A∓C is defined; C is set to 0
/// as the KUKA controller displays it.
pub fn rotation_to_abc(r: &Rotation3<f64>) -> [f64; 3] {
    let m = r.matrix();
    let cb = (m[(0, 0)] * m[(0, 0)] + m[(1, 0)] * m[(1, 0)]).sqrt();
    let b = (-m[(2, 0)]).atan2(cb);
    if cb < 1e-10 {
        let a = (-m[(0, 1)]).atan2(m[(1, 1)]);
        [a, b, 0.0]
    } else {
        let a = m[(1, 0)].atan2(m[(0, 0)]);
        let c = m[(2, 1)].atan2(m[(2, 2)]);
        [a, b, c]
    }
}

/// The matrix L_b of the paper's appendix (Eq. 13): maps the angular velocity in the base
/// frame (rad/s) to the rates of the KUKA angles (A', B', C') (rad/s), at angles `a`, `b`
/// (radians). Singular at B = ±90°.
pub fn l_b(a: f64, b: f64) -> Matrix3<f64> {
    let (sa, ca) = a.sin_cos();
    let (tb, cb) = (b.tan(), b.cos());
    Matrix3::new(ca * tb, sa * tb, 1.0, -sa, ca, 0.0, ca / cb, sa / cb, 0.0)
}

/// L_a = blockdiag(I3, L_b(a, b)) (Eq. 13), angles in radians.
pub fn l_a(a: f64, b: f64) -> nalgebra::Matrix6<f64> {
    let mut m = nalgebra::Matrix6::identity();
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&l_b(a, b));
    m
}

/// Wraps an angle in degrees into (-180°, 180°], with 0 (not -0) for a multiple of 360°.
pub fn wrap_deg(x: f64) -> f64 {
    let mut y = x % 360.0;
    if y <= -180.0 {
        y += 360.0;
    } else if y > 180.0 {
        y -= 360.0;
    }
    if y == 0.0 { 0.0 } else { y }
}

/// Wraps an angle in radians into (-π, π].
pub fn wrap_pi(x: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut y = x % two_pi;
    if y <= -std::f64::consts::PI {
        y += two_pi;
    } else if y > std::f64::consts::PI {
        y -= two_pi;
    }
    y
}
