//! The least squares in the joint compliances.
//!
//! Eq. 6 without gravity (which a loaded-minus-unloaded difference cancels) is linear in the
//! compliances c_i = 1/k_i: the TCP's deflection twist under a wrench W (what the robot exerts
//! on the load, base frame) is
//!
//! [v; ω] = -Σ_i c_i · J_i (J_iᵀ W)
//!
//! with J_i the i-th column of the geometric Jacobian at the TCP (the planner's, at the
//! reported joints). A target at p (base frame) moves by v + ω × (p - p_TCP); a measured
//! orientation gives ω (weighted as [`ROTATION_MM_PER_RAD`]). Stacking every measured
//! coordinate gives A·c = b (mm), solved for c ≥ 0 in the relative compliances x_i = c_i / c0_i
//! (c0 from the input model), so that every column is in mm per unit of relative change.
//!
//! Non-negative least squares, exactly: the optimum of a convex problem with six unknowns is the
//! unconstrained least-squares solution on its set of positive unknowns, so the solver tries the
//! unconstrained solution on every subset of the free joints (at most 63 SVDs) and keeps the best
//! feasible one.
//!
//! A joint the poses cannot separate (its column zero, its compliance at the bound, or a
//! relative standard error above the limit) is fixed at the input model's value, the worst one
//! first, and the others are solved again.

use deflection::{Joints, RobotModel, Wrench};
use nalgebra::{DMatrix, DVector, Vector3, Vector6};

use crate::measurements::{Measurements, Pair};

/// A measured rotation of 1 rad counts as 1000 mm in the least squares: a rotation is weighted
/// like the displacement it gives a point 1 m away.
pub const ROTATION_MM_PER_RAD: f64 = 1000.0;

/// Joint names, for messages.
pub const JOINT_NAMES: [&str; 6] = ["A1", "A2", "A3", "A4", "A5", "A6"];

/// Why the identification cannot be done.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// Fewer measured coordinates than joints to identify.
    #[error(
        "{source_name}: {equations} measured coordinates for 6 joint compliances: at least 7 are needed"
    )]
    TooFewEquations {
        /// The measurement file.
        source_name: String,
        /// Measured coordinates.
        equations: usize,
    },
    /// A pair's wrench is in a frame the identification does not take.
    #[error(
        "{source_name} line {line}: pair `{id}`: the wrench must be in the tool or the base frame"
    )]
    Frame {
        /// The measurement file.
        source_name: String,
        /// Line of the pair.
        line: u64,
        /// The pair.
        id: String,
    },
    /// No pair loads the robot.
    #[error("{source_name}: no pair loads the robot (every wrench is zero)")]
    NoLoad {
        /// The measurement file.
        source_name: String,
    },
}

/// Why a joint is not identified.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "reason")]
pub enum Unidentified {
    /// No measured coordinate depends on its compliance (its column is zero).
    NotExcited,
    /// The poses do not separate it: at the measurement noise, the relative standard error
    /// its compliance would have is above the limit (its column is small or close to a
    /// combination of the others').
    NotSeparated {
        /// The relative standard error predicted from the poses and the noise.
        predicted: f64,
    },
    /// The least squares puts its compliance at the bound 0 (an infinitely stiff joint).
    AtBound,
}

impl std::fmt::Display for Unidentified {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Unidentified::NotExcited => f.write_str("no measurement depends on it"),
            Unidentified::NotSeparated { predicted } => write!(
                f,
                "relative standard error {:.1} % at the measurement noise",
                predicted * 100.0
            ),
            Unidentified::AtBound => f.write_str("the least squares puts its compliance at 0"),
        }
    }
}

/// One joint's result.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct JointEstimate {
    /// A1..A6.
    pub name: &'static str,
    /// The input model's stiffness, N·m/rad.
    pub input_stiffness: f64,
    /// The identified stiffness (the input model's when not identified), N·m/rad.
    pub stiffness: f64,
    /// Its standard error from the residuals, N·m/rad (none when not identified).
    pub stiffness_std_error: Option<f64>,
    /// The relative standard error of its compliance that the poses give at the measurement
    /// noise [`IdentifyOptions::noise_mm`] (none when not excited).
    pub predicted_relative_std_error: Option<f64>,
    /// Whether the poses identify it.
    pub identified: bool,
    /// Why not, when not.
    pub unidentified: Option<Unidentified>,
}

