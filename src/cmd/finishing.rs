//! Commands of the second system (scan-based finishing, crate `finishing`): `calibrate`,
//! `finish-path`, `cutting` and `finishing-gen-data`. Thin: argument parsing, file I/O and
//! printing; every computation is in the library. Units: mm and degrees on the command line and
//! in files (see docs/finishing.md).

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::{Args, Subcommand, ValueEnum};
use finishing::calib::{
    CalibrationConfig, CalibrationReport, JointOptions, Method, QualityOptions,
    SphereProfileConfig, YSign, assess, calibrate, read_calibration_json, validate,
};
use finishing::corner::{
    CornerConfig, Orthogonalisation, PathConfig, PathReport, ToolFrame, finish_path, write_path_csv,
};
use finishing::cutting::{
    CriticalRow, CuttingParams, DepthChoice, Frf, MillingMode, StabilityMethod, ZOA_LOW_IMMERSION,
    check_choice_inputs, choose_from_table, critical_table, lobe_curves, stability_limits,
};
use finishing::euler::EulerConvention;
use finishing::plot::{
    LobePlot, ValidationSphere, frf_svg, lobe_svg, lower_envelope, path_svg, profile_fit_svg,
    validation_svg,
};
use finishing::profile::{Profile, ProfileFile, read_profiles};
use finishing::program::{KrlOptions, KrlTool, krl_name, write_krl};
use finishing::scan::MedianWindow;
use finishing::sd::{ModalModel, SdConfig, fit_modes, sd_lobe};
use finishing::stream::{InvalidMarker, MatchOptions, mark_invalid};
use finishing::synth::{ExampleOptions, write_example};
use serde::Serialize;
use tracing::info;

#[derive(Subcommand)]
pub enum Command {
    /// Hand-eye calibration of the laser scanner with a calibration sphere (two-stage method
    /// plus a joint refinement), and validation like the paper's Table 1.
    Calibrate(CalibrateArgs),
    /// Milling path for a scanned corner joint: planes, flash, depth of cut, orientation, passes,
    /// and the KUKA KRL program.
    FinishPath(Box<FinishPathArgs>),
    /// Chatter-free axial and radial depth from a tool-tip FRF (semi-discretisation or
    /// zero-order stability lobes).
    Cutting(CuttingArgs),
    /// Write the synthetic example data set of the finishing commands.
    FinishingGenData(GenDataArgs),
}

#[derive(Clone, Copy, ValueEnum)]
pub enum Euler {
    /// Stäubli rx, ry, rz: R = Rx·Ry·Rz.
    Staubli,
    /// KUKA A, B, C: R = Rz(A)·Ry(B)·Rx(C).
    Kuka,
}

impl From<Euler> for EulerConvention {
    fn from(e: Euler) -> Self {
        match e {
            Euler::Staubli => EulerConvention::StaubliXyz,
            Euler::Kuka => EulerConvention::KukaAbc,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
pub enum Sign {
    Positive,
    Negative,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum MethodArg {
    /// The paper's two stages.
    TwoStage,
    /// Joint refinement over all profile points.
    Joint,
}

/// How a scanner marks a pixel without return: `zero` (z_L = 0) or a sentinel value.
fn parse_marker(s: &str) -> Result<InvalidMarker, String> {
    InvalidMarker::parse(s)
        .ok_or_else(|| format!("expected `zero` or a number (the scanner's sentinel), got {s:?}"))
}

#[derive(Args)]
pub struct ProfileInput {
    /// Scanner marker of invalid points besides `nan`: `zero` (z_L = 0) or a sentinel value
    /// (e.g. -99999.9999). Default: NaN only.
    #[arg(long, value_parser = parse_marker, allow_hyphen_values = true, value_name = "zero|VALUE")]
    invalid_marker: Option<InvalidMarker>,
}

impl ProfileInput {
    fn read(&self, path: &std::path::Path) -> anyhow::Result<ProfileFile> {
        let mut f = read_profiles(path)?;
        self.mark(&mut f.profiles, path);
        Ok(f)
    }

    fn mark(&self, profiles: &mut [Profile], path: &std::path::Path) {
        if let Some(m) = self.invalid_marker {
            let n = mark_invalid(profiles, m);
            info!(
                "{}: {n} points marked invalid by the scanner",
                path.display()
            );
        }
    }
}

#[derive(Args)]
pub struct CalibrateArgs {
    /// Profile CSV of the translation-only poses (stage 1).
    #[arg(long)]
    translations: PathBuf,
    /// Profile CSV of the rotation poses (stage 2).
    #[arg(long)]
    rotations: PathBuf,
    /// Profile CSV of further sphere profiles at any poses (joint refinement only).
    #[arg(long)]
    general: Option<PathBuf>,
    /// Profile CSV of validation sweeps (one `scan` label per sweep).
    #[arg(long)]
    validation: Option<PathBuf>,
    /// Calibration sphere radius, mm.
    #[arg(long, default_value_t = 15.0)]
    sphere_radius: f64,
    /// Side of the laser plane the sphere centre is on (sign of y_L).
    #[arg(long, value_enum, default_value = "positive")]
    y_sign: Sign,
    /// Reject profiles whose |y_L| is below this, mm.
    #[arg(long, default_value_t = 3.0)]
    min_abs_y: f64,
    /// Skip the joint refinement.
    #[arg(long)]
    no_joint: bool,
    /// Also fit the sphere radius in the joint refinement.
    #[arg(long)]
    fit_radius: bool,
    /// Which estimate becomes `hand_eye` in the output.
    #[arg(long = "use", value_enum, default_value = "two-stage")]
    method: MethodArg,
    /// Euler convention of the angles written.
    #[arg(long, value_enum, default_value = "staubli")]
    euler: Euler,
    /// Robot position error (1 sigma per axis, mm) that the residual check allows for.
    #[arg(long, default_value_t = 0.1)]
    robot_sigma: f64,
    /// Write the calibration even if its residuals are far above its noise (the file then
    /// records `quality.accepted: false`, and `finish-path` refuses it without --force).
    #[arg(long)]
    force: bool,
    /// SVG of a translation profile with its fitted circle (Fig. 4 b).
    #[arg(long, value_name = "FILE.svg")]
    profile_svg: Option<PathBuf>,
    /// SVG of the validation spheres (Fig. 5; needs --validation).
    #[arg(long, value_name = "FILE.svg")]
    validation_svg: Option<PathBuf>,
    #[command(flatten)]
    input: ProfileInput,
    /// Output calibration JSON.
    #[arg(
        short = 'o',
        long = "out",
        visible_alias = "output",
        value_name = "CALIB.json"
    )]
    out: PathBuf,
}

fn parse_pair(s: &str) -> Result<[f64; 2], String> {
    let v: Vec<&str> = s.split(',').collect();
    if v.len() != 2 {
        return Err(format!("expected two numbers `lo,hi`, got {s:?}"));
    }
    let p = |t: &str| {
        t.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("{t:?} is not a number"))
    };
    Ok([p(v[0])?, p(v[1])?])
}

fn parse_frame6(s: &str) -> Result<[f64; 6], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
        .collect::<Option<Vec<f64>>>()
        .ok_or_else(|| format!("expected six numbers X,Y,Z,A,B,C (mm, degrees), got {s:?}"))?;
    v.try_into()
        .map_err(|_| format!("expected six numbers X,Y,Z,A,B,C (mm, degrees), got {s:?}"))
}

