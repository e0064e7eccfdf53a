//! Building a plan: deflection along the CAD path (Eq. 6), compensation added (Eq. 12), one
//! Bézier fit per axis with the order raised until the tolerance holds (paper §3).

use std::collections::BTreeMap;
use std::path::Path;

use bezier::{FitError, FitOptions, Parametrisation, ParametrisationError};
use deflection::{
    AnalysisError, Configuration, ModelError, PoseAnalysis, ProcessWrench, RobotModel,
};

use crate::axis::Axis;
use crate::format::{
    AxisPlan, FORMAT, Nominal, OrderChoice, Plan, PlanInputs, PosesInfo, Range, RobotInfo, VERSION,
    WrenchInfo,
};
use crate::poses::{PosePath, unwrap_degrees};

/// Default fit tolerance: the paper's ξ = 0.01 (mm for lengths, degrees for angles).
pub const DEFAULT_TOLERANCE: f64 = 0.01;
/// Default highest order tried when the order is chosen automatically.
pub const DEFAULT_MAX_ORDER: usize = 20;
/// The paper's planned axes.
pub const PAPER_AXES: [Axis; 3] = [Axis::Y, Axis::Z, Axis::B];
/// Samples over u in [0, 1] used for the correction range of a plan.
const RANGE_SAMPLES: usize = 1001;

/// Loads a robot model file, or the embedded KR500-2MT for `None`, with its provenance.
pub fn load_robot(path: Option<&Path>) -> Result<(RobotModel, RobotInfo), ModelError> {
    match path {
        None => {
            let model = RobotModel::kr500_2mt();
            let info = RobotInfo {
                name: model.name.clone(),
                source: "<embedded kr500-2mt.toml>".into(),
                sha256: crate::file::sha256_hex(deflection::model::KR500_2MT_TOML.as_bytes()),
            };
            Ok((model, info))
        }
        Some(p) => {
            let source_name = p.display().to_string();
            let text = std::fs::read_to_string(p).map_err(|error| ModelError::Io {
                source_name: source_name.clone(),
                error,
            })?;
            let model = RobotModel::from_toml_str(&text, &source_name)?;
            let info = RobotInfo {
                name: model.name.clone(),
                source: source_name,
                sha256: crate::file::sha256_hex(text.as_bytes()),
            };
            Ok((model, info))
        }
    }
}

/// What to plan.
#[derive(Debug, Clone)]
pub struct PlanRequest<'a> {
    /// The CAD path (TCP poses, base frame).
    pub path: &'a PosePath,
    /// The robot model.
    pub robot: &'a RobotModel,
    /// Where the model came from.
    pub robot_info: RobotInfo,
    /// The process wrench.
    pub wrench: ProcessWrench,
    /// Inverse-kinematics configuration.
    pub configuration: Configuration,
    /// Axes to fit (x is the parameter; fitting it is allowed and exact at order 1).
    pub axes: Vec<Axis>,
    /// Axes that get the compensation added; a subset of `axes`.
    pub compensate: Vec<Axis>,
    /// Largest acceptable fit error at the CAD poses (mm for lengths, degrees for angles).
    pub tolerance: f64,
    /// Fixed order, or automatic up to a maximum.
    pub order: OrderChoice,
}

impl<'a> PlanRequest<'a> {
    /// The paper's request on a path: axes y, z, B all compensated, tolerance 0.01, order
    /// automatic up to [`DEFAULT_MAX_ORDER`], default configuration, the paper's wrench.
    pub fn paper(path: &'a PosePath, robot: &'a RobotModel, robot_info: RobotInfo) -> Self {
        Self {
            path,
            robot,
            robot_info,
            wrench: ProcessWrench::paper(),
            configuration: Configuration::default(),
            axes: PAPER_AXES.to_vec(),
            compensate: PAPER_AXES.to_vec(),
            tolerance: DEFAULT_TOLERANCE,
            order: OrderChoice::Max(DEFAULT_MAX_ORDER),
        }
    }
}

/// Why a plan could not be made. Errors that come from one pose name its source line.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The request itself is inconsistent.
    #[error("{field}: {problem}")]
    Request {
        /// The option at fault (`--compensate`, `--tolerance`...).
        field: &'static str,
        /// What was expected.
        problem: String,
    },
    /// A pose has no inverse kinematics in the configuration.
    #[error("{source_name} line {line}: {error}")]
    Unreachable {
        /// The pose file.
        source_name: String,
        /// The line of the pose.
        line: u64,
        /// The kinematic error (names the pose).
        error: AnalysisError,
    },
    /// The path cannot be parametrised by x.
    #[error("{source_name} line {line}: {problem}")]
    Parametrisation {
        /// The pose file.
        source_name: String,
        /// The line of the offending pose (0 if none).
        line: u64,
        /// What is wrong.
        problem: String,
    },
    /// A fit failed.
    #[error("axis {axis}: {error}")]
    Fit {
        /// The axis.
        axis: Axis,
        /// The fit error.
        error: FitError,
    },
}

