//! Per-cycle cost of the paper's x lookup and of the projection onto the program path, measured
//! interleaved: 301 rounds, each timing 2,000 calls of every case in turn (the order rotating),
//! so that load from other processes falls on all cases alike. Prints the median ns per call of
//! each case and the added cost against the baseline. `cargo bench -p plan --bench
//! cycle_interleaved`.

use std::hint::black_box;
use std::time::Instant;

use plan::build::{build_plan, load_robot};
use plan::{PathTracker, PlanEvaluator, PlanRequest, PosePath, TrackerConfig};

mod common;
use common::{arc_request, circle};

const ROUNDS: usize = 301;
const CALLS: usize = 2_000;

type Case = Box<dyn FnMut() -> f64>;

fn main() {
    let (robot, info) = load_robot(None).expect("embedded model");
    let paper = PosePath::paper();
    let lin_x = build_plan(&PlanRequest::paper(&paper, &robot, info.clone()))
        .expect("paper plan")
        .plan;
    let arc = |path: &PosePath, all: bool| {
        build_plan(&arc_request(path, &robot, info.clone(), all))
            .expect("arc-length plan")
            .plan
    };
    let spline = arc(&paper, false);
    let ring = circle(360);
    let circle6 = arc(&ring, true);

    let mut cases: Vec<(&str, Case)> = Vec::new();
    {
        let eval = PlanEvaluator::new(&lin_x);
        let xs: Vec<f64> = common::walk(&eval, CALLS).iter().map(|p| p[0]).collect();
        cases.push((
            "correction_at_x, paper lin/x (y, z, b) [baseline]",
            Box::new(move || {
                xs.iter()
                    .map(|&x| eval.correction_at_x(black_box(x)).values[1])
                    .sum()
            }),
        ));
    }
    {
        let eval = PlanEvaluator::new(&circle6);
        let l = eval.program().length_mm();
        cases.push((
            "correction_at_s, circle (6 axes) [its evaluation alone]",
            Box::new(move || {
                (0..CALLS)
                    .map(|k| {
                        eval.correction_at_s(black_box(l * k as f64 / CALLS as f64))
                            .values[1]
                    })
                    .sum()
            }),
        ));
    }
    for (name, plan) in [
        ("track, paper lin/x (y, z, b)", lin_x.clone()),
        ("track, paper spline/arc-length (y, z, b)", spline),
        ("track, circle spline/arc-length (6 axes)", circle6),
    ] {
        let eval = PlanEvaluator::new(&plan);
        let points = common::walk(&eval, CALLS);
        let mut tracker = PathTracker::new(eval, TrackerConfig::default());
        cases.push((
            name,
            Box::new(move || {
                tracker.warm_start(0.0);
                points
                    .iter()
                    .map(|p| tracker.track(black_box(*p)).correction[1])
                    .sum()
            }),
        ));
    }

    let mut times: Vec<Vec<f64>> = vec![Vec::with_capacity(ROUNDS); cases.len()];
    let mut sink = 0.0;
    for round in 0..ROUNDS {
        for j in 0..cases.len() {
            let i = (j + round) % cases.len();
            let t = Instant::now();
            sink += (cases[i].1)();
            times[i].push(t.elapsed().as_nanos() as f64 / CALLS as f64);
        }
    }
    black_box(sink);
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let medians: Vec<f64> = times.iter_mut().map(median).collect();
    println!("per call, median of {ROUNDS} interleaved rounds of {CALLS} calls:");
    for (k, (name, _)) in cases.iter().enumerate() {
        println!(
            "  {:>8.1} ns  (+{:>6.1} ns vs baseline)  {name}",
            medians[k],
            medians[k] - medians[0]
        );
    }
    println!(
        "  projection alone on the 6-axis circle (track - its evaluation): {:.1} ns",
        medians[4] - medians[1]
    );
}