#[derive(Args)]
pub struct FinishPathArgs {
    /// Profile CSV of the corner scan, in scan order; or a time-stamped profile stream
    /// (`time_s,profile,xl_mm,zl_mm`) with --poses.
    #[arg(long)]
    scan: PathBuf,
    /// Robot pose stream (`time_s,x_mm,y_mm,z_mm` + angles) for a time-stamped scan: each
    /// profile gets the flange pose interpolated at its time.
    #[arg(long, value_name = "POSES.csv")]
    poses: Option<PathBuf>,
    /// Added to the profile time stamps to get controller time, s.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    time_offset: f64,
    /// Calibration JSON (as written by `calibrate`; its `hand_eye` is used).
    #[arg(long)]
    calibration: PathBuf,
    /// Use a calibration that `calibrate --force` wrote although its residuals were rejected.
    #[arg(long)]
    force: bool,
    /// `cutting`'s result (JSON): radial depth, axial steps and spindle speed.
    #[arg(long, value_name = "CUTTING.json")]
    cutting: Option<PathBuf>,
    /// d: maximum depth of the tool marks below the top face, mm.
    #[arg(long)]
    depth: f64,
    /// w: width of the tool marks from the corner edge, mm.
    #[arg(long)]
    width: f64,
    /// a_e: radial depth of cut per pass, mm [default: from --cutting].
    #[arg(long)]
    radial_depth: Option<f64>,
    /// Axial steps per level (the width split into equal steps) [default: from --cutting, or 1].
    #[arg(long)]
    axial_steps: Option<usize>,
    /// Median filter window along the scan: 0 (off), 3 or 5.
    #[arg(long, default_value_t = 3)]
    median: usize,
    /// Laser-x range of the top-face points, mm: `lo,hi`.
    #[arg(long, value_parser = parse_pair, default_value = "20,48", allow_hyphen_values = true)]
    top_window: [f64; 2],
    /// Laser-x range of the side-face points, mm: `lo,hi`.
    #[arg(long, value_parser = parse_pair, default_value = "-48,-5", allow_hyphen_values = true)]
    side_window: [f64; 2],
    /// The weld band extends this far outside the side face, mm.
    #[arg(long, default_value_t = 1.0)]
    band_outside: f64,
    /// A band point counts for the flash height only with a neighbour within this height, mm.
    #[arg(long, default_value_t = 0.1)]
    spike_step: f64,
    /// Orthogonalisation of the tool frame.
    #[arg(long, value_enum, default_value = "gram-schmidt")]
    orthogonalise: Ortho,
    /// Tool diameter, mm.
    #[arg(long, default_value_t = 6.0)]
    tool_diameter: f64,
    /// The path is the cutting contact line (no D/2 offset along n_t).
    #[arg(long)]
    no_radius_compensation: bool,
    /// Tool-tip offset from the corner line along -n_s, mm [default: the width w].
    #[arg(long)]
    lateral_offset: Option<f64>,
    /// Lead-in before the entry plane, mm.
    #[arg(long, default_value_t = 5.0)]
    lead_in: f64,
    /// Lead-out after the exit plane, mm.
    #[arg(long, default_value_t = 5.0)]
    lead_out: f64,
    /// Approach/retract height along n_t, mm.
    #[arg(long, default_value_t = 5.0)]
    retract: f64,
    /// Depth that may be added to the passes instead of a new pass, mm.
    #[arg(long, default_value_t = 0.05)]
    depth_tolerance: f64,
    /// Tool frame: `spindle` (tool z along the spindle axis -n_s, x horizontal along the feed:
    /// KUKA B = 0) or three signed frame axes for the tool's x, y, z, e.g. `nt,ns,yt`
    /// (n_t, n_s, y_t: Stäubli (-90, 0, -90) for a level corner; gimbal-locked in KUKA angles) or `nt,yt,-ns`.
    #[arg(long, default_value = "spindle", allow_hyphen_values = true)]
    tool_axes: String,
    /// Alternate the pass direction.
    #[arg(long)]
    zigzag: bool,
    /// Euler convention of the path CSV.
    #[arg(long, value_enum, default_value = "staubli")]
    euler: Euler,
    /// Output path CSV.
    #[arg(
        short = 'o',
        long = "out",
        visible_alias = "output",
        value_name = "PATH.csv"
    )]
    out: PathBuf,
    /// Output report JSON.
    #[arg(long, value_name = "REPORT.json")]
    report: Option<PathBuf>,
    /// KUKA KRL milling program to write (.src).
    #[arg(long, value_name = "OUT.src")]
    krl: Option<PathBuf>,
    /// Feed of the milling moves, mm/s (the paper: 60).
    #[arg(long, default_value_t = 60.0)]
    feed: f64,
    /// Spindle speed, rev/min [default: from --cutting].
    #[arg(long)]
    spindle_rpm: Option<f64>,
    /// The spindle's maximum speed, rev/min (the analog output is speed / maximum).
    #[arg(long, default_value_t = 16000.0)]
    spindle_max_rpm: f64,
    /// Analog output that sets the spindle speed.
    #[arg(long, default_value_t = 1)]
    spindle_anout: u32,
    /// The controller's tool number of the spindle TCP (`$TOOL = TOOL_DATA[n]`).
    #[arg(long, default_value_t = 1)]
    tool_number: u32,
    /// The spindle TCP as a frame flange -> tool tip, `X,Y,Z,A,B,C` (mm, degrees), written
    /// into the program instead of --tool-number.
    #[arg(long, value_parser = parse_frame6, allow_hyphen_values = true)]
    tcp: Option<[f64; 6]>,
    /// SVG of the path over the scan (Fig. 6 b).
    #[arg(long, value_name = "FILE.svg")]
    svg: Option<PathBuf>,
    #[command(flatten)]
    input: ProfileInput,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum Ortho {
    GramSchmidt,
    Polar,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum MethodChoice {
    /// Semi-discretisation (Insperger & Stépán, zeroth order) over the spindle's speed range.
    Sd,
    /// Zero-order (Altintas & Budak) absolute limit; optimistic at low radial immersion.
    Zoa,
}

#[derive(Args)]
pub struct CuttingArgs {
    /// FRF CSV: freq_hz,gxx_re,gxx_im,gyy_re,gyy_im (m/N).
    #[arg(long)]
    frf: PathBuf,
    /// Number of flutes.
    #[arg(long, default_value_t = 4)]
    flutes: u32,
    /// Tangential cutting coefficient K_t, N/mm² (MPa).
    #[arg(long)]
    kt: f64,
    /// Radial-to-tangential ratio K_r.
    #[arg(long)]
    kr: f64,
    /// Tool diameter, mm.
    #[arg(long, default_value_t = 6.0)]
    diameter: f64,
    /// Up milling (default: down milling).
    #[arg(long)]
    up: bool,
    /// Axial engagement needed (the width of the marks w for peripheral milling), mm.
    #[arg(long)]
    width: f64,
    /// Total radial depth to remove z, mm.
    #[arg(long)]
    depth: f64,
    /// Depth that may be added to the passes instead of a new pass, mm.
    #[arg(long, default_value_t = 0.05)]
    depth_tolerance: f64,
    /// Safety factor S >= 1 (a_p <= a_crit / S).
    #[arg(long, default_value_t = 1.5)]
    safety: f64,
    /// Stability method.
    #[arg(long, value_enum, default_value = "sd")]
    method: MethodChoice,
    /// The spindle's speed range, rev/min: `lo,hi`.
    #[arg(long, value_parser = parse_pair, default_value = "4000,16000")]
    spindle_range: [f64; 2],
    /// Semi-discretisation: intervals per tooth period.
    #[arg(long, default_value_t = 60)]
    sd_intervals: usize,
    /// Semi-discretisation: grid speeds over the spindle range.
    #[arg(long, default_value_t = 120)]
    sd_speeds: usize,
    /// Step of the candidate radial depths, mm.
    #[arg(long, default_value_t = 0.05)]
    ae_step: f64,
    /// Largest candidate radial depth, mm [default: the diameter].
    #[arg(long)]
    ae_max: Option<f64>,
    /// SVG stability lobe diagram to write.
    #[arg(long, value_name = "FILE.svg")]
    svg: Option<PathBuf>,
    /// SVG of the FRF (Fig. 7 a), with the fitted modes for --method sd.
    #[arg(long, value_name = "FILE.svg")]
    frf_svg: Option<PathBuf>,
    /// Zero-order lobes drawn.
    #[arg(long, default_value_t = 12)]
    lobes: u32,
    /// Spindle-speed range of the diagram, rev/min: `lo,hi` [default: the spindle range (sd),
    /// from the last lobe drawn to 1.3 x the first (zoa)].
    #[arg(long, value_parser = parse_pair)]
    rpm: Option<[f64; 2]>,
    /// Accept an FRF of implausible magnitude (a file not in m/N?) or a poor modal fit.
    #[arg(long)]
    force: bool,
    /// Output JSON.
    #[arg(
        short = 'o',
        long = "out",
        visible_alias = "output",
        value_name = "CUTTING.json"
    )]
    out: Option<PathBuf>,
}

