//! Milling stability by semi-discretisation (Insperger and Stépán, *Semi-discretization method
//! for delayed systems*, Int. J. Numer. Meth. Engng 55, 2002; *Updated semi-discretization
//! method for periodic delay-differential equations with discrete delay*, 61, 2004), zeroth
//! order, for the same two-direction model as the zero-order method of [`crate::cutting`].
//!
//! **Model.** Tool-tip displacement `r = (x, y)` (mm), x the feed direction. Each direction is a
//! sum of modes ([`Mode`]: f_n Hz, ζ, k N/m), realised as parallel modal coordinates
//! `m_k q̈_k + c_k q̇_k + k_k q_k = F` with `x = Σ q_k`, so that the receptance of the model is
//! the sum of the modes' receptances. The regenerative force is
//! `F(t) = ½ a_p K_t A(t) (r(t) − r(t − τ))`, `τ = 60/(N n)` s, with the directional matrix of
//! Altintas and Budak summed over the teeth in cut,
//! `a_xx = −sin 2φ − K_r(1 − cos 2φ)`, `a_xy = −(1 + cos 2φ) − K_r sin 2φ`,
//! `a_yx = (1 − cos 2φ) − K_r sin 2φ`, `a_yy = sin 2φ − K_r(1 + cos 2φ)` (φ_j = Ω t + 2πj/N;
//! its average over the immersion is the zero-order `[α]` of [`crate::cutting`]).
//!
//! **Discretisation.** The tooth period τ is split into `m` intervals of `Δt = τ/m`. On interval
//! i the periodic coefficients are replaced by their averages and the delayed displacement by
//! the constant `½(r_{i−m} + r_{i−m+1})` (zeroth order); the interval is then solved exactly
//! (matrix exponential of the augmented system). The product over one period is the
//! monodromy matrix Φ; the cut is stable at `(n, a_p)` when every eigenvalue of Φ is inside
//! the unit circle. Only the delayed samples that the cut uses are kept in the state: at low
//! radial immersion (one tooth in cut over a fraction of the period) Φ is small.
//!
//! **Limits.** At one spindle speed, the limit is the lowest depth found unstable (a geometric
//! ladder from a guess, then bisection to a relative tolerance); this assumes that a depth found
//! stable is stable all the way down to zero (no unstable islands below it narrower than the
//! ladder's ratio 1.5). The critical depth over a spindle-speed range is found by bisection on
//! "stable at every speed of a grid uniform in τ", then refined by a golden-section search in
//! speed around the critical grid speed.
//!
//! Units: depths mm, speeds rev/min, frequencies Hz, K_t N/mm², stiffness N/m at the edges
//! (N/mm inside), time s.

use std::f64::consts::PI;

use nalgebra::{Complex, DMatrix, Matrix2, linalg::Schur};
use serde::Serialize;

use crate::cutting::{CuttingParams, Frf, Mode, directional_coefficients};
use crate::error::CuttingError;

/// A modal model of the tool tip: modes in x (feed) and in y (normal), cross terms neglected.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModalModel {
    /// Modes of G_xx.
    pub x: Vec<Mode>,
    /// Modes of G_yy.
    pub y: Vec<Mode>,
    /// Relative RMS difference between the FRF and the model's receptance over the samples
    /// with |G| above 5 % of the peak (0 for a model not fitted to an FRF).
    pub fit_error: f64,
}

/// Fit modes to the direct terms of an FRF: peak picking (|G| local maxima above 5 % of the
/// largest, at most 8 a direction), then per peak a linear least-squares fit of
/// `1/G = k − mω² + icω` over its half-power band (exact for one mode), repeated with the
/// other modes subtracted.
pub fn fit_modes(frf: &Frf) -> Result<ModalModel, CuttingError> {
    let x = fit_direction(&frf.freq_hz, &frf.gxx).map_err(|m| CuttingError::ModalFit {
        direction: "x",
        message: m,
    })?;
    let y = fit_direction(&frf.freq_hz, &frf.gyy).map_err(|m| CuttingError::ModalFit {
        direction: "y",
        message: m,
    })?;
    let err = |g: &[Complex<f64>], modes: &[Mode]| {
        let gmax = g.iter().map(|v| v.norm()).fold(0.0, f64::max);
        let (mut num, mut den) = (0.0, 0.0);
        for (f, v) in frf.freq_hz.iter().zip(g) {
            if v.norm() >= 0.05 * gmax {
                let m: Complex<f64> = modes.iter().map(|m| m.receptance(*f)).sum();
                num += (m - v).norm_sqr();
                den += v.norm_sqr();
            }
        }
        if den > 0.0 { (num / den).sqrt() } else { 0.0 }
    };
    let fit_error = err(&frf.gxx, &x).max(err(&frf.gyy, &y));
    Ok(ModalModel { x, y, fit_error })
}

