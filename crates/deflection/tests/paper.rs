//! The figures of docs/model.md §2 on the paper's CAD path with the paper's wrench.

use deflection::{Configuration, KukaPose, ProcessWrench, RobotModel};

const CAD: &str = include_str!("../../../data/paper-weld-path-cad.csv");

fn cad_path() -> Vec<KukaPose> {
    CAD.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|f| f.trim().parse().unwrap()).collect();
            KukaPose::from_array([v[0], v[1], v[2], v[3], v[4], v[5]])
        })
        .collect()
}

fn assert_joints_deg(got: &deflection::Joints, want: [f64; 6], tol: f64) {
    for i in 0..6 {
        let g = got[i].to_degrees();
        assert!(
            (g - want[i]).abs() <= tol,
            "A{}: got {g:.4}°, want {:.2}° ± {tol}",
            i + 1,
            want[i]
        );
    }
}

#[test]
fn check_poses_of_spec_section_2() {
    let model = RobotModel::kr500_2mt();
    let path = cad_path();
    assert_eq!(path.len(), 100);
    let first = model
        .inverse_pose(&path[0], Configuration::default())
        .unwrap();
    let last = model
        .inverse_pose(&path[99], Configuration::default())
        .unwrap();
    // docs/model.md §2 gives two decimals; 0.01° is the tolerance.
    assert_joints_deg(&first, [-55.19, -42.93, 54.34, 7.81, 73.50, 122.92], 0.01);
    assert_joints_deg(&last, [-64.42, -52.58, 73.68, -12.47, 75.11, 119.45], 0.01);
}

#[test]
fn home_pose_puts_the_flange_at_abc_0_90_0() {
    let model = RobotModel::kr500_2mt();
    let q = deflection::Joints::new(0.0, -90f64.to_radians(), 90f64.to_radians(), 0.0, 0.0, 0.0);
    let flange = KukaPose::from_isometry(&model.flange(&q));
    assert!(flange.a.abs() < 1e-9 && (flange.b - 90.0).abs() < 1e-9 && flange.c.abs() < 1e-9);
    // Flange position: L1x + L34 + L5 forward, L1z + L2 + D4 up (D4 = -55 mm).
    assert!(
        (flange.x - (500.0 + 1025.0 + 290.0)).abs() < 1e-9,
        "{flange:?}"
    );
    assert!(flange.y.abs() < 1e-9);
    assert!(
        (flange.z - (1045.0 + 1300.0 - 55.0)).abs() < 1e-9,
        "{flange:?}"
    );
}

#[test]
fn paper_path_compensation_matches_reference_and_paper() {
    let model = RobotModel::kr500_2mt();
    let wrench = ProcessWrench::paper();
    let path = cad_path();
    let comp: Vec<_> = path
        .iter()
        .map(|p| {
            model
                .analyse(p, &wrench, Configuration::default())
                .unwrap()
                .compensation
                .0
        })
        .collect();
    let (s, e) = (comp[0], comp[99]);
    // Independent reference computation (docs/model.md §2 table): within 0.05 mm.
    for (name, got, want) in [
        ("dY start", s.dy, -2.65),
        ("dY end", e.dy, -2.20),
        ("dZ start", s.dz, -7.29),
        ("dZ end", e.dz, -4.95),
    ] {
        assert!(
            (got - want).abs() <= 0.05,
            "{name}: {got:.3} vs reference {want}"
        );
    }
    // Angles against the reference: dC -0.216 constant, dB +0.186 -> +0.135 (0.005°).
    for (name, got, want) in [
        ("dC start", s.dc, -0.216),
        ("dC end", e.dc, -0.216),
        ("dB start", s.db, 0.186),
        ("dB end", e.db, 0.135),
    ] {
        assert!(
            (got - want).abs() <= 0.005,
            "{name}: {got:.4} vs reference {want}"
        );
    }
    // The paper's own figures (Fig. 5): within 0.35 mm.
    for (name, got, want) in [
        ("dY start", s.dy, -2.72),
        ("dY end", e.dy, -2.20),
        ("dZ start", s.dz, -7.24),
        ("dZ end", e.dz, -4.70),
    ] {
        assert!(
            (got - want).abs() <= 0.35,
            "{name}: {got:.3} vs paper {want}"
        );
    }
    // The physical deflection is the negative: the loaded robot is pushed up (+z) and the
    // tool drifts to +y.
    let d = model
        .analyse(&path[0], &wrench, Configuration::default())
        .unwrap()
        .deflection()
        .0;
    assert!(d.dz > 7.0 && d.dy > 2.5);
}