#[derive(Args)]
pub struct GenDataArgs {
    /// Directory to write into.
    #[arg(
        short = 'o',
        long = "out",
        visible_alias = "output",
        value_name = "DIR"
    )]
    out: PathBuf,
    /// RNG seed.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Euler convention of the poses written.
    #[arg(long, value_enum, default_value = "staubli")]
    euler: Euler,
    /// Points per calibration profile.
    #[arg(long, default_value_t = 640)]
    calibration_points: usize,
    /// Corner scan length, mm.
    #[arg(long, default_value_t = 50.0)]
    corner_length: f64,
    /// Corner profile pitch, mm.
    #[arg(long, default_value_t = 0.5)]
    corner_pitch: f64,
    /// Corner pixels per profile (at most 1280).
    #[arg(long, default_value_t = 640)]
    corner_points: usize,
}

pub fn run(c: Command) -> anyhow::Result<()> {
    match c {
        Command::Calibrate(a) => run_calibrate(a),
        Command::FinishPath(a) => run_finish_path(*a),
        Command::Cutting(a) => run_cutting(a),
        Command::FinishingGenData(a) => run_gen(a),
    }
}

/// Write through a temporary file and a rename: a failed run leaves no partial file.
fn write_file(
    path: &std::path::Path,
    fill: impl FnOnce(&mut dyn std::io::Write) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    plan::file::write_atomically(path, fill).map_err(|e| match e {
        plan::file::AtomicWriteError::Fill(e) => e.context(format!("writing {}", path.display())),
        plan::file::AtomicWriteError::Io { path, error } => {
            anyhow::anyhow!("writing {path}: {error}")
        }
    })?;
    info!("wrote {}", path.display());
    Ok(())
}