/// A plan and what it was computed from, for reports and plots.
#[derive(Debug, Clone)]
pub struct PlanOutcome {
    /// The plan.
    pub plan: Plan,
    /// The model's result at every CAD pose.
    pub analyses: Vec<PoseAnalysis>,
    /// u of every CAD pose.
    pub u: Vec<f64>,
    /// CAD value of every axis at every pose (angles unwrapped), mm or degrees.
    pub cad: BTreeMap<Axis, Vec<f64>>,
    /// Planned (CAD plus compensation where compensated) value of each fitted axis.
    pub planned: BTreeMap<Axis, Vec<f64>>,
    /// Notes for the user (e.g. a fixed order that misses the tolerance).
    pub warnings: Vec<String>,
}

/// The paper's plan on the embedded path and model (compensated y, z, B; tolerance 0.01; order
/// automatic): what `fsw-rsi plan` makes with no arguments.
pub fn paper_plan() -> Plan {
    let path = PosePath::paper();
    let (robot, info) = load_robot(None).expect("the embedded model is valid");
    build_plan(&PlanRequest::paper(&path, &robot, info))
        .expect("the paper's plan builds")
        .plan
}

/// Computes the model along the path: one analysis per pose, errors naming the line.
pub fn analyse_path(
    robot: &RobotModel,
    path: &PosePath,
    wrench: &ProcessWrench,
    configuration: Configuration,
) -> Result<Vec<PoseAnalysis>, PlanError> {
    path.poses
        .iter()
        .enumerate()
        .map(|(i, p)| {
            robot
                .analyse(p, wrench, configuration)
                .map_err(|error| PlanError::Unreachable {
                    source_name: path.source.clone(),
                    line: path.line_of(i),
                    error,
                })
        })
        .collect()
}

