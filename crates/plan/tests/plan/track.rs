//! The per-cycle projection onto the program path (`plan::track::PathTracker`): it recovers s
//! on the path, keeps to its branch where a seam passes near itself, holds the ends, never
//! allocates, never panics, never returns a non-finite number.
//!
//! The counting global allocator of `test-support`, in this test binary only, counts the
//! allocations of the calling thread (thread-local, so the harness's other threads do not count).

use std::hint::black_box;
use std::sync::OnceLock;

use deflection::KukaPose;
use nalgebra::Vector3;
use plan::build::{build_plan, load_robot};
use plan::{
    Axis, ParamKind, PathTracker, Plan, PlanEvaluator, PlanRequest, PosePath, ProgramKind,
    TrackerConfig,
};
use proptest::prelude::*;

#[global_allocator]
static GLOBAL: test_support::CountingAllocator = test_support::CountingAllocator;

/// Allocations made by this thread while `f` runs.
fn allocations_in(f: impl FnOnce()) -> u64 {
    test_support::allocations_in(f).1
}

fn seam(name: &str) -> PosePath {
    let file = format!("{}/../../data/seams/{name}", env!("CARGO_MANIFEST_DIR"));
    PosePath::load(std::path::Path::new(&file)).unwrap()
}

fn arc_plan(path: &PosePath) -> Plan {
    let (robot, info) = load_robot(None).unwrap();
    let mut req = PlanRequest::paper(path, &robot, info);
    req.program = ProgramKind::Spline;
    req.param = ParamKind::ArcLength;
    req.wrench = deflection::ProcessWrench::paper_seam();
    req.axes = Axis::ALL.to_vec();
    req.compensate = Axis::ALL.to_vec();
    build_plan(&req).unwrap().plan
}

fn circle_plan() -> &'static Plan {
    static P: OnceLock<Plan> = OnceLock::new();
    P.get_or_init(|| arc_plan(&seam("circle.csv")))
}

fn paper_plan() -> &'static Plan {
    static P: OnceLock<Plan> = OnceLock::new();
    P.get_or_init(plan::paper_plan)
}

/// A hairpin near the paper's workspace: out along -x at y = 2000, a half circle of radius
/// 5 mm, back along +x at y = 2010 (the branches 10 mm apart), tool pointing down.
fn hairpin_plan() -> &'static Plan {
    static P: OnceLock<Plan> = OnceLock::new();
    P.get_or_init(|| {
        let mut poses = Vec::new();
        for k in 0..=100 {
            poses.push(KukaPose::new(
                1400.0 - 3.0 * f64::from(k),
                2000.0,
                850.0,
                0.0,
                0.0,
                180.0,
            ));
        }
        for k in 1..30 {
            let a = std::f64::consts::PI * f64::from(k) / 30.0;
            poses.push(KukaPose::new(
                1100.0 - 5.0 * a.sin(),
                2005.0 - 5.0 * a.cos(),
                850.0,
                0.0,
                0.0,
                180.0,
            ));
        }
        for k in 0..=100 {
            poses.push(KukaPose::new(
                1100.0 + 3.0 * f64::from(k),
                2010.0,
                850.0,
                0.0,
                0.0,
                180.0,
            ));
        }
        let path = PosePath {
            source: "<hairpin>".into(),
            lines: (1..=poses.len() as u64).collect(),
            poses,
            sha256: String::new(),
        };
        arc_plan(&path)
    })
}

fn tracker(plan: &Plan) -> PathTracker {
    PathTracker::new(PlanEvaluator::new(plan), TrackerConfig::default())
}

#[test]
fn the_counter_sees_allocations() {
    let n = allocations_in(|| {
        let v: Vec<f64> = black_box(vec![1.0; 16]);
        black_box(v);
    });
    assert!(n >= 1);
}

#[test]
fn ten_thousand_cycles_allocate_nothing() {
    for plan in [circle_plan(), paper_plan()] {
        let mut t = tracker(plan);
        let program = t.evaluator().program().clone();
        let l = program.length_mm();
        let points: Vec<[f64; 3]> = (0..10_000)
            .map(|k| {
                let p = program.position_at_s(l * f64::from(k) / 9_999.0);
                // Every 97th cycle something hostile.
                match k % 97 {
                    13 => [f64::NAN, 0.0, 0.0],
                    29 => [1e300, -1e300, 0.0],
                    _ => [p.x + 0.2, p.y - 0.1, p.z],
                }
            })
            .collect();
        let mut sum = 0.0;
        let n = allocations_in(|| {
            for p in &points {
                let r = t.track(black_box(*p));
                sum += r.s_mm + r.correction[1];
            }
        });
        black_box(sum);
        assert_eq!(n, 0, "{n} allocations in 10,000 cycles");
    }
}

