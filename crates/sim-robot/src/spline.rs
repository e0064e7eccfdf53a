//! A cubic spline through points in 3-D with not-a-knot end conditions (de Boor, *A
//! Practical Guide to Splines*, ch. IV): C², through every knot, exact for a cubic, with first
//! and second derivatives; beyond its ends it continues as its end segments' cubics.
//!
//! (The `splines` crate interpolates with Catmull-Rom and Bézier keys but gives no
//! derivatives, which the seam's frame and the closest-point search need.)

use nalgebra::Vector3;

/// Why a spline cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SplineError {
    /// Fewer than two knots.
    #[error("a spline needs at least 2 points, got {0}")]
    TooFew(usize),
    /// The knots' parameters do not increase strictly.
    #[error("point {index}: its parameter {value} does not increase from the previous one")]
    NotIncreasing {
        /// Index of the offending knot.
        index: usize,
        /// Its parameter.
        value: f64,
    },
    /// Lengths differ.
    #[error("{params} parameters for {values} points")]
    Mismatch {
        /// Number of parameters.
        params: usize,
        /// Number of values.
        values: usize,
    },
}

/// The spline's value and derivatives at a parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplinePoint {
    /// Value.
    pub value: Vector3<f64>,
    /// First derivative with respect to the parameter.
    pub d1: Vector3<f64>,
    /// Second derivative.
    pub d2: Vector3<f64>,
}

/// A cubic spline s ↦ P(s) through (s_i, P_i), not-a-knot ends.
#[derive(Debug, Clone)]
pub struct CubicSpline3 {
    s: Vec<f64>,
    p: Vec<Vector3<f64>>,
    /// Second derivatives at the knots.
    m: Vec<Vector3<f64>>,
}

impl CubicSpline3 {
    /// The spline through `points` at parameters `s` (strictly increasing).
    pub fn new(s: Vec<f64>, points: Vec<Vector3<f64>>) -> Result<Self, SplineError> {
        let n = s.len();
        if n != points.len() {
            return Err(SplineError::Mismatch {
                params: n,
                values: points.len(),
            });
        }
        if n < 2 {
            return Err(SplineError::TooFew(n));
        }
        for i in 1..n {
            // Also rejects NaN.
            if s[i].partial_cmp(&s[i - 1]) != Some(std::cmp::Ordering::Greater) {
                return Err(SplineError::NotIncreasing {
                    index: i,
                    value: s[i],
                });
            }
        }
        // The second derivatives M_i at the knots: for each interior knot
        //   h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i + h_i M_{i+1}
        //     = 6 ((P_{i+1} - P_i)/h_i - (P_i - P_{i-1})/h_{i-1}),
        // closed by the not-a-knot conditions (the third derivative continuous at the second
        // and the last but one knot, so the first two and the last two segments are one cubic
        // each: M_0 = M_1 + h_0 (M_1 - M_2)/h_1, and the same at the end), with four or more
        // knots; with three, M_0 = M_1 = M_2 (one parabola); with two, a line.
        let h: Vec<f64> = (0..n - 1).map(|i| s[i + 1] - s[i]).collect();
        let mut m = vec![Vector3::zeros(); n];
        if n == 3 {
            let r = ((points[2] - points[1]) / h[1] - (points[1] - points[0]) / h[0]) * 6.0;
            let c = r / (3.0 * (h[0] + h[1]));
            m = vec![c; 3];
        } else if n > 3 {
            // Tridiagonal system in M_1 .. M_{n-2} (Thomas algorithm).
            let k = n - 2;
            let mut sub = vec![0.0; k];
            let mut diag = vec![0.0; k];
            let mut sup = vec![0.0; k];
            let mut rhs = vec![Vector3::zeros(); k];
            for j in 0..k {
                let i = j + 1;
                sub[j] = h[i - 1];
                diag[j] = 2.0 * (h[i - 1] + h[i]);
                sup[j] = h[i];
                rhs[j] = ((points[i + 1] - points[i]) / h[i]
                    - (points[i] - points[i - 1]) / h[i - 1])
                    * 6.0;
            }
            // Not-a-knot: substitute M_0 and M_{n-1}.
            let (h0, h1) = (h[0], h[1]);
            diag[0] += h0 * (1.0 + h0 / h1);
            sup[0] -= h0 * h0 / h1;
            let (ha, hb) = (h[n - 2], h[n - 3]);
            diag[k - 1] += ha * (1.0 + ha / hb);
            sub[k - 1] -= ha * ha / hb;
            for j in 1..k {
                let w = sub[j] / diag[j - 1];
                diag[j] -= w * sup[j - 1];
                let prev = rhs[j - 1];
                rhs[j] -= prev * w;
            }
            m[k] = rhs[k - 1] / diag[k - 1];
            for j in (0..k - 1).rev() {
                m[j + 1] = (rhs[j] - m[j + 2] * sup[j]) / diag[j];
            }
            m[0] = m[1] + (m[1] - m[2]) * (h0 / h1);
            m[n - 1] = m[n - 2] + (m[n - 2] - m[n - 3]) * (ha / hb);
        }
        Ok(Self { s, p: points, m })
    }

