//! Least-squares fit of a scalar Bézier curve to samples, and order escalation (paper §3.2).

use nalgebra::{DMatrix, DVector, SVD};
use serde::{Deserialize, Serialize};

use crate::{BezierCurve, MAX_ORDER, bernstein_row};

/// The `max_order` of [`FitOptions::new`]: 20.
pub const DEFAULT_MAX_ORDER: usize = 20;

/// A fitted curve and how well it matches the samples it was fitted to.
///
/// Errors are in the units of the fitted values (mm for a y or z coordinate, degrees for an
/// angle), measured at the samples only: between samples the curve is not checked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    /// The least-squares curve; its order is `curve.order()`.
    pub curve: BezierCurve,
    /// `max_i |P(u_i) - values_i|` (paper Eq. 11, in absolute value), units of the values.
    pub max_error: f64,
    /// Index (0-based) of the sample where `max_error` occurs (the first, on ties).
    pub max_error_index: usize,
    /// `sqrt(mean_i (P(u_i) - values_i)²)`, units of the values.
    pub rms_error: f64,
    /// 2-norm condition number of the m × (n+1) Bernstein matrix (largest over smallest singular
    /// value), dimensionless. It bounds how much the control points (not the fitted values)
    /// can move relative to a change of the data; it grows roughly geometrically with the order.
    pub condition_number: f64,
}

/// What [`fit_to_tolerance`] tries.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitOptions {
    /// The largest acceptable `max_error` (paper's ξ), in the units of the values (ξ = 0.01 mm
    /// in the paper). Finite and > 0. Met when `max_error <= tolerance`.
    pub tolerance: f64,
    /// The first order tried, `0..=max_order`.
    pub min_order: usize,
    /// The last order tried, `min_order..=MAX_ORDER`. Orders above `samples - 1` are not tried
    /// (they would not be determined by the samples).
    pub max_order: usize,
}

impl FitOptions {
    /// Options with the given tolerance (units of the values), `min_order` 0 (so the result is
    /// the lowest order that meets the tolerance) and `max_order` [`DEFAULT_MAX_ORDER`].
    #[must_use]
    pub fn new(tolerance: f64) -> Self {
        Self {
            tolerance,
            min_order: 0,
            max_order: DEFAULT_MAX_ORDER,
        }
    }

    fn validate(&self) -> Result<(), FitError> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(FitError::InvalidOptions {
                field: "tolerance",
                reason: format!("{} is not a finite number > 0", self.tolerance),
            });
        }
        if self.max_order > MAX_ORDER {
            return Err(FitError::InvalidOptions {
                field: "max_order",
                reason: format!("{} is above MAX_ORDER = {MAX_ORDER}", self.max_order),
            });
        }
        if self.min_order > self.max_order {
            return Err(FitError::InvalidOptions {
                field: "min_order",
                reason: format!("{} is above max_order = {}", self.min_order, self.max_order),
            });
        }
        Ok(())
    }
}