fn fit_direction(freq: &[f64], g: &[Complex<f64>]) -> Result<Vec<Mode>, String> {
    let mag: Vec<f64> = g.iter().map(|v| v.norm()).collect();
    let gmax = mag.iter().copied().fold(0.0, f64::max);
    if gmax == 0.0 {
        return Ok(Vec::new());
    }
    let mut peaks: Vec<usize> = (1..mag.len().saturating_sub(1))
        .filter(|&i| mag[i] >= mag[i - 1] && mag[i] > mag[i + 1] && mag[i] >= 0.05 * gmax)
        .collect();
    peaks.sort_by(|a, b| mag[*b].total_cmp(&mag[*a]));
    peaks.truncate(8);
    if peaks.is_empty() {
        return Err("no resonance peak inside the frequency range".into());
    }
    // Half-power bands (at least 3 samples either side).
    let bands: Vec<(usize, usize)> = peaks
        .iter()
        .map(|&p| {
            let half = mag[p] / 2f64.sqrt();
            let mut lo = p;
            while lo > 0 && mag[lo - 1] >= half {
                lo -= 1;
            }
            let mut hi = p;
            while hi + 1 < mag.len() && mag[hi + 1] >= half {
                hi += 1;
            }
            (
                lo.min(p.saturating_sub(3)),
                (hi.max(p + 3)).min(mag.len() - 1),
            )
        })
        .collect();
    let w = |i: usize| 2.0 * PI * freq[i];
    let mut kmc: Vec<[f64; 3]> = vec![[0.0; 3]; peaks.len()];
    let recept = |p: &[f64; 3], om: f64| {
        let d = Complex::new(p[0] - p[1] * om * om, p[2] * om);
        if d.norm() > 0.0 {
            Complex::new(1.0, 0.0) / d
        } else {
            Complex::new(0.0, 0.0)
        }
    };
    for pass in 0..4 {
        for (q, &(lo, hi)) in bands.iter().enumerate() {
            // Normal equations of k − mω² = Re(1/h) and cω = Im(1/h).
            let (mut s11, mut s12, mut s22, mut b1, mut b2, mut cn, mut cd) =
                (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
            for (i, &gi) in g.iter().enumerate().take(hi + 1).skip(lo) {
                let om = w(i);
                let mut h = gi;
                if pass > 0 {
                    for (o, p) in kmc.iter().enumerate() {
                        if o != q {
                            h -= recept(p, om);
                        }
                    }
                }
                if h.norm() == 0.0 {
                    continue;
                }
                let inv = Complex::new(1.0, 0.0) / h;
                let u = -om * om;
                s11 += 1.0;
                s12 += u;
                s22 += u * u;
                b1 += inv.re;
                b2 += u * inv.re;
                cn += om * inv.im;
                cd += om * om;
            }
            let det = s11 * s22 - s12 * s12;
            if det.abs() <= 1e-300 || cd == 0.0 {
                return Err(format!(
                    "the band around {:.1} Hz is too narrow to fit a mode",
                    freq[peaks[q]]
                ));
            }
            kmc[q] = [
                (s22 * b1 - s12 * b2) / det,
                (s11 * b2 - s12 * b1) / det,
                cn / cd,
            ];
        }
    }
    kmc.iter()
        .zip(&peaks)
        .map(|(&[k, m, c], &p)| {
            if !(k > 0.0 && m > 0.0 && c > 0.0 && k.is_finite() && m.is_finite()) {
                return Err(format!(
                    "the peak at {:.1} Hz gives no positive stiffness, mass and damping (k = {k:.3e} N/m)",
                    freq[p]
                ));
            }
            let wn = (k / m).sqrt();
            Ok(Mode {
                natural_hz: wn / (2.0 * PI),
                damping: c / (2.0 * (k * m).sqrt()),
                stiffness_n_per_m: k,
            })
        })
        .collect()
}

/// Settings of the semi-discretisation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SdConfig {
    /// Intervals per tooth period m (default 60).
    pub intervals: usize,
    /// Spindle-speed range searched, rev/min (default 4,000–16,000).
    pub spindle_range_rpm: (f64, f64),
    /// Grid speeds in the range, uniform in the tooth period (default 120).
    pub speeds: usize,
    /// Relative tolerance of the depth limits (default 1e-3).
    pub rel_tol: f64,
}