    /// The knots' parameters.
    pub fn knots(&self) -> &[f64] {
        &self.s
    }

    /// The knots' points.
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.p
    }

    /// The value and derivatives at `s`; beyond the ends, the end segments' cubics.
    pub fn eval(&self, s: f64) -> SplinePoint {
        let n = self.s.len();
        // The segment [s_i, s_{i+1}] that holds s.
        let i = match self.s.partition_point(|&k| k <= s) {
            0 => 0,
            j => (j - 1).min(n - 2),
        };
        let h = self.s[i + 1] - self.s[i];
        let a = (self.s[i + 1] - s) / h;
        let b = (s - self.s[i]) / h;
        let (p0, p1, m0, m1) = (self.p[i], self.p[i + 1], self.m[i], self.m[i + 1]);
        let value = p0 * a + p1 * b + (m0 * (a * a * a - a) + m1 * (b * b * b - b)) * (h * h / 6.0);
        let d1 = (p1 - p0) / h + (m1 * (3.0 * b * b - 1.0) - m0 * (3.0 * a * a - 1.0)) * (h / 6.0);
        let d2 = m0 * a + m1 * b;
        SplinePoint { value, d1, d2 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproduces_a_cubic_and_passes_through_knots() {
        // A straight line and a cubic are reproduced exactly; knots of a curve are hit.
        let s: Vec<f64> = (0..7).map(|i| f64::from(i) * 1.5).collect();
        let line: Vec<Vector3<f64>> = s
            .iter()
            .map(|&t| Vector3::new(2.0 * t, 1.0 - t, 0.5 * t))
            .collect();
        let sp = CubicSpline3::new(s.clone(), line).unwrap();
        let e = sp.eval(4.2);
        assert!((e.value - Vector3::new(8.4, -3.2, 2.1)).norm() < 1e-12);
        assert!(e.d2.norm() < 1e-12);
        let cubic = |t: f64| Vector3::new(t * t * t - 2.0 * t, 0.5 * t * t, 3.0 - t);
        let sp = CubicSpline3::new(s.clone(), s.iter().map(|&t| cubic(t)).collect()).unwrap();
        for t in [-0.5, 0.3, 2.9, 8.0, 9.5] {
            assert!((sp.eval(t).value - cubic(t)).norm() < 1e-9, "{t}");
        }
        let curve: Vec<Vector3<f64>> = s
            .iter()
            .map(|&t| Vector3::new(t.sin(), t * t, t.cos()))
            .collect();
        let sp = CubicSpline3::new(s.clone(), curve.clone()).unwrap();
        for (t, p) in s.iter().zip(&curve) {
            assert!((sp.eval(*t).value - p).norm() < 1e-12);
        }
        // C¹ and C² at an interior knot.
        let (l, r) = (sp.eval(3.0 - 1e-9), sp.eval(3.0 + 1e-9));
        assert!((l.d1 - r.d1).norm() < 1e-6 && (l.d2 - r.d2).norm() < 1e-6);
        // The derivative is the derivative.
        let d = (sp.eval(2.0 + 1e-6).value - sp.eval(2.0 - 1e-6).value) / 2e-6;
        assert!((d - sp.eval(2.0).d1).norm() < 1e-6);
        assert!(matches!(
            CubicSpline3::new(vec![0.0, 0.0], vec![Vector3::zeros(); 2]),
            Err(SplineError::NotIncreasing { index: 1, .. })
        ));
    }
}
