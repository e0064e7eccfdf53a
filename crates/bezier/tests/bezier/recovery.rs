//! Exact recovery of known control points, and refitting the paper's Table 2 curves.
//!
//! Table 2 (Kolegain et al. 2018, reproduced in docs/model.md §3) is copied below as constants; see
//! tests/README.md for the source.

use bezier::{BezierCurve, Parametrisation, fit};

/// Table 2: 5th-order control points of the compensated path, x, y, z in mm, B in degrees.
const PX: [f64; 6] = [1522.50, 1373.446, 1224.392, 1075.338, 926.284, 777.229];
const PY: [f64; 6] = [2005.373, 2005.526, 2005.643, 2005.737, 2005.817, 2005.893];
const PZ: [f64; 6] = [880.257, 850.144, 835.477, 835.048, 848.825, 877.899];
const PB: [f64; 6] = [-9.130, -4.564, -0.092, 4.353, 8.820, 13.374];

fn curve(points: &[f64]) -> BezierCurve {
    BezierCurve::new(points.to_vec()).unwrap()
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

fn uniform(m: usize) -> Vec<f64> {
    (0..m).map(|k| k as f64 / (m - 1) as f64).collect()
}

#[test]
fn known_control_points_are_recovered_at_their_order() {
    // Orders 0..=12, control points of mixed sign and magnitude, sampled at non-uniform u.
    for order in 0..=12usize {
        let points: Vec<f64> = (0..=order)
            .map(|i| 50.0 * ((i as f64 * 1.3).sin() + 0.1 * i as f64))
            .collect();
        let known = curve(&points);
        let m = 3 * (order + 1) + 7;
        let u: Vec<f64> = (0..m)
            .map(|k| {
                let s = k as f64 / (m - 1) as f64;
                s * s * (3.0 - 2.0 * s) // smoothstep: denser near the ends
            })
            .collect();
        let values: Vec<f64> = u.iter().map(|&u| known.eval(u)).collect();
        let f = fit(&u, &values, order).unwrap();
        assert_eq!(f.curve.order(), order);
        let d = max_abs_diff(f.curve.control_points(), &points);
        assert!(d < 1e-9, "order {order}: control points off by {d}");
        assert!(
            f.max_error < 1e-10,
            "order {order}: max error {}",
            f.max_error
        );
        assert!(f.rms_error <= f.max_error);
    }
}

#[test]
fn table2_refit_at_the_sample_parameters_reproduces_all_rows() {
    // Sample each Table 2 curve at 100 uniform u and refit at order 5 on the same u.
    let u = uniform(100);
    for (name, row) in [("Px", PX), ("Py", PY), ("Pz", PZ), ("PB", PB)] {
        let values: Vec<f64> = u.iter().map(|&u| curve(&row).eval(u)).collect();
        let f = fit(&u, &values, 5).unwrap();
        let d = max_abs_diff(f.curve.control_points(), &row);
        assert!(d < 1e-6, "{name}: control points off by {d}");
        assert!(f.max_error < 1e-9, "{name}: max error {}", f.max_error);
    }
}

#[test]
fn table2_refit_by_x_from_the_px_curve() {
    // x from the Px curve at 100 points, u by x (paper Eq. 8), y, z, B sampled at that u and
    // refitted at order 5: the control points come back.
    let px = curve(&PX);
    let xs: Vec<f64> = uniform(100).iter().map(|&s| px.eval(s)).collect();
    let (param, u) = Parametrisation::by_x(&xs).unwrap();
    assert_eq!(
        param,
        Parametrisation::x_span(1522.5, 777.229).unwrap(),
        "the weld runs in -x"
    );
    assert_eq!((u[0], u[99]), (0.0, 1.0));
    for (name, row) in [("Py", PY), ("Pz", PZ), ("PB", PB)] {
        let c = curve(&row);
        let values: Vec<f64> = u.iter().map(|&u| c.eval(u)).collect();
        let f = fit(&u, &values, 5).unwrap();
        let d = max_abs_diff(f.curve.control_points(), &row);
        assert!(d < 1e-6, "{name}: control points off by {d}");
    }

    // x itself is linear in its own u, so the refitted Px row is the straight line between the
    // ends, which Table 2's row (rounded to 0.001 mm) matches to that rounding only.
    let f = fit(&u, &xs, 5).unwrap();
    let line: Vec<f64> = (0..=5)
        .map(|i| PX[0] + (PX[5] - PX[0]) * i as f64 / 5.0)
        .collect();
    let d_line = max_abs_diff(f.curve.control_points(), &line);
    assert!(
        d_line < 1e-9,
        "Px refit vs the line through its ends: {d_line}"
    );
    let d_table = max_abs_diff(f.curve.control_points(), &PX);
    assert!(d_table < 1e-3, "Px refit vs Table 2: {d_table}");
}

#[test]
fn table2_y_z_b_sampled_on_the_curve_parameter_and_fitted_by_x() {
    // The planner's real situation: the data are the curves at their own parameter s, while
    // the fit uses u by x. Because Table 2's Px is not exactly linear (its last point is
    // 0.001 mm off the line), u differs from s by up to 7.2e-7 and the control points move by
    // up to 1.5e-4 mm (Pz, measured); the fit still holds the data to 5e-7 mm, far inside the
    // paper's ξ = 0.01 mm.
    let s = uniform(100);
    let px = curve(&PX);
    let xs: Vec<f64> = s.iter().map(|&s| px.eval(s)).collect();
    let (_, u) = Parametrisation::by_x(&xs).unwrap();
    let du = max_abs_diff(&u, &s);
    assert!(du < 1e-6, "u by x vs the curve parameter: {du}");
    for (name, row) in [("Py", PY), ("Pz", PZ), ("PB", PB)] {
        let c = curve(&row);
        let values: Vec<f64> = s.iter().map(|&s| c.eval(s)).collect();
        let f = fit(&u, &values, 5).unwrap();
        let d = max_abs_diff(f.curve.control_points(), &row);
        assert!(d < 5e-4, "{name}: control points off by {d}");
        assert!(f.max_error < 2e-6, "{name}: max error {}", f.max_error);
    }
}
