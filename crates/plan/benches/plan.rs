//! Plan cost against path size (targets: a 10,000-pose seam in under 1 s; 100,000 poses in
//! arc-length parametrisation in under 1 s, linear in poses), and the per-cycle work: the
//! paper's x lookup and, in the same run, the projection onto the program path (target: at most
//! 0.5 µs more).

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use deflection::KukaPose;
use plan::build::{build_plan, load_robot};
use plan::{PathTracker, PlanEvaluator, PlanRequest, PosePath, TrackerConfig};
use std::hint::black_box;

mod common;
use common::{arc_request, circle, walk};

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
