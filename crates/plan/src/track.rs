//! The plan's parameter at run time: where on the program path the robot is, from its reported
//! position, once per controller cycle (sans-IO: the caller passes positions, the tracker keeps
//! only its last parameter).
//!
//! The caller passes the reported TCP position (RIst X, Y, Z, base frame, mm) minus the
//! translation of the correction the controller is applying (which the caller knows): that is
//! where the program alone would have put the tool, on the program path up to the controller's
//! path error. The tracker projects it onto the program path:
//!
//! - `lin`: the orthogonal projection onto the line, closed form;
//! - `spline`: Newton's method on (P(τ) - p)·P'(τ) = 0 in the chord-length parameter τ,
//!   warm-started from the last cycle's τ, every step kept inside a window from
//!   [`TrackerConfig::back_mm`] behind to [`TrackerConfig::forward_mm`] ahead of it (so where a
//!   seam passes near itself the parameter cannot jump to the other branch), at most
//!   [`TrackerConfig::max_newton`] steps; when Newton does not converge or leaves a residual
//!   above [`TrackerConfig::fallback_residual_mm`], a sampled search of the window
//!   ([`TrackerConfig::fallback_samples`] points) and a Newton polish from its best point, the
//!   nearer result kept (flagged `fallback`).
//!
//! The correction is then the plan's at s (by arc length) or at u(x) (a plan by x, exactly
//! [`PlanEvaluator::correction_at_x`]). Before the start and after the end of the path the
//! parameter is held at the end (flagged). A non-finite position, or one beyond 10⁹ mm, is not
//! used: the last result is returned again, flagged `held`. No call allocates, panics or returns
//! a non-finite number.

use nalgebra::Vector3;

use crate::eval::{Correction, PlanEvaluator};
use crate::program::Spline;

/// Positions beyond this (mm, any coordinate) are not used.
pub const MAX_POSITION_MM: f64 = 1e9;

/// Settings of the projection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// How far behind the last parameter the projection may go, mm of the chord-length
    /// parameter (≈ arc length). Default 2 mm.
    pub back_mm: f64,
    /// How far ahead, mm. Default 25 mm: 2 m/s for one 12 ms cycle; a weld moves 0.06 mm a
    /// cycle at 300 mm/min.
    pub forward_mm: f64,
    /// Newton steps at most. Default 8.
    pub max_newton: u32,
    /// Points of the fallback search over the window. Default 32.
    pub fallback_samples: u32,
    /// A residual above this (mm) after Newton triggers the fallback search. Default 0.5 mm.
    pub fallback_residual_mm: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            back_mm: 2.0,
            forward_mm: 25.0,
            max_newton: 8,
            fallback_samples: 32,
            fallback_residual_mm: 0.5,
        }
    }
}

/// What happened in one projection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TrackFlags {
    /// The position is before the start of the path (or u < 0 by x): the start value is held.
    pub before_start: bool,
    /// The position is past the end (or u > 1 by x): the end value is held.
    pub after_end: bool,
    /// The fallback search ran (Newton did not converge, or left a large residual).
    pub fallback: bool,
    /// The position was not usable (non-finite or absurd): the last result is repeated.
    pub held: bool,
}

/// The result of one cycle's projection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tracked {
    /// Arc length along the program path, mm, in [0, L].
    pub s_mm: f64,
    /// The plan parameter, in [0, 1].
    pub u: f64,
    /// The correction at that parameter for every axis (mm, degrees; base frame, the
    /// controller's convention), indexed by [`crate::Axis::index`].
    pub correction: [f64; 6],
    /// Distance from the position to the program path at s, mm.
    pub residual_mm: f64,
    /// Flags.
    pub flags: TrackFlags,
}

impl Tracked {
    /// Whether the position was on the plan's span (neither before the start nor after the end).
    pub fn in_range(&self) -> bool {
        !(self.flags.before_start || self.flags.after_end)
    }
}

/// A plan's parameter tracker: owns the plan's evaluator and the last parameter.
#[derive(Debug, Clone)]
pub struct PathTracker {
    eval: PlanEvaluator,
    config: TrackerConfig,
    /// Last chord-length parameter (spline) or arc length (lin), mm.
    tau: f64,
    /// Piece of the last τ (spline).
    piece: usize,
    last: Tracked,
}

