//! What the monitor shows that does not change during a run: the title, the plan (its
//! fingerprint and its correction curve, drawn behind the live values) and the configuration
//! files with their SHA-256.

use std::path::Path;

use plan::{Axis, Plan, PlanEvaluator};
use serde::Serialize;
use serde::ser::{SerializeMap, Serializer};

use crate::record::axis_key;

/// A file the run was made from, and its SHA-256.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Fingerprint {
    /// What it is (`plan`, `settings`, `ethernet config`, ...).
    pub role: String,
    /// Where it was read from (as given), or a name for an embedded default.
    pub path: String,
    /// SHA-256 of its content, lower-case hex.
    pub sha256: String,
}

impl Fingerprint {
    /// The fingerprint of content already read.
    pub fn of_bytes(role: &str, path: &str, bytes: &[u8]) -> Self {
        Self {
            role: role.to_owned(),
            path: path.to_owned(),
            sha256: plan::file::sha256_hex(bytes),
        }
    }

    /// Reads the file and fingerprints it.
    pub fn of_file(role: &str, path: &Path) -> std::io::Result<Self> {
        let bytes = std::fs::read(path)?;
        Ok(Self::of_bytes(role, &path.display().to_string(), &bytes))
    }
}

/// The plan's real-time correction sampled over u, for the page to draw behind the live
/// values: mm for x, y, z and degrees for A, B, C; zero on axes the plan does not carry.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanCurve {
    /// The axes the plan corrects (`x`, `y`, `z`, `a`, `b`, `c`).
    #[serde(serialize_with = "ser_axis_list")]
    pub axes: Vec<Axis>,
    /// The sample parameters, 0 to 1.
    pub u: Vec<f64>,
    /// The correction at each sample, per axis.
    #[serde(serialize_with = "ser_curves")]
    pub correction: Vec<[f64; 6]>,
}

fn ser_axis_list<S: Serializer>(v: &[Axis], s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq(v.iter().map(|a| axis_key(*a)))
}

fn ser_curves<S: Serializer>(v: &[[f64; 6]], s: S) -> Result<S::Ok, S::Error> {
    let mut m = s.serialize_map(Some(6))?;
    for axis in Axis::ALL {
        let column: Vec<f64> = v.iter().map(|c| c[axis.index()]).collect();
        m.serialize_entry(axis_key(axis), &column)?;
    }
    m.end()
}

impl PlanCurve {
    /// Samples the plan's correction at `samples` (at least 2) evenly spaced u.
    pub fn from_plan(plan: &Plan, samples: usize) -> Self {
        let eval = PlanEvaluator::new(plan);
        let n = samples.max(2);
        let u: Vec<f64> = (0..n).map(|i| i as f64 / (n - 1) as f64).collect();
        let correction = u.iter().map(|&u| eval.correction_at_u(u).values).collect();
        Self {
            axes: eval.axes().collect(),
            u,
            correction,
        }
    }
}

/// The monitor's fixed facts, passed in at start.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct MonitorInfo {
    /// Shown as the page's title (e.g. `fsw-rsi serve` or `fsw-rsi experiment: compensated`).
    pub title: String,
    /// The plan's fingerprint (SHA-256 of its JSON, as the server logs it).
    pub plan: Option<Fingerprint>,
    /// The plan's correction curve.
    #[serde(skip)]
    pub plan_curve: Option<PlanCurve>,
    /// The configuration files (settings, Ethernet config, robot model, ...).
    pub config: Vec<Fingerprint>,
    /// Whether the records carry a simulator's ground truth (deviation, true force).
    pub simulated: bool,
    /// What the six corrections in the records are: `cartesian` (RKorr: X, Y, Z mm, A, B, C
    /// degrees, base frame) or `joint` (AK: A1..A6 degrees; the page then labels them so and
    /// does not draw the plan's Cartesian curves behind them).
    pub correction: rsi_proto::CorrectionSpace,
}

impl MonitorInfo {
    /// Facts with a title and nothing else.
    pub fn new(title: impl Into<String>) -> Self {
        Self {
            title: title.into(),
            ..Self::default()
        }
    }

    /// Adds the plan: its fingerprint ([`Plan::sha256`], the identity the server logs) under
    /// `path`, and its correction sampled at 501 points.
    pub fn with_plan(mut self, path: &str, plan: &Plan) -> Self {
        self.plan = Some(Fingerprint {
            role: "plan".into(),
            path: path.to_owned(),
            sha256: plan.sha256(),
        });
        self.plan_curve = Some(PlanCurve::from_plan(plan, 501));
        self
    }

    /// Adds a configuration file's fingerprint.
    pub fn with_config(mut self, fingerprint: Fingerprint) -> Self {
        self.config.push(fingerprint);
        self
    }

    /// Says what the six corrections in the records are (Cartesian by default).
    pub fn with_correction(mut self, space: rsi_proto::CorrectionSpace) -> Self {
        self.correction = space;
        self
    }

    /// Marks the run as a simulation (the page then expects the true deviation and force).
    pub fn simulated(mut self, simulated: bool) -> Self {
        self.simulated = simulated;
        self
    }
}
