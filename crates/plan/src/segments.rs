//! Fitting the axes of an arc-length plan: Bézier segments of the arc length s, shared breaks
//! for all axes, C¹ joins, each segment fitted by order escalation to the tolerance.
//!
//! The whole seam is tried first as one segment. A segment whose axes do not all meet the
//! tolerance by [`SPLIT_ORDER`] is split at the sample nearest the middle of its arc length,
//! and the halves are fitted again; a segment of two samples cannot be split and escalates up to
//! the maximum order instead. A break is at a sample: every axis's value there is the sample's,
//! its slope (per mm of s) that of a local least-squares cubic through the [`JOIN_HALF_WINDOW`]
//! samples on each side, and both neighbouring segments are fitted with them fixed
//! ([`bezier::fit_with_ends`]), so the correction is C¹ in s. Since the segments pass exactly
//! through their break samples, splitting always ends with the tolerance met.

use bezier::{
    BezierCurve, EndCondition, EndConditions, Fit, FitError, FitOptions, fit,
    fit_to_tolerance_with_ends, fit_with_ends,
};

/// A segment whose axes need more than this order is split (when it has samples enough).
pub const SPLIT_ORDER: usize = 8;
/// Samples on each side of a break used to estimate the value and slope there.
pub const JOIN_HALF_WINDOW: usize = 4;

/// How the order of each segment is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SegmentOrder {
    /// Escalate up to this order (splitting first past [`SPLIT_ORDER`]).
    Max(usize),
    /// This order for every segment (at least 3 where a segment has two joins); split until
    /// the tolerance holds or the segments cannot be split.
    Fixed(usize),
}

/// One fitted segment: its sample range and one fit per axis.
#[derive(Debug, Clone)]
pub struct FittedSegment {
    /// Arc length at the start and end, mm.
    pub start: f64,
    /// Arc length at the end, mm.
    pub end: f64,
    /// The fit of each axis (same order as the values given), in u = (s - start) / (end -
    /// start).
    pub fits: Vec<Fit>,
}

/// Why the segments could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SegmentError {
    /// An axis's fit failed on the segment.
    #[error("axis {axis} on s = {start:.3} .. {end:.3} mm: {error}")]
    Fit {
        /// Index of the axis in the values given.
        axis: usize,
        /// Segment start, mm.
        start: f64,
        /// Segment end, mm.
        end: f64,
        /// The fit error.
        error: FitError,
    },
}

/// The value (the sample's) and slope (per mm, from a local cubic) of `values` at sample `k`.
fn join_condition(s: &[f64], values: &[f64], k: usize) -> Result<(f64, f64), FitError> {
    let lo = k.saturating_sub(JOIN_HALF_WINDOW);
    let hi = (k + JOIN_HALF_WINDOW).min(s.len() - 1);
    let (s_lo, s_hi) = (s[lo], s[hi]);
    let u: Vec<f64> = s[lo..=hi]
        .iter()
        .map(|&v| (v - s_lo) / (s_hi - s_lo))
        .collect();
    let order = 3.min(hi - lo);
    let f = fit(&u, &values[lo..=hi], order)?;
    let (_, d) = f.curve.eval_with_derivative((s[k] - s_lo) / (s_hi - s_lo));
    Ok((values[k], d / (s_hi - s_lo)))
}

struct Job {
    a: usize,
    b: usize,
    start: Option<Vec<(f64, f64)>>,
    end: Option<Vec<(f64, f64)>>,
}