/// A sanitised config: finite, non-negative windows, at least one step and two samples.
fn sanitise(c: TrackerConfig) -> TrackerConfig {
    let pos = |v: f64, d: f64| if v.is_finite() && v >= 0.0 { v } else { d };
    let d = TrackerConfig::default();
    TrackerConfig {
        back_mm: pos(c.back_mm, d.back_mm),
        forward_mm: pos(c.forward_mm, d.forward_mm),
        max_newton: c.max_newton.clamp(1, 100),
        fallback_samples: c.fallback_samples.clamp(2, 10_000),
        fallback_residual_mm: pos(c.fallback_residual_mm, d.fallback_residual_mm),
    }
}

/// Newton projection of `p` onto the spline from `tau0`, within [lo, hi]: (τ, piece, distance,
/// converged).
fn newton(
    sp: &Spline,
    p: &Vector3<f64>,
    tau0: f64,
    hint: usize,
    lo: f64,
    hi: f64,
    steps: u32,
) -> (f64, usize, f64, bool) {
    let mut tau = tau0.clamp(lo, hi);
    let mut piece = hint;
    let mut converged = false;
    let max_step = (hi - lo).max(1e-9);
    for _ in 0..steps {
        let (i, q, d1, d2) = sp.eval_tau(tau, piece);
        piece = i;
        let r = q - p;
        let f = r.dot(&d1);
        let g = d1.dot(&d1);
        let mut fp = g + r.dot(&d2);
        if fp.is_nan() || fp <= 1e-9 * g {
            // Beyond the centre of curvature: Gauss-Newton (always a descent direction).
            fp = g;
        }
        if fp.is_nan() || fp <= 0.0 {
            break;
        }
        let step = (-f / fp).clamp(-max_step, max_step);
        let next = (tau + step).clamp(lo, hi);
        let moved = (next - tau).abs();
        tau = next;
        // A step of 1e-7 mm: the next would be below 1e-12 mm (quadratic convergence).
        if moved < 1e-7 {
            converged = true;
            break;
        }
    }
    let (i, q, _, _) = sp.eval_tau(tau, piece);
    (tau, i, (q - p).norm(), converged)
}

impl PathTracker {
    /// A tracker for a plan, at the start of its path (s = 0).
    pub fn new(eval: PlanEvaluator, config: TrackerConfig) -> Self {
        let c = eval.correction_at_u(0.0);
        Self {
            eval,
            config: sanitise(config),
            tau: 0.0,
            piece: 0,
            last: Tracked {
                s_mm: 0.0,
                u: 0.0,
                correction: c.values,
                residual_mm: 0.0,
                flags: TrackFlags::default(),
            },
        }
    }

    /// The plan's evaluator.
    pub fn evaluator(&self) -> &PlanEvaluator {
        &self.eval
    }

    /// The settings in use.
    pub fn config(&self) -> TrackerConfig {
        self.config
    }

    /// The last result (at construction: s = 0).
    pub fn last(&self) -> Tracked {
        self.last
    }

    /// Restarts the warm start at arc length `s_mm` (clamped to the path; NaN is 0), e.g. for
    /// a session resumed where it was.
    pub fn warm_start(&mut self, s_mm: f64) {
        let l = self.eval.program().length_mm();
        let s = if s_mm.is_nan() {
            0.0
        } else {
            s_mm.clamp(0.0, l)
        };
        match self.eval.program().spline() {
            Some(sp) => {
                self.tau = sp.tau_at_s(s);
                self.piece = sp.piece_at_tau(self.tau, self.piece);
            }
            None => self.tau = s,
        }
    }

    /// Projects onto the whole path, without a window (nearest point; the first of equally
    /// near ones), and restarts the warm start there. Costs O(poses): for the start of a
    /// session whose position is unknown, not for every cycle.
    pub fn relocate(&mut self, position_mm: [f64; 3]) -> Tracked {
        let p = Vector3::from(position_mm);
        if !usable(&p) {
            return self.held();
        }
        if let Some(sp) = self.eval.program().spline() {
            let mut best = (f64::INFINITY, 0.0, 0usize);
            for i in 0..sp.pieces.len() {
                let (t0, t1) = (sp.tau[i], sp.tau[i + 1]);
                for k in 0..4 {
                    let tau = t0 + (t1 - t0) * f64::from(k) / 4.0;
                    let d = (sp.eval_tau(tau, i).1 - p).norm();
                    if d < best.0 {
                        best = (d, tau, i);
                    }
                }
            }
            let end = sp.tau_end();
            if (sp.eval_tau(end, sp.pieces.len() - 1).1 - p).norm() < best.0 {
                best = (0.0, end, sp.pieces.len() - 1);
            }
            let i = best.2;
            let lo = sp.tau[i.saturating_sub(1)];
            let hi = sp.tau[(i + 2).min(sp.tau.len() - 1)];
            let (tau, piece, _, _) = newton(sp, &p, best.1, i, lo, hi, self.config.max_newton);
            self.tau = tau;
            self.piece = piece;
        } else if let Some(l) = self.eval.program().line() {
            self.tau = (p - l.p0).dot(&l.dir).clamp(0.0, l.length);
        }
        self.track(position_mm)
    }

