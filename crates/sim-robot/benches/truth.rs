//! One cycle of the simulated robot (`TrueRobot::settle`: the axial force's secant steps, each
//! an equilibrium of the loaded arm, and the plate contact), full truth against linear. Target:
//! under 50 µs a cycle in `full`, so that a 4 ms real-time run keeps its pace.

use criterion::{Criterion, criterion_group, criterion_main};
use deflection::{Configuration, Joints, KukaPose, RobotModel};
use nalgebra::Vector3;
use sim_robot::robot::{ProcessParams, TrueRobot};
use sim_robot::truth::TruthModel;
use sim_robot::workpiece::Workpiece;
use std::hint::black_box;

/// Commanded joints along the middle half of the paper's seam, 0.06 mm apart (one 12 ms cycle
/// at 300 mm/min), each pose pressed 7.5 mm into the plate along the tool axis (about the
/// deflection plus the penetration at 8000 N; 9-12 kN here, the full truth's arm sagging under
/// gravity too, with no teach).
fn commands(model: &RobotModel, poses: &[KukaPose]) -> Vec<Joints> {
    let n = 6000;
    (0..n)
        .map(|k| {
            let u = 25.0 + 50.0 * f64::from(k) / f64::from(n);
            let (i, f) = (u.floor() as usize, u.fract());
            let (a, b) = (poses[i].to_array(), poses[i + 1].to_array());
            let mut v = [0.0; 6];
            for j in 0..6 {
                v[j] = a[j] + f * (b[j] - a[j]);
            }
            let mut p = KukaPose::from_array(v);
            let z = p.to_isometry().rotation * Vector3::z();
            p.x += 7.5 * z.x;
            p.y += 7.5 * z.y;
            p.z += 7.5 * z.z;
            model.inverse_pose(&p, Configuration::default()).unwrap()
        })
        .collect()
}

fn cycle(c: &mut Criterion) {
    let model = RobotModel::kr500_2mt();
    let poses = plan::PosePath::paper().poses;
    let qs = commands(&model, &poses);
    for (name, truth) in [
        ("settle full", TruthModel::full()),
        ("settle linear", TruthModel::linear()),
    ] {
        let plate = truth.effects.plate.then(|| truth.plate.clone());
        let workpiece = Workpiece::from_seam(&poses, plate).unwrap();
        let mut robot = TrueRobot::new(&truth, [0.0; 6], ProcessParams::default());
        let mut force = 0.0;
        let mut t = 0.0;
        for q in qs.iter().take(20) {
            force = robot.settle(q, t, &workpiece, force).axial_n;
            t += 0.012;
        }
        eprintln!("{name}: axial force after warm-up {force:.0} N");
        let mut k = 20usize;
        c.bench_function(name, |b| {
            b.iter(|| {
                k = (k + 1) % qs.len();
                t += 0.012;
                let s = robot.settle(black_box(&qs[k]), t, &workpiece, force);
                force = s.axial_n;
                s
            })
        });
    }
}

criterion_group!(benches, cycle);
criterion_main!(benches);
