//! Evaluating a plan once per controller cycle: the correction at a parameter (u, x or the arc
//! length s), the program path, the planned pose. No heap allocation, no failure.

use bezier::{BezierCurve, Parametrisation};
use deflection::KukaPose;

use crate::axis::Axis;
use crate::correction::apply_correction;
use crate::format::Plan;
use crate::program::{Program, ProgramError, ProgramPath};
use crate::segments::eval_segments;

/// The real-time correction P_ext at one parameter (base frame; mm for x, y, z, degrees for A,
/// B, C; zero on axes the plan does not carry), in the controller's convention
/// ([`crate::correction`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correction {
    /// The plan parameter used, clamped to [0, 1] (by x: u of Eq. 8; by arc length:
    /// (s - s0) / (s1 - s0)).
    pub u: f64,
    /// False when the position was outside the plan's range (u clamped to an end).
    pub in_range: bool,
    /// Correction per axis, indexed by [`Axis::index`].
    pub values: [f64; 6],
}

#[derive(Debug, Clone)]
enum Curve {
    /// By x: one curve in u.
    Single(BezierCurve),
    /// By arc length: one curve per segment (breaks in [`PlanEvaluator`]).
    Segments(Vec<BezierCurve>),
}

#[derive(Debug, Clone)]
struct AxisEval {
    axis: Axis,
    curve: Curve,
    /// With the `lin` program the curves are absolute: the line's value at u = 0 and u = 1,
    /// subtracted to give the correction.
    line: Option<(f64, f64)>,
}

/// A plan prepared for per-cycle evaluation.
#[derive(Debug, Clone)]
pub struct PlanEvaluator {
    parametrisation: Parametrisation,
    program: ProgramPath,
    /// Arc-length plans: segment starts, then the end of the last (mm).
    breaks: Vec<f64>,
    axes: Vec<AxisEval>,
}

impl PlanEvaluator {
    /// Prepares a validated plan ([`Plan::validate`]). A plan whose program path cannot be
    /// prepared (only possible for a plan that fails validation) gives an evaluator that
    /// corrects nothing; use [`PlanEvaluator::try_new`] to see the error.
    pub fn new(plan: &Plan) -> Self {
        Self::try_new(plan).unwrap_or_else(|_| {
            let zero = KukaPose::default();
            let mut one = zero;
            one.x = 1.0;
            Self {
                parametrisation: plan.parametrisation,
                // A unit line cannot fail.
                program: ProgramPath::new(&Program::Lin {
                    start: zero,
                    end: one,
                })
                .unwrap_or_else(|_| unreachable!("a unit line is a valid program")),
                breaks: Vec::new(),
                axes: Vec::new(),
            }
        })
    }

    /// Prepares a plan, or says why its program path is unusable.
    pub fn try_new(plan: &Plan) -> Result<Self, ProgramError> {
        let program = ProgramPath::new(&plan.program)?;
        let by_x = matches!(plan.parametrisation, Parametrisation::ByX { .. });
        let mut breaks = Vec::new();
        let axes = plan
            .axes
            .iter()
            .filter_map(|(&axis, a)| {
                let curve = if by_x {
                    Curve::Single(BezierCurve::new(a.control_points.clone()).ok()?)
                } else {
                    if breaks.is_empty() {
                        breaks = a.segments.iter().map(|g| g.start).collect();
                        breaks.push(a.segments.last()?.end);
                    }
                    let curves: Vec<BezierCurve> = a
                        .segments
                        .iter()
                        .map(|g| BezierCurve::new(g.control_points.clone()).ok())
                        .collect::<Option<_>>()?;
                    if curves.len() + 1 != breaks.len() {
                        return None;
                    }
                    Curve::Segments(curves)
                };
                let line = match &plan.program {
                    Program::Lin { start, end } => {
                        Some((start.to_array()[axis.index()], end.to_array()[axis.index()]))
                    }
                    Program::Spline { .. } => None,
                };
                Some(AxisEval { axis, curve, line })
            })
            .collect();
        Ok(Self {
            parametrisation: plan.parametrisation,
            program,
            breaks,
            axes,
        })
    }

