//! The simulator's ground truth: its own kinematics against the planner's, the equilibrium of
//! the loaded arm, the teach, and the plate through the CAD poses.

use deflection::{Configuration, KukaPose, ProcessWrench, RobotModel};
use nalgebra::{Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim_robot::arm::{ArmParams, GRAVITY_M_PER_S2, TrueArm};
use sim_robot::robot::{ProcessLoad, ProcessParams, TrueRobot};
use sim_robot::truth::{Effect, TruthModel};
use sim_robot::workpiece::Workpiece;

fn random_joints(rng: &mut ChaCha8Rng) -> Vector6<f64> {
    Vector6::from_fn(|_, _| rng.random_range(-170f64..170.0).to_radians())
}

fn paper_poses() -> Vec<KukaPose> {
    plan::PosePath::paper().poses
}

#[test]
fn forward_kinematics_agrees_with_the_planner_to_1e_9_mm() {
    let arm = TrueArm::new(ArmParams::kr500_2mt(), [0.0; 6]);
    let model = RobotModel::kr500_2mt();
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let (mut worst_p, mut worst_r) = (0.0f64, 0.0f64);
    for _ in 0..2000 {
        let q = random_joints(&mut rng);
        for (ours, theirs) in [
            (arm.forward(&q), model.forward(&q)),
            (arm.flange(&q), model.flange(&q)),
        ] {
            let dp = (ours.translation.vector - theirs.translation.vector).norm() * 1e3;
            let dr = (ours.rotation.inverse() * theirs.rotation).angle();
            worst_p = worst_p.max(dp);
            worst_r = worst_r.max(dr);
        }
    }
    eprintln!("FK: worst position {worst_p:.2e} mm, worst rotation {worst_r:.2e} rad");
    assert!(worst_p < 1e-9, "{worst_p} mm");
    assert!(worst_r < 1e-12, "{worst_r} rad");
}

#[test]
fn jacobian_is_the_derivative_of_the_kinematics() {
    let arm = TrueArm::new(ArmParams::kr500_2mt(), [0.0; 6]);
    let model = RobotModel::kr500_2mt();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..50 {
        let q = random_joints(&mut rng);
        let frames = arm.frames(&q);
        let p = arm.forward(&q).translation.vector;
        let j = TrueArm::jacobian_at(&frames, &p);
        let h = 1e-7;
        for i in 0..6 {
            let mut dq = Vector6::zeros();
            dq[i] = h;
            let (a, b) = (arm.forward(&(q + dq)), arm.forward(&(q - dq)));
            let v = (a.translation.vector - b.translation.vector) / (2.0 * h);
            let w = (a.rotation * b.rotation.inverse()).scaled_axis() / (2.0 * h);
            let col = j.column(i);
            assert!((col.fixed_rows::<3>(0) - v).norm() < 1e-6, "column {i}");
            assert!((col.fixed_rows::<3>(3) - w).norm() < 1e-6, "column {i}");
        }
        // And the planner's Jacobian is the same matrix.
        assert!((j - model.jacobian(&q)).amax() < 1e-12);
    }
}

#[test]
fn gravity_torques_are_the_gradient_of_the_potential_energy() {
    let mut params = ArmParams::kr500_2mt();
    params.counterbalance_a2 = false;
    let arm = TrueArm::new(params.clone(), [0.0; 6]);
    let energy = |q: &Vector6<f64>| -> f64 {
        let f = arm.frames(q);
        (0..6)
            .map(|i| params.links[i].mass_kg * GRAVITY_M_PER_S2 * f.com[i].z)
            .sum()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..20 {
        let q = random_joints(&mut rng);
        let tau = arm.link_gravity_torques(&arm.frames(&q));
        for i in 0..6 {
            let mut dq = Vector6::zeros();
            dq[i] = 1e-6;
            let grad = (energy(&(q + dq)) - energy(&(q - dq))) / 2e-6;
            // τ = -∂V/∂q: gravity pushes the joint down the potential.
            assert!(
                (tau[i] + grad).abs() < 1e-4,
                "A{}: {} vs {}",
                i + 1,
                tau[i],
                -grad
            );
        }
        assert!(
            tau[0].abs() < 1e-9,
            "a vertical axis carries no gravity torque"
        );
    }
}

fn paper_load() -> ProcessLoad {
    ProcessLoad {
        travel: None,
        axial_n: 8000.0,
        spindle_rad: 0.7,
    }
}

#[test]
fn linear_truth_is_the_planners_linear_law() {
    // q_true = q_cmd - C·Jᵀ(q_cmd)·W, computed here with the planner's Jacobian and tool
    // rotation: the law the simulator had before the full truth.
    let model = RobotModel::kr500_2mt();
    let robot = TrueRobot::new(&TruthModel::linear(), [0.1; 6], ProcessParams::default());
    let wrench = ProcessWrench::paper();
    let k = model.stiffness();
    for pose in paper_poses().iter().step_by(11) {
        let q = model.inverse_pose(pose, Configuration::default()).unwrap();
        let eq = robot.equilibrium(&q, Some(&paper_load()), None);
        let w = wrench
            .in_base(&model.tool_rotation(&q), None)
            .expect("a tool-frame wrench needs no travel")
            .to_vector();
        let dq = -(model.jacobian(&q).transpose() * w).component_div(&k) * 1.1;
        assert!((eq.q - (q + dq)).amax() < 1e-15, "{} vs {}", eq.q, q + dq);
        let tcp = (eq.tcp.translation.vector - model.forward(&(q + dq)).translation.vector).norm();
        assert!(tcp < 1e-12);
        assert_eq!(eq.iterations, 1);
    }
}

#[test]
fn the_full_equilibrium_converges_to_a_residual_below_1e_6_nm() {
    let model = RobotModel::kr500_2mt();
    let robot = TrueRobot::new(&TruthModel::full(), [0.0; 6], ProcessParams::default());
    let linear = TrueRobot::new(&TruthModel::linear(), [0.0; 6], ProcessParams::default());
    let load = paper_load();
    let mut worst = 0.0f64;
    for pose in paper_poses().iter().step_by(9) {
        let q = model.inverse_pose(pose, Configuration::default()).unwrap();
        let eq = robot.equilibrium(&q, Some(&load), None);
        assert!(
            eq.iterations < sim_robot::robot::MAX_ITERATIONS,
            "{}",
            eq.iterations
        );
        let r = robot.residual_torque(&q, &eq, Some(&load));
        worst = worst.max(r.amax());
        assert!(r.amax() < 1e-6, "residual {r}");
        // The solution is not the linear law's: the loads moved with the arm.
        let lin = linear.equilibrium(&q, Some(&load), None);
        let d = (eq.tcp.translation.vector - lin.tcp.translation.vector).norm() * 1e3;
        assert!(d > 0.05, "full and linear differ by only {d} mm");
        // ... and a pass of the linear law from the solution is not an equilibrium.
        let mut off = eq;
        off.q = lin.q;
        assert!(robot.residual_torque(&q, &off, Some(&load)).amax() > 1.0);
    }
    eprintln!("worst residual torque {worst:.2e} N·m");
    // Each effect alone converges too.
    for e in Effect::ALL {
        let mut t = TruthModel::linear();
        t.effects.set(Effect::Equilibrium, true);
        t.effects.set(e, true);
        let robot = TrueRobot::new(&t, [0.0; 6], ProcessParams::default());
        let q = model
            .inverse_pose(&paper_poses()[50], Configuration::default())
            .unwrap();
        let eq = robot.equilibrium(&q, Some(&load), None);
        let r = robot.residual_torque(&q, &eq, Some(&load));
        assert!(r.amax() < 1e-6, "{e}: residual {r}");
    }
}

#[test]
fn teaching_puts_the_unloaded_true_tcp_on_the_cad_pose() {
    let model = RobotModel::kr500_2mt();
    let mut robot = TrueRobot::new(&TruthModel::full(), [0.0; 6], ProcessParams::default());
    let pose = paper_poses()[0];
    let target = pose.to_isometry();
    let q0 = model.inverse_pose(&pose, Configuration::default()).unwrap();
    let q = robot.teach(&target, &q0);
    let eq = robot.equilibrium(&q, None, None);
    let err = (eq.tcp.translation.vector - target.translation.vector).norm() * 1e3;
    assert!(err < 1e-9, "{err} mm");
    assert!((eq.tcp.rotation.inverse() * target.rotation).angle() < 1e-12);
    // The taught joints hold the gravity sag: the controller's view is off the CAD pose.
    let shown = model.forward_pose(&q);
    let sag =
        ((shown.x - pose.x).powi(2) + (shown.y - pose.y).powi(2) + (shown.z - pose.z).powi(2))
            .sqrt();
    assert!(sag > 0.2 && sag < 5.0, "gravity sag {sag} mm");
    assert!(
        shown.z > pose.z,
        "the program holds the robot up against its sag"
    );
}

#[test]
fn the_seam_passes_through_every_cad_pose() {
    let poses = paper_poses();
    let w = Workpiece::from_seam(&poses, None).unwrap();
    assert_eq!(w.knots().len(), poses.len());
    for (i, (pose, s)) in poses.iter().zip(w.knots()).enumerate() {
        let p = Vector3::new(pose.x, pose.y, pose.z);
        let f = w.frame(*s);
        assert!(
            (f.point - p).norm() < 1e-9,
            "pose {i}: {}",
            (f.point - p).norm()
        );
        let at = w.locate(&p, f64::NAN);
        assert!(
            (at.s_mm - s).abs() < 1e-6,
            "pose {i}: foot at {} not {s}",
            at.s_mm
        );
        assert!(
            at.lateral_mm.abs() < 1e-9 && at.normal_mm.abs() < 1e-9,
            "pose {i}"
        );
        // The frame: orthonormal, and the CAD tool axis is the normal tilted 2.5° in the
        // travel direction (the paper's tilt angle).
        assert!(f.tangent.dot(&f.normal).abs() < 1e-12);
        assert!((f.left - f.tangent.cross(&f.normal)).norm() < 1e-12);
        let z = pose.to_isometry().rotation * Vector3::z();
        let tilt = z.angle(&f.normal).to_degrees();
        assert!((tilt - 2.5).abs() < 1e-3, "pose {i}: tilt {tilt}°");
    }
    // Between poses the seam is the circular arc of the paper's plate (R = 1909.8 mm about
    // (1137.506, 2758.116) in x-z): within 1e-4 mm of it.
    let (xc, zc, radius) = (1137.5060995258068, 2758.1160693983534, 1909.8167407834808);
    let len = w.length_mm();
    for k in 0..=1000 {
        let p = w.frame(len * f64::from(k) / 1000.0).point;
        let r = ((p.x - xc).powi(2) + (p.z - zc).powi(2)).sqrt();
        assert!((r - radius).abs() < 1e-4, "{k}: {}", r - radius);
        assert!((p.y - 2008.093).abs() < 1e-9);
    }
}

#[test]
fn deviations_have_the_documented_directions() {
    let poses = paper_poses();
    let w = Workpiece::from_seam(&poses, None).unwrap();
    let s = w.knots()[40];
    let f = w.frame(s);
    // The paper welds in -x, the plate below the tool: left of the travel seen from above
    // is -y, into the plate is about -z.
    assert!(f.tangent.x < -0.95 && f.left.y < -0.999 && f.normal.z < -0.95);
    let p = f.point + f.left * 0.3 + f.normal * 0.1;
    let d = w.deviation(&p, &f.point, s);
    assert!((d.lateral_mm - 0.3).abs() < 1e-9, "{d:?}");
    assert!((d.normal_mm - 0.1).abs() < 1e-9, "{d:?}");
    assert!(d.along_track_mm.abs() < 1e-9, "{d:?}");
    // 2 mm back along the tangent: lagging by 2 mm (to the seam's curvature, 1/1910 mm).
    let behind = f.point - f.tangent * 2.0;
    let d = w.deviation(&behind, &f.point, s);
    assert!((d.along_track_mm - 2.0).abs() < 1e-5, "{d:?}");
    let d = w.deviation(&f.point, &behind, s);
    assert!(
        (d.along_track_mm + 2.0).abs() < 1e-5,
        "ahead of the reference: {d:?}"
    );
}

/// A static load at the TCP (a stiffness measurement, `TrueRobot::hold`): under the linear
/// truth, the planner's law with the load in the tool frame, or in the base frame turned by the
/// tool rotation at q_cmd (the same load then); under the equilibrium, in equilibrium.
#[test]
fn held_under_a_tcp_load_the_robot_deflects_by_the_linear_law_or_in_equilibrium() {
    use sim_robot::robot::{TcpLoad, TcpLoadFrame};
    let model = RobotModel::kr500_2mt();
    let errors = [0.2, -0.1, 0.15, 0.0, 0.1, -0.2];
    let mut robot = TrueRobot::new(&TruthModel::linear(), errors, ProcessParams::default());
    let k = model.stiffness();
    let wrench = deflection::Wrench::new([1200.0, -2500.0, 6000.0], [40.0, -90.0, 700.0]);
    for pose in paper_poses().iter().step_by(17) {
        let q = model.inverse_pose(pose, Configuration::default()).unwrap();
        let unloaded = robot.hold(&q, None);
        assert!(
            (unloaded.q - q).amax() == 0.0,
            "no load, no gravity: no deflection"
        );
        let tool = TcpLoad {
            wrench,
            frame: TcpLoadFrame::Tool,
        };
        let loaded = robot.hold(&q, Some(&tool));
        let w = wrench.rotated(&model.tool_rotation(&q)).to_vector();
        let c = Vector6::from_fn(|i, _| (1.0 + errors[i]) / k[i]);
        let dq = -(model.jacobian(&q).transpose() * w).component_mul(&c);
        assert!(
            (loaded.q - (q + dq)).amax() < 1e-15,
            "{} vs {}",
            loaded.q,
            q + dq
        );
        let base = TcpLoad {
            wrench: wrench.rotated(&model.tool_rotation(&q)),
            frame: TcpLoadFrame::Base,
        };
        let same = robot.hold(&q, Some(&base));
        assert!((same.q - loaded.q).amax() < 1e-15);
    }
    // In equilibrium the tool-frame load turns with the tool and the base-frame one does not:
    // they differ, and each is an equilibrium.
    let mut t = TruthModel::linear();
    t.effects.set(Effect::Equilibrium, true);
    let mut robot = TrueRobot::new(&t, [0.0; 6], ProcessParams::default());
    let q = model
        .inverse_pose(&paper_poses()[30], Configuration::default())
        .unwrap();
    let tool = TcpLoad {
        wrench,
        frame: TcpLoadFrame::Tool,
    };
    let base = TcpLoad {
        wrench: wrench.rotated(&model.tool_rotation(&q)),
        frame: TcpLoadFrame::Base,
    };
    let a = robot.hold(&q, Some(&tool));
    let b = robot.hold(&q, Some(&base));
    let d = (a.tcp.translation.vector - b.tcp.translation.vector).norm() * 1e3;
    assert!(
        d > 1e-4 && d < 0.1,
        "follower and fixed loads differ by {d} mm"
    );
    assert!(a.iterations > 1 && a.iterations < sim_robot::robot::MAX_ITERATIONS);
}

/// The laser tracker's noise: σ = 0.02 mm + 10 µm/m of distance per coordinate, Gaussian,
/// independent, seeded.
#[test]
fn the_tracker_reads_with_the_documented_noise() {
    use sim_robot::tracker::LaserTracker;
    let tracker = LaserTracker::beside_the_paper_seam();
    let p = Vector3::from(tracker.position_mm) + Vector3::new(0.0, -2000.0, 0.0);
    assert!((tracker.sigma_at(&p) - 0.04).abs() < 1e-12);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let n = 4000;
    let reads: Vec<Vector3<f64>> = (0..n).map(|_| tracker.read(&p, &mut rng) - p).collect();
    for k in 0..3 {
        let mean = reads.iter().map(|r| r[k]).sum::<f64>() / n as f64;
        let sd = (reads.iter().map(|r| (r[k] - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
        assert!(mean.abs() < 3.0 * 0.04 / (n as f64).sqrt(), "mean {mean}");
        assert!((sd / 0.04 - 1.0).abs() < 0.05, "standard deviation {sd} mm");
    }
    // The coordinates are independent.
    let cov = reads.iter().map(|r| r[0] * r[1]).sum::<f64>() / n as f64;
    assert!(cov.abs() < 3.0 * 0.04 * 0.04 / (n as f64).sqrt(), "{cov}");
}

/// A campaign is reproducible from its seed, and with backlash a load and its release move the
/// gears (what the joints' lost motion adds to a measured displacement).
#[test]
fn a_campaign_is_seeded_and_shows_the_lost_motion() {
    use sim_robot::robot::{TcpLoad, TcpLoadFrame};
    use sim_robot::tracker::{Campaign, LaserTracker, Target};
    let model = RobotModel::kr500_2mt();
    let q = model
        .inverse_pose(&paper_poses()[10], Configuration::default())
        .unwrap();
    let load = TcpLoad {
        wrench: deflection::Wrench::new([0.0, 0.0, 8000.0], [0.0; 3]),
        frame: TcpLoadFrame::Tool,
    };
    let targets = vec![Target {
        name: "smr1".into(),
        tool_mm: [150.0, 0.0, -200.0],
    }];
    let campaign = |truth: &TruthModel, seed| {
        Campaign::new(
            TrueRobot::new(truth, [0.0; 6], ProcessParams::default()),
            LaserTracker::beside_the_paper_seam(),
            targets.clone(),
            seed,
        )
    };
    let (mut a, mut b, mut c) = (
        campaign(&TruthModel::linear(), 5),
        campaign(&TruthModel::linear(), 5),
        campaign(&TruthModel::linear(), 6),
    );
    let (ra, rb, rc) = (
        a.measure(&q, &load),
        b.measure(&q, &load),
        c.measure(&q, &load),
    );
    assert_eq!(ra.targets, rb.targets);
    assert_ne!(ra.targets[0].loaded_mm, rc.targets[0].loaded_mm);
    assert_eq!(ra.targets[0].true_loaded_mm, rc.targets[0].true_loaded_mm);
    // With backlash (and gravity holding the gears), a second identical pair starts where the
    // first one's release left the gears.
    let mut t = TruthModel::linear();
    t.effects.set(Effect::Backlash, true);
    t.effects.set(Effect::Gravity, true);
    let mut d = campaign(&t, 5);
    let first = d.measure(&q, &load);
    let second = d.measure(&q, &load);
    let moved = |r: &sim_robot::tracker::PairReading| {
        (r.targets[0].true_loaded_mm - r.targets[0].true_unloaded_mm).norm()
    };
    let linear = moved(&ra);
    assert!(
        (moved(&first) - linear).abs() > 0.01,
        "backlash adds to the displacement: {} vs {linear} mm",
        moved(&first)
    );
    eprintln!(
        "backlash: first pair unloaded {:?}, second {:?} (rad)",
        first.unloaded.backlash.as_slice(),
        second.unloaded.backlash.as_slice()
    );
    assert_ne!(first.unloaded.backlash, second.unloaded.backlash);
}
