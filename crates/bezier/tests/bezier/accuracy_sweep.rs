//! The accuracy sweep (in the style of kurbo's fit tests): for tolerances from 1 mm down to
//! 1e-6 mm, `fit_to_tolerance` either meets the tolerance at the lowest order that can, or
//! reports `ToleranceNotMet` at the maximum order; the chosen order never falls as the tolerance
//! shrinks. Run with `--nocapture` to see the table.

use bezier::{BezierCurve, FitError, FitOptions, Parametrisation, fit, fit_to_tolerance};

const TOLERANCES_MM: [f64; 7] = [1.0, 0.1, 0.01, 1e-3, 1e-4, 1e-5, 1e-6];

/// Table 2's x and z rows (mm), see tests/README.md.
const PX: [f64; 6] = [1522.50, 1373.446, 1224.392, 1075.338, 926.284, 777.229];
const PZ: [f64; 6] = [880.257, 850.144, 835.477, 835.048, 848.825, 877.899];

struct Signal {
    name: &'static str,
    xs: Vec<f64>,
    values: Vec<f64>,
}

/// 100 samples of Table 2's z curve, x from its Px curve, plus a small non-polynomial term
/// (a 0.02 mm sine ripple): like the compensated seam, but no polynomial fits it exactly.
fn seam_z() -> Signal {
    let px = BezierCurve::new(PX.to_vec()).unwrap();
    let pz = BezierCurve::new(PZ.to_vec()).unwrap();
    let s: Vec<f64> = (0..100).map(|k| k as f64 / 99.0).collect();
    Signal {
        name: "seam z + 0.02 mm ripple",
        xs: s.iter().map(|&s| px.eval(s)).collect(),
        values: s
            .iter()
            .map(|&s| pz.eval(s) + 0.02 * (3.0 * std::f64::consts::PI * s).sin())
            .collect(),
    }
}

/// A circular arc in the x-z plane (radius 1565 mm, chord 745 mm, sag 45 mm, as the paper's
/// seam), 100 points equidistant along the arc, travelled in -x: z(x) = zc - sqrt(R² - (x-xc)²).
fn circular_arc() -> Signal {
    let (r, xc, zc) = (1565.0_f64, 1149.86, 835.0 + 1565.0);
    let half_angle = (372.64_f64 / r).asin();
    let (xs, values) = (0..100)
        .map(|k| {
            let phi = half_angle * (1.0 - 2.0 * k as f64 / 99.0);
            (xc + r * phi.sin(), zc - r * phi.cos())
        })
        .unzip();
    Signal {
        name: "circular arc R 1565 mm",
        xs,
        values,
    }
}

/// The seam z plus a narrow 0.05 mm bump (a tack or a clamp mark): smooth but needing a high
/// order, so that the finest tolerances are not met by order 20.
fn seam_with_bump() -> Signal {
    let mut s = seam_z();
    let (x0, x1) = (s.xs[0], s.xs[99]);
    for (v, &x) in s.values.iter_mut().zip(&s.xs) {
        let u = (x - x0) / (x1 - x0);
        *v += 0.05 * (-((u - 0.4) / 0.08).powi(2)).exp();
    }
    s.name = "seam z + 0.05 mm bump";
    s
}

/// What one tolerance gave: `Some(order)` when met, `None` for ToleranceNotMet.
fn sweep(signal: &Signal, options: FitOptions) -> Vec<Option<usize>> {
    let (_, u) = Parametrisation::by_x(&signal.xs).unwrap();
    let mut outcome = Vec::new();
    for tol in TOLERANCES_MM {
        let opts = FitOptions {
            tolerance: tol,
            ..options
        };
        match fit_to_tolerance(&u, &signal.values, &opts) {
            Ok(f) => {
                let order = f.curve.order();
                eprintln!(
                    "{:26} tol {tol:7.0e} mm: order {order:2}, max error {:.3e} mm, rms {:.3e} mm",
                    signal.name, f.max_error, f.rms_error
                );
                assert!(
                    f.max_error <= tol,
                    "{}: {} > {tol}",
                    signal.name,
                    f.max_error
                );
                assert!(order >= opts.min_order && order <= opts.max_order);
                // The lowest order that meets the tolerance: the one below does not.
                if order > opts.min_order {
                    let below = fit(&u, &signal.values, order - 1).unwrap();
                    assert!(
                        below.max_error > tol,
                        "{}: order {} already meets {tol}",
                        signal.name,
                        order - 1
                    );
                }
                outcome.push(Some(order));
            }
            Err(FitError::ToleranceNotMet {
                tolerance,
                max_order,
                best_max_error,
                best,
            }) => {
                eprintln!(
                    "{:26} tol {tol:7.0e} mm: not met up to order {max_order}, best {best_max_error:.3e} mm at order {}",
                    signal.name,
                    best.curve.order()
                );
                assert_eq!(tolerance, tol);
                assert_eq!(max_order, opts.max_order);
                assert!(best_max_error > tol);
                assert_eq!(best.max_error, best_max_error);
                assert!(best.curve.order() >= opts.min_order && best.curve.order() <= max_order);
                // No order in the range meets it (checked at the top order, the usual best).
                assert!(fit(&u, &signal.values, max_order).unwrap().max_error > tol);
                outcome.push(None);
            }
            Err(e) => panic!("{} at tolerance {tol}: {e}", signal.name),
        }
    }
    // Non-decreasing order as the tolerance shrinks; once not met, never met again.
    let ranked: Vec<usize> = outcome
        .iter()
        .map(|o| o.unwrap_or(options.max_order + 1))
        .collect();
    assert!(
        ranked.windows(2).all(|w| w[0] <= w[1]),
        "{}: orders {outcome:?}",
        signal.name
    );
    outcome
}

#[test]
fn seam_like_z_meets_every_tolerance() {
    let outcome = sweep(&seam_z(), FitOptions::new(1.0));
    assert!(outcome.iter().all(Option::is_some), "{outcome:?}");
    // 1 mm needs more than a constant (the seam sags by 45 mm).
    assert!(outcome[0].unwrap() >= 2, "{outcome:?}");
}

#[test]
fn circular_arc_meets_every_tolerance() {
    let outcome = sweep(&circular_arc(), FitOptions::new(1.0));
    assert!(outcome.iter().all(Option::is_some), "{outcome:?}");
    assert!(outcome[6].unwrap() > outcome[0].unwrap(), "{outcome:?}");
}

#[test]
fn a_narrow_bump_reports_the_max_order_at_fine_tolerances() {
    let outcome = sweep(&seam_with_bump(), FitOptions::new(1.0));
    assert!(outcome[0].is_some(), "1 mm is met: {outcome:?}");
    assert!(
        outcome[6].is_none(),
        "1e-6 mm is not met by order 20: {outcome:?}"
    );
}

#[test]
fn a_raised_min_order_is_respected() {
    let options = FitOptions {
        min_order: 5,
        ..FitOptions::new(1.0)
    };
    let outcome = sweep(&seam_z(), options);
    assert_eq!(outcome[0], Some(5), "the paper's order 5 for 1 mm");
}
