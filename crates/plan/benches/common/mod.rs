//! Seams and request helpers shared by the plan benches.

#![allow(dead_code)]

use deflection::{KukaPose, ProcessWrench, RobotModel};
use plan::format::RobotInfo;
use plan::{Axis, ParamKind, PlanEvaluator, PlanRequest, PosePath, ProgramKind};

/// A closed circle of `n` chords (radius 200 mm at (1150, 2000, 850), tool pointing down).
pub fn circle(n: usize) -> PosePath {
    let poses: Vec<KukaPose> = (0..=n)
        .map(|k| {
            let a = std::f64::consts::TAU * (k % n) as f64 / n as f64;
            KukaPose::new(
                1150.0 + 200.0 * a.cos(),
                2000.0 + 200.0 * a.sin(),
                850.0,
                0.0,
                0.0,
                180.0,
            )
        })
        .collect();
    PosePath {
        source: format!("<circle of {n} chords>"),
        lines: (1..=poses.len() as u64).collect(),
        poses,
        sha256: String::new(),
    }
}

/// The spline program by arc length, seam-frame wrench; all six axes or the paper's three.
pub fn arc_request<'a>(
    path: &'a PosePath,
    robot: &'a RobotModel,
    info: RobotInfo,
    all_axes: bool,
) -> PlanRequest<'a> {
    let mut req = PlanRequest::paper(path, robot, info);
    req.program = ProgramKind::Spline;
    req.param = ParamKind::ArcLength;
    req.wrench = ProcessWrench::paper_seam();
    if all_axes {
        req.axes = Axis::ALL.to_vec();
        req.compensate = Axis::ALL.to_vec();
    }
    req
}

/// `n` positions along the program path, 0.06 mm apart (300 mm/min at 12 ms), slightly off it.
pub fn walk(eval: &PlanEvaluator, n: usize) -> Vec<[f64; 3]> {
    let l = eval.program().length_mm();
    (0..n)
        .map(|k| {
            let p = eval.program().position_at_s((0.06 * k as f64) % l);
            [p.x + 0.05, p.y - 0.02, p.z]
        })
        .collect()
}
