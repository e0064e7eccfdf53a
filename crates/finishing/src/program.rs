//! Robot programs for the milling path: KUKA KRL (`.src`).
//!
//! The program moves the tool frame (TCP) through the path's poses, in the robot base frame, mm
//! and degrees, KUKA `A, B, C` (`R = Rz(A)·Ry(B)·Rx(C)`). It defines the TCP (`$TOOL`, a tool
//! number of the controller or an explicit frame flange → TCP), the base (`$BASE = $ROBROOT`:
//! the robot base), the feed (`$VEL.CP`, m/s), switches the spindle on through an analog output
//! scaled to the spindle's maximum speed, moves PTP to the first approach point, then LIN
//! through every pose (approach, lead-in, entry, exit, lead-out, retract of each pass; the moves
//! between passes run at the retract height), and switches the spindle off. Exact stops (no
//! approximate positioning): the path has few points and the cut is short.

use std::io::Write;

use crate::corner::MillingPath;
use crate::euler::EulerConvention;

/// The TCP the program selects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KrlTool {
    /// `$TOOL = TOOL_DATA[n]`: the spindle's TCP measured on the controller.
    Number(u32),
    /// `$TOOL = {X, Y, Z, A, B, C}`: flange → TCP, mm and degrees (KUKA A, B, C).
    Frame([f64; 6]),
}

/// Settings of the KRL program.
#[derive(Debug, Clone, PartialEq)]
pub struct KrlOptions {
    /// Program name (the `DEF`; letters, digits and `_`, at most 24 characters).
    pub name: String,
    /// Feed along the path, mm/s (the paper: 60).
    pub feed_mm_s: f64,
    /// Spindle speed, rev/min.
    pub spindle_rpm: f64,
    /// The spindle's maximum speed, rev/min (the analog output is `rpm / max`; the paper's
    /// BIAX RSC-16000: 16,000).
    pub spindle_max_rpm: f64,
    /// Index of the analog output that sets the spindle speed.
    pub spindle_anout: u32,
    /// The TCP.
    pub tool: KrlTool,
    /// Spin-up wait after switching the spindle on, s.
    pub spin_up_s: f64,
    /// Comment lines written at the top (without the `;`).
    pub comments: Vec<String>,
}

impl Default for KrlOptions {
    fn default() -> Self {
        Self {
            name: "finish_path".into(),
            feed_mm_s: 60.0,
            spindle_rpm: 8000.0,
            spindle_max_rpm: 16000.0,
            spindle_anout: 1,
            tool: KrlTool::Number(1),
            spin_up_s: 2.0,
            comments: Vec::new(),
        }
    }
}

/// A KRL identifier from any text: letters, digits and `_`, starting with a letter, at most 24
/// characters.
pub fn krl_name(text: &str) -> String {
    let mut s: String = text
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if !s.starts_with(|c: char| c.is_ascii_alphabetic()) {
        s.insert_str(0, "p_");
    }
    s.truncate(24);
    s
}

fn frame(v: [f64; 6]) -> String {
    format!(
        "{{X {:.4}, Y {:.4}, Z {:.4}, A {:.4}, B {:.4}, C {:.4}}}",
        v[0], v[1], v[2], v[3], v[4], v[5]
    )
}

/// Why a program could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ProgramError {
    /// A setting is out of range.
    #[error("invalid {name} = {value}: expected {expected}")]
    Parameter {
        /// Setting.
        name: &'static str,
        /// Value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// Writing failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

/// Write the path as a KRL program (see the module docs).
pub fn write_krl<W: Write>(
    mut w: W,
    path: &MillingPath,
    opts: &KrlOptions,
) -> Result<(), ProgramError> {
    let bad = |name, value, expected| {
        Err(ProgramError::Parameter {
            name,
            value,
            expected,
        })
    };
    if !(opts.feed_mm_s.is_finite() && opts.feed_mm_s > 0.0 && opts.feed_mm_s <= 2000.0) {
        return bad("feed (mm/s)", opts.feed_mm_s, "0 < feed <= 2000");
    }
    if !(opts.spindle_max_rpm.is_finite() && opts.spindle_max_rpm > 0.0) {
        return bad(
            "spindle maximum speed (rev/min)",
            opts.spindle_max_rpm,
            "> 0",
        );
    }
    if !(opts.spindle_rpm.is_finite()
        && opts.spindle_rpm > 0.0
        && opts.spindle_rpm <= opts.spindle_max_rpm)
    {
        return bad(
            "spindle speed (rev/min)",
            opts.spindle_rpm,
            "0 < speed <= the spindle's maximum",
        );
    }
    if path.poses.is_empty() {
        return bad("number of path poses", 0.0, "at least one pose");
    }
    let name = krl_name(&opts.name);
    let abc = EulerConvention::KukaAbc.angles_deg(&path.tool_rotation);
    writeln!(w, "&ACCESS RVP")?;
    writeln!(w, "&REL 1")?;
    writeln!(w, "DEF {name}( )")?;
    for c in &opts.comments {
        writeln!(w, "; {c}")?;
    }
    writeln!(
        w,
        "; Tool frame (TCP) in the robot base frame, mm and degrees, R = Rz(A)*Ry(B)*Rx(C)."
    )?;
    writeln!(
        w,
        "; {} radial passes x {} axial steps, {} poses.",
        path.passes,
        path.axial_steps,
        path.poses.len()
    )?;
    writeln!(w, "BAS(#INITMOV, 0)")?;
    match opts.tool {
        KrlTool::Number(n) => writeln!(
            w,
            "$TOOL = TOOL_DATA[{n}] ; the spindle TCP (flange -> tool tip, tool z along the spindle axis)"
        )?,
        KrlTool::Frame(f) => writeln!(
            w,
            "$TOOL = {} ; the spindle TCP (flange -> tool tip, tool z along the spindle axis)",
            frame(f)
        )?,
    }
    writeln!(w, "$BASE = $ROBROOT ; poses are in the robot base frame")?;
    writeln!(
        w,
        "$VEL.CP = {:.4} ; m/s: feed {} mm/s",
        opts.feed_mm_s / 1000.0,
        opts.feed_mm_s
    )?;
    writeln!(
        w,
        "$ANOUT[{}] = {:.4} ; spindle on: {:.0} rev/min of {:.0}",
        opts.spindle_anout,
        opts.spindle_rpm / opts.spindle_max_rpm,
        opts.spindle_rpm,
        opts.spindle_max_rpm
    )?;
    writeln!(w, "WAIT SEC {:.1} ; spin-up", opts.spin_up_s.max(0.0))?;
    let pose = |p: &crate::corner::PathPose| {
        let t = p.pose.translation.vector;
        frame([t.x, t.y, t.z, abc[0], abc[1], abc[2]])
    };
    writeln!(w, "PTP {} ; above the first pass", pose(&path.poses[0]))?;
    let mut last = None;
    for p in &path.poses {
        if last != Some((p.pass, p.axial_step)) {
            writeln!(
                w,
                "; pass {} (level {:.3} mm), axial step {} of {} (tool tip {:.3} mm from the corner)",
                p.pass, p.level_mm, p.axial_step, path.axial_steps, p.lateral_mm
            )?;
            last = Some((p.pass, p.axial_step));
        }
        writeln!(w, "LIN {} ; {}", pose(p), p.kind.name())?;
    }
    writeln!(w, "$ANOUT[{}] = 0.0 ; spindle off", opts.spindle_anout)?;
    writeln!(w, "END")?;
    w.flush()?;
    Ok(())
}