/// The largest residual of one target.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WorstResidual {
    /// The pair.
    pub id: String,
    /// The target.
    pub target: String,
    /// The row's line.
    pub line: u64,
    /// Length of the target's position residual, mm.
    pub residual_mm: f64,
}

/// The identification's result.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Identification {
    /// Joints 1 to 6.
    pub joints: Vec<JointEstimate>,
    /// Loaded/unloaded pairs used.
    pub pairs: usize,
    /// Measured coordinates (rows of the least squares).
    pub equations: usize,
    /// Condition number of the design matrix over all six joints with its columns scaled to
    /// unit length (independent of the units and sizes of the compliances); none when a column
    /// is zero.
    pub condition_number: Option<f64>,
    /// The same over the identified joints only.
    pub condition_number_identified: Option<f64>,
    /// RMS of the residuals (mm; rotations as [`ROTATION_MM_PER_RAD`]).
    pub residual_rms_mm: f64,
    /// RMS of the residuals with the input model's stiffness, mm.
    pub input_residual_rms_mm: f64,
    /// The target with the largest residual.
    pub worst: Option<WorstResidual>,
    /// The limit on the predicted relative standard error of an identified joint.
    pub max_relative_std_error: f64,
    /// The noise of a measured coordinate assumed, mm.
    pub noise_mm: f64,
}

impl Identification {
    /// The identified (or kept) stiffness of joints 1 to 6, N·m/rad.
    pub fn stiffness(&self) -> [f64; 6] {
        std::array::from_fn(|i| self.joints[i].stiffness)
    }

    /// The joints not identified.
    pub fn unidentified(&self) -> Vec<&JointEstimate> {
        self.joints.iter().filter(|j| !j.identified).collect()
    }

    /// Whether the residuals are of the size of the measurement noise (RMS at most twice
    /// the noise assumed): if not, joint compliance alone does not explain the measurements
    /// and the standard errors are those of a model that does not fit.
    pub fn fits(&self) -> bool {
        self.residual_rms_mm <= 2.0 * self.noise_mm
    }
}

/// The deflection twist of the TCP per unit compliance of each joint, SI: column i is
/// -J_i (J_iᵀ W) ([v (m); ω (rad)] per rad/(N·m)) for a base-frame wrench `w` (what the robot
/// exerts on the load) at joints `q`, with the planner's Jacobian.
pub fn twist_per_compliance(model: &RobotModel, q: &Joints, w: &Wrench) -> [Vector6<f64>; 6] {
    let jac = model.jacobian(q);
    let wv = w.to_vector();
    std::array::from_fn(|i| {
        let col = jac.column(i).into_owned();
        -col * col.dot(&wv)
    })
}

/// The rows a point on the tool (base frame, mm) gives: its displacement (mm) per unit
/// compliance of each joint, given the twists of [`twist_per_compliance`] and the TCP
/// (base frame, mm).
pub fn point_rows(
    twists: &[Vector6<f64>; 6],
    tcp_mm: &Vector3<f64>,
    point_mm: &Vector3<f64>,
) -> [[f64; 6]; 3] {
    let r = (point_mm - tcp_mm) * 1e-3;
    let mut rows = [[0.0; 6]; 3];
    for (i, t) in twists.iter().enumerate() {
        let v = Vector3::new(t[0], t[1], t[2]);
        let w = Vector3::new(t[3], t[4], t[5]);
        let d = (v + w.cross(&r)) * 1e3;
        for k in 0..3 {
            rows[k][i] = d[k];
        }
    }
    rows
}

/// The base-frame wrench of a pair (tool frame turned with the planner's tool rotation at the
/// pair's joints).
fn base_wrench(
    model: &RobotModel,
    pair: &Pair,
    source_name: &str,
) -> Result<Wrench, IdentifyError> {
    let r = model.tool_rotation(&pair.joints);
    pair.wrench
        .in_base(&r, None)
        .map_err(|_| IdentifyError::Frame {
            source_name: source_name.to_string(),
            line: pair.line,
            id: pair.id.clone(),
        })
}

/// What each row of the design matrix comes from.
#[derive(Debug, Clone, Copy)]
struct RowOrigin {
    pair: usize,
    observation: usize,
    position: bool,
}

/// The design matrix A (mm per rad/(N·m), one column per joint), the measured b (mm) and what
/// each row comes from.
struct Design {
    a: DMatrix<f64>,
    b: DVector<f64>,
    origin: Vec<RowOrigin>,
}

