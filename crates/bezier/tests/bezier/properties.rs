//! Property tests of the identities of the Bernstein basis and of Bézier curves.

use approx::assert_relative_eq;
use bezier::{BezierCurve, MAX_CONTROL_POINTS, MAX_ORDER, bernstein, bernstein_row, fit};
use proptest::prelude::*;

/// Control points of order 0..=max_order, values in ±1000 (mm-like).
fn control_points(max_order: usize) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(-1000.0..1000.0f64, 1..=max_order + 1)
}

/// The Bernstein sum Σ P_i B_i^n(u), independently of de Casteljau.
fn bernstein_sum(points: &[f64], u: f64) -> f64 {
    let n = points.len() - 1;
    points
        .iter()
        .enumerate()
        .map(|(i, p)| p * bernstein(n, i, u))
        .sum()
}

/// Scale of a curve's values: Σ |P_i| bounds |P(u)| on [0, 1].
fn scale(points: &[f64]) -> f64 {
    points.iter().map(|p| p.abs()).sum::<f64>().max(1.0)
}

proptest! {
    #[test]
    fn basis_is_a_non_negative_partition_of_unity(n in 0..=MAX_ORDER, u in 0.0..=1.0f64) {
        let mut row = [0.0; MAX_CONTROL_POINTS];
        let row = &mut row[..=n];
        bernstein_row(u, row);
        prop_assert!(row.iter().all(|&b| b >= 0.0));
        prop_assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-13);
        for (i, &b) in row.iter().enumerate() {
            // The single polynomial agrees with the row (same recurrence, other order of sums).
            prop_assert!((bernstein(n, i, u) - b).abs() <= 1e-14 + 1e-13 * b);
        }
    }

    #[test]
    fn basis_is_symmetric(n in 0..=MAX_ORDER, i in 0..=MAX_ORDER, u in 0.0..=1.0f64) {
        let i = i.min(n);
        let a = bernstein(n, i, u);
        let b = bernstein(n, n - i, 1.0 - u);
        prop_assert!((a - b).abs() <= 1e-14 + 1e-12 * a, "{} vs {}", a, b);
    }

    #[test]
    fn partition_of_unity_holds_outside_the_unit_interval(n in 0..=10usize, u in -2.0..3.0f64) {
        let mut row = vec![0.0; n + 1];
        bernstein_row(u, &mut row);
        // Cancellation grows like (|u| + |1 - u|)^n.
        let growth = (u.abs() + (1.0 - u).abs()).powi(n as i32);
        prop_assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-14 * growth.max(1.0) * 10.0);
    }

    #[test]
    fn de_casteljau_equals_the_bernstein_sum(points in control_points(MAX_ORDER), u in 0.0..=1.0f64) {
        let c = BezierCurve::new(points.clone()).unwrap();
        let direct = bernstein_sum(&points, u);
        prop_assert!((c.eval(u) - direct).abs() <= 1e-12 * scale(&points));
    }

    #[test]
    fn endpoints_interpolate_exactly(points in control_points(MAX_ORDER)) {
        let c = BezierCurve::new(points.clone()).unwrap();
        prop_assert_eq!(c.eval(0.0), points[0]);
        prop_assert_eq!(c.eval(1.0), points[points.len() - 1]);
        prop_assert_eq!(c.eval_with_derivative(0.0).0, points[0]);
        prop_assert_eq!(c.eval_with_derivative(1.0).0, points[points.len() - 1]);
    }

    #[test]
    fn derivative_matches_central_differences(points in control_points(10), u in 0.0..=1.0f64) {
        let c = BezierCurve::new(points.clone()).unwrap();
        let h = 1e-5;
        let fd = (c.eval(u + h) - c.eval(u - h)) / (2.0 * h);
        let d = c.derivative().eval(u);
        // Truncation h²/6 |P'''| <= h² n³ 8 Σ|P_i| / 6, rounding ε Σ|P_i| / h.
        let n = (points.len() - 1) as f64;
        let bound = scale(&points) * (h * h * n.powi(3) * 8.0 / 6.0 * 4.0 + 1e-9);
        prop_assert!((fd - d).abs() <= bound, "fd {} vs {} (bound {})", fd, d, bound);
    }

    #[test]
    fn derivative_forms_agree(points in control_points(MAX_ORDER), u in 0.0..=1.0f64, k in 0..=4usize) {
        let c = BezierCurve::new(points.clone()).unwrap();
        let mut hodograph = c.clone();
        for _ in 0..k {
            hodograph = hodograph.derivative();
        }
        let by_hodograph = if k > c.order() { 0.0 } else { hodograph.eval(u) };
        let direct = c.eval_derivative(u, k);
        let n = c.order() as f64;
        let tol = 1e-12 * scale(&points) * (2.0 * n + 1.0).powi(k as i32);
        prop_assert!((by_hodograph - direct).abs() <= tol, "k {}: {} vs {}", k, by_hodograph, direct);
        if k == 1 {
            let (v, d) = c.eval_with_derivative(u);
            prop_assert!((v - c.eval(u)).abs() <= 1e-12 * scale(&points));
            prop_assert!((d - direct).abs() <= tol);
        }
    }

    #[test]
    fn degree_elevation_keeps_the_curve(points in control_points(MAX_ORDER - 1), u in 0.0..=1.0f64) {
        let c = BezierCurve::new(points.clone()).unwrap();
        let e = c.elevate().unwrap();
        prop_assert_eq!(e.order(), c.order() + 1);
        prop_assert_eq!(e.control_points()[0], points[0]);
        prop_assert_eq!(e.control_points()[e.order()], points[c.order()]);
        prop_assert!((e.eval(u) - c.eval(u)).abs() <= 1e-12 * scale(&points));
    }

    #[test]
    fn fit_of_an_elevated_curve_finds_the_same_polynomial(points in control_points(8), extra in 1..=3usize) {
        // Sampled from an order-n curve and fitted at order n + extra: the fit is the elevated
        // curve (the same polynomial), with zero error to rounding.
        let c = BezierCurve::new(points.clone()).unwrap();
        let mut elevated = c.clone();
        for _ in 0..extra {
            elevated = elevated.elevate().unwrap();
        }
        let u: Vec<f64> = (0..40).map(|k| k as f64 / 39.0).collect();
        let values: Vec<f64> = u.iter().map(|&u| c.eval(u)).collect();
        let f = fit(&u, &values, c.order() + extra).unwrap();
        for (a, b) in f.curve.control_points().iter().zip(elevated.control_points()) {
            assert_relative_eq!(*a, *b, epsilon = 1e-8 * scale(&points));
        }
        prop_assert!(f.max_error <= 1e-9 * scale(&points));
    }

    #[test]
    fn serde_round_trip_is_exact(points in control_points(MAX_ORDER)) {
        let c = BezierCurve::new(points).unwrap();
        let json = serde_json::to_string(&c).unwrap();
        let back: BezierCurve = serde_json::from_str(&json).unwrap();
        prop_assert_eq!(back, c);
    }
}
