//! `BezierCurve::eval` and its derivative forms never touch the heap: the real-time server calls
//! them every 4 ms. The counting global allocator of `test-support`, in this test binary only,
//! counts the allocations made by this thread (a thread-local counter, so the harness's other
//! threads do not disturb the count).

use std::hint::black_box;

use bezier::{BezierCurve, MAX_CONTROL_POINTS, Parametrisation, bernstein, bernstein_row};

#[global_allocator]
static GLOBAL: test_support::CountingAllocator = test_support::CountingAllocator;

/// Allocations made by this thread while `f` runs.
fn allocations_in(f: impl FnOnce()) -> u64 {
    test_support::allocations_in(f).1
}

#[test]
fn the_counter_sees_allocations() {
    // Guards the test below against a counter that never counts.
    let n = allocations_in(|| {
        let v: Vec<f64> = black_box(vec![1.0; 16]);
        black_box(&v);
    });
    assert!(n >= 1, "a Vec allocation was not counted");
}

#[test]
fn eval_allocates_nothing_in_10000_calls() {
    let paper_z =
        BezierCurve::new(vec![880.257, 850.144, 835.477, 835.048, 848.825, 877.899]).unwrap();
    let widest =
        BezierCurve::new((0..MAX_CONTROL_POINTS).map(|i| (i as f64).sin()).collect()).unwrap();
    let param = Parametrisation::x_span(1522.5, 777.229).unwrap();
    let mut row = [0.0; MAX_CONTROL_POINTS];
    let mut sum = 0.0;
    let n = allocations_in(|| {
        for k in 0..10_000 {
            // The server's per-cycle work: u from the reported x, then the curve values.
            let x = 1522.5 - 745.271 * k as f64 / 9_999.0;
            let u = param.u_from_x(black_box(x));
            for c in [&paper_z, &widest] {
                sum += c.eval(u);
                let (p, d) = c.eval_with_derivative(u);
                sum += p + d;
                sum += c.eval_derivative(u, 2);
            }
            bernstein_row(u, &mut row);
            sum += row[3] + bernstein(32, 16, u);
        }
    });
    black_box(sum);
    assert_eq!(n, 0, "allocations during 10,000 evaluations");
}