    /// The axes the plan corrects.
    pub fn axes(&self) -> impl Iterator<Item = Axis> + '_ {
        self.axes.iter().map(|a| a.axis)
    }

    /// The plan's parametrisation.
    pub fn parametrisation(&self) -> Parametrisation {
        self.parametrisation
    }

    /// Whether the plan is parametrised by the arc length (its parameter comes from projecting
    /// the reported position onto the program path, [`crate::track::PathTracker`]).
    pub fn by_arc_length(&self) -> bool {
        matches!(self.parametrisation, Parametrisation::ArcLength { .. })
    }

    /// The program path.
    pub fn program(&self) -> &ProgramPath {
        &self.program
    }

    /// u for a reported x (mm), unclamped. Meaningful for a plan by x only: an arc-length plan
    /// gives NaN (no u follows from x alone).
    #[inline]
    pub fn u_from_x(&self, x: f64) -> f64 {
        match self.parametrisation {
            Parametrisation::ByX { .. } => self.parametrisation.u_from_x(x),
            _ => f64::NAN,
        }
    }

    /// The correction at the robot's reported x (mm, base frame), for a plan by x. A
    /// non-finite x, and any x for an arc-length plan (whose parameter needs the whole
    /// position: [`crate::track::PathTracker`]), give u = 0 flagged out of range; the caller
    /// decides to hold.
    #[inline]
    pub fn correction_at_x(&self, x: f64) -> Correction {
        let u = self.u_from_x(x);
        self.correction_at_u(u)
    }

    /// The correction at parameter `u` (the plan's parameter normalised to [0, 1]); u outside
    /// [0, 1] (or NaN) is clamped and flagged.
    #[inline]
    pub fn correction_at_u(&self, u: f64) -> Correction {
        let in_range = (0.0..=1.0).contains(&u);
        let u = if u.is_nan() { 0.0 } else { u.clamp(0.0, 1.0) };
        let mut values = [0.0; 6];
        match self.parametrisation {
            Parametrisation::ByX { .. } => {
                for a in &self.axes {
                    values[a.axis.index()] = self.axis_correction(a, u, u);
                }
            }
            _ => {
                let s = self.parametrisation.from_u(u);
                for a in &self.axes {
                    values[a.axis.index()] = self.axis_correction(a, u, s);
                }
            }
        }
        Correction {
            u,
            in_range,
            values,
        }
    }

    /// The correction at arc length `s` (mm) along the program path; s outside [0, L] (or
    /// NaN) is clamped and flagged. For a plan by x, u is that of the program's x at s.
    #[inline]
    pub fn correction_at_s(&self, s: f64) -> Correction {
        let in_range = (0.0..=self.program.length_mm()).contains(&s);
        let mut c = match self.parametrisation {
            Parametrisation::ByX { .. } => {
                let x = self.program.position_at_s(s).x;
                self.correction_at_u(self.parametrisation.u_from_x(x))
            }
            _ => {
                let s = if s.is_nan() {
                    0.0
                } else {
                    s.clamp(0.0, self.program.length_mm())
                };
                self.correction_at_u(self.parametrisation.u_from(s))
            }
        };
        c.in_range &= in_range;
        c
    }

    /// One axis's correction at normalised u and at the curve's own coordinate `c` (u for a
    /// plan by x, s for an arc-length plan).
    #[inline]
    fn axis_correction(&self, a: &AxisEval, u: f64, c: f64) -> f64 {
        let value = match &a.curve {
            Curve::Single(curve) => curve.eval(c),
            Curve::Segments(curves) => eval_segments(&self.breaks, curves, c),
        };
        match a.line {
            Some((l0, l1)) => value - (l0 + u * (l1 - l0)),
            None => value,
        }
    }

    /// The planned absolute value of `axis` at `u` (clamped), or `None` if not planned: the
    /// curve itself with the `lin` program, the corrected program pose's value with `spline`
    /// ([`PlanEvaluator::planned_pose_at_u`]).
    pub fn planned_at_u(&self, axis: Axis, u: f64) -> Option<f64> {
        let u = if u.is_nan() { 0.0 } else { u.clamp(0.0, 1.0) };
        let a = self.axes.iter().find(|a| a.axis == axis)?;
        if a.line.is_some() {
            let c = match self.parametrisation {
                Parametrisation::ByX { .. } => u,
                _ => self.parametrisation.from_u(u),
            };
            Some(match &a.curve {
                Curve::Single(curve) => curve.eval(c),
                Curve::Segments(curves) => eval_segments(&self.breaks, curves, c),
            })
        } else {
            Some(self.planned_pose_at_u(u).to_array()[axis.index()])
        }
    }

    /// The program's pose at the plan parameter `u` (clamped): for a plan by x, the line's pose
    /// at that u (angles interpolated linearly); for an arc-length plan the program path at
    /// s(u).
    pub fn program_pose_at_u(&self, u: f64) -> KukaPose {
        let u = if u.is_nan() { 0.0 } else { u.clamp(0.0, 1.0) };
        match self.parametrisation {
            Parametrisation::ByX { .. } => self.program.pose_at_s(u * self.program.length_mm()),
            _ => self.program.pose_at_s(self.parametrisation.from_u(u)),
        }
    }

    /// The planned pose at `u` (clamped): the program pose with the correction applied in the
    /// controller's convention ([`apply_correction`]). Base frame, mm, degrees.
    pub fn planned_pose_at_u(&self, u: f64) -> KukaPose {
        let c = self.correction_at_u(u);
        apply_correction(&self.program_pose_at_u(c.u), &c.values)
    }
}