fn write_json<T: serde::Serialize>(path: &std::path::Path, v: &T) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(v)? + "\n";
    write_file(path, |w| Ok(w.write_all(text.as_bytes())?))
}

fn write_text(path: &std::path::Path, text: &str) -> anyhow::Result<()> {
    write_file(path, |w| Ok(w.write_all(text.as_bytes())?))
}

fn convention_name(c: EulerConvention) -> &'static str {
    match c {
        EulerConvention::StaubliXyz => "Staubli rx, ry, rz",
        EulerConvention::KukaAbc => "KUKA A, B, C",
    }
}

fn run_calibrate(a: CalibrateArgs) -> anyhow::Result<()> {
    let conv: EulerConvention = a.euler.into();
    let t = a.input.read(&a.translations)?;
    let r = a.input.read(&a.rotations)?;
    let g = a.general.as_ref().map(|p| a.input.read(p)).transpose()?;
    let v = a.validation.as_ref().map(|p| a.input.read(p)).transpose()?;
    if a.validation_svg.is_some() && v.is_none() {
        bail!("--validation-svg needs --validation (the sweeps to draw)");
    }
    let cfg = CalibrationConfig {
        sphere: SphereProfileConfig {
            sphere_radius_mm: a.sphere_radius,
            y_sign: match a.y_sign {
                Sign::Positive => YSign::Positive,
                Sign::Negative => YSign::Negative,
            },
            min_abs_y_mm: a.min_abs_y,
            ..Default::default()
        },
        joint: (!a.no_joint).then_some(JointOptions {
            fit_radius: a.fit_radius,
            ..Default::default()
        }),
        ..Default::default()
    };
    let tr: Vec<_> = t.profiles.iter().collect();
    let rr: Vec<_> = r.profiles.iter().collect();
    let gr: Vec<_> = g.iter().flat_map(|f| f.profiles.iter()).collect();
    let c = calibrate(&tr, &rr, &gr, &cfg).context("calibration")?;
    for rej in &c.rejected {
        println!(
            "rejected {} profile {}: {}",
            rej.scan, rej.index, rej.reason
        );
    }
    let method = match a.method {
        MethodArg::TwoStage => Method::TwoStage,
        MethodArg::Joint => Method::Joint,
    };
    let chosen = c.hand_eye(method);
    let val = match &v {
        Some(v) => Some(
            validate(&v.scans(), &chosen)
                .map_err(|(scan, e)| anyhow::anyhow!("validation scan {scan}: {e}"))?,
        ),
        None => None,
    };
    let quality = assess(
        &c,
        &QualityOptions {
            robot_sigma_mm: a.robot_sigma,
            ..Default::default()
        },
    );
    let report = CalibrationReport::new(
        &c,
        method,
        conv,
        val.as_ref().map(|t| (method, t)),
        quality.clone(),
    );
    let he = &report.hand_eye;
    println!(
        "hand-eye ({}): t_L = [{:.3}, {:.3}, {:.3}] mm, R_L = [{:.4}, {:.4}, {:.4}] deg ({})",
        match report.method {
            Method::TwoStage => "two-stage",
            Method::Joint => "joint refinement",
        },
        he.translation_mm[0],
        he.translation_mm[1],
        he.translation_mm[2],
        he.rotation_deg[0],
        he.rotation_deg[1],
        he.rotation_deg[2],
        convention_name(he.convention)
    );
    println!(
        "two-stage: stage 1 rms {:.4} mm, stage 2 rms {:.4} mm (expected {:.4} mm), sphere centre [{:.3}, {:.3}, {:.3}] mm",
        report.two_stage.stage1_rms_mm,
        report.two_stage.stage2_rms_mm,
        quality.expected_stage_rms_mm,
        report.two_stage.sphere_centre_mm[0],
        report.two_stage.sphere_centre_mm[1],
        report.two_stage.sphere_centre_mm[2]
    );
    if let Some(j) = &report.joint {
        println!(
            "joint: rms {:.4} mm over {} points, sigma R_L [{:.4}, {:.4}, {:.4}] deg, sigma t_L [{:.4}, {:.4}, {:.4}] mm",
            j.rms_mm,
            j.n_points,
            j.sigma_rotation_deg[0],
            j.sigma_rotation_deg[1],
            j.sigma_rotation_deg[2],
            j.sigma_translation_mm[0],
            j.sigma_translation_mm[1],
            j.sigma_translation_mm[2]
        );
    }
    if let Some(v) = &report.validation {
        println!("validation (base frame, mm):  x  y  z  R_s");
        for r in &v.rows {
            println!(
                "  {:8} {:10.3} {:10.3} {:10.3} {:8.3}",
                r.scan, r.centre_mm[0], r.centre_mm[1], r.centre_mm[2], r.radius_mm
            );
        }
        println!(
            "  {:8} {:10.3} {:10.3} {:10.3} {:8.3}",
            "std", v.std_mm[0], v.std_mm[1], v.std_mm[2], v.std_mm[3]
        );
    }
    if !quality.accepted {
        let mut text = quality
            .problems
            .iter()
            .map(|p| format!("  - {p}"))
            .collect::<Vec<_>>()
            .join("\n");
        if c.two_stage.stage1.reflection_guarded {
            let other = match a.y_sign {
                Sign::Positive => "negative",
                Sign::Negative => "positive",
            };
            text.push_str(&format!(
                "\n  the run used --y-sign {}: try --y-sign {other}",
                match a.y_sign {
                    Sign::Positive => "positive",
                    Sign::Negative => "negative",
                }
            ));
        }
        if !a.force {
            bail!(
                "calibration rejected, nothing written:\n{text}\n(--force writes it anyway, marked as rejected)"
            );
        }
        eprintln!(
            "warning: calibration rejected, written because of --force (finish-path refuses it without --force):\n{text}"
        );
    }
    if let Some(svg) = &a.profile_svg {
        let (scan, idx, sc) = c
            .centres
            .first()
            .ok_or_else(|| anyhow::anyhow!("no profile gave a sphere centre to draw"))?;
        let prof = t
            .profiles
            .iter()
            .chain(&r.profiles)
            .find(|p| &p.scan == scan && p.index == *idx)
            .ok_or_else(|| anyhow::anyhow!("profile {scan} {idx} not found"))?;
        let text = profile_fit_svg(
            prof,
            &sc.circle,
            &format!(
                "Profile {scan} {idx}: circle fit, sphere centre y_L = {:.3} mm",
                sc.centre.y
            ),
        )?;
        write_text(svg, &text)?;
    }
    if let (Some(svg), Some(v), Some(tab)) = (&a.validation_svg, &v, &val) {
        let x = chosen.isometry();
        let scans = v.scans();
        let spheres: Vec<ValidationSphere<'_>> = scans
            .iter()
            .zip(&tab.rows)
            .map(|((label, profs), row)| ValidationSphere {
                label,
                points: profs
                    .iter()
                    .flat_map(|p| p.to_base(&x))
                    .filter(|q| q.x.is_finite())
                    .collect(),
                fit: &row.fit,
            })
            .collect();
        write_text(svg, &validation_svg(&spheres)?)?;
    }
    write_json(&a.out, &report)?;
    Ok(())
}