/// The least-squares problem of the measurements.
fn design(model: &RobotModel, m: &Measurements) -> Result<Design, IdentifyError> {
    let mut rows: Vec<[f64; 6]> = Vec::new();
    let mut b: Vec<f64> = Vec::new();
    let mut origin = Vec::new();
    for (pi, pair) in m.pairs.iter().enumerate() {
        let w = base_wrench(model, pair, &m.source)?;
        let twists = twist_per_compliance(model, &pair.joints, &w);
        let tcp_mm = model.forward(&pair.joints).translation.vector * 1e3;
        for (oi, o) in pair.observations.iter().enumerate() {
            let pr = point_rows(&twists, &tcp_mm, &o.unloaded_mm);
            let d = o.loaded_mm - o.unloaded_mm;
            for k in 0..3 {
                rows.push(pr[k]);
                b.push(d[k]);
                origin.push(RowOrigin {
                    pair: pi,
                    observation: oi,
                    position: true,
                });
            }
            if let Some((ru, rl)) = &o.orientation {
                // By quaternion: robust for the small rotations of a deflection.
                let rot = nalgebra::UnitQuaternion::from_rotation_matrix(&(rl * ru.inverse()))
                    .scaled_axis()
                    * ROTATION_MM_PER_RAD;
                for k in 0..3 {
                    rows.push(std::array::from_fn(|i| {
                        twists[i][3 + k] * ROTATION_MM_PER_RAD
                    }));
                    b.push(rot[k]);
                    origin.push(RowOrigin {
                        pair: pi,
                        observation: oi,
                        position: false,
                    });
                }
            }
        }
    }
    Ok(Design {
        a: DMatrix::from_fn(rows.len(), 6, |r, c| rows[r][c]),
        b: DVector::from_vec(b),
        origin,
    })
}

/// The columns of `a` that are not zero: longer than 1e-9 times the longest (a joint that no
/// measurement depends on gives a column of rounding errors).
pub fn excited_columns(a: &DMatrix<f64>) -> Vec<usize> {
    let norms: Vec<f64> = a.column_iter().map(|c| c.norm()).collect();
    let max = norms.iter().copied().fold(0.0, f64::max);
    (0..a.ncols())
        .filter(|&i| max > 0.0 && norms[i] > 1e-9 * max)
        .collect()
}

/// Condition number of `a`'s columns `cols`, each scaled to unit length; none when a column is
/// zero or the matrix is singular.
pub fn scaled_condition_number(a: &DMatrix<f64>, cols: &[usize]) -> Option<f64> {
    if cols.is_empty() || a.nrows() < cols.len() {
        return None;
    }
    let mut s = a.select_columns(cols);
    for mut c in s.column_iter_mut() {
        let n = c.norm();
        if !(n > 0.0 && n.is_finite()) {
            return None;
        }
        c /= n;
    }
    let sv = s.singular_values();
    let (max, min) = (sv.max(), sv.min());
    (min > 0.0 && (max / min).is_finite()).then_some(max / min)
}

/// Unconstrained least squares on columns `cols`: the solution and the residual sum of
/// squares, or none when those columns are rank-deficient.
fn lstsq(a: &DMatrix<f64>, b: &DVector<f64>, cols: &[usize]) -> Option<(DVector<f64>, f64)> {
    let s = a.select_columns(cols);
    let svd = s.clone().svd(true, true);
    let (max, min) = (svd.singular_values.max(), svd.singular_values.min());
    if !(min > max * 1e-12 && min > 0.0) {
        return None;
    }
    let x = svd.solve(b, 0.0).ok()?;
    let r = b - s * &x;
    Some((x, r.norm_squared()))
}

/// Non-negative least squares on columns `cols` (exact, by the subsets of `cols`): x ≥ 0 (one
/// value per entry of `cols`) and the residual sum of squares.
pub fn nnls(a: &DMatrix<f64>, b: &DVector<f64>, cols: &[usize]) -> (Vec<f64>, f64) {
    if let Some((x, rss)) = lstsq(a, b, cols)
        && x.iter().all(|v| *v >= 0.0)
    {
        return (x.iter().copied().collect(), rss);
    }
    let n = cols.len();
    let mut best = (vec![0.0; n], b.norm_squared());
    for mask in 1u32..(1 << n) {
        let subset: Vec<usize> = (0..n).filter(|k| mask & (1 << k) != 0).collect();
        let sub_cols: Vec<usize> = subset.iter().map(|&k| cols[k]).collect();
        let Some((x, rss)) = lstsq(a, b, &sub_cols) else {
            continue;
        };
        if x.iter().all(|v| *v >= 0.0) && rss < best.1 {
            let mut full = vec![0.0; n];
            for (j, &k) in subset.iter().enumerate() {
                full[k] = x[j];
            }
            best = (full, rss);
        }
    }
    best
}

