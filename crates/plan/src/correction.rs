//! The controller's correction convention: how a correction (X, Y, Z, A, B, C) is applied to
//! the program's pose. One function, [`apply_correction`], shared by the server's planner and the
//! simulated controller (docs/conventions.md, "The correction convention").
//!
//! The convention is that of KUKA RSI's POSCORR object with `RefCorrSys` = Base in absolute
//! mode: the correction is a frame in the base coordinate system, its origin at the TCP:
//!
//! - corrected position = program position + (X, Y, Z) (mm, base axes);
//! - corrected orientation = R_corr · R_program, with R_corr = Rz(A)·Ry(B)·Rx(C) (degrees, the
//!   KUKA angle convention), i.e. the correction rotates the tool about axes parallel to the
//!   base axes through the TCP, applied on the left (in the base frame).
//!
//! The position of the TCP does not depend on the rotation part, so the engine can remove the
//! applied correction from a reported position by subtracting (X, Y, Z).

use deflection::KukaPose;
use deflection::pose::{abc_to_rotation, rotation_to_abc};
use nalgebra::{UnitQuaternion, Vector3};

/// R_corr = Rz(A)·Ry(B)·Rx(C) of a correction (indices 3, 4, 5 in degrees).
#[inline]
pub fn correction_rotation(correction: &[f64; 6]) -> UnitQuaternion<f64> {
    abc_to_rotation(
        correction[3].to_radians(),
        correction[4].to_radians(),
        correction[5].to_radians(),
    )
}

/// The corrected pose: `program` (base frame, mm, degrees) with `correction` (X, Y, Z in mm,
/// A, B, C in degrees) applied in the controller's convention (module documentation). The
/// result's angles are the KUKA angles of the corrected rotation (B in [-90°, 90°], A and C in
/// (-180°, 180°]). No allocation.
#[inline]
pub fn apply_correction(program: &KukaPose, correction: &[f64; 6]) -> KukaPose {
    let r_prog = abc_to_rotation(
        program.a.to_radians(),
        program.b.to_radians(),
        program.c.to_radians(),
    );
    let r = correction_rotation(correction) * r_prog;
    let [a, b, c] = rotation_to_abc(&r.to_rotation_matrix());
    KukaPose::new(
        program.x + correction[0],
        program.y + correction[1],
        program.z + correction[2],
        a.to_degrees(),
        b.to_degrees(),
        c.to_degrees(),
    )
}

/// The correction that takes `program` to `corrected` in the controller's convention: the
/// inverse of [`apply_correction`] (A, B, C of R_corrected · R_programᵀ).
pub fn correction_between(program: &KukaPose, corrected: &KukaPose) -> [f64; 6] {
    let rp = program.to_isometry().rotation;
    let rc = corrected.to_isometry().rotation;
    let [a, b, c] = rotation_to_abc(&(rc * rp.inverse()).to_rotation_matrix());
    [
        corrected.x - program.x,
        corrected.y - program.y,
        corrected.z - program.z,
        a.to_degrees(),
        b.to_degrees(),
        c.to_degrees(),
    ]
}

/// The A, B, C (degrees) of the correction rotation exp(ω×) for a rotation vector ω (base
/// frame, radians): what the orientation compensation of Eq. 6 is in the controller's
/// convention.
pub fn abc_of_rotation_vector(omega: &Vector3<f64>) -> [f64; 3] {
    let r = UnitQuaternion::from_scaled_axis(*omega);
    rotation_to_abc(&r.to_rotation_matrix()).map(f64::to_degrees)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn apply_and_between_are_inverse_and_the_rotation_is_on_the_left() {
        let program = KukaPose::new(1100.0, 2000.0, 850.0, 10.0, -9.0, 175.0);
        let corr = [1.0, -2.0, 3.0, 0.4, -0.3, 0.2];
        let c = apply_correction(&program, &corr);
        let back = correction_between(&program, &c);
        for i in 0..6 {
            assert!(
                (back[i] - corr[i]).abs() < 1e-10,
                "{i}: {} vs {}",
                back[i],
                corr[i]
            );
        }
        // Left side: R_c = R_corr R_p, checked with matrices built independently here.
        let rot = |a: f64, b: f64, cc: f64| {
            let (a, b, cc) = (a.to_radians(), b.to_radians(), cc.to_radians());
            nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), a)
                * nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), b)
                * nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), cc)
        };
        let want = rot(corr[3], corr[4], corr[5]) * rot(program.a, program.b, program.c);
        let got = rot(c.a, c.b, c.c);
        assert!((want.matrix() - got.matrix()).norm() < 1e-12);
        // A pure B correction of a pose with A = 0 adds to B (the paper's case).
        let paper = KukaPose::new(0.0, 0.0, 0.0, 0.0, -9.13, 180.0);
        let c = apply_correction(&paper, &[0.0, 0.0, 0.0, 0.0, 0.25, 0.0]);
        assert!((c.b - (-9.13 + 0.25)).abs() < 1e-12 && c.a.abs() < 1e-12);
        assert!((c.c.abs() - 180.0).abs() < 1e-12);
    }

    #[test]
    fn small_rotation_vectors_have_abc_close_to_their_z_y_x_components() {
        let w = Vector3::new(0.003, -0.002, 0.001);
        let [a, b, c] = abc_of_rotation_vector(&w);
        // Second order: |ω|² ≈ 1.4e-5 rad² ≈ 8e-4°.
        assert!((a - w.z.to_degrees()).abs() < 1e-3);
        assert!((b - w.y.to_degrees()).abs() < 1e-3);
        assert!((c - w.x.to_degrees()).abs() < 1e-3);
    }
}