/// What `finish-path` takes from `cutting`'s JSON.
struct CuttingPlan {
    radial_depth_mm: f64,
    radial_passes: Option<u64>,
    depth_mm: Option<f64>,
    axial_steps: usize,
    spindle_rpm: f64,
    width_mm: Option<f64>,
    method: String,
}

fn read_cutting(path: &std::path::Path) -> anyhow::Result<CuttingPlan> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| anyhow::anyhow!("{}:{}: {e}", path.display(), e.line()))?;
    let num = |key: &str| {
        v.get(key).and_then(|x| x.as_f64()).ok_or_else(|| {
            anyhow::anyhow!(
                "{}: key \"{key}\" missing or not a number (expected the JSON `fsw-rsi cutting --out` writes)",
                path.display()
            )
        })
    };
    let steps = num("axial_steps")?;
    if !(steps >= 1.0 && steps.fract() == 0.0) {
        bail!(
            "{}: \"axial_steps\" = {steps}: expected a whole number >= 1",
            path.display()
        );
    }
    Ok(CuttingPlan {
        radial_depth_mm: num("radial_depth_mm")?,
        radial_passes: v.get("radial_passes").and_then(|x| x.as_u64()),
        depth_mm: v
            .get("inputs")
            .and_then(|i| i.get("depth_mm"))
            .and_then(|x| x.as_f64()),
        axial_steps: steps as usize,
        spindle_rpm: num("spindle_rpm")?,
        width_mm: v
            .get("inputs")
            .and_then(|i| i.get("width_mm"))
            .and_then(|x| x.as_f64()),
        method: v
            .get("method")
            .and_then(|m| m.as_str())
            .unwrap_or("unknown")
            .to_string(),
    })
}