/// Options of the identification.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentifyOptions {
    /// A joint whose compliance would have a relative standard error above this at the
    /// measurement noise is not identified (kept at the input model's value): 0.01 = 1 %.
    pub max_relative_std_error: f64,
    /// The standard deviation of a measured coordinate (a loaded minus an unloaded reading),
    /// mm: 0.057 = two tracker readings of 0.04 mm.
    pub noise_mm: f64,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        Self {
            max_relative_std_error: 0.01,
            noise_mm: 0.057,
        }
    }
}

/// Identifies the joint stiffness from the measurements, with `model` (the input model) for
/// the kinematics and as the value of the joints that the poses cannot separate.
///
/// Which joints the poses separate depends on the poses and the noise only: the worst joint
/// whose predicted relative standard error ([`predicted_relative_std_error`]) is above the
/// limit is fixed at the input model's value, and so on until every free joint is below it.
/// The free joints are then solved for by non-negative least squares (a joint at the bound is
/// fixed too and the rest solved again), and their standard errors come from the residuals.
pub fn identify(
    model: &RobotModel,
    m: &Measurements,
    opts: &IdentifyOptions,
) -> Result<Identification, IdentifyError> {
    let Design { a, b, origin } = design(model, m)?;
    let equations = a.nrows();
    if equations < 7 {
        return Err(IdentifyError::TooFewEquations {
            source_name: m.source.clone(),
            equations,
        });
    }
    let c0 = model.stiffness().map(|k| 1.0 / k);
    // Columns in mm per unit relative compliance.
    let mut a_rel = a.clone();
    for (i, mut col) in a_rel.column_iter_mut().enumerate() {
        col *= c0[i];
    }
    let excited = excited_columns(&a_rel);
    if excited.is_empty() {
        return Err(IdentifyError::NoLoad {
            source_name: m.source.clone(),
        });
    }
    let condition_number = if excited.len() == 6 {
        scaled_condition_number(&a_rel, &excited)
    } else {
        None
    };
    let ones = DVector::from_element(6, 1.0);
    let input_residual_rms_mm = ((&b - &a_rel * &ones).norm_squared() / equations as f64).sqrt();

    // Relative compliance per joint: fixed (at 1, the input model) or free.
    let mut fixed: [Option<Unidentified>; 6] =
        std::array::from_fn(|i| (!excited.contains(&i)).then_some(Unidentified::NotExcited));
    let limit = opts.max_relative_std_error;
    let free_of = |fixed: &[Option<Unidentified>; 6]| -> Vec<usize> {
        (0..6).filter(|&i| fixed[i].is_none()).collect()
    };
    let mut predicted = [None; 6];
    // The joints the poses separate.
    loop {
        let free = free_of(&fixed);
        let pred = predicted_relative_std_error(&a_rel, &free, opts.noise_mm);
        for (k, &i) in free.iter().enumerate() {
            predicted[i] = Some(pred[k]);
        }
        let worst = free
            .iter()
            .zip(&pred)
            .max_by(|p, q| p.1.total_cmp(q.1))
            .filter(|(_, v)| v.is_nan() || **v > limit);
        match worst {
            Some((&i, &v)) => fixed[i] = Some(Unidentified::NotSeparated { predicted: v }),
            None => break,
        }
    }
    // Their compliances, non-negative.
    let (free, fit) = loop {
        let free = free_of(&fixed);
        let fit = fit_free(&a_rel, &b, &fixed, &free);
        match free.iter().zip(&fit.x).find(|(_, x)| **x <= 0.0) {
            Some((&i, _)) => fixed[i] = Some(Unidentified::AtBound),
            None => break (free, fit),
        }
    };
    let mut x = ones.clone();
    let mut sx = [None; 6];
    for (k, &i) in free.iter().enumerate() {
        x[i] = fit.x[k];
        sx[i] = Some(fit.std_error[k]);
    }
    let residual = &b - &a_rel * &x;
    let residual_rms_mm = (residual.norm_squared() / equations as f64).sqrt();
    let worst = worst_residual(m, &origin, &residual);
    let joints = (0..6)
        .map(|i| {
            let k_in = model.joints[i].stiffness;
            // c = x·c0, k = 1/c = k_in/x; σ_k = σ_c / c² = k_in·σ_x / x².
            JointEstimate {
                name: JOINT_NAMES[i],
                input_stiffness: k_in,
                stiffness: k_in / x[i],
                stiffness_std_error: sx[i].map(|s| k_in * s / (x[i] * x[i])),
                predicted_relative_std_error: predicted[i],
                identified: fixed[i].is_none(),
                unidentified: fixed[i],
            }
        })
        .collect();
    Ok(Identification {
        joints,
        pairs: m.pairs.len(),
        equations,
        condition_number,
        condition_number_identified: scaled_condition_number(&a_rel, &free),
        residual_rms_mm,
        input_residual_rms_mm,
        worst,
        max_relative_std_error: limit,
        noise_mm: opts.noise_mm,
    })
}

