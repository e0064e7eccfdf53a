//! Interleaved timing for the benches that print figures against baselines in the same run.
//!
//! On a shared machine the load changes from one second to the next, so timing one case after
//! another (as criterion does) compares cases under different loads. [`interleaved`] runs
//! every case for a short batch, round after round, and takes per case the median and the
//! 10th and 90th percentiles of its batches: all cases see the same load, and the median
//! ignores the rounds a neighbour's burst spoilt.

use std::time::Instant;

/// A case: a name and a closure that runs one iteration.
pub struct Case<'a> {
    /// Printed in the table.
    pub name: String,
    /// One iteration.
    pub run: Box<dyn FnMut() + 'a>,
}

impl<'a> Case<'a> {
    /// A case named `name`.
    pub fn new(name: impl Into<String>, run: impl FnMut() + 'a) -> Case<'a> {
        Case {
            name: name.into(),
            run: Box::new(run),
        }
    }
}

/// Per-iteration time of one case, in nanoseconds.
#[derive(Clone, Debug)]
pub struct Timing {
    /// The case's name.
    pub name: String,
    /// Median over the rounds of the mean time of an iteration in a batch (ns).
    pub median_ns: f64,
    /// 10th percentile (ns).
    pub p10_ns: f64,
    /// 90th percentile (ns).
    pub p90_ns: f64,
}

/// Runs each case `warm_up` iterations, then `rounds` rounds of `batch` iterations of every
/// case in turn; returns each case's [`Timing`].
pub fn interleaved(cases: &mut [Case<'_>], rounds: usize, batch: usize) -> Vec<Timing> {
    let warm_up = batch.max(1000);
    for case in cases.iter_mut() {
        for _ in 0..warm_up {
            (case.run)();
        }
    }
    let mut samples = vec![Vec::with_capacity(rounds); cases.len()];
    for _ in 0..rounds {
        for (case, out) in cases.iter_mut().zip(&mut samples) {
            let start = Instant::now();
            for _ in 0..batch {
                (case.run)();
            }
            out.push(start.elapsed().as_nanos() as f64 / batch as f64);
        }
    }
    cases
        .iter()
        .zip(samples)
        .map(|(case, mut s)| {
            s.sort_by(f64::total_cmp);
            let at = |q: f64| s[((s.len() - 1) as f64 * q).round() as usize];
            Timing {
                name: case.name.clone(),
                median_ns: at(0.5),
                p10_ns: at(0.1),
                p90_ns: at(0.9),
            }
        })
        .collect()
}

/// Prints a table of `timings` (median, p10, p90 in µs) with each median's ratio to the
/// first timing whose name starts with `baseline` (none: no ratio column).
pub fn print_table(title: &str, timings: &[Timing], baseline: &str) {
    let base = timings
        .iter()
        .find(|t| t.name.starts_with(baseline))
        .map(|t| t.median_ns);
    let width = timings
        .iter()
        .map(|t| t.name.len())
        .max()
        .unwrap_or(4)
        .max(4);
    println!("\n{title}");
    println!(
        "{:<width$}  {:>10}  {:>10}  {:>10}  {:>8}",
        "case", "median µs", "p10 µs", "p90 µs", "ratio"
    );
    for t in timings {
        let ratio = base.map_or_else(String::new, |b| format!("{:.2}", t.median_ns / b));
        println!(
            "{:<width$}  {:>10.3}  {:>10.3}  {:>10.3}  {:>8}",
            t.name,
            t.median_ns / 1e3,
            t.p10_ns / 1e3,
            t.p90_ns / 1e3,
            ratio
        );
    }
    if base.is_some() {
        println!("(ratio: median over the median of \"{baseline}…\")");
    }
}