    fn held(&mut self) -> Tracked {
        let mut t = self.last;
        t.flags.held = true;
        t
    }

    /// One cycle: the parameter, correction and residual for the position `position_mm`
    /// (reported TCP position minus the applied correction's translation; base frame, mm). No
    /// allocation.
    pub fn track(&mut self, position_mm: [f64; 3]) -> Tracked {
        let p = Vector3::from(position_mm);
        if !usable(&p) {
            return self.held();
        }
        let cfg = self.config;
        let program = self.eval.program();
        let length = program.length_mm();
        let mut flags = TrackFlags::default();
        let (s, residual) = if let Some(sp) = program.spline() {
            let end = sp.tau_end();
            let lo = (self.tau - cfg.back_mm).max(0.0);
            let hi = (self.tau + cfg.forward_mm).min(end);
            let (mut tau, mut piece, mut dist, converged) =
                newton(sp, &p, self.tau, self.piece, lo, hi, cfg.max_newton);
            if !converged || dist > cfg.fallback_residual_mm {
                flags.fallback = true;
                let n = cfg.fallback_samples;
                let (mut best_d, mut best_tau, mut hint) = (f64::INFINITY, lo, piece);
                for k in 0..=n {
                    let t = lo + (hi - lo) * f64::from(k) / f64::from(n);
                    let (i, q, _, _) = sp.eval_tau(t, hint);
                    hint = i;
                    let d = (q - p).norm();
                    if d < best_d {
                        (best_d, best_tau) = (d, t);
                    }
                }
                let half = (hi - lo) / f64::from(n);
                let (t2, i2, d2, _) = newton(
                    sp,
                    &p,
                    best_tau,
                    hint,
                    (best_tau - half).max(lo),
                    (best_tau + half).min(hi),
                    cfg.max_newton,
                );
                if d2 < dist {
                    (tau, piece, dist) = (t2, i2, d2);
                }
            }
            // Before the start or past the end: the nearest point is an end and the position
            // lies beyond it along the tangent.
            if tau <= 0.0 || tau >= end {
                let (_, q, d1, _) = sp.eval_tau(tau, piece);
                let along = (p - q).dot(&d1);
                flags.before_start = tau <= 0.0 && along < 0.0;
                flags.after_end = tau >= end && along > 0.0;
            }
            self.tau = tau;
            self.piece = piece;
            (sp.s_at_tau(tau, piece), dist)
        } else if let Some(l) = program.line() {
            let along = (p - l.p0).dot(&l.dir);
            flags.before_start = along < 0.0;
            flags.after_end = along > l.length;
            let s = along.clamp(0.0, l.length);
            self.tau = s;
            (s, (l.p0 + l.dir * s - p).norm())
        } else {
            (0.0, 0.0)
        };
        let c: Correction = if self.eval.by_arc_length() {
            self.eval.correction_at_s(s)
        } else {
            // A plan by x: the paper's parameter, exactly as `correction_at_x`.
            let c = self.eval.correction_at_x(p.x);
            flags.before_start = c.u <= 0.0 && !c.in_range;
            flags.after_end = c.u >= 1.0 && !c.in_range;
            c
        };
        let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
        let out = Tracked {
            s_mm: finite(s).clamp(0.0, length),
            u: finite(c.u),
            correction: c.values.map(finite),
            residual_mm: finite(residual),
            flags,
        };
        self.last = out;
        out
    }
}

#[inline]
fn usable(p: &Vector3<f64>) -> bool {
    p.iter()
        .all(|v| v.is_finite() && v.abs() <= MAX_POSITION_MM)
}