impl Default for SdConfig {
    fn default() -> Self {
        Self {
            intervals: 60,
            spindle_range_rpm: (4000.0, 16000.0),
            speeds: 120,
            rel_tol: 1e-3,
        }
    }
}

/// The linear system at one radial depth, ready to be evaluated at any speed and depth.
#[derive(Debug, Clone)]
pub struct SdSystem {
    /// Number of modal coordinates.
    n: usize,
    /// Free dynamics (2n × 2n), state `[q; q̇]` in mm, mm/s.
    a0: DMatrix<f64>,
    /// Force (N) to state derivative (2n × 2).
    bf: DMatrix<f64>,
    /// Modal coordinates to displacement (2 × 2n).
    s: DMatrix<f64>,
    params: CuttingParams,
    phi_st: f64,
    phi_ex: f64,
    intervals: usize,
}

/// Which eigenvalue crossed the unit circle at a limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Bifurcation {
    /// A complex pair (chatter at a frequency other than the tooth passing's harmonics).
    Hopf,
    /// A real negative multiplier (period doubling, the flip lobes of low immersion).
    Flip,
    /// A real positive multiplier.
    Fold,
}

impl SdSystem {
    /// Build the system for radial depth `ae_mm` (checks the parameters like the zero-order
    /// method).
    pub fn new(
        model: &ModalModel,
        params: &CuttingParams,
        ae_mm: f64,
        intervals: usize,
    ) -> Result<Self, CuttingError> {
        params.check()?;
        let (phi_st, phi_ex) = params.immersion(ae_mm)?;
        if intervals < 4 {
            return Err(CuttingError::Parameter {
                name: "number of intervals m",
                value: intervals as f64,
                expected: "at least 4 intervals per tooth period",
            });
        }
        let modes: Vec<(usize, &Mode)> = model
            .x
            .iter()
            .map(|m| (0, m))
            .chain(model.y.iter().map(|m| (1, m)))
            .collect();
        let n = modes.len();
        if n == 0 {
            return Err(CuttingError::ModalFit {
                direction: "x and y",
                message: "no mode".into(),
            });
        }
        let mut a0 = DMatrix::zeros(2 * n, 2 * n);
        let mut bf = DMatrix::zeros(2 * n, 2);
        let mut s = DMatrix::zeros(2, 2 * n);
        for (k, (dir, m)) in modes.iter().enumerate() {
            let wn = 2.0 * PI * m.natural_hz;
            let k_mm = m.stiffness_n_per_m * 1e-3; // N/mm
            let mass = k_mm / (wn * wn);
            a0[(k, n + k)] = 1.0;
            a0[(n + k, k)] = -wn * wn;
            a0[(n + k, n + k)] = -2.0 * m.damping * wn;
            bf[(n + k, *dir)] = 1.0 / mass;
            s[(*dir, k)] = 1.0;
        }
        Ok(Self {
            n,
            a0,
            bf,
            s,
            params: *params,
            phi_st,
            phi_ex,
            intervals,
        })
    }

    /// Mean of the directional matrix `½K_t Σ_j g(φ_j) a(φ_j)` over the tooth-0 angles
    /// `u .. u + du` (N/mm² ; multiply by a_p for N/mm).
    fn h_mean(&self, u: f64, du: f64) -> Matrix2<f64> {
        let nf = self.params.flutes as usize;
        let pitch = 2.0 * PI / nf as f64;
        let mut acc = [0.0; 4];
        for j in 0..nf {
            let lo = u + j as f64 * pitch;
            let hi = lo + du;
            // Windows [φ_st + 2πk, φ_ex + 2πk] that overlap [lo, hi].
            let k0 = ((lo - self.phi_ex) / (2.0 * PI)).floor() as i64;
            let k1 = ((hi - self.phi_st) / (2.0 * PI)).ceil() as i64;
            for k in k0..=k1 {
                let a = (self.phi_st + 2.0 * PI * k as f64).max(lo);
                let b = (self.phi_ex + 2.0 * PI * k as f64).min(hi);
                if b > a {
                    let d = directional_coefficients(self.params.kr, a, b);
                    // directional_coefficients is ∫ a(φ) dφ over [a, b].
                    for (s, v) in acc.iter_mut().zip(d) {
                        *s += v;
                    }
                }
            }
        }
        let f = 0.5 * self.params.kt_n_per_mm2 / du;
        Matrix2::new(acc[0], acc[1], acc[2], acc[3]) * f
    }

