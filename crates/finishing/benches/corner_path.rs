//! Corner-joint path from a 200 mm scan of 2,400 profiles × 1,280 points (target < 1 s):
//! median filter, mapping to the base frame, plane fits with outlier rejection, flash height,
//! orientation, entry/exit planes and the pass-by-pass path. The scan is generated in memory
//! (not timed). Also times the calibration of T2 (16 profiles × 1280 points, both methods) and
//! one semi-discretisation critical depth of T5's mode (m = 60, 4,000–16,000 rev/min) at a low
//! (0.3 mm, Φ 40 × 40) and a full (6 mm, 124 × 124) radial immersion.
//!
//! `cargo bench -p finishing --bench corner_path -- --warm-up-time 1 --measurement-time 5`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use finishing::calib::{CalibrationConfig, JointOptions, calibrate};
use finishing::corner::{CornerConfig, PathConfig, finish_path};
use finishing::synth::{CornerSetup, SphereSetup};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn corner(c: &mut Criterion) {
    let setup = CornerSetup {
        length_mm: 200.0,
        pitch_mm: 200.0 / 2399.0,
        points_per_profile: 1280,
        ..CornerSetup::default()
    };
    let (profiles, _) = setup.generate(&mut ChaCha8Rng::seed_from_u64(1));
    assert_eq!(profiles.len(), 2400);
    let cc = CornerConfig::default();
    let pc = PathConfig::default();
    let mut g = c.benchmark_group("corner");
    g.sample_size(10);
    g.bench_function("finish_path_2400x1280", |b| {
        b.iter(|| finish_path(black_box(&profiles), &setup.hand_eye, &cc, &pc).unwrap())
    });
    g.finish();
}

fn calibration(c: &mut Criterion) {
    let s = SphereSetup::default();
    let (t, r) = s.calibration_profiles(&mut ChaCha8Rng::seed_from_u64(2));
    let tr: Vec<_> = t.iter().collect();
    let rr: Vec<_> = r.iter().collect();
    let cfg = CalibrationConfig {
        joint: Some(JointOptions::default()),
        ..Default::default()
    };
    c.bench_function("calibrate_16x1280_two_stage_and_joint", |b| {
        b.iter(|| calibrate(black_box(&tr), &rr, &[], &cfg).unwrap())
    });
}

fn semi_discretisation(c: &mut Criterion) {
    use finishing::cutting::{CuttingParams, MillingMode, critical_depth};
    use finishing::sd::{SdConfig, fit_modes, sd_critical_depth};
    let frf = finishing::synth::spec_frf(2.0);
    let p = CuttingParams {
        flutes: 4,
        kt_n_per_mm2: 796.0,
        kr: 0.212,
        diameter_mm: 6.0,
        mode: MillingMode::Down,
    };
    let model = fit_modes(&frf).unwrap();
    let cfg = SdConfig::default();
    let mut g = c.benchmark_group("sd");
    g.sample_size(10);
    for ae in [0.3, 6.0] {
        let (guess, _) = critical_depth(&frf, &p, ae).unwrap();
        g.bench_function(format!("critical_depth_ae_{ae}"), |b| {
            b.iter(|| sd_critical_depth(&model, &p, black_box(ae), guess, &cfg).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, corner, calibration, semi_discretisation);
criterion_main!(benches);