/// Why a fit failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// `u` and `values` have different lengths.
    #[error("u has {u_len} samples but values has {values_len}: they must pair up")]
    LengthMismatch {
        /// `u.len()`.
        u_len: usize,
        /// `values.len()`.
        values_len: usize,
    },
    /// A sample is NaN or infinite.
    #[error("{field}[{index}] is {value}, expected a finite number")]
    NonFinite {
        /// `"u"` or `"values"`.
        field: &'static str,
        /// Index of the first non-finite sample (0-based).
        index: usize,
        /// Its value.
        value: f64,
    },
    /// Fewer samples than the control points of the order asked for.
    #[error(
        "an order-{order} fit has {needed} control points and needs at least {needed} samples, got {samples}"
    )]
    TooFewSamples {
        /// Number of samples given.
        samples: usize,
        /// The order asked for.
        order: usize,
        /// `order + 1`.
        needed: usize,
    },
    /// The order asked for is above [`MAX_ORDER`].
    #[error("order {order} is above the maximum order {max}")]
    OrderTooHigh {
        /// The order asked for.
        order: usize,
        /// [`MAX_ORDER`].
        max: usize,
    },
    /// The samples do not determine an order-`order` curve: the Bernstein matrix has numerical
    /// rank below `order + 1` (all `u` equal, or fewer distinct `u` than control points).
    #[error(
        "the samples do not determine an order-{order} curve: the Bernstein matrix has numerical rank {rank} of {needed} (are all u equal, or fewer distinct u than {needed}?)",
        needed = order + 1
    )]
    RankDeficient {
        /// The order asked for.
        order: usize,
        /// The numerical rank found (singular values above `ε · max(m, n+1) · σ_max`).
        rank: usize,
    },
    /// The linear algebra did not produce a usable curve (the SVD did not converge, or the
    /// control points overflowed, e.g. for values near `f64::MAX`).
    #[error("order-{order} fit failed numerically: {reason}")]
    Numerical {
        /// The order being fitted.
        order: usize,
        /// What went wrong.
        reason: &'static str,
    },
    /// The order asked for is below what the end conditions need (3 with both ends fixed, 1
    /// with one).
    #[error(
        "an order-{order} curve cannot meet the end conditions: they need order {needed} or more"
    )]
    OrderTooLowForEnds {
        /// The order asked for.
        order: usize,
        /// The lowest order that can meet them.
        needed: usize,
    },
    /// [`FitOptions`] are inconsistent.
    #[error("invalid fit options: {field} {reason}")]
    InvalidOptions {
        /// The offending field of [`FitOptions`].
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// [`fit_to_tolerance`] tried every order up to `max_order` and none met the tolerance. The
    /// best fit tried is kept: the caller decides whether to use it.
    #[error(
        "no fit of order up to {max_order} meets the tolerance {tolerance}: best max error {best_max_error} at order {best_order}",
        best_order = best.curve.order()
    )]
    ToleranceNotMet {
        /// The tolerance asked for (units of the values).
        tolerance: f64,
        /// The highest order tried: `FitOptions::max_order`, or `samples - 1` when that is lower.
        max_order: usize,
        /// `best.max_error` (units of the values).
        best_max_error: f64,
        /// The tried fit with the smallest `max_error` (the lowest such order on ties).
        best: Box<Fit>,
    },
}

/// Least-squares fit of an order-`order` Bézier curve to `(u_i, values_i)`: the control points
/// minimise `Σ (P(u_i) - values_i)²` (paper Eqs. 9-10).
///
/// `u` is dimensionless (normally from [`crate::Parametrisation::by_x`], in `[0, 1]`); any finite
/// values are accepted, but the Bernstein basis is well conditioned on `[0, 1]` only. `values` are
/// in the units of the coordinate; the curve, `max_error` and `rms_error` are in the same units.
///
/// The m × (n+1) Bernstein matrix is solved by Householder QR (not the normal equations of the
/// paper's Eq. 10, whose condition number is the square of the matrix's); its rank is checked from
/// the singular values of the triangular factor. Cost `O(m n²)`, memory `m (n+1)` `f64`.
///
/// Errors: different lengths, a non-finite sample (named by field and index), fewer samples than
/// `order + 1`, `order > MAX_ORDER`, rank deficiency (e.g. all `u` equal).
pub fn fit(u: &[f64], values: &[f64], order: usize) -> Result<Fit, FitError> {
    check_samples(u, values)?;
    fit_checked(u, values, order)
}