/// Fits segments to samples `(s[i], values[axis][i])` (s strictly increasing, mm), each axis to
/// its tolerance (`tolerances[axis]`, units of its values). Returns the segments in order of s;
/// the warnings say where a fixed order misses the tolerance.
pub fn fit_segments(
    s: &[f64],
    values: &[Vec<f64>],
    tolerances: &[f64],
    names: &[String],
    order: SegmentOrder,
    warnings: &mut Vec<String>,
) -> Result<Vec<FittedSegment>, SegmentError> {
    let m = s.len();
    let mut done: Vec<(usize, FittedSegment)> = Vec::new();
    let mut stack = vec![Job {
        a: 0,
        b: m - 1,
        start: None,
        end: None,
    }];
    while let Some(job) = stack.pop() {
        let (a, b) = (job.a, job.b);
        let (s0, s1) = (s[a], s[b]);
        let span = s1 - s0;
        let u: Vec<f64> = s[a..=b].iter().map(|&v| (v - s0) / span).collect();
        let ends_of = |axis: usize| EndConditions {
            start: job.start.as_ref().map(|c| EndCondition {
                value: c[axis].0,
                derivative: c[axis].1 * span,
            }),
            end: job.end.as_ref().map(|c| EndCondition {
                value: c[axis].0,
                derivative: c[axis].1 * span,
            }),
        };
        let splittable = b - a >= 2;
        let err = |axis: usize, error: FitError| SegmentError::Fit {
            axis,
            start: s0,
            end: s1,
            error,
        };
        let mut fits = Vec::with_capacity(values.len());
        let mut all_met = true;
        for (axis, v) in values.iter().enumerate() {
            let ends = ends_of(axis);
            let f = match order {
                SegmentOrder::Fixed(n) => {
                    let n = n.max(ends.min_order());
                    fit_with_ends(&u, &v[a..=b], n, &ends).map_err(|e| err(axis, e))?
                }
                SegmentOrder::Max(max_order) => {
                    let top = if splittable {
                        max_order.min(SPLIT_ORDER)
                    } else {
                        max_order
                    };
                    let opts = FitOptions {
                        tolerance: tolerances[axis],
                        min_order: 1,
                        max_order: top.max(ends.min_order()),
                    };
                    match fit_to_tolerance_with_ends(&u, &v[a..=b], &opts, &ends) {
                        Ok(f) => f,
                        Err(FitError::ToleranceNotMet { best, .. }) if splittable => *best,
                        Err(e) => return Err(err(axis, e)),
                    }
                }
            };
            all_met &= f.max_error <= tolerances[axis];
            fits.push(f);
        }
        let can_split = splittable && !matches!(order, SegmentOrder::Fixed(n) if n < 3);
        if all_met || !can_split {
            if !all_met {
                for (axis, f) in fits.iter().enumerate() {
                    if f.max_error > tolerances[axis] {
                        warnings.push(format!(
                            "axis {} on s = {s0:.3} .. {s1:.3} mm: order {} leaves a max error of {:.4}, above the tolerance {}",
                            names.get(axis).map_or("?", String::as_str),
                            f.curve.order(),
                            f.max_error,
                            tolerances[axis]
                        ));
                    }
                }
            }
            done.push((
                a,
                FittedSegment {
                    start: s0,
                    end: s1,
                    fits,
                },
            ));
            continue;
        }
        // Split at the sample nearest the middle of the arc length (an inner sample).
        let mid = 0.5 * (s0 + s1);
        let k = (a + s[a..=b].partition_point(|&v| v < mid)).clamp(a + 1, b - 1);
        let join: Vec<(f64, f64)> = values
            .iter()
            .enumerate()
            .map(|(axis, v)| join_condition(s, v, k).map_err(|e| err(axis, e)))
            .collect::<Result<_, _>>()?;
        // Right half pushed first: the left is fitted first (the order does not matter).
        stack.push(Job {
            a: k,
            b,
            start: Some(join.clone()),
            end: job.end,
        });
        stack.push(Job {
            a,
            b: k,
            start: job.start,
            end: Some(join),
        });
    }
    done.sort_by_key(|(a, _)| *a);
    Ok(done.into_iter().map(|(_, seg)| seg).collect())
}

/// Evaluates segmented curves at s (clamped to the segments' span): `breaks` are the starts of
/// the segments followed by the end of the last. No allocation.
#[inline]
pub fn eval_segments(breaks: &[f64], curves: &[BezierCurve], s: f64) -> f64 {
    let k = breaks[1..breaks.len() - 1].partition_point(|&b| b <= s);
    let (s0, s1) = (breaks[k], breaks[k + 1]);
    curves[k].eval(((s - s0) / (s1 - s0)).clamp(0.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_winding_signal_is_split_into_c1_segments_that_meet_the_tolerance() {
        let m = 2000;
        let s: Vec<f64> = (0..m).map(|k| k as f64 * 0.75).collect();
        let f = |s: f64| 3.0 * (s / 40.0).sin() + 0.001 * s;
        let v = vec![s.iter().map(|&s| f(s)).collect::<Vec<_>>()];
        let mut warnings = Vec::new();
        let segs = fit_segments(
            &s,
            &v,
            &[0.01],
            &["y".into()],
            SegmentOrder::Max(20),
            &mut warnings,
        )
        .unwrap();
        assert!(warnings.is_empty(), "{warnings:?}");
        assert!(
            segs.len() > 1,
            "one segment cannot hold 6 periods at order {SPLIT_ORDER}"
        );
        for w in segs.windows(2) {
            let (l, r) = (&w[0], &w[1]);
            assert_eq!(l.end, r.start);
            let (vl, dl) = l.fits[0].curve.eval_with_derivative(1.0);
            let (vr, dr) = r.fits[0].curve.eval_with_derivative(0.0);
            assert!((vl - vr).abs() < 1e-12, "value jump at {}", l.end);
            let (dl, dr) = (dl / (l.end - l.start), dr / (r.end - r.start));
            assert!(
                (dl - dr).abs() < 1e-12,
                "slope jump at {}: {dl} vs {dr}",
                l.end
            );
        }
        let breaks: Vec<f64> = segs
            .iter()
            .map(|g| g.start)
            .chain([segs[segs.len() - 1].end])
            .collect();
        let curves: Vec<BezierCurve> = segs.iter().map(|g| g.fits[0].curve.clone()).collect();
        for (&si, &vi) in s.iter().zip(&v[0]) {
            assert!((eval_segments(&breaks, &curves, si) - vi).abs() <= 0.01 + 1e-12);
        }
        for g in &segs {
            assert!(g.fits[0].curve.order() <= SPLIT_ORDER);
        }
    }

    #[test]
    fn a_smooth_signal_stays_one_segment() {
        let s: Vec<f64> = (0..500).map(|k| k as f64).collect();
        let v = vec![s.iter().map(|&s| 2.0 + 1e-3 * s - 1e-6 * s * s).collect()];
        let segs = fit_segments(
            &s,
            &v,
            &[1e-6],
            &["y".into()],
            SegmentOrder::Max(20),
            &mut Vec::new(),
        )
        .unwrap();
        assert_eq!(segs.len(), 1);
        assert_eq!(segs[0].fits[0].curve.order(), 2);
    }
}