    /// The spectral radius of the monodromy matrix at spindle speed `rpm` and axial depth
    /// `ap_mm`, and the kind of its largest eigenvalue.
    pub fn spectral_radius(&self, rpm: f64, ap_mm: f64) -> (f64, Bifurcation) {
        let phi = self.monodromy(rpm, ap_mm);
        let d = phi.nrows();
        let best = if d > ARNOLDI_ABOVE {
            arnoldi_dominant(&phi, ARNOLDI_STEPS).or_else(|| dense_dominant(phi))
        } else {
            dense_dominant(phi)
        };
        let Some(best) = best else {
            return (f64::INFINITY, Bifurcation::Hopf);
        };
        let mu = best.1;
        let kind = if mu.im.abs() > 1e-6 * mu.norm() {
            Bifurcation::Hopf
        } else if mu.re < 0.0 {
            Bifurcation::Flip
        } else {
            Bifurcation::Fold
        };
        (best.0, kind)
    }

    /// The monodromy matrix Φ over one tooth period at `rpm` and `ap_mm` (state: the modal
    /// coordinates and velocities, then the delayed displacement samples the cut uses).
    pub fn monodromy(&self, rpm: f64, ap_mm: f64) -> DMatrix<f64> {
        let n2 = 2 * self.n;
        let m = self.intervals;
        let nf = self.params.flutes as f64;
        let tau = 60.0 / (nf * rpm);
        let dt = tau / m as f64;
        let dphi = 2.0 * PI / (nf * m as f64);
        let span = self.phi_ex - self.phi_st;
        let full = span >= 2.0 * PI / nf - 1e-12;
        let c = if full {
            m
        } else {
            ((span / dphi - 1e-9).ceil() as usize).clamp(1, m)
        };
        let nprev = if full { m } else { c + 1 };
        let d = n2 + 2 * nprev;
        // z as a linear function of the initial state (n2 × d), delayed samples (2 × d each).
        let mut z = DMatrix::<f64>::zeros(n2, d);
        for i in 0..n2 {
            z[(i, i)] = 1.0;
        }
        let mut rec: Vec<DMatrix<f64>> = Vec::with_capacity(nprev);
        let mut aug = DMatrix::<f64>::zeros(n2 + 2, n2 + 2);
        for i in 0..c {
            let r_i = &self.s * &z;
            let h = self.h_mean(self.phi_st + i as f64 * dphi, dphi);
            let h = DMatrix::from_column_slice(2, 2, h.as_slice());
            let bh = &self.bf * h * ap_mm; // n2 × 2
            let a_i = &self.a0 + &bh * &self.s;
            aug.fill(0.0);
            aug.view_mut((0, 0), (n2, n2)).copy_from(&(a_i * dt));
            aug.view_mut((0, n2), (n2, 2)).copy_from(&(-&bh * dt));
            let e = expm(&aug);
            let p = e.view((0, 0), (n2, n2));
            let w = e.view((0, n2), (n2, 2)) * 0.5;
            // z ← P z + W ½(r_{i−m} + r_{i−m+1}): the delayed samples are unit columns of the
            // state, except r_m = r_0 of this period in the full case.
            let mut next = p * &z;
            let mut add_unit = |k: usize| {
                let mut cols = next.view_mut((0, n2 + 2 * k), (n2, 2));
                cols += &w;
            };
            add_unit(i);
            if full && i + 1 == m {
                next += &w * &rec[0];
            } else {
                add_unit(i + 1);
            }
            z = next;
            rec.push(r_i);
        }
        if !full {
            rec.push(&self.s * &z);
            let rest = expm(&(&self.a0 * (dt * (m - c) as f64)));
            z = rest * z;
        }
        let mut phi = DMatrix::<f64>::zeros(d, d);
        phi.view_mut((0, 0), (n2, d)).copy_from(&z);
        for (k, r) in rec.iter().enumerate() {
            phi.view_mut((n2 + 2 * k, 0), (2, d)).copy_from(r);
        }
        phi
    }