fn run_finish_path(a: FinishPathArgs) -> anyhow::Result<()> {
    let conv: EulerConvention = a.euler.into();
    let Some(median) = MedianWindow::from_len(a.median) else {
        bail!("--median {}: expected 0, 3 or 5", a.median);
    };
    let tool_frame = ToolFrame::parse(&a.tool_axes)?;
    let cutting = a.cutting.as_deref().map(read_cutting).transpose()?;
    if let Some(cw) = cutting.as_ref().and_then(|c| c.width_mm)
        && (cw - a.width).abs() > 1e-6
    {
        bail!(
            "{} was computed for a width of {cw} mm, but --width is {} mm: run cutting with --width {}",
            a.cutting
                .as_deref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
            a.width,
            a.width
        );
    }
    let radial_depth = match (a.radial_depth, &cutting) {
        (Some(r), _) => r,
        (None, Some(c)) => c.radial_depth_mm,
        (None, None) => bail!("--radial-depth is needed (or --cutting CUTTING.json)"),
    };
    let axial_steps = a
        .axial_steps
        .or(cutting.as_ref().map(|c| c.axial_steps))
        .unwrap_or(1);
    let spindle_rpm = a.spindle_rpm.or(cutting.as_ref().map(|c| c.spindle_rpm));
    if a.krl.is_some() && spindle_rpm.is_none() {
        bail!("--krl needs the spindle speed: --cutting CUTTING.json or --spindle-rpm N");
    }
    let (hand_eye, problems) = read_calibration_json(&a.calibration)?;
    if !problems.is_empty() {
        let text = problems
            .iter()
            .map(|p| format!("  - {p}"))
            .collect::<Vec<_>>()
            .join("\n");
        if !a.force {
            bail!(
                "{}: this calibration was rejected when it was made:\n{text}\n(recalibrate, or --force to use it anyway)",
                a.calibration.display()
            );
        }
        eprintln!(
            "warning: using the rejected calibration {} because of --force:\n{text}",
            a.calibration.display()
        );
    }
    let mut profiles = match &a.poses {
        Some(poses) => {
            let timed = finishing::stream::read_profile_stream(&a.scan)?;
            let stream = finishing::stream::read_pose_stream(poses)?;
            let n = timed.len();
            let p = finishing::stream::match_poses(
                timed,
                &stream,
                &MatchOptions {
                    time_offset_s: a.time_offset,
                    max_gap_s: None,
                },
                &a.scan,
            )?;
            println!(
                "matched {n} profiles to the pose stream {} ({} poses, every {:.1} ms)",
                poses.display(),
                stream.time_s.len(),
                1e3 * stream.median_interval()
            );
            p
        }
        None => {
            if finishing::stream::is_profile_stream(&a.scan)? {
                bail!(
                    "{} is a time-stamped profile stream: give the robot's pose stream with --poses FILE",
                    a.scan.display()
                );
            }
            read_profiles(&a.scan)?.profiles
        }
    };
    a.input.mark(&mut profiles, &a.scan);
    let ortho = match a.orthogonalise {
        Ortho::GramSchmidt => Orthogonalisation::GramSchmidt,
        Ortho::Polar => Orthogonalisation::Polar,
    };
    let cc = CornerConfig {
        median,
        top_window_mm: a.top_window,
        side_window_mm: a.side_window,
        mark_depth_mm: a.depth,
        mark_width_mm: a.width,
        band_outside_mm: a.band_outside,
        spike_step_mm: a.spike_step,
        orthogonalisation: ortho,
        ..Default::default()
    };
    let pc = PathConfig {
        radial_depth_mm: radial_depth,
        depth_tolerance_mm: a.depth_tolerance,
        tool_diameter_mm: a.tool_diameter,
        radius_compensation: !a.no_radius_compensation,
        lateral_offset_mm: a.lateral_offset,
        lead_in_mm: a.lead_in,
        lead_out_mm: a.lead_out,
        retract_mm: a.retract,
        tool_frame,
        zigzag: a.zigzag,
        axial_steps,
    };
    let (an, path) = finish_path(&profiles, &hand_eye, &cc, &pc)
        .with_context(|| format!("corner analysis of {}", a.scan.display()))?;
    let report = PathReport::new(&an, &path, &tool_frame, ortho, conv);
    if let Some(c) = &cutting
        && a.radial_depth.is_none()
        && let (Some(n), Some(z)) = (c.radial_passes, c.depth_mm)
        && n != path.passes as u64
    {
        eprintln!(
            "note: cutting planned {n} radial passes for a depth of {z} mm; the scan gives a depth of cut of {:.3} mm: {} passes of {:.3} mm",
            report.depth_of_cut_mm, path.passes, path.step_mm
        );
    }
    println!(
        "flash h_f = {:.3} mm at [{:.2}, {:.2}, {:.2}], depth of cut z = {:.3} mm, {} passes of {:.3} mm x {} axial step{} of {:.3} mm",
        report.flash_height_mm,
        report.flash_point_mm[0],
        report.flash_point_mm[1],
        report.flash_point_mm[2],
        report.depth_of_cut_mm,
        report.passes,
        report.step_mm,
        path.axial_steps,
        if path.axial_steps == 1 { "" } else { "s" },
        a.lateral_offset.unwrap_or(a.width) / path.axial_steps as f64
    );
    println!(
        "n_t = [{:.5}, {:.5}, {:.5}], n_s = [{:.5}, {:.5}, {:.5}], corner {:.3} deg, tool ({}) = [{:.3}, {:.3}, {:.3}] deg ({})",
        report.top_normal[0],
        report.top_normal[1],
        report.top_normal[2],
        report.side_normal[0],
        report.side_normal[1],
        report.side_normal[2],
        report.corner_angle_deg,
        report.tool_axes,
        report.tool_angles_deg[0],
        report.tool_angles_deg[1],
        report.tool_angles_deg[2],
        convention_name(conv)
    );
    write_file(&a.out, |w| Ok(write_path_csv(w, &path, conv)?))?;
    if let Some(r) = &a.report {
        write_json(r, &report)?;
    }
    if let (Some(krl), Some(rpm)) = (&a.krl, spindle_rpm) {
        let abc = EulerConvention::KukaAbc.angles_deg(&path.tool_rotation);
        if abc[1].abs() > 80.0 {
            eprintln!(
                "warning: KUKA B = {:.3} deg is near the A, B, C singularity at +-90 deg: use --tool-axes spindle",
                abc[1]
            );
        }
        let stem = krl
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "finish_path".into());
        let opts = KrlOptions {
            name: krl_name(&stem),
            feed_mm_s: a.feed,
            spindle_rpm: rpm,
            spindle_max_rpm: a.spindle_max_rpm,
            spindle_anout: a.spindle_anout,
            tool: match a.tcp {
                Some(f) => KrlTool::Frame(f),
                None => KrlTool::Number(a.tool_number),
            },
            comments: vec![
                format!(
                    "Milling path written by fsw-rsi finish-path from {}",
                    a.scan.display()
                ),
                format!(
                    "flash h_f {:.3} mm, depth of cut z {:.3} mm, a_e {:.3} mm{}",
                    report.flash_height_mm,
                    report.depth_of_cut_mm,
                    report.step_mm,
                    cutting
                        .as_ref()
                        .map(|c| format!(", cutting parameters by {}", c.method))
                        .unwrap_or_default()
                ),
            ],
            ..Default::default()
        };
        write_file(krl, |w| Ok(write_krl(w, &path, &opts)?))?;
        println!(
            "KRL program {} ({} moves, feed {} mm/s, spindle {:.0} rev/min, tool B = {:.3} deg)",
            krl.display(),
            path.poses.len(),
            a.feed,
            rpm,
            abc[1]
        );
    }
    if let Some(svg) = &a.svg {
        let x = hand_eye.isometry();
        let filtered = finishing::scan::median_filter(&profiles, median);
        let mut pts = Vec::new();
        let mut owner = Vec::new();
        for (k, p) in filtered.iter().enumerate() {
            for q in p.to_base(&x) {
                pts.push(q);
                owner.push(k);
            }
        }
        write_text(
            svg,
            &path_svg(&pts, &owner, &an, &path, a.tool_diameter, a.spike_step)?,
        )?;
    }
    info!("{} poses", path.poses.len());
    Ok(())
}