#[test]
fn positions_on_the_program_path_give_their_arc_length_back() {
    let plan = circle_plan();
    let mut t = tracker(plan);
    let program = t.evaluator().program().clone();
    let l = program.length_mm();
    // 0.06 mm a cycle (300 mm/min at 12 ms) for 2000 cycles, then 5 mm steps round the rest.
    let mut s = 0.0;
    let mut fallbacks = 0;
    while s <= l {
        let p = program.position_at_s(s);
        let r = t.track([p.x, p.y, p.z]);
        assert!((r.s_mm - s).abs() < 1e-6, "s {s}: tracked {}", r.s_mm);
        assert!(r.residual_mm < 1e-6, "s {s}: residual {}", r.residual_mm);
        assert!(r.in_range() || s == 0.0 || s == l, "s {s}: {:?}", r.flags);
        fallbacks += usize::from(r.flags.fallback);
        // The correction is the plan's at s.
        let c = t.evaluator().correction_at_s(s);
        for i in 0..6 {
            assert!((r.correction[i] - c.values[i]).abs() < 1e-9);
        }
        s += if s < 120.0 { 0.06 } else { 5.0 };
    }
    assert_eq!(fallbacks, 0, "Newton needed its fallback on the path");
    // The closed seam ends where it starts: at the end the parameter is L, not 0.
    let p = program.position_at_s(l);
    let r = t.track([p.x, p.y, p.z]);
    assert!((r.s_mm - l).abs() < 1e-6, "{}", r.s_mm);
}

#[test]
fn an_offset_position_gives_the_foot_point_and_the_offset_as_residual() {
    let plan = circle_plan();
    let mut t = tracker(plan);
    let program = t.evaluator().program().clone();
    let up = Vector3::z();
    for k in 0..400 {
        let s = 0.5 * f64::from(k);
        let p = program.position_at_s(s);
        let side = program.tangent_at_s(s).cross(&up);
        // 0.8 mm sideways and 0.3 mm up: the foot point is still p (the circle's radius is
        // 200 mm, the offset normal to the tangent).
        let q = p + side * 0.8 + up * 0.3;
        let r = t.track([q.x, q.y, q.z]);
        assert!((r.s_mm - s).abs() < 2e-3, "s {s}: {}", r.s_mm);
        assert!(
            (r.residual_mm - (0.8f64.hypot(0.3))).abs() < 1e-3,
            "{}",
            r.residual_mm
        );
    }
}

#[test]
fn near_the_other_branch_of_a_hairpin_the_parameter_stays_on_its_branch() {
    let plan = hairpin_plan();
    let mut t = tracker(plan);
    let program = t.evaluator().program().clone();
    // Along the outbound branch (y = 2000, s < 300 mm) the reported positions are 6 mm toward
    // the return branch (y = 2010), so they are nearer to it (4 mm) than to their own (6 mm).
    let mut last = 0.0;
    for k in 0..2500 {
        let s = 0.1 * f64::from(k);
        let p = program.position_at_s(s);
        let r = t.track([p.x, p.y + 6.0, p.z]);
        assert!(
            (r.s_mm - s).abs() < 1e-3,
            "s {s}: tracked {} (the other branch is at s ≈ {})",
            r.s_mm,
            program.length_mm() - s
        );
        assert!(r.s_mm >= last - 1e-9, "s went back");
        last = r.s_mm;
        assert!((r.residual_mm - 6.0).abs() < 1e-3);
    }
    // A tracker started without history and relocated globally picks the nearer branch: the
    // window is what keeps the parameter on its own.
    let mut fresh = tracker(plan);
    let p = program.position_at_s(100.0);
    let r = fresh.relocate([p.x, p.y + 6.0, p.z]);
    assert!(
        (r.s_mm - (program.length_mm() - 100.0)).abs() < 1.0,
        "{}",
        r.s_mm
    );
}

#[test]
fn before_the_start_and_after_the_end_the_end_values_are_held_and_flagged() {
    let plan = hairpin_plan();
    let mut t = tracker(plan);
    let program = t.evaluator().program().clone();
    let l = program.length_mm();
    let (p0, t0) = (program.position_at_s(0.0), program.tangent_at_s(0.0));
    let q = p0 - t0 * 3.0;
    let r = t.track([q.x, q.y, q.z]);
    assert!(r.flags.before_start && !r.in_range());
    assert_eq!(r.s_mm, 0.0);
    assert_eq!(r.correction, t.evaluator().correction_at_s(0.0).values);
    assert!((r.residual_mm - 3.0).abs() < 1e-9);
    t.warm_start(l - 1.0);
    let (p1, t1) = (program.position_at_s(l), program.tangent_at_s(l));
    let q = p1 + t1 * 2.0;
    let r = t.track([q.x, q.y, q.z]);
    assert!(r.flags.after_end && !r.in_range(), "{r:?}");
    assert!((r.s_mm - l).abs() < 1e-9);
    assert_eq!(r.correction, t.evaluator().correction_at_s(l).values);
    // A position that cannot be used repeats the last result, flagged.
    let h = t.track([f64::INFINITY, 0.0, 0.0]);
    assert!(h.flags.held);
    assert_eq!(h.s_mm, r.s_mm);
    assert_eq!(h.correction, r.correction);
}