/// Fits orders `min_order, min_order + 1, ...` and returns the first whose `max_error <=
/// tolerance`, i.e. the lowest order from `min_order` that meets the tolerance (paper §3.2: raise
/// the order from n to n + 1 until the maximum error is below ξ).
///
/// Units as for [`fit`]; `options.tolerance` is in the units of the values.
///
/// When no order up to `max_order` (or `samples - 1`, if lower) meets the tolerance, the error is
/// [`FitError::ToleranceNotMet`] with the best fit tried. The other errors are those of [`fit`]
/// (for the first order that fails: a rank-deficient order stops the escalation, since a higher
/// order cannot be determined either) and [`FitError::InvalidOptions`].
pub fn fit_to_tolerance(u: &[f64], values: &[f64], options: &FitOptions) -> Result<Fit, FitError> {
    options.validate()?;
    check_samples(u, values)?;
    let top = options.max_order.min(u.len().saturating_sub(1));
    let mut best = fit_checked(u, values, options.min_order)?;
    if best.max_error <= options.tolerance {
        return Ok(best);
    }
    for order in options.min_order + 1..=top {
        let candidate = fit_checked(u, values, order)?;
        if candidate.max_error <= options.tolerance {
            return Ok(candidate);
        }
        if candidate.max_error < best.max_error {
            best = candidate;
        }
    }
    Err(FitError::ToleranceNotMet {
        tolerance: options.tolerance,
        max_order: top,
        best_max_error: best.max_error,
        best: Box::new(best),
    })
}

fn check_samples(u: &[f64], values: &[f64]) -> Result<(), FitError> {
    if u.len() != values.len() {
        return Err(FitError::LengthMismatch {
            u_len: u.len(),
            values_len: values.len(),
        });
    }
    for (field, samples) in [("u", u), ("values", values)] {
        if let Some((index, &value)) = samples.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(FitError::NonFinite {
                field,
                index,
                value,
            });
        }
    }
    Ok(())
}

/// The value and first derivative a fitted curve must have at one of its ends: `value` in the
/// units of the values, `derivative` = dP/du in those units per unit of `u`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EndCondition {
    /// P at the end, units of the values.
    pub value: f64,
    /// dP/du at the end, units of the values per unit of `u`.
    pub derivative: f64,
}

/// End conditions for [`fit_with_ends`]: where given, the curve's value and first derivative
/// at u = 0 (`start`) and u = 1 (`end`) are fixed, so that consecutive segments join with C¹
/// continuity. `Default` is no condition (the plain least-squares fit).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EndConditions {
    /// Value and derivative at u = 0.
    pub start: Option<EndCondition>,
    /// Value and derivative at u = 1.
    pub end: Option<EndCondition>,
}

impl EndConditions {
    /// The lowest order that can meet the conditions: 3 with both ends (4 fixed control
    /// points), 1 with one end, 0 with none.
    #[must_use]
    pub fn min_order(&self) -> usize {
        match (self.start.is_some(), self.end.is_some()) {
            (true, true) => 3,
            (true, false) | (false, true) => 1,
            (false, false) => 0,
        }
    }

    /// The control points an order-`order` curve must have to meet the conditions, as
    /// (index, value): P_0 = v_0, P_1 = v_0 + d_0 / n at the start, P_n = v_1,
    /// P_{n-1} = v_1 - d_1 / n at the end. `order >= min_order()`.
    fn fixed(&self, order: usize, out: &mut Vec<(usize, f64)>) {
        let n = order as f64;
        if let Some(c) = self.start {
            out.push((0, c.value));
            out.push((1, c.value + c.derivative / n));
        }
        if let Some(c) = self.end {
            out.push((order - 1, c.value - c.derivative / n));
            out.push((order, c.value));
        }
    }

    fn validate(&self) -> Result<(), FitError> {
        for (field, c) in [("start", self.start), ("end", self.end)] {
            if let Some(c) = c
                && !(c.value.is_finite() && c.derivative.is_finite())
            {
                return Err(FitError::InvalidOptions {
                    field,
                    reason: format!("end condition {c:?} is not finite"),
                });
            }
        }
        Ok(())
    }
}

