//! Prints the measured figures quoted in docs/finishing.md (the T1-T5 analogues of docs/finishing.md).
//!
//! `cargo run --release -p finishing --example figures [-- TRIALS]` (default 200 trials).

use finishing::calib::{CalibrationConfig, JointOptions, calibrate, rotation_error_deg, validate};
use finishing::corner::{CornerConfig, PathConfig, finish_path};
use finishing::cutting::{CuttingParams, MillingMode, critical_depth};
use finishing::fit::{fit_circle, fit_circle_kasa};
use finishing::profile::{LaserPoint, group_by_scan};
use finishing::synth::{CornerSetup, SphereSetup, spec_frf};
use nalgebra::{Rotation3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn main() {
    let trials: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let mut rng = ChaCha8Rng::seed_from_u64(2024);

    // T1: Kasa bias on a ±30° arc with 50 µm noise (circle radius 12 and 15 mm).
    let noise = Normal::new(0.0, 0.05).unwrap();
    for radius in [12.0, 15.0] {
        let (mut kb, mut gb) = (Vec::new(), Vec::new());
        for _ in 0..trials {
            let pts: Vec<LaserPoint> = (0..1280)
                .map(|j| {
                    let phi = (-30.0 + 60.0 * j as f64 / 1279.0f64).to_radians();
                    LaserPoint::new(
                        radius * phi.sin() + noise.sample(&mut rng),
                        -radius * phi.cos() + noise.sample(&mut rng),
                    )
                })
                .collect();
            kb.push(fit_circle_kasa(&pts).unwrap().radius - radius);
            gb.push(fit_circle(&pts).unwrap().radius - radius);
        }
        println!(
            "T1 ±30° arc, 50 µm, R {radius}: radius bias Kasa {:+.1} µm, geometric LM {:+.1} µm ({trials} trials)",
            mean(&kb) * 1e3,
            mean(&gb) * 1e3
        );
    }

    // T2: calibration errors.
    for (label, robot) in [
        ("12 µm profile noise", 0.0),
        ("plus robot σ 0.02 mm", 0.02),
        ("plus robot σ 0.1 mm", 0.1),
    ] {
        let setup = SphereSetup {
            robot_noise_mm: robot,
            ..SphereSetup::default()
        };
        let cfg = CalibrationConfig {
            joint: Some(JointOptions::default()),
            ..Default::default()
        };
        let (mut r2, mut t2, mut rj, mut tj) = (vec![], vec![], vec![], vec![]);
        for _ in 0..trials {
            let (t, r) = setup.calibration_profiles(&mut rng);
            let tr: Vec<_> = t.iter().collect();
            let rr: Vec<_> = r.iter().collect();
            let c = calibrate(&tr, &rr, &[], &cfg).unwrap();
            let truth = &setup.hand_eye;
            r2.push(rotation_error_deg(
                &c.two_stage.hand_eye.rotation,
                &truth.rotation,
            ));
            t2.push((c.two_stage.hand_eye.translation - truth.translation).norm());
            let j = c.joint.unwrap();
            rj.push(rotation_error_deg(&j.hand_eye.rotation, &truth.rotation));
            tj.push((j.hand_eye.translation - truth.translation).norm());
        }
        println!(
            "T2 {label}: two-stage rot {:.4}° (p95 {:.4}°), trans {:.3} mm (p95 {:.3}); joint rot {:.4}° (p95 {:.4}°), trans {:.3} mm (p95 {:.3})",
            mean(&r2),
            pct(&mut r2, 0.95),
            mean(&t2),
            pct(&mut t2, 0.95),
            mean(&rj),
            pct(&mut rj, 0.95),
            mean(&tj),
            pct(&mut tj, 0.95)
        );
    }

    // T3: validation sweeps with the true X and with R_L off by 0.2°.
    let setup = SphereSetup::default();
    let sweeps = setup.validation_sweeps(&setup.validation_orientations(), 0.25, 400, &mut rng);
    let scans = group_by_scan(&sweeps);
    let true_x = setup.hand_eye;
    let t = validate(&scans, &true_x).unwrap();
    let err = t
        .rows
        .iter()
        .map(|r| (r.fit.centre - setup.sphere_centre).norm())
        .fold(0.0, f64::max);
    println!(
        "T3 true X: max centre error {:.2e} mm, radii {:?}",
        err,
        t.rows
            .iter()
            .map(|r| format!("{:.4}", r.fit.radius))
            .collect::<Vec<_>>()
    );
    let mut off = true_x;
    off.rotation =
        Rotation3::from_axis_angle(&Vector3::x_axis(), 0.2f64.to_radians()) * off.rotation;
    let t = validate(&scans, &off).unwrap();
    println!(
        "T3 R_L off 0.2°: std x {:.3} y {:.3} z {:.3} R {:.4} mm; radii {:?}",
        t.std[0],
        t.std[1],
        t.std[2],
        t.std[3],
        t.rows
            .iter()
            .map(|r| format!("{:.4}", r.fit.radius))
            .collect::<Vec<_>>()
    );

    // T4: the corner.
    let cs = CornerSetup::default();
    let (profiles, truth) = cs.generate(&mut rng);
    let t0 = std::time::Instant::now();
    let (a, p) = finish_path(
        &profiles,
        &cs.hand_eye,
        &CornerConfig::default(),
        &PathConfig::default(),
    )
    .unwrap();
    let dt = t0.elapsed();
    let nt = Vector3::from(truth.top_normal);
    let ns = Vector3::from(truth.side_normal);
    println!(
        "T4 {} profiles x {}: normals err {:.2e} / {:.2e} rad, h_f {:.4} (sampled truth {:.4}), z {:.4}, N {}, {} spikes, {:.0} ms (one run, release)",
        truth.profiles,
        cs.points_per_profile,
        a.top.normal.angle(&nt),
        a.side.normal.angle(&ns),
        a.flash_height_mm,
        truth.flash_height_sampled_mm,
        a.depth_of_cut_mm,
        p.passes,
        truth.spikes,
        dt.as_secs_f64() * 1e3
    );

    // T5: stability.
    let frf = spec_frf(0.5);
    let params = CuttingParams {
        flutes: 4,
        kt_n_per_mm2: 796.0,
        kr: 0.212,
        diameter_mm: 6.0,
        mode: MillingMode::Down,
    };
    for (label, ae) in [("slot", 6.0), ("half immersion", 3.0), ("a_e/D = 0.1", 0.6)] {
        let (a, f) = critical_depth(&frf, &params, ae).unwrap();
        println!("T5 {label}: a_crit {a:.4} mm at {f:.1} Hz");
    }
}