    /// The stability limit at one spindle speed, mm: the lowest depth found unstable, starting
    /// from `guess_mm` (see the module docs): a ladder of ratio 1.5 brackets the crossing of
    /// the spectral radius through 1, then regula falsi (Illinois) in log(depth) narrows it to
    /// the relative tolerance. Infinite if stable up to 10 m.
    pub fn limit_at(&self, rpm: f64, guess_mm: f64, rel_tol: f64) -> f64 {
        let f = |a: f64| self.spectral_radius(rpm, a).0 - 1.0;
        let mut lo = guess_mm.max(1e-6);
        let mut flo = f(lo);
        let (mut hi, mut fhi);
        if flo < 0.0 {
            hi = lo * 1.5;
            fhi = f(hi);
            while fhi < 0.0 {
                (lo, flo) = (hi, fhi);
                hi *= 1.5;
                if hi > 1e4 {
                    return f64::INFINITY;
                }
                fhi = f(hi);
            }
        } else {
            (hi, fhi) = (lo, flo);
            lo /= 1.5;
            flo = f(lo);
            while flo >= 0.0 {
                (hi, fhi) = (lo, flo);
                lo /= 1.5;
                if lo < 1e-9 {
                    return 0.0;
                }
                flo = f(lo);
            }
        }
        // Illinois on x = ln a, f(lo) < 0 <= f(hi).
        let (mut xl, mut xh) = (lo.ln(), hi.ln());
        let mut side = 0i8;
        for _ in 0..60 {
            if xh - xl < rel_tol {
                break;
            }
            let mut x = xh - fhi * (xh - xl) / (fhi - flo);
            if !(x > xl && x < xh) {
                x = 0.5 * (xl + xh);
            }
            let fx = f(x.exp());
            if fx < 0.0 {
                xl = x;
                flo = fx;
                if side == -1 {
                    fhi *= 0.5;
                }
                side = -1;
            } else {
                xh = x;
                fhi = fx;
                if side == 1 {
                    flo *= 0.5;
                }
                side = 1;
            }
            // Close enough to the crossing: stop at the unstable side.
            if fx.abs() < 1e-7 {
                return x.exp();
            }
        }
        xh.exp()
    }
}