/// The cutting JSON: the choice, and what `finish-path --cutting` needs.
#[derive(Serialize)]
struct CuttingFile<'a> {
    #[serde(flatten)]
    choice: &'a DepthChoice,
    /// Recommended spindle speed, rev/min: the speed in the spindle range whose ±5 % window
    /// has the largest worst-case stable depth at the chosen a_e.
    spindle_rpm: f64,
    /// That worst-case stable depth, mm.
    stable_depth_at_spindle_rpm_mm: f64,
    spindle_range_rpm: [f64; 2],
    #[serde(skip_serializing_if = "Option::is_none")]
    modal_model: Option<&'a ModalModel>,
    warnings: &'a [String],
    inputs: CuttingInputs<'a>,
}

#[derive(Serialize)]
struct CuttingInputs<'a> {
    frf: &'a std::path::Path,
    flutes: u32,
    kt_n_per_mm2: f64,
    kr: f64,
    diameter_mm: f64,
    milling: &'a str,
    width_mm: f64,
    depth_mm: f64,
    depth_tolerance_mm: f64,
    sd_intervals: usize,
    sd_speeds: usize,
}

/// Relative half-width of the speed window of [`robust_speed`] (a pneumatic spindle's speed
/// varies: the paper's ran between 7,200 and 8,400 rev/min).
const SPEED_WINDOW: f64 = 0.05;

/// The speed of `boundary` (`(rpm, a_lim)`, any order) whose window `±window·rpm` has the
/// largest worst-case limit, and that worst-case limit (mm).
fn robust_speed(boundary: &[(f64, f64)], window: f64) -> (f64, f64) {
    let mut best = (f64::NAN, f64::NEG_INFINITY);
    for &(n, _) in boundary {
        let worst = boundary
            .iter()
            .filter(|(m, _)| (m - n).abs() <= window * n)
            .map(|(_, a)| *a)
            .fold(f64::INFINITY, f64::min);
        if worst.is_finite() && worst > best.1 {
            best = (n, worst);
        }
    }
    best
}