#[test]
fn when_newton_cannot_finish_the_sampled_fallback_finds_the_point_in_the_window() {
    let plan = circle_plan();
    let config = TrackerConfig {
        max_newton: 1,
        ..TrackerConfig::default()
    };
    let mut t = PathTracker::new(PlanEvaluator::new(plan), config);
    let program = t.evaluator().program().clone();
    t.warm_start(100.0);
    // 20 mm ahead in one cycle: one Newton step does not get there; the fallback does.
    let p = program.position_at_s(120.0);
    let r = t.track([p.x, p.y, p.z]);
    assert!(r.flags.fallback, "{r:?}");
    assert!((r.s_mm - 120.0).abs() < 0.05, "{}", r.s_mm);
    // Beyond the forward window (25 mm) the parameter stops at the window's edge.
    let p = program.position_at_s(200.0);
    let r = t.track([p.x, p.y, p.z]);
    assert!(r.s_mm < 146.0 && r.s_mm > 140.0, "{}", r.s_mm);
}

#[test]
fn a_plan_by_x_is_tracked_exactly_as_correction_at_x() {
    let plan = paper_plan();
    let eval = PlanEvaluator::new(plan);
    let mut t = tracker(plan);
    for k in -20..=220 {
        let x = 1522.5 - 745.271 * f64::from(k) / 200.0;
        let (y, z) = (2008.0 + 0.01 * f64::from(k), 880.0);
        let r = t.track([x, y, z]);
        let c = eval.correction_at_x(x);
        assert_eq!(r.correction, c.values, "x {x}");
        assert_eq!(r.u, c.u);
        assert_eq!(r.in_range(), c.in_range, "x {x}");
        assert_eq!(r.flags.before_start, k < 0);
        assert_eq!(r.flags.after_end, k > 200);
        // The residual is the distance from the straight program line.
        let prog = eval.program();
        let foot = prog.position_at_s(r.s_mm);
        let d = (Vector3::new(x, y, z) - foot).norm();
        assert!((r.residual_mm - d).abs() < 1e-9);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    /// Any sequence of positions, near the path or anywhere, finite or not: no panic, every
    /// output finite, s in [0, L], u in [0, 1].
    #[test]
    fn outputs_are_always_finite_and_in_range(
        which in 0usize..3,
        steps in prop::collection::vec(
            prop_oneof![
                4 => (-0.5f64..1.5, -5.0f64..5.0, -5.0f64..5.0).prop_map(|(a, b, c)| (a, b, c, 0u8)),
                1 => any::<(f64, f64, f64)>().prop_map(|(a, b, c)| (a, b, c, 1u8)),
            ],
            1..60,
        ),
        back in prop_oneof![Just(2.0), 0.0f64..50.0, Just(f64::NAN)],
        forward in prop_oneof![Just(25.0), 0.0f64..500.0, Just(-1.0)],
    ) {
        let plan = [circle_plan(), paper_plan(), hairpin_plan()][which];
        let config = TrackerConfig { back_mm: back, forward_mm: forward, ..TrackerConfig::default() };
        let mut t = PathTracker::new(PlanEvaluator::new(plan), config);
        let program = t.evaluator().program().clone();
        let l = program.length_mm();
        for (k, (a, b, c, kind)) in steps.into_iter().enumerate() {
            let p = if kind == 0 {
                let q = program.position_at_s(a * l);
                [q.x + b, q.y + c, q.z + 0.3 * b]
            } else {
                [a, b, c]
            };
            // The global relocation costs O(poses): every 8th step.
            let relocated = if k % 8 == 7 { t.relocate(p) } else { t.track(p) };
            for r in [t.track(p), relocated] {
                prop_assert!(r.s_mm.is_finite() && (0.0..=l).contains(&r.s_mm), "{r:?}");
                prop_assert!(r.u.is_finite() && (0.0..=1.0).contains(&r.u), "{r:?}");
                prop_assert!(r.residual_mm.is_finite() && r.residual_mm >= 0.0, "{r:?}");
                prop_assert!(r.correction.iter().all(|v| v.is_finite()), "{r:?}");
            }
        }
    }
}