/// The matrix exponential by a Taylor series (error below 1e-16 for norms ≤ 0.5) with scaling
/// and squaring: the interval matrices here are small (6 × 6 for two modes) and of modest norm.
fn expm(a: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    let norm = (0..n)
        .map(|j| a.column(j).iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let sq = if norm > 0.5 {
        (norm / 0.5).log2().ceil() as i32
    } else {
        0
    };
    let b = a / 2f64.powi(sq);
    let mut term = DMatrix::<f64>::identity(n, n);
    let mut sum = term.clone();
    for k in 1..=18 {
        term = &term * &b / k as f64;
        sum += &term;
        if term.amax() < 1e-17 * sum.amax() {
            break;
        }
    }
    for _ in 0..sq {
        sum = &sum * &sum;
    }
    sum
}

/// Monodromy matrices larger than this use [`arnoldi_dominant`] (checked, with the dense Schur
/// decomposition as the fallback).
const ARNOLDI_ABOVE: usize = 48;
/// Krylov dimension of [`arnoldi_dominant`].
const ARNOLDI_STEPS: usize = 36;

/// The eigenvalue of largest modulus by the real Schur decomposition, with its modulus.
fn dense_dominant(phi: DMatrix<f64>) -> Option<(f64, Complex<f64>)> {
    let eig = Schur::try_new(phi, 1e-13, 5000)?.complex_eigenvalues();
    eig.iter()
        .map(|v| (v.norm(), *v))
        .max_by(|a, b| a.0.total_cmp(&b.0))
}

/// The eigenvalue of largest modulus by `k` Arnoldi steps (twice-orthogonalised Gram–Schmidt)
/// from a fixed start vector, accepted only if its Ritz residual `β_k |y_k|/|y|` is below
/// 1e-9 (y from inverse iteration on the Hessenberg matrix); None otherwise.
fn arnoldi_dominant(phi: &DMatrix<f64>, k: usize) -> Option<(f64, Complex<f64>)> {
    use nalgebra::DVector;
    let d = phi.nrows();
    let k = k.min(d);
    let mut v: Vec<DVector<f64>> = Vec::with_capacity(k + 1);
    let mut h = DMatrix::<f64>::zeros(k + 1, k);
    let mut v0 = DVector::from_fn(d, |i, _| 1.0 + 0.37 * ((i * 7919 % 101) as f64 / 101.0));
    v0 /= v0.norm();
    v.push(v0);
    let scale = phi.norm().max(1e-300);
    let mut m = k;
    let mut beta = 0.0;
    for j in 0..k {
        let mut w = phi * &v[j];
        for _ in 0..2 {
            for (i, vi) in v.iter().enumerate().take(j + 1) {
                let c = vi.dot(&w);
                h[(i, j)] += c;
                w.axpy(-c, vi, 1.0);
            }
        }
        beta = w.norm();
        h[(j + 1, j)] = beta;
        if beta <= 1e-13 * scale {
            m = j + 1;
            beta = 0.0;
            break;
        }
        v.push(w / beta);
    }
    let hm = h.view((0, 0), (m, m)).into_owned();
    let (rho, theta) = dense_dominant(hm.clone())?;
    if beta == 0.0 {
        return Some((rho, theta));
    }
    let shift = theta * (1.0 + 1e-10) + Complex::new(1e-14, 1e-14);
    let hc = hm.map(|x| Complex::new(x, 0.0)) - DMatrix::<Complex<f64>>::identity(m, m) * shift;
    let lu = hc.lu();
    let mut y = DMatrix::<Complex<f64>>::from_element(m, 1, Complex::new(1.0, 0.0));
    for _ in 0..3 {
        y = lu.solve(&y)?;
        let n = y.norm();
        if !(n.is_finite() && n > 0.0) {
            return None;
        }
        y /= Complex::new(n, 0.0);
    }
    let residual = beta * y[(m - 1, 0)].norm();
    (residual <= 1e-9).then_some((rho, theta))
}

/// The critical depth of a radial depth over a spindle-speed range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SdCritical {
    /// Critical axial depth, mm: the cut is stable below it at every speed of the range.
    pub axial_mm: f64,
    /// The speed where it is reached, rev/min.
    pub spindle_rpm: f64,
    /// The kind of instability there.
    pub bifurcation: Bifurcation,
}

fn speed_grid(flutes: u32, cfg: &SdConfig) -> Result<Vec<f64>, CuttingError> {
    let (lo, hi) = cfg.spindle_range_rpm;
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
        return Err(CuttingError::Parameter {
            name: "spindle-speed range lower end",
            value: lo,
            expected: "0 < lo < hi (rev/min)",
        });
    }
    let nf = flutes as f64;
    let (t0, t1) = (60.0 / (nf * hi), 60.0 / (nf * lo));
    let n = cfg.speeds.max(2);
    Ok((0..n)
        .map(|k| 60.0 / (nf * (t0 + (t1 - t0) * k as f64 / (n - 1) as f64)))
        .collect())
}

