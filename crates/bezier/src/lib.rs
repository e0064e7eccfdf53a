//! Scalar Bézier curves for weld paths (paper section 3, docs/model.md §3).
//!
//! Each coordinate of a weld path (y and z in mm, the pitch angle B in degrees, ...) is fitted as
//! its own scalar Bézier curve `P(u) = Σ P_i B_i^n(u)` on a normalised parameter `u ∈ [0, 1]`.
//! The units of a curve are those of its control points: a curve fitted to y in mm has control
//! points in mm and evaluates to mm. The parameter `u` is dimensionless; which physical quantity
//! it stands for is decided by a separate, explicit [`Parametrisation`] (for now "by x", paper
//! Eq. 8, x in mm in whatever frame the caller's x is given, the robot base frame in the paper).
//!
//! The pieces:
//!
//! - [`bernstein`] and [`bernstein_row`]: the Bernstein basis, by the stable recurrence.
//! - [`BezierCurve`]: control points, de Casteljau evaluation without heap allocation
//!   ([`BezierCurve::eval`]), derivatives (hodograph), degree elevation, serde as a plain JSON
//!   array of control points.
//! - [`fit`]: least-squares fit of one order by Householder QR (not the normal equations of the
//!   paper's Eq. 10), with a rank check from the singular values of the triangular factor.
//! - [`fit_to_tolerance`]: order escalation until `max |error| <= tolerance` (paper §3.2), with
//!   a typed [`FitError::ToleranceNotMet`] carrying the best fit when the maximum order is reached.
//! - [`fit_with_ends`], [`fit_to_tolerance_with_ends`]: the same with the value and derivative
//!   fixed at either end ([`EndConditions`]), so that segments of a long seam join with C¹
//!   continuity.
//! - [`Parametrisation`]: u from x (paper Eq. 8), requiring strictly monotonic x, or from the
//!   arc length s along a path.
//!
//! ```
//! use bezier::{fit_to_tolerance, FitOptions, Parametrisation};
//!
//! // A seam travelled in -x (mm, base frame), z (mm) a gentle sag.
//! let xs: Vec<f64> = (0..100).map(|k| 1522.5 - 7.5 * k as f64).collect();
//! let zs: Vec<f64> = xs.iter().map(|x| 835.0 + 1e-4 * (x - 1150.0).powi(2)).collect();
//! let (param, u) = Parametrisation::by_x(&xs)?;
//! let fit = fit_to_tolerance(&u, &zs, &FitOptions::new(0.01))?;
//! assert!(fit.max_error <= 0.01);
//! assert_eq!(fit.curve.order(), 2);
//! // The curve is evaluated at the u of a reported x.
//! let z = fit.curve.eval(param.u_from_x(1200.0));
//! assert!((z - (835.0 + 1e-4 * 50.0_f64.powi(2))).abs() < 1e-9);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod basis;
mod curve;
mod fit;
mod param;

pub use basis::{bernstein, bernstein_row};
pub use curve::{BezierCurve, BezierError};
pub use fit::{
    DEFAULT_MAX_ORDER, EndCondition, EndConditions, Fit, FitError, FitOptions, fit,
    fit_to_tolerance, fit_to_tolerance_with_ends, fit_with_ends,
};
pub use param::{Direction, Parametrisation, ParametrisationError};

/// The highest order (degree) of a [`BezierCurve`]: 32.
///
/// Evaluation uses a stack scratch array of [`MAX_CONTROL_POINTS`] `f64`s, so this bounds the
/// stack use of [`BezierCurve::eval`] (264 bytes). The Bernstein least-squares matrix grows
/// ill-conditioned with the order (measured on 100 uniform samples, [`Fit::condition_number`]:
/// order 5: 21, 10: 5.5e2, 20: 4.9e5, 25: 1.6e7, 32: 2.5e9); weld seams need far less (the
/// paper uses order 5).
pub const MAX_ORDER: usize = 32;

/// The largest number of control points of a [`BezierCurve`]: `MAX_ORDER + 1`.
pub const MAX_CONTROL_POINTS: usize = MAX_ORDER + 1;
