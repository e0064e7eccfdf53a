//! Error types of the finishing library.
//!
//! Every error that comes from an input file names the file, the 1-based line and the field
//! (column name) and says what was expected. Degenerate calibration poses and ill-posed geometry
//! are typed errors, never panics.

use std::path::PathBuf;

/// A bad CSV input: which file, which line (1-based, the header is line 1), which field, and
/// what was expected.
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    /// The file could not be opened or read.
    #[error("{file}: cannot read")]
    Io {
        /// The file.
        file: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The CSV layer itself failed (unbalanced quotes, ragged rows, invalid UTF-8).
    #[error("{file}:{line}: malformed CSV: {message}")]
    Malformed {
        /// The file.
        file: PathBuf,
        /// 1-based line number.
        line: u64,
        /// What the CSV reader said.
        message: String,
    },
    /// A required column is missing from the header.
    #[error("{file}:1: missing column `{field}` (expected header: {expected})")]
    MissingColumn {
        /// The file.
        file: PathBuf,
        /// The missing column name.
        field: String,
        /// The header that was expected.
        expected: String,
    },
    /// A field could not be parsed or is out of range.
    #[error("{file}:{line}: field `{field}` = {value:?}: expected {expected}")]
    Field {
        /// The file.
        file: PathBuf,
        /// 1-based line number.
        line: u64,
        /// Column name.
        field: String,
        /// The text found.
        value: String,
        /// What was expected.
        expected: String,
    },
    /// The file has a header but no data rows.
    #[error("{file}: no data rows")]
    Empty {
        /// The file.
        file: PathBuf,
    },
}

/// Why a circle or sphere fit failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Fewer valid (finite) points than the fit needs.
    #[error("too few valid points: {found}, need at least {needed}")]
    TooFewPoints {
        /// Valid points found.
        found: usize,
        /// Minimum needed.
        needed: usize,
    },
    /// The points are (nearly) collinear or coplanar, so the fit is singular.
    #[error("degenerate point set: {0}")]
    Degenerate(String),
    /// The iteration did not converge.
    #[error("fit did not converge after {0} iterations")]
    NoConvergence(usize),
}

/// Why a calibration stage or refinement failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// Not enough usable poses in a group.
    #[error("{stage}: {found} usable poses, need at least {needed}")]
    TooFewPoses {
        /// Which stage ("stage 1 (translations)", ...).
        stage: &'static str,
        /// Usable poses found.
        found: usize,
        /// Minimum needed.
        needed: usize,
    },
    /// The translation-only poses do not share one flange orientation.
    #[error(
        "stage 1 (translations): pose {index} is rotated by {angle_deg:.4} deg from pose 0 (tolerance {tolerance_deg} deg); stage 1 needs a constant flange orientation"
    )]
    TranslationPosesRotate {
        /// 0-based index of the pose within the group.
        index: usize,
        /// Rotation from the first pose, degrees.
        angle_deg: f64,
        /// Tolerance, degrees.
        tolerance_deg: f64,
    },
    /// The translation differences are (nearly) collinear: R_L is not determined.
    #[error(
        "stage 1 (translations): the translation differences are collinear (second/first singular value {ratio:.2e} < {min_ratio:.2e}); move the flange in at least two non-parallel directions"
    )]
    CollinearTranslations {
        /// Second over first singular value of the robot translation differences.
        ratio: f64,
        /// Threshold.
        min_ratio: f64,
    },
    /// All relative rotations share one axis: t_L is not determined along that axis.
    #[error(
        "stage 2 (rotations): the rotations share a single axis (smallest/largest singular value {ratio:.2e} < {min_ratio:.2e}); rotate about at least two non-parallel axes"
    )]
    SingleRotationAxis {
        /// Smallest over largest singular value of the stacked (R^{n-1} - R^n).
        ratio: f64,
        /// Threshold.
        min_ratio: f64,
    },
    /// The joint refinement's normal equations are singular.
    #[error("joint refinement: singular normal equations ({0})")]
    Singular(String),
    /// A sphere-centre or fit failure in one profile made a stage impossible.
    #[error("{0}")]
    Fit(#[from] FitError),
}

/// Why the corner analysis or path generation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    /// A parameter is out of range.
    #[error("invalid {name} = {value}: expected {expected}")]
    Parameter {
        /// Parameter name.
        name: &'static str,
        /// Value given.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// The scan has too few profiles.
    #[error("the scan has {0} profiles, need at least 2")]
    TooFewProfiles(usize),
    /// A face window selected too few points.
    #[error("{face} face: {found} points in the laser-x window, need at least {needed}")]
    TooFewFacePoints {
        /// "top" or "side".
        face: &'static str,
        /// Points found.
        found: usize,
        /// Minimum needed.
        needed: usize,
    },
    /// The fitted faces are (nearly) parallel, so there is no corner line.
    #[error("top and side faces are nearly parallel (angle {angle_deg:.3} deg)")]
    FacesParallel {
        /// Angle between the normals, degrees.
        angle_deg: f64,
    },
    /// The entry or exit plane is (nearly) parallel to the corner line.
    #[error("{which} plane is nearly parallel to the corner line (|n . y_t| = {dot:.3})")]
    EndPlaneParallel {
        /// "entry" or "exit".
        which: &'static str,
        /// |n . y_t|.
        dot: f64,
    },
    /// No point lies in the weld band, so there is no flash height.
    #[error("no valid point in the weld band (lateral 0..{width_mm} mm from the side face)")]
    EmptyBand {
        /// Band width, mm.
        width_mm: f64,
    },
    /// Tool axis permutation is not a rotation.
    #[error(
        "tool axes `{0}`: expected three signed axes from nt, ns, yt forming a right-handed frame, e.g. `nt,ns,yt` or `nt,yt,-ns`"
    )]
    ToolAxes(String),
    /// A plane fit failed.
    #[error("{face} plane: {source}")]
    Fit {
        /// Which plane.
        face: &'static str,
        /// The fit error.
        #[source]
        source: FitError,
    },
}

/// Why a stability computation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CuttingError {
    /// A parameter is out of range.
    #[error("invalid {name} = {value}: expected {expected}")]
    Parameter {
        /// Parameter name.
        name: &'static str,
        /// Value given.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// No chatter frequency in the FRF gives a positive stability limit.
    #[error(
        "no positive stability limit at a_e = {radial_depth_mm} mm: the FRF has no real part of the right sign"
    )]
    NoLimit {
        /// Radial depth, mm.
        radial_depth_mm: f64,
    },
    /// No modal model could be fitted to the FRF (semi-discretisation).
    #[error("modal fit of the FRF's {direction} direction: {message}")]
    ModalFit {
        /// "x" or "y".
        direction: &'static str,
        /// What went wrong.
        message: String,
    },
    /// The FRF's magnitude is implausible for a tool tip (wrong units).
    #[error("{0}")]
    ImplausibleFrf(String),
    /// The SVG plot could not be drawn or written.
    #[error("stability lobe plot: {0}")]
    Plot(String),
}