/// The semi-discretisation critical depth at `ae_mm` over the speed range of `cfg`;
/// `guess_mm` (e.g. the zero-order limit) starts the search.
///
/// The spectral radius at `guess_mm` is computed at every grid speed; at its local maxima (the
/// lobes' lowest points, at most 8, highest first) the limit is found by [`SdSystem::limit_at`],
/// and the lowest is refined by a golden-section search in τ between its grid neighbours.
pub fn sd_critical_depth(
    model: &ModalModel,
    params: &CuttingParams,
    ae_mm: f64,
    guess_mm: f64,
    cfg: &SdConfig,
) -> Result<SdCritical, CuttingError> {
    let sys = SdSystem::new(model, params, ae_mm, cfg.intervals)?;
    let speeds = speed_grid(params.flutes, cfg)?;
    let guess = if guess_mm.is_finite() && guess_mm > 0.0 {
        guess_mm
    } else {
        1.0
    };
    let rho: Vec<f64> = speeds
        .iter()
        .map(|&n| sys.spectral_radius(n, guess).0)
        .collect();
    let n = speeds.len();
    let mut peaks: Vec<usize> = (0..n)
        .filter(|&k| (k == 0 || rho[k] >= rho[k - 1]) && (k + 1 == n || rho[k] >= rho[k + 1]))
        .collect();
    peaks.sort_by(|a, b| rho[*b].total_cmp(&rho[*a]));
    peaks.truncate(8);
    let mut best = (f64::INFINITY, 0usize);
    for &k in &peaks {
        let a = sys.limit_at(speeds[k], guess, cfg.rel_tol);
        if a < best.0 {
            best = (a, k);
        }
    }
    let (grid_a, crit) = best;
    if !grid_a.is_finite() {
        return Ok(SdCritical {
            axial_mm: f64::INFINITY,
            spindle_rpm: f64::NAN,
            bifurcation: Bifurcation::Hopf,
        });
    }
    // Golden-section refinement in τ between the critical speed's neighbours.
    let nf = params.flutes as f64;
    let tau = |rpm: f64| 60.0 / (nf * rpm);
    let (mut ta, mut tb) = (
        tau(speeds[crit.saturating_sub(1)]),
        tau(speeds[(crit + 1).min(n - 1)]),
    );
    if ta > tb {
        std::mem::swap(&mut ta, &mut tb);
    }
    let f = |t: f64| sys.limit_at(60.0 / (nf * t), grid_a, cfg.rel_tol);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut x1, mut x2) = (tb - g * (tb - ta), ta + g * (tb - ta));
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..8 {
        if f1 < f2 {
            tb = x2;
            x2 = x1;
            f2 = f1;
            x1 = tb - g * (tb - ta);
            f1 = f(x1);
        } else {
            ta = x1;
            x1 = x2;
            f1 = f2;
            x2 = ta + g * (tb - ta);
            f2 = f(x2);
        }
    }
    let (best_t, best_a) = if f1 < f2 { (x1, f1) } else { (x2, f2) };
    let (axial_mm, rpm) = if best_a < grid_a {
        (best_a, 60.0 / (nf * best_t))
    } else {
        (grid_a, speeds[crit])
    };
    Ok(SdCritical {
        axial_mm,
        spindle_rpm: rpm,
        bifurcation: sys
            .spectral_radius(rpm, axial_mm * (1.0 + 2.0 * cfg.rel_tol))
            .1,
    })
}

/// The semi-discretisation stability boundary at `ae_mm` over the speed range of `cfg`:
/// `(rpm, a_lim mm)` at each grid speed (the lobe diagram), starting each search at `guess_mm`.
pub fn sd_lobe(
    model: &ModalModel,
    params: &CuttingParams,
    ae_mm: f64,
    guess_mm: f64,
    cfg: &SdConfig,
) -> Result<Vec<(f64, f64)>, CuttingError> {
    let sys = SdSystem::new(model, params, ae_mm, cfg.intervals)?;
    let speeds = speed_grid(params.flutes, cfg)?;
    let mut out = Vec::with_capacity(speeds.len());
    let mut guess = guess_mm;
    for &n in speeds.iter().rev() {
        let a = sys.limit_at(n, guess, cfg.rel_tol);
        if a.is_finite() && a > 0.0 {
            guess = a;
        }
        out.push((n, a));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cutting::MillingMode;

    #[test]
    fn arnoldi_agrees_with_the_dense_eigenvalues() {
        let frf = crate::synth::spec_frf(2.0);
        let p = CuttingParams {
            flutes: 4,
            kt_n_per_mm2: 796.0,
            kr: 0.212,
            diameter_mm: 6.0,
            mode: MillingMode::Down,
        };
        let m = fit_modes(&frf).unwrap();
        let mut used = 0;
        for ae in [2.0, 3.0, 6.0] {
            let s = SdSystem::new(&m, &p, ae, 60).unwrap();
            for (rpm, a) in [
                (4100.0, 0.5),
                (6050.0, 0.95),
                (9814.0, 0.37),
                (15000.0, 3.0),
            ] {
                let phi = s.monodromy(rpm, a);
                assert!(phi.nrows() > ARNOLDI_ABOVE);
                let dense = dense_dominant(phi.clone()).unwrap().0;
                if let Some((r, _)) = arnoldi_dominant(&phi, ARNOLDI_STEPS) {
                    used += 1;
                    assert!(
                        (r - dense).abs() < 1e-9,
                        "a_e {ae}, {rpm} rpm, {a} mm: {r} vs {dense}"
                    );
                }
            }
        }
        assert!(used >= 10, "Arnoldi accepted only {used} of 12");
    }
}