struct FreeFit {
    /// Relative compliance of each free joint.
    x: Vec<f64>,
    /// Its standard error (infinite when not determined).
    std_error: Vec<f64>,
}

/// NNLS of the free joints with the fixed ones at their input value, and the standard errors
/// of the positive ones from the residual variance.
fn fit_free(
    a_rel: &DMatrix<f64>,
    b: &DVector<f64>,
    fixed: &[Option<Unidentified>; 6],
    free: &[usize],
) -> FreeFit {
    let mut rhs = b.clone();
    for (i, f) in fixed.iter().enumerate() {
        if f.is_some() {
            rhs -= a_rel.column(i);
        }
    }
    if free.is_empty() {
        return FreeFit {
            x: Vec::new(),
            std_error: Vec::new(),
        };
    }
    let (x, rss) = nnls(a_rel, &rhs, free);
    let positive: Vec<usize> = (0..free.len()).filter(|&k| x[k] > 0.0).collect();
    let mut std_error = vec![f64::INFINITY; free.len()];
    let dof = a_rel.nrows().saturating_sub(positive.len());
    if !positive.is_empty() && dof > 0 {
        let cols: Vec<usize> = positive.iter().map(|&k| free[k]).collect();
        // The residual's standard deviation as the noise.
        let s = (rss / dof as f64).sqrt();
        for (&k, e) in positive
            .iter()
            .zip(predicted_relative_std_error(a_rel, &cols, s))
        {
            std_error[k] = e;
        }
    }
    FreeFit { x, std_error }
}

fn worst_residual(
    m: &Measurements,
    origin: &[RowOrigin],
    residual: &DVector<f64>,
) -> Option<WorstResidual> {
    let mut per: std::collections::BTreeMap<(usize, usize), f64> = Default::default();
    for (r, o) in origin.iter().enumerate() {
        if o.position {
            *per.entry((o.pair, o.observation)).or_default() += residual[r] * residual[r];
        }
    }
    per.into_iter()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|((p, o), ss)| {
            let obs = &m.pairs[p].observations[o];
            WorstResidual {
                id: m.pairs[p].id.clone(),
                target: obs.target.clone(),
                line: obs.line,
                residual_mm: ss.sqrt(),
            }
        })
}

/// The standard error of each of the columns `cols` of a design matrix in relative
/// compliances, for a noise of `noise_mm` on every measured coordinate:
/// noise · sqrt(diag((AᵀA)⁻¹)) over those columns (by SVD); infinite for a column the others
/// make indistinguishable.
pub fn predicted_relative_std_error(
    a_rel: &DMatrix<f64>,
    cols: &[usize],
    noise_mm: f64,
) -> Vec<f64> {
    if cols.is_empty() {
        return Vec::new();
    }
    let svd = a_rel.select_columns(cols).svd(false, true);
    let Some(vt) = svd.v_t else {
        return vec![f64::INFINITY; cols.len()];
    };
    (0..cols.len())
        .map(|j| {
            let var: f64 = (0..svd.singular_values.len())
                .map(|r| {
                    let s = svd.singular_values[r];
                    if s > 0.0 {
                        (vt[(r, j)] / s).powi(2)
                    } else {
                        f64::INFINITY
                    }
                })
                .sum();
            noise_mm * var.sqrt()
        })
        .collect()
}
