//! The test seams of `data/seams/`: their geometry is what their header says (checked here
//! from the formulas, not by the code that wrote them), the KR500-2MT reaches them in the
//! default configuration, and plans along the spline program carry only the compensation, with
//! orientation corrections that put the loaded robot's tool back on the CAD orientation.

use std::sync::OnceLock;

use deflection::{Configuration, KukaPose, ProcessWrench, RobotModel, seam_frame};
use nalgebra::{Vector3, Vector6};
use plan::build::{build_plan, load_robot, seam_tangents};
use plan::{
    Axis, ParamKind, PlanEvaluator, PlanOutcome, PlanRequest, PosePath, ProgramKind,
    apply_correction,
};

const SEAMS: [&str; 4] = [
    "circle.csv",
    "line-y.csv",
    "s-curve.csv",
    "cylinder-sine.csv",
];

fn seam(name: &str) -> PosePath {
    let file = format!("{}/../../data/seams/{name}", env!("CARGO_MANIFEST_DIR"));
    PosePath::load(std::path::Path::new(&file)).unwrap()
}

fn tool_axis(p: &KukaPose) -> Vector3<f64> {
    p.to_isometry()
        .rotation
        .to_rotation_matrix()
        .matrix()
        .column(2)
        .into_owned()
}

fn position(p: &KukaPose) -> Vector3<f64> {
    Vector3::new(p.x, p.y, p.z)
}

/// The spline/arc-length plan of a seam with all six axes compensated, seam-frame wrench.
fn outcome(name: &str) -> &'static PlanOutcome {
    static P: OnceLock<Vec<(String, PlanOutcome)>> = OnceLock::new();
    let all = P.get_or_init(|| {
        let (robot, info) = load_robot(None).unwrap();
        SEAMS
            .iter()
            .map(|n| {
                let path = seam(n);
                let mut req = PlanRequest::paper(&path, &robot, info.clone());
                req.program = ProgramKind::Spline;
                req.param = ParamKind::ArcLength;
                req.wrench = ProcessWrench::paper_seam();
                req.axes = Axis::ALL.to_vec();
                req.compensate = Axis::ALL.to_vec();
                (n.to_string(), build_plan(&req).unwrap())
            })
            .collect()
    });
    &all.iter().find(|(n, _)| n == name).unwrap().1
}

#[test]
fn every_seam_is_reachable_in_the_default_configuration_away_from_the_wrist_singularity() {
    let robot = RobotModel::kr500_2mt();
    for name in SEAMS {
        let path = seam(name);
        assert!(path.poses.len() > 100, "{name}");
        for (i, p) in path.poses.iter().enumerate() {
            let q = robot
                .inverse_pose(p, Configuration::default())
                .unwrap_or_else(|e| panic!("{name} pose {i}: {e}"));
            assert!(
                q[4].to_degrees() > 20.0,
                "{name} pose {i}: A5 {}",
                q[4].to_degrees()
            );
            // The round trip lands on the pose.
            let back = robot.forward_pose(&q);
            assert!((position(&back) - position(p)).norm() < 1e-6);
        }
    }
}

#[test]
fn the_seams_have_the_geometry_their_headers_state() {
    let down = -Vector3::z();
    // Circle: radius 200 about (1150, 2000, 850), closed, the tool 2.5° off vertical toward
    // travel, tilting in two angles (B and C both vary).
    let c = seam("circle.csv");
    let centre = Vector3::new(1150.0, 2000.0, 850.0);
    for p in &c.poses {
        assert!(((position(p) - centre).norm() - 200.0).abs() < 1e-5);
    }
    assert_eq!(c.poses[0], c.poses[c.poses.len() - 1]);
    let tangents = seam_tangents(&c).unwrap();
    for (p, t) in c.poses.iter().zip(&tangents) {
        let a = tool_axis(p);
        assert!((a.angle(&down).to_degrees() - 2.5).abs() < 1e-6);
        assert!(a.dot(t) > 0.0, "the tool tip leans toward travel");
    }
    let spread = |v: &[f64]| {
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - v.iter().copied().fold(f64::INFINITY, f64::min)
    };
    let bs: Vec<f64> = c.poses.iter().map(|p| p.b).collect();
    let cs: Vec<f64> = c
        .poses
        .iter()
        .map(|p| deflection::pose::wrap_deg(p.c - 180.0))
        .collect();
    assert!(spread(&bs) > 4.9 && spread(&cs) > 4.9, "B and C both tilt");

    // Straight along +y.
    let l = seam("line-y.csv");
    for w in l.poses.windows(2) {
        assert!(w[1].y > w[0].y && w[1].x == w[0].x && w[1].z == w[0].z);
    }

    // S-curve: x goes back and forth (both signs of dx), y strictly increases.
    let s = seam("s-curve.csv");
    let dx: Vec<f64> = s.poses.windows(2).map(|w| w[1].x - w[0].x).collect();
    assert!(dx.iter().any(|&d| d > 1.0) && dx.iter().any(|&d| d < -1.0));
    let sign_changes = dx.windows(2).filter(|w| w[0] * w[1] < 0.0).count();
    assert_eq!(sign_changes, 2, "x turns twice");
    for p in &s.poses {
        let want = 1150.0 + 150.0 * (std::f64::consts::TAU * (p.y - 1700.0) / 600.0).sin();
        assert!((p.x - want).abs() < 1e-5);
    }

    // Sinusoid on the cylinder: on the surface, the tool along the inward normal, y ±82 mm,
    // C within 8° of 180°.
    let y = seam("cylinder-sine.csv");
    let axis_point = |x: f64| Vector3::new(x, 2000.0, 260.0);
    let mut max_dy: f64 = 0.0;
    let mut max_dc: f64 = 0.0;
    for p in &y.poses {
        let r = position(p) - axis_point(p.x);
        assert!((r.norm() - 590.0).abs() < 1e-5 && r.x == 0.0);
        let inward = -r / r.norm();
        assert!(
            tool_axis(p).angle(&inward) < 1e-7,
            "tool normal to the surface"
        );
        max_dy = max_dy.max((p.y - 2000.0).abs());
        max_dc = max_dc.max(deflection::pose::wrap_deg(p.c - 180.0).abs());
    }
    assert!((max_dy - 82.1).abs() < 0.1, "{max_dy}");
    assert!((max_dc - 8.0).abs() < 1e-3, "{max_dc}");
}

