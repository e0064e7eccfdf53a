//! How the curve parameter `u` relates to the path: by x (paper Eq. 8), or by the arc length s
//! along the robot program's path.

use std::fmt;

use serde::{Deserialize, Serialize};

/// The direction of a strictly monotonic sequence of x.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// Each x larger than the one before.
    Increasing,
    /// Each x smaller than the one before (the paper's weld runs in -x).
    Decreasing,
}

impl fmt::Display for Direction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Direction::Increasing => "increasing",
            Direction::Decreasing => "decreasing",
        })
    }
}

/// Why samples cannot be parametrised, or a parametrisation is invalid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParametrisationError {
    /// Fewer than 2 samples.
    #[error("parametrising by x needs at least 2 samples of x, got {len}")]
    TooFewSamples {
        /// Number of samples given.
        len: usize,
    },
    /// A sample of x is NaN or infinite.
    #[error("x[{index}] is {value}, expected a finite number")]
    NonFinite {
        /// Index of the first non-finite sample (0-based).
        index: usize,
        /// Its value.
        value: f64,
    },
    /// x is not strictly monotonic: the first sample that breaks the direction.
    #[error(
        "x is not strictly {direction} at sample {index}: x[{prev_index}] = {previous}, x[{index}] = {value}",
        prev_index = index - 1
    )]
    NotMonotonic {
        /// Index (0-based, >= 1) of the first sample that is not strictly beyond the one before
        /// it in `direction`.
        index: usize,
        /// `x[index - 1]`, in the units of x.
        previous: f64,
        /// `x[index]`, in the units of x.
        value: f64,
        /// The direction expected: that of `x[last] - x[0]` (of `x[1] - x[0]` when those are
        /// equal).
        direction: Direction,
    },
    /// The span `x0 .. x1` cannot define a parameter: an end is not finite, the ends are equal,
    /// or their difference overflows.
    #[error("x0 = {x0} and x1 = {x1} must be finite and distinct, with a finite difference")]
    InvalidSpan {
        /// The x at u = 0.
        x0: f64,
        /// The x at u = 1.
        x1: f64,
    },
    /// The arc-length span `s0 .. s1` is not finite or not increasing.
    #[error("s0 = {s0} and s1 = {s1} must be finite with s0 < s1 (mm of arc length)")]
    InvalidArcLength {
        /// The arc length at u = 0, mm.
        s0: f64,
        /// The arc length at u = 1, mm.
        s1: f64,
    },
}

/// How the dimensionless curve parameter `u` maps to the path.
///
/// Serialised with a `kind` tag, e.g. `{"kind": "x", "x0": 1522.5, "x1": 777.229}` or
/// `{"kind": "arc-length", "s0": 0.0, "s1": 1256.6}`; deserialisation validates the span.
/// Non-exhaustive: match with a wildcard arm and construct through the functions below.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ParametrisationRepr", into = "ParametrisationRepr")]
#[non_exhaustive]
pub enum Parametrisation {
    /// By x (paper Eq. 8): `u = (x - x0) / (x1 - x0)`, linear in x. x in mm (the path's x
    /// coordinate, robot base frame in the paper). `x0 != x1`, both finite; `x1 < x0` for a seam
    /// travelled in -x.
    #[non_exhaustive]
    ByX {
        /// x at u = 0 (the first sample), mm.
        x0: f64,
        /// x at u = 1 (the last sample), mm.
        x1: f64,
    },
    /// By the arc length s (mm) along a path: `u = (s - s0) / (s1 - s0)`, `s0 < s1`, both
    /// finite. Which path s is measured along is said by the user of the parametrisation (the
    /// robot program's path in a plan).
    #[non_exhaustive]
    ArcLength {
        /// s at u = 0, mm.
        s0: f64,
        /// s at u = 1, mm.
        s1: f64,
    },
}

/// The serde shape of [`Parametrisation`], validated on the way in.
#[derive(Serialize, Deserialize)]
#[serde(tag = "kind", deny_unknown_fields)]
enum ParametrisationRepr {
    #[serde(rename = "x")]
    ByX { x0: f64, x1: f64 },
    #[serde(rename = "arc-length")]
    ArcLength { s0: f64, s1: f64 },
}

