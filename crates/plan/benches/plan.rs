//! Plan cost against path size (targets: a 10,000-pose seam in under 1 s; 100,000 poses in
//! arc-length parametrisation in under 1 s, linear in poses), and the per-cycle work: the
//! paper's x lookup and, in the same run, the projection onto the program path (target: at most
//! 0.5 µs more).

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use deflection::{KukaPose, ProcessWrench};
use plan::build::{build_plan, load_robot};
use plan::{
    Axis, ParamKind, PathTracker, PlanEvaluator, PlanRequest, PosePath, ProgramKind, TrackerConfig,
};
use std::hint::black_box;

/// The paper's path resampled to `n` poses by linear interpolation between its CAD poses.
fn dense_path(n: usize) -> PosePath {
    let paper = PosePath::paper();
    let m = paper.poses.len() - 1;
    let poses: Vec<KukaPose> = (0..n)
        .map(|k| {
            let s = k as f64 / (n - 1) as f64 * m as f64;
            let i = (s.floor() as usize).min(m - 1);
            let t = s - i as f64;
            let (a, b) = (paper.poses[i].to_array(), paper.poses[i + 1].to_array());
            KukaPose::from_array(std::array::from_fn(|j| a[j] + t * (b[j] - a[j])))
        })
        .collect();
    PosePath {
        source: format!("<paper path resampled to {n}>"),
        lines: (1..=n as u64).collect(),
        poses,
        sha256: String::new(),
    }
}

/// A closed circle of `n` chords (radius 200 mm at (1150, 2000, 850), tool pointing down).
fn circle(n: usize) -> PosePath {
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

fn arc_request<'a>(
    path: &'a PosePath,
    robot: &'a deflection::RobotModel,
    info: plan::format::RobotInfo,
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

fn plan_sizes(c: &mut Criterion) {
    let (robot, info) = load_robot(None).unwrap();
    let mut group = c.benchmark_group("plan");
    group.sample_size(10);
    for n in [1_000usize, 100_000] {
        let path = dense_path(n);
        group.bench_with_input(BenchmarkId::new("paper lin/x", n), &path, |b, path| {
            b.iter(|| {
                build_plan(black_box(&PlanRequest::paper(path, &robot, info.clone()))).unwrap()
            })
        });
    }
    for n in [1_000usize, 10_000, 100_000] {
        let path = dense_path(n);
        group.bench_with_input(
            BenchmarkId::new("paper spline/arc-length", n),
            &path,
            |b, path| {
                b.iter(|| {
                    build_plan(black_box(&arc_request(path, &robot, info.clone(), false))).unwrap()
                })
            },
        );
    }
    for n in [10_000usize, 100_000] {
        let path = circle(n);
        group.bench_with_input(
            BenchmarkId::new("circle spline/arc-length 6 axes", n),
            &path,
            |b, path| {
                b.iter(|| {
                    build_plan(black_box(&arc_request(path, &robot, info.clone(), true))).unwrap()
                })
            },
        );
    }
    group.finish();
}

/// Positions along the program path, 0.06 mm apart (300 mm/min at 12 ms), cycling.
fn walk(eval: &PlanEvaluator, n: usize) -> Vec<[f64; 3]> {
    let l = eval.program().length_mm();
    (0..n)
        .map(|k| {
            let p = eval.program().position_at_s((0.06 * k as f64) % l);
            [p.x + 0.05, p.y - 0.02, p.z]
        })
        .collect()
}

fn per_cycle(c: &mut Criterion) {
    let (robot, info) = load_robot(None).unwrap();
    let paper = PosePath::paper();
    let lin_x = build_plan(&PlanRequest::paper(&paper, &robot, info.clone()))
        .unwrap()
        .plan;
    let spline = build_plan(&arc_request(&paper, &robot, info.clone(), false))
        .unwrap()
        .plan;
    let ring = circle(360);
    let circle6 = build_plan(&arc_request(&ring, &robot, info, true))
        .unwrap()
        .plan;
    let mut group = c.benchmark_group("cycle");
    let eval = PlanEvaluator::new(&lin_x);
    let xs: Vec<f64> = walk(&eval, 10_000).iter().map(|p| p[0]).collect();
    let mut k = 0;
    group.bench_function("correction_at_x, paper lin/x (y, z, b): baseline", |b| {
        b.iter(|| {
            k = (k + 1) % xs.len();
            eval.correction_at_x(black_box(xs[k]))
        })
    });
    let eval6 = PlanEvaluator::new(&circle6);
    let l6 = eval6.program().length_mm();
    let mut k = 0;
    group.bench_function("correction_at_s, circle (6 axes): evaluation alone", |b| {
        b.iter(|| {
            k = (k + 1) % 10_000;
            eval6.correction_at_s(black_box(l6 * k as f64 / 10_000.0))
        })
    });
    for (name, plan) in [
        ("track, paper lin/x (y, z, b)", &lin_x),
        ("track, paper spline/arc-length (y, z, b)", &spline),
        ("track, circle spline/arc-length (6 axes)", &circle6),
    ] {
        let eval = PlanEvaluator::new(plan);
        let points = walk(&eval, 10_000);
        let mut tracker = PathTracker::new(eval, TrackerConfig::default());
        let mut k = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                k += 1;
                if k == points.len() {
                    k = 0;
                    tracker.warm_start(0.0);
                }
                tracker.track(black_box(points[k]))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, plan_sizes, per_cycle);
criterion_main!(benches);