/// [`fit`] with the value and derivative fixed at the ends given in `ends`: the remaining
/// control points minimise `Σ (P(u_i) - values_i)²`. Units as for [`fit`].
///
/// Errors: those of [`fit`], [`FitError::OrderTooLowForEnds`] when `order <
/// ends.min_order()`, and [`FitError::InvalidOptions`] for a non-finite condition. With no
/// free control point left (order 3 with both ends, a Hermite cubic) the curve is the
/// conditions alone; it still needs one sample to be measured.
pub fn fit_with_ends(
    u: &[f64],
    values: &[f64],
    order: usize,
    ends: &EndConditions,
) -> Result<Fit, FitError> {
    ends.validate()?;
    check_samples(u, values)?;
    fit_checked_with(u, values, order, ends)
}

/// [`fit_to_tolerance`] with end conditions: orders from `max(options.min_order,
/// ends.min_order())` up, the first that meets the tolerance, else
/// [`FitError::ToleranceNotMet`] with the best one (its `max_order` the highest order tried).
/// The escalation stops before an order with more free control points than samples, and at the
/// first order above the lowest that the samples do not determine (rank deficient).
pub fn fit_to_tolerance_with_ends(
    u: &[f64],
    values: &[f64],
    options: &FitOptions,
    ends: &EndConditions,
) -> Result<Fit, FitError> {
    options.validate()?;
    ends.validate()?;
    check_samples(u, values)?;
    let fixed = 2 * (usize::from(ends.start.is_some()) + usize::from(ends.end.is_some()));
    let min_order = options.min_order.max(ends.min_order());
    if min_order > options.max_order {
        return Err(FitError::OrderTooLowForEnds {
            order: options.max_order,
            needed: min_order,
        });
    }
    // Free control points = order + 1 - fixed must not exceed the samples.
    let top = options
        .max_order
        .min((u.len() + fixed).saturating_sub(1))
        .max(min_order);
    let mut best = fit_checked_with(u, values, min_order, ends)?;
    if best.max_error <= options.tolerance {
        return Ok(best);
    }
    let mut tried = min_order;
    for order in min_order + 1..=top {
        let candidate = match fit_checked_with(u, values, order, ends) {
            Ok(c) => c,
            // The samples do not determine this order (nor a higher one): stop here.
            Err(FitError::RankDeficient { .. } | FitError::Numerical { .. }) => break,
            Err(e) => return Err(e),
        };
        tried = order;
        if candidate.max_error <= options.tolerance {
            return Ok(candidate);
        }
        if candidate.max_error < best.max_error {
            best = candidate;
        }
    }
    Err(FitError::ToleranceNotMet {
        tolerance: options.tolerance,
        max_order: tried,
        best_max_error: best.max_error,
        best: Box::new(best),
    })
}

/// [`fit`] on samples already checked for lengths and finiteness.
fn fit_checked(u: &[f64], values: &[f64], order: usize) -> Result<Fit, FitError> {
    fit_checked_with(u, values, order, &EndConditions::default())
}