/// Builds the plan (paper §3.3): compensation per pose, added to the CAD values of the
/// compensated axes, each fitted axis fitted in u (by x).
pub fn build_plan(req: &PlanRequest<'_>) -> Result<PlanOutcome, PlanError> {
    if req.axes.is_empty() {
        return Err(PlanError::Request {
            field: "--axes",
            problem: "at least one axis must be fitted".into(),
        });
    }
    if let Some(a) = req.compensate.iter().find(|a| !req.axes.contains(a)) {
        return Err(PlanError::Request {
            field: "--compensate",
            problem: format!("axis {a} is compensated but not fitted: add it to --axes"),
        });
    }
    if !(req.tolerance.is_finite() && req.tolerance > 0.0) {
        return Err(PlanError::Request {
            field: "--tolerance",
            problem: format!("must be a finite number > 0, got {}", req.tolerance),
        });
    }
    let path = req.path;
    let analyses = analyse_path(req.robot, path, &req.wrench, req.configuration)?;

    let mut cad: BTreeMap<Axis, Vec<f64>> = BTreeMap::new();
    for axis in Axis::ALL {
        let mut v: Vec<f64> = path
            .poses
            .iter()
            .map(|p| p.to_array()[axis.index()])
            .collect();
        if axis.is_angle() {
            unwrap_degrees(&mut v);
        }
        cad.insert(axis, v);
    }
    let xs = &cad[&Axis::X];
    let (parametrisation, u) = Parametrisation::by_x(xs).map_err(|e| {
        let (line, problem) = match &e {
            ParametrisationError::NotMonotonic {
                index,
                previous,
                value,
                direction,
            } => (
                path.line_of(*index),
                format!(
                    "x = {value} mm breaks the strictly {direction} x of the path (line {}: x = \
                     {previous} mm); parametrising by x needs x strictly monotonic along the seam",
                    path.line_of(index - 1)
                ),
            ),
            ParametrisationError::NonFinite { index, .. } => (path.line_of(*index), e.to_string()),
            _ => (0, e.to_string()),
        };
        PlanError::Parametrisation {
            source_name: path.source.clone(),
            line,
            problem,
        }
    })?;

    let unwrapped = |i: usize| {
        let mut v = [0.0; 6];
        for axis in Axis::ALL {
            v[axis.index()] = cad[&axis][i];
        }
        deflection::KukaPose::from_array(v)
    };
    let nominal = Nominal::Line {
        start: unwrapped(0),
        end: unwrapped(path.poses.len() - 1),
    };

    let mut warnings = Vec::new();
    let mut axes = BTreeMap::new();
    let mut planned = BTreeMap::new();
    for &axis in &req.axes {
        let compensated = req.compensate.contains(&axis);
        let comp: Vec<f64> = analyses
            .iter()
            .map(|a| {
                if compensated {
                    a.compensation.0.to_array()[axis.index()]
                } else {
                    0.0
                }
            })
            .collect();
        let values: Vec<f64> = cad[&axis].iter().zip(&comp).map(|(c, d)| c + d).collect();
        let fit = match req.order {
            OrderChoice::Fixed(n) => {
                let f =
                    bezier::fit(&u, &values, n).map_err(|error| PlanError::Fit { axis, error })?;
                if f.max_error > req.tolerance {
                    warnings.push(format!(
                        "axis {axis}: order {n} leaves a max error of {:.4} {}, above the tolerance {} {}",
                        f.max_error,
                        axis.unit(),
                        req.tolerance,
                        axis.unit()
                    ));
                }
                f
            }
            OrderChoice::Max(max_order) => {
                let opts = FitOptions {
                    tolerance: req.tolerance,
                    min_order: 1,
                    max_order,
                };
                bezier::fit_to_tolerance(&u, &values, &opts)
                    .map_err(|error| PlanError::Fit { axis, error })?
            }
        };
        let (mut cmin, mut cmax) = (f64::INFINITY, f64::NEG_INFINITY);
        for k in 0..RANGE_SAMPLES {
            let uk = k as f64 / (RANGE_SAMPLES - 1) as f64;
            let c = fit.curve.eval(uk) - nominal.at(axis, uk);
            cmin = cmin.min(c);
            cmax = cmax.max(c);
        }
        let range = |v: &[f64]| Range {
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        };
        axes.insert(
            axis,
            AxisPlan {
                unit: axis.unit().into(),
                order: fit.curve.order(),
                control_points: fit.curve.control_points().to_vec(),
                max_error: fit.max_error,
                rms_error: fit.rms_error,
                compensated,
                compensation: range(&comp),
                correction: Range {
                    min: cmin,
                    max: cmax,
                },
            },
        );
        planned.insert(axis, values);
    }

    let w = req.wrench.wrench;
    let plan = Plan {
        format: FORMAT.into(),
        version: VERSION,
        parametrisation,
        nominal,
        axes,
        inputs: PlanInputs {
            robot: req.robot_info.clone(),
            poses: PosesInfo {
                source: path.source.clone(),
                count: path.poses.len(),
                sha256: path.sha256.clone(),
            },
            wrench: WrenchInfo {
                force_n: [w.force.x, w.force.y, w.force.z],
                torque_nm: [w.torque.x, w.torque.y, w.torque.z],
                frame: req.wrench.frame,
            },
            configuration: req.configuration,
            compensate: req.compensate.clone(),
            tolerance: req.tolerance,
            order: req.order,
        },
    };
    Ok(PlanOutcome {
        plan,
        analyses,
        u,
        cad,
        planned,
        warnings,
    })
}

impl Plan {
    /// A short table: axis, order, max and RMS fit error, compensation and correction ranges.
    pub fn summary_table(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!(
            "plan of {} poses from {} ({}), parametrised by x from {:.3} to {:.3} mm\n",
            self.inputs.poses.count,
            self.inputs.poses.source,
            self.inputs.robot.name,
            match self.parametrisation {
                Parametrisation::ByX { x0, .. } => x0,
                _ => f64::NAN,
            },
            match self.parametrisation {
                Parametrisation::ByX { x1, .. } => x1,
                _ => f64::NAN,
            },
        ));
        s.push_str(
            "axis  unit  order  max error   rms error   compensation range     correction range\n",
        );
        for (axis, a) in &self.axes {
            s.push_str(&format!(
                "{:<4}  {:<4}  {:>5}  {:>9.6}   {:>9.6}   {:>9.4} .. {:<9.4}  {:>9.4} .. {:<9.4}\n",
                axis.to_string(),
                a.unit,
                a.order,
                a.max_error,
                a.rms_error,
                a.compensation.min,
                a.compensation.max,
                a.correction.min,
                a.correction.max
            ));
        }
        s
    }
}