/// With the spline program the correction is the compensation alone: on every axis the largest
/// |correction| (sampled here at 5001 points of s through the evaluator) is at most the largest
/// |compensation| plus 0.5 mm or 0.05°.
#[test]
fn with_the_spline_program_the_correction_stays_within_the_compensation() {
    for name in SEAMS {
        let out = outcome(name);
        let eval = PlanEvaluator::new(&out.plan);
        let l = eval.program().length_mm();
        let mut largest = [0.0_f64; 6];
        for k in 0..=5000 {
            let c = eval.correction_at_s(l * f64::from(k) / 5000.0);
            for (m, v) in largest.iter_mut().zip(c.values) {
                *m = m.max(v.abs());
            }
        }
        for axis in Axis::ALL {
            let comp = out.fitted[&axis]
                .iter()
                .fold(0.0_f64, |m, v| m.max(v.abs()));
            let margin = if axis.is_angle() { 0.05 } else { 0.5 };
            assert!(
                largest[axis.index()] <= comp + margin,
                "{name} {axis}: correction {} vs compensation {comp}",
                largest[axis.index()]
            );
            // And it is the compensation: the fit meets it to the tolerance at the poses.
            assert!(
                largest[axis.index()] >= comp - out.plan.inputs.tolerance - 1e-9,
                "{name} {axis}"
            );
        }
        // The compensation is a few mm, not the seam's shape.
        assert!(largest[..3].iter().all(|&v| v < 8.0), "{name}: {largest:?}");
    }
}

/// The orientation corrections are rotations: with the correction applied to the program's
/// pose (the controller's convention) and the robot deflected by its compliance under the
/// process wrench (q_true = q_cmd - K⁻¹ Jᵀ W, the physics of Eq. 6 applied forward, at the
/// commanded joints), the tool lands on the CAD pose, on seams whose tool tilts in two angles.
#[test]
fn six_dof_corrections_put_the_loaded_tool_on_the_cad_pose_where_the_tool_tilts_in_two_angles() {
    let robot = RobotModel::kr500_2mt();
    let k = robot.stiffness();
    let wrench = ProcessWrench::paper_seam();
    for name in ["circle.csv", "s-curve.csv", "cylinder-sine.csv"] {
        let out = outcome(name);
        let path = seam(name);
        let tangents = seam_tangents(&path).unwrap();
        let eval = PlanEvaluator::new(&out.plan);
        let (mut worst_p, mut worst_r, mut uncorrected_r) = (0.0_f64, 0.0_f64, 0.0_f64);
        for i in (0..path.poses.len()).step_by(5) {
            let cad = path.poses[i];
            let s = out.s[i];
            let program = eval.program().pose_at_s(s);
            let corr = eval.correction_at_s(s).values;
            let loaded = |cmd: &KukaPose| {
                let q = robot.inverse_pose(cmd, Configuration::default()).unwrap();
                // The load acts in the seam frame at the CAD pose.
                let r = cad.to_isometry().rotation.to_rotation_matrix();
                let frame = seam_frame(&r, &tangents[i]).unwrap();
                let w = wrench.wrench.rotated(&frame).to_vector();
                let dq: Vector6<f64> = (robot.jacobian(&q).transpose() * w).component_div(&k);
                robot.forward(&(q - dq))
            };
            let cad_iso = cad.to_isometry();
            let got = loaded(&apply_correction(&program, &corr));
            worst_p =
                worst_p.max((got.translation.vector - cad_iso.translation.vector).norm() * 1e3);
            worst_r = worst_r.max(got.rotation.angle_to(&cad_iso.rotation).to_degrees());
            let mut position_only = corr;
            position_only[3..].fill(0.0);
            let plain = loaded(&apply_correction(&program, &position_only));
            uncorrected_r =
                uncorrected_r.max(plain.rotation.angle_to(&cad_iso.rotation).to_degrees());
        }
        eprintln!(
            "{name}: loaded tool off the CAD pose by {worst_p:.4} mm, {worst_r:.5}° \
             ({uncorrected_r:.4}° without the orientation corrections)"
        );
        assert!(worst_p < 0.1, "{name}: position off by {worst_p} mm");
        assert!(worst_r < 0.02, "{name}: orientation off by {worst_r}°");
        assert!(
            uncorrected_r > 0.15,
            "{name}: without orientation corrections the tool is off by only {uncorrected_r}°"
        );
    }
}