/// The fit with end conditions on checked samples.
fn fit_checked_with(
    u: &[f64],
    values: &[f64],
    order: usize,
    ends: &EndConditions,
) -> Result<Fit, FitError> {
    if order > MAX_ORDER {
        return Err(FitError::OrderTooHigh {
            order,
            max: MAX_ORDER,
        });
    }
    if order < ends.min_order() {
        return Err(FitError::OrderTooLowForEnds {
            order,
            needed: ends.min_order(),
        });
    }
    let mut fixed = Vec::with_capacity(4);
    ends.fixed(order, &mut fixed);
    let cols = order + 1;
    let is_fixed = |c: usize| fixed.iter().any(|&(i, _)| i == c);
    let free: Vec<usize> = (0..cols).filter(|&c| !is_fixed(c)).collect();
    let m = u.len();
    if m < free.len().max(1) {
        return Err(FitError::TooFewSamples {
            samples: m,
            order,
            needed: free.len().max(1),
        });
    }

    // The Bernstein rows, row-major, then the free columns copied column by column into the
    // (column-major) matrix: sequential writes instead of a stride of m per element.
    let mut rows = vec![0.0; m * cols];
    let mut rhs = DVector::from_column_slice(values);
    for ((ui, row), r) in u
        .iter()
        .zip(rows.chunks_exact_mut(cols))
        .zip(rhs.iter_mut())
    {
        bernstein_row(*ui, row);
        for &(c, v) in &fixed {
            *r -= row[c] * v;
        }
    }
    let mut a = DMatrix::<f64>::zeros(m, free.len());
    for (column, &c) in a.as_mut_slice().chunks_exact_mut(m).zip(&free) {
        for (dst, row) in column.iter_mut().zip(rows.chunks_exact(cols)) {
            *dst = row[c];
        }
    }

    let mut points = vec![0.0; cols];
    for &(c, v) in &fixed {
        points[c] = v;
    }
    let mut condition_number = 1.0;
    if !free.is_empty() {
        let n_free = free.len();
        let qr = a.qr();
        let r = qr.r();
        let svd = SVD::try_new(r.clone(), false, false, f64::EPSILON, 100_000).ok_or(
            FitError::Numerical {
                order,
                reason: "the SVD of the triangular factor did not converge",
            },
        )?;
        let sigma_max = svd.singular_values.max();
        let sigma_min = svd.singular_values.min();
        let threshold = f64::EPSILON * m.max(n_free) as f64 * sigma_max;
        let rank = svd
            .singular_values
            .iter()
            .filter(|&&s| s > threshold)
            .count();
        if rank < n_free {
            return Err(FitError::RankDeficient {
                order,
                rank: rank + fixed.len(),
            });
        }
        qr.q_tr_mul(&mut rhs);
        let top = rhs.rows(0, n_free).into_owned();
        let coefficients = r
            .solve_upper_triangular(&top)
            .ok_or(FitError::RankDeficient { order, rank })?;
        for (k, &c) in free.iter().enumerate() {
            points[c] = coefficients[k];
        }
        condition_number = sigma_max / sigma_min;
    }
    let curve = BezierCurve::new(points).map_err(|_| FitError::Numerical {
        order,
        reason: "a control point is not finite",
    })?;

    // The fitted values from the Bernstein rows already computed: O(n) a sample instead of
    // de Casteljau's O(n²) (the same sum, to rounding).
    let points = curve.control_points();
    let mut max_error = 0.0_f64;
    let mut max_error_index = 0;
    let mut sum_sq = 0.0;
    for (i, (row, &vi)) in rows.chunks_exact(cols).zip(values).enumerate() {
        let fitted: f64 = row.iter().zip(points).map(|(b, p)| b * p).sum();
        let e = (fitted - vi).abs();
        if e > max_error {
            max_error = e;
            max_error_index = i;
        }
        sum_sq += e * e;
    }
    if !(max_error.is_finite() && sum_sq.is_finite()) {
        return Err(FitError::Numerical {
            order,
            reason: "the fit error is not finite",
        });
    }
    Ok(Fit {
        curve,
        max_error,
        max_error_index,
        rms_error: (sum_sq / m as f64).sqrt(),
        condition_number,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(m: usize) -> (Vec<f64>, Vec<f64>) {
        let u: Vec<f64> = (0..m).map(|k| k as f64 / (m - 1) as f64).collect();
        let v = u.iter().map(|u| 3.0 - 2.0 * u).collect();
        (u, v)
    }

    #[test]
    fn input_errors_name_the_problem() {
        let (u, v) = line(10);
        assert_eq!(
            fit(&u[..9], &v, 1),
            Err(FitError::LengthMismatch {
                u_len: 9,
                values_len: 10
            })
        );
        let mut bad = v.clone();
        bad[4] = f64::INFINITY;
        let err = fit(&u, &bad, 1).unwrap_err();
        assert_eq!(
            err.to_string(),
            "values[4] is inf, expected a finite number"
        );
        let mut bad_u = u.clone();
        bad_u[7] = f64::NAN;
        assert!(matches!(
            fit(&bad_u, &v, 1),
            Err(FitError::NonFinite {
                field: "u",
                index: 7,
                ..
            })
        ));
        assert_eq!(
            fit(&u[..3], &v[..3], 3),
            Err(FitError::TooFewSamples {
                samples: 3,
                order: 3,
                needed: 4
            })
        );
        assert_eq!(
            fit(&[], &[], 0),
            Err(FitError::TooFewSamples {
                samples: 0,
                order: 0,
                needed: 1
            })
        );
        assert_eq!(
            fit(&u, &v, MAX_ORDER + 1),
            Err(FitError::OrderTooHigh {
                order: MAX_ORDER + 1,
                max: MAX_ORDER
            })
        );
    }

    #[test]
    fn all_u_equal_is_rank_deficient() {
        let u = vec![0.5; 20];
        let v: Vec<f64> = (0..20).map(|k| k as f64).collect();
        let err = fit(&u, &v, 2).unwrap_err();
        assert_eq!(err, FitError::RankDeficient { order: 2, rank: 1 });
        // Order 0 is determined: the mean.
        let f = fit(&u, &v, 0).unwrap();
        assert!((f.curve.control_points()[0] - 9.5).abs() < 1e-12);
    }

    #[test]
    fn too_few_distinct_u_is_rank_deficient() {
        // Three distinct parameters, each sampled four times, cannot fix an order-3 curve.
        let u: Vec<f64> = [0.0, 0.5, 1.0].iter().cycle().take(12).copied().collect();
        let v: Vec<f64> = u.iter().map(|u| u * u).collect();
        assert_eq!(
            fit(&u, &v, 3).unwrap_err(),
            FitError::RankDeficient { order: 3, rank: 3 }
        );
        assert!(fit(&u, &v, 2).unwrap().max_error < 1e-14);
    }

    #[test]
    fn options_are_validated() {
        let (u, v) = line(10);
        for (options, field) in [
            (FitOptions::new(0.0), "tolerance"),
            (FitOptions::new(f64::NAN), "tolerance"),
            (
                FitOptions {
                    max_order: MAX_ORDER + 1,
                    ..FitOptions::new(0.1)
                },
                "max_order",
            ),
            (
                FitOptions {
                    min_order: 4,
                    max_order: 3,
                    tolerance: 0.1,
                },
                "min_order",
            ),
        ] {
            match fit_to_tolerance(&u, &v, &options) {
                Err(FitError::InvalidOptions { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{options:?}: expected InvalidOptions({field}), got {other:?}"),
            }
        }
    }

    #[test]
    fn escalation_is_capped_by_the_number_of_samples() {
        // 4 samples of a non-polynomial signal and a tolerance below rounding: orders 0..=3 are
        // tried (order 3 interpolates, to rounding), not the 10 asked for.
        let u = [0.0, 0.3, 0.6, 1.0];
        let v: Vec<f64> = u.iter().map(|u: &f64| u.exp()).collect();
        let options = FitOptions {
            tolerance: 1e-300,
            min_order: 0,
            max_order: 10,
        };
        match fit_to_tolerance(&u, &v, &options) {
            Err(FitError::ToleranceNotMet {
                max_order,
                best,
                best_max_error,
                ..
            }) => {
                assert_eq!(max_order, 3);
                assert_eq!(best.curve.order(), 3);
                assert_eq!(best.max_error, best_max_error);
                assert!(best_max_error < 1e-12);
            }
            other => panic!("expected ToleranceNotMet, got {other:?}"),
        }
        let too_few = FitOptions {
            min_order: 4,
            ..options
        };
        assert!(matches!(
            fit_to_tolerance(&u, &v, &too_few),
            Err(FitError::TooFewSamples { order: 4, .. })
        ));
    }

    #[test]
    fn end_conditions_are_met_exactly_and_a_curve_with_them_is_recovered() {
        // A quintic sampled at 40 points; its own end values and derivatives as conditions.
        let c = BezierCurve::new(vec![1.0, -2.0, 4.0, 0.5, 3.0, -1.0]).unwrap();
        let u: Vec<f64> = (0..40).map(|k| k as f64 / 39.0).collect();
        let v: Vec<f64> = u.iter().map(|&u| c.eval(u)).collect();
        let at = |u: f64| {
            let (value, derivative) = c.eval_with_derivative(u);
            EndCondition { value, derivative }
        };
        let ends = EndConditions {
            start: Some(at(0.0)),
            end: Some(at(1.0)),
        };
        let f = fit_with_ends(&u, &v, 5, &ends).unwrap();
        for (a, b) in f.curve.control_points().iter().zip(c.control_points()) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
        // Conditions that differ from the data are still met exactly, at the cost of the error.
        let bent = EndConditions {
            start: Some(EndCondition {
                value: 1.5,
                derivative: 0.0,
            }),
            end: None,
        };
        let f = fit_with_ends(&u, &v, 6, &bent).unwrap();
        let (p0, d0) = f.curve.eval_with_derivative(0.0);
        assert!((p0 - 1.5).abs() < 1e-15 && d0.abs() < 1e-12, "{p0} {d0}");
        assert!(f.max_error > 0.1);
        // Order 3 with both ends is the Hermite cubic: no free control point.
        let h = fit_with_ends(&u, &v, 3, &ends).unwrap();
        assert_eq!(h.curve.order(), 3);
        assert!((h.curve.eval(1.0) - c.eval(1.0)).abs() < 1e-15);
        assert_eq!(
            fit_with_ends(&u, &v, 2, &ends).unwrap_err(),
            FitError::OrderTooLowForEnds {
                order: 2,
                needed: 3
            }
        );
    }

    #[test]
    fn segments_fitted_with_shared_end_conditions_join_with_c1() {
        // sin over two periods, split in two at u = 0.5 of the whole: the join value and slope
        // are given to both halves, each fitted to 1e-6 by order escalation.
        let m = 200;
        let s: Vec<f64> = (0..m).map(|k| k as f64 / (m - 1) as f64).collect();
        let f = |s: f64| (4.0 * std::f64::consts::PI * s).sin();
        let df = |s: f64| 4.0 * std::f64::consts::PI * (4.0 * std::f64::consts::PI * s).cos();
        let (left, right): (Vec<usize>, Vec<usize>) = (0..m).partition(|&k| s[k] <= 0.5);
        let join = EndCondition {
            value: f(0.5),
            derivative: df(0.5) * 0.5, // per unit of the half's u
        };
        let opts = FitOptions {
            tolerance: 1e-6,
            min_order: 0,
            max_order: 20,
        };
        let fit_half = |idx: &[usize], s0: f64, ends: EndConditions| {
            let u: Vec<f64> = idx.iter().map(|&k| (s[k] - s0) / 0.5).collect();
            let v: Vec<f64> = idx.iter().map(|&k| f(s[k])).collect();
            fit_to_tolerance_with_ends(&u, &v, &opts, &ends).unwrap()
        };
        let a = fit_half(
            &left,
            0.0,
            EndConditions {
                start: None,
                end: Some(join),
            },
        );
        let b = fit_half(
            &right,
            0.5,
            EndConditions {
                start: Some(join),
                end: None,
            },
        );
        assert!(a.max_error <= 1e-6 && b.max_error <= 1e-6);
        let (va, da) = a.curve.eval_with_derivative(1.0);
        let (vb, db) = b.curve.eval_with_derivative(0.0);
        assert!(
            (va - vb).abs() < 1e-14 && (da - db).abs() < 1e-9,
            "{va} {vb} {da} {db}"
        );
    }
}