fn run_cutting(a: CuttingArgs) -> anyhow::Result<()> {
    let frf = Frf::read_csv(&a.frf)?;
    let mut warnings: Vec<String> = Vec::new();
    if let Err(e) = frf.check_plausible() {
        if !a.force {
            bail!("{}: {e} (--force uses it anyway)", a.frf.display());
        }
        warnings.push(format!("{}: {e}", a.frf.display()));
    }
    let params = CuttingParams {
        flutes: a.flutes,
        kt_n_per_mm2: a.kt,
        kr: a.kr,
        diameter_mm: a.diameter,
        mode: if a.up {
            MillingMode::Up
        } else {
            MillingMode::Down
        },
    };
    let ae_max = a.ae_max.unwrap_or(a.diameter);
    if !(a.ae_step > 0.0 && ae_max >= a.ae_step) {
        bail!(
            "--ae-step {} / --ae-max {ae_max}: expected 0 < step <= max (mm)",
            a.ae_step
        );
    }
    let [lo, hi] = a.spindle_range;
    if !(lo > 0.0 && hi > lo) {
        bail!("--spindle-range {lo},{hi}: expected 0 < lo < hi (rev/min)");
    }
    let n = (ae_max / a.ae_step + 1e-9).floor() as usize;
    // Rounded to 1e-9 mm so that 3 x 0.05 is 0.15 in the output.
    let cands: Vec<f64> = (1..=n)
        .map(|i| (i as f64 * a.ae_step * 1e9).round() / 1e9)
        .collect();
    check_choice_inputs(a.width, a.depth, a.safety, &cands)?;
    let sd_cfg = SdConfig {
        intervals: a.sd_intervals,
        spindle_range_rpm: (lo, hi),
        speeds: a.sd_speeds,
        ..Default::default()
    };
    let method = match a.method {
        MethodChoice::Sd => StabilityMethod::Sd,
        MethodChoice::Zoa => StabilityMethod::Zoa,
    };
    let model = match method {
        StabilityMethod::Sd => {
            let m = fit_modes(&frf)?;
            let show = |modes: &[finishing::cutting::Mode]| {
                modes
                    .iter()
                    .map(|m| {
                        format!(
                            "{:.1} Hz, damping {:.4}, k {:.3e} N/m",
                            m.natural_hz, m.damping, m.stiffness_n_per_m
                        )
                    })
                    .collect::<Vec<_>>()
                    .join("; ")
            };
            println!(
                "modal fit (error {:.2} %): x: {}; y: {}",
                100.0 * m.fit_error,
                show(&m.x),
                show(&m.y)
            );
            if m.fit_error > 0.2 {
                let msg = format!(
                    "the modes fitted to {} differ from it by {:.0} % (RMS): the semi-discretisation needs a modal model of the FRF",
                    a.frf.display(),
                    100.0 * m.fit_error
                );
                if !a.force {
                    bail!("{msg}; use --method zoa, or --force");
                }
                warnings.push(msg);
            }
            Some(m)
        }
        StabilityMethod::Zoa => None,
    };
    let t0 = std::time::Instant::now();
    let table = critical_table(&frf, &params, &cands, model.as_ref().map(|m| (m, &sd_cfg)))?;
    info!(
        "a_crit table of {} rows in {:.1} s",
        table.len(),
        t0.elapsed().as_secs_f64()
    );
    if method == StabilityMethod::Zoa {
        let low: Vec<&CriticalRow> = table
            .iter()
            .filter(|r| r.radial_depth_mm / a.diameter < ZOA_LOW_IMMERSION)
            .collect();
        if let Some(last) = low.last() {
            warnings.push(format!(
                "the zero-order method is optimistic at a_e/D < {ZOA_LOW_IMMERSION} (flip lobes): {} rows up to a_e = {:.2} mm; --method sd checks them",
                low.len(),
                last.radial_depth_mm
            ));
        }
    }
    let choice = choose_from_table(table, method, a.width, a.depth, a.depth_tolerance, a.safety)?;
    if method == StabilityMethod::Zoa && choice.radial_depth_mm / a.diameter < ZOA_LOW_IMMERSION {
        warnings.push(format!(
            "the chosen a_e = {:.2} mm is below {ZOA_LOW_IMMERSION} D: its zero-order limit may be far too high",
            choice.radial_depth_mm
        ));
    }
    // The boundary at the chosen a_e over the spindle range, and the best speed in it.
    let lim = stability_limits(&frf, &params, choice.radial_depth_mm)?;
    let sd_boundary = match &model {
        Some(m) => Some(sd_lobe(
            m,
            &params,
            choice.radial_depth_mm,
            choice.critical_axial_mm,
            &sd_cfg,
        )?),
        None => None,
    };
    let in_range: Vec<(f64, f64)> = match &sd_boundary {
        Some(b) => b.clone(),
        None => {
            let xs: Vec<f64> = (0..=600)
                .map(|k| lo + (hi - lo) * k as f64 / 600.0)
                .collect();
            let curves = lobe_curves(&lim, a.flutes, 200, f64::INFINITY);
            xs.iter()
                .zip(lower_envelope(&curves, &xs))
                .filter_map(|(x, y)| y.map(|y| (*x, y)))
                .collect()
        }
    };
    let (spindle_rpm, stable_at) = robust_speed(&in_range, SPEED_WINDOW);
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    let row = choice
        .table
        .iter()
        .find(|r| r.radial_depth_mm == choice.radial_depth_mm);
    println!(
        "{}: a_e = {:.3} mm ({} radial passes), a_p = {:.3} mm ({} axial step{}), a_crit(a_e) = {:.3} mm{}, S = {}: {}",
        match method {
            StabilityMethod::Sd => format!(
                "semi-discretisation (m = {}, {lo:.0}-{hi:.0} rev/min)",
                a.sd_intervals
            ),
            StabilityMethod::Zoa => "zero-order".to_string(),
        },
        choice.radial_depth_mm,
        choice.radial_passes,
        choice.axial_depth_mm,
        choice.axial_steps,
        if choice.axial_steps == 1 { "" } else { "s" },
        choice.critical_axial_mm,
        row.map(|r| match method {
            StabilityMethod::Sd => format!(" (lowest at {:.0} rev/min)", r.spindle_rpm),
            StabilityMethod::Zoa => format!(
                " (the k = 0 lobe's minimum, at {:.0} rev/min)",
                r.spindle_rpm
            ),
        })
        .unwrap_or_default(),
        choice.safety,
        choice.rule
    );
    println!(
        "spindle speed {spindle_rpm:.0} rev/min: stable up to {stable_at:.3} mm within +-5 % of it at a_e = {:.3} mm (the best such speed in {lo:.0}-{hi:.0} rev/min)",
        choice.radial_depth_mm
    );
    if let Some(svg) = &a.svg {
        let text = lobe_svg(&LobePlot {
            limits: &lim,
            flutes: a.flutes,
            n_lobes: a.lobes,
            rpm_range: a.rpm.map(|r| (r[0], r[1])),
            radial_depth_mm: choice.radial_depth_mm,
            critical_mm: choice.critical_axial_mm,
            axial_mm: choice.axial_depth_mm,
            table: &choice.table,
            required_mm: a.safety * a.width,
            method,
            sd_boundary: sd_boundary.as_deref(),
            spindle_range_rpm: Some((lo, hi)),
        })?;
        write_text(svg, &text)?;
    }
    if let Some(svg) = &a.frf_svg {
        write_text(svg, &frf_svg(&frf, model.as_ref())?)?;
    }
    if let Some(out) = &a.out {
        write_json(
            out,
            &CuttingFile {
                choice: &choice,
                spindle_rpm,
                stable_depth_at_spindle_rpm_mm: stable_at,
                spindle_range_rpm: [lo, hi],
                modal_model: model.as_ref(),
                warnings: &warnings,
                inputs: CuttingInputs {
                    frf: &a.frf,
                    flutes: a.flutes,
                    kt_n_per_mm2: a.kt,
                    kr: a.kr,
                    diameter_mm: a.diameter,
                    milling: if a.up { "up" } else { "down" },
                    width_mm: a.width,
                    depth_mm: a.depth,
                    depth_tolerance_mm: a.depth_tolerance,
                    sd_intervals: a.sd_intervals,
                    sd_speeds: a.sd_speeds,
                },
            },
        )?;
    }
    Ok(())
}

fn run_gen(a: GenDataArgs) -> anyhow::Result<()> {
    if a.corner_points == 0 || a.corner_points > finishing::profile::MAX_POINTS_PER_PROFILE {
        bail!("--corner-points {}: expected 1..=1280", a.corner_points);
    }
    if a.calibration_points < 20
        || a.calibration_points > finishing::profile::MAX_POINTS_PER_PROFILE
    {
        bail!(
            "--calibration-points {}: expected 20..=1280",
            a.calibration_points
        );
    }
    if !(a.corner_length > 0.0 && a.corner_pitch > 0.0) {
        bail!("--corner-length and --corner-pitch must be positive (mm)");
    }
    let opts = ExampleOptions {
        seed: a.seed,
        convention: a.euler.into(),
        calibration_points: a.calibration_points,
        corner_length_mm: a.corner_length,
        corner_pitch_mm: a.corner_pitch,
        corner_points: a.corner_points,
        ..Default::default()
    };
    let files = write_example(&a.out, &opts)
        .with_context(|| format!("writing the example data into {}", a.out.display()))?;
    for (p, n) in files {
        println!("{} ({} bytes)", p.display(), n);
    }
    Ok(())
}