impl Parametrisation {
    /// Parametrises samples by their x (paper Eq. 8): `u_i = (x_i - x_0) / (x_m - x_0)`, `x_m` the
    /// last sample. Returns the parametrisation (`x0 = x_0`, `x1 = x_m`) and the `u_i`, which rise
    /// from exactly 0 to exactly 1.
    ///
    /// x (mm) must be strictly monotonic, increasing or decreasing: the direction is that of
    /// `x_m - x_0` (of `x_1 - x_0` if those are equal), and the error names the first index that
    /// is not strictly beyond the one before it, with both values. Also errors on fewer than 2
    /// samples and on a non-finite x (first index). Indices are 0-based sample indices (a CSV
    /// reader adds its header and 1-based line numbering).
    pub fn by_x(xs: &[f64]) -> Result<(Parametrisation, Vec<f64>), ParametrisationError> {
        let (&first, &last) = match (xs.first(), xs.last()) {
            (Some(first), Some(last)) if xs.len() >= 2 => (first, last),
            _ => return Err(ParametrisationError::TooFewSamples { len: xs.len() }),
        };
        if let Some((index, &value)) = xs.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(ParametrisationError::NonFinite { index, value });
        }
        let direction = if last > first || (last == first && xs[1] >= xs[0]) {
            Direction::Increasing
        } else {
            Direction::Decreasing
        };
        for (i, w) in xs.windows(2).enumerate() {
            let ok = match direction {
                Direction::Increasing => w[1] > w[0],
                Direction::Decreasing => w[1] < w[0],
            };
            if !ok {
                return Err(ParametrisationError::NotMonotonic {
                    index: i + 1,
                    previous: w[0],
                    value: w[1],
                    direction,
                });
            }
        }
        let param = Parametrisation::x_span(first, last)?;
        let span = last - first;
        let u = xs.iter().map(|&x| (x - first) / span).collect();
        Ok((param, u))
    }

    /// A by-x parametrisation with `u = 0` at `x0` and `u = 1` at `x1` (mm), e.g. read back from
    /// a plan. Error: an end not finite, `x0 == x1`, or `x1 - x0` overflowing.
    pub fn x_span(x0: f64, x1: f64) -> Result<Parametrisation, ParametrisationError> {
        if x0.is_finite() && x1.is_finite() && x0 != x1 && (x1 - x0).is_finite() {
            Ok(Parametrisation::ByX { x0, x1 })
        } else {
            Err(ParametrisationError::InvalidSpan { x0, x1 })
        }
    }

    /// An arc-length parametrisation with `u = 0` at `s0` and `u = 1` at `s1` (mm). Error: an
    /// end not finite or `s0 >= s1`.
    pub fn arc_length_span(s0: f64, s1: f64) -> Result<Parametrisation, ParametrisationError> {
        if s0.is_finite() && s1.is_finite() && s0 < s1 && (s1 - s0).is_finite() {
            Ok(Parametrisation::ArcLength { s0, s1 })
        } else {
            Err(ParametrisationError::InvalidArcLength { s0, s1 })
        }
    }

    /// The serde tag of this kind: `"x"` for [`Parametrisation::ByX`], `"arc-length"` for
    /// [`Parametrisation::ArcLength`].
    #[must_use]
    pub fn kind(&self) -> &'static str {
        match self {
            Parametrisation::ByX { .. } => "x",
            Parametrisation::ArcLength { .. } => "arc-length",
        }
    }

    /// The span of the parameter's coordinate: (x0, x1) or (s0, s1), mm.
    #[must_use]
    pub fn span(&self) -> (f64, f64) {
        match *self {
            Parametrisation::ByX { x0, x1 } => (x0, x1),
            Parametrisation::ArcLength { s0, s1 } => (s0, s1),
        }
    }

    /// The curve parameter `u` (dimensionless) at the parameter's coordinate `c` (mm): x for
    /// [`Parametrisation::ByX`], s for [`Parametrisation::ArcLength`]: `(c - c0) / (c1 - c0)`.
    /// Not clamped. No allocation.
    #[must_use]
    pub fn u_from(&self, c: f64) -> f64 {
        let (c0, c1) = self.span();
        (c - c0) / (c1 - c0)
    }

    /// The coordinate (x or s, mm) at `u`: `(1 - u) c0 + u c1`, exact at the ends, not clamped.
    #[must_use]
    pub fn from_u(&self, u: f64) -> f64 {
        let (c0, c1) = self.span();
        (1.0 - u) * c0 + u * c1
    }

    /// The curve parameter `u` (dimensionless) at path coordinate `x` (mm):
    /// `(x - x0) / (x1 - x0)`. For an arc-length parametrisation the argument is s (as
    /// [`Parametrisation::u_from`]).
    ///
    /// Not clamped: an x before `x0` or beyond `x1` gives `u < 0` or `u > 1`, so the caller sees
    /// that the tool is off the fitted span and decides (clamp to `[0, 1]` to hold the end
    /// values, or stop). No allocation.
    #[must_use]
    pub fn u_from_x(&self, x: f64) -> f64 {
        self.u_from(x)
    }

    /// The path coordinate x (mm) at curve parameter `u`: `(1 - u) x0 + u x1`, exact at
    /// `u = 0` and `u = 1`. Not clamped (a `u` outside `[0, 1]` extrapolates linearly). For an
    /// arc-length parametrisation it is s (as [`Parametrisation::from_u`]).
    #[must_use]
    pub fn x_from_u(&self, u: f64) -> f64 {
        self.from_u(u)
    }
}

impl TryFrom<ParametrisationRepr> for Parametrisation {
    type Error = ParametrisationError;

    fn try_from(repr: ParametrisationRepr) -> Result<Self, Self::Error> {
        match repr {
            ParametrisationRepr::ByX { x0, x1 } => Parametrisation::x_span(x0, x1),
            ParametrisationRepr::ArcLength { s0, s1 } => Parametrisation::arc_length_span(s0, s1),
        }
    }
}

impl From<Parametrisation> for ParametrisationRepr {
    fn from(param: Parametrisation) -> Self {
        match param {
            Parametrisation::ByX { x0, x1 } => ParametrisationRepr::ByX { x0, x1 },
            Parametrisation::ArcLength { s0, s1 } => ParametrisationRepr::ArcLength { s0, s1 },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decreasing_x_gives_rising_u() {
        let (p, u) = Parametrisation::by_x(&[10.0, 7.0, 4.0, 2.0]).unwrap();
        assert_eq!(p, Parametrisation::ByX { x0: 10.0, x1: 2.0 });
        assert_eq!(u, vec![0.0, 0.375, 0.75, 1.0]);
        assert_eq!(p.kind(), "x");
        assert_eq!(p.u_from_x(12.0), -0.25);
        assert_eq!(p.x_from_u(1.0), 2.0);
        assert_eq!(p.x_from_u(0.0), 10.0);
    }

    #[test]
    fn arc_length_spans_and_their_serde_form() {
        let p = Parametrisation::arc_length_span(0.0, 1256.5).unwrap();
        assert_eq!(p.kind(), "arc-length");
        assert_eq!(p.u_from(628.25), 0.5);
        assert_eq!(p.from_u(1.0), 1256.5);
        assert!(Parametrisation::arc_length_span(5.0, 5.0).is_err());
        assert!(Parametrisation::arc_length_span(5.0, 1.0).is_err());
        assert!(Parametrisation::arc_length_span(0.0, f64::INFINITY).is_err());
    }

    #[test]
    fn span_is_validated() {
        assert!(Parametrisation::x_span(1.0, 1.0).is_err());
        assert!(Parametrisation::x_span(f64::NAN, 1.0).is_err());
        assert!(Parametrisation::x_span(-f64::MAX, f64::MAX).is_err());
        assert!(matches!(
            Parametrisation::by_x(&[-f64::MAX, f64::MAX]),
            Err(ParametrisationError::InvalidSpan { .. })
        ));
    }
}
