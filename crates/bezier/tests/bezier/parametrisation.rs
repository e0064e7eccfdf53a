//! Parametrisation by x (paper Eq. 8): monotonicity errors name the right sample.

use bezier::{Direction, Parametrisation, ParametrisationError};

/// A seam travelled in -x like the paper's: 100 samples from 1522.5 mm down to 777.229 mm.
fn paper_like_x() -> Vec<f64> {
    (0..100)
        .map(|k| 1522.5 - 745.271 * k as f64 / 99.0)
        .collect()
}

#[test]
fn a_backward_step_is_reported_at_its_index_with_both_values() {
    let mut xs = paper_like_x();
    xs[37] = xs[35]; // x[36] < x[37] = x[35]: the seam steps back in +x at sample 37
    let err = Parametrisation::by_x(&xs).unwrap_err();
    assert_eq!(
        err,
        ParametrisationError::NotMonotonic {
            index: 37,
            previous: xs[36],
            value: xs[35],
            direction: Direction::Decreasing,
        }
    );
    let msg = err.to_string();
    assert!(
        msg.starts_with("x is not strictly decreasing at sample 37: x[36] = "),
        "{msg}"
    );
    assert!(msg.contains(&format!("x[37] = {}", xs[35])), "{msg}");
}

#[test]
fn a_repeated_x_is_not_strictly_monotonic() {
    let mut xs: Vec<f64> = (0..10).map(f64::from).collect();
    xs[6] = xs[5];
    assert!(matches!(
        Parametrisation::by_x(&xs),
        Err(ParametrisationError::NotMonotonic {
            index: 6,
            direction: Direction::Increasing,
            ..
        })
    ));
}

#[test]
fn the_direction_is_that_of_the_whole_seam_so_an_early_glitch_is_found_at_once() {
    // Sample 1 jumps the wrong way; the seam runs in -x overall, so sample 1 is the culprit
    // (judging the direction from the first pair would blame sample 2 instead).
    let mut xs = paper_like_x();
    xs[1] = 1530.0;
    assert!(matches!(
        Parametrisation::by_x(&xs),
        Err(ParametrisationError::NotMonotonic {
            index: 1,
            previous: 1522.5,
            value: 1530.0,
            direction: Direction::Decreasing,
        })
    ));
}

#[test]
fn a_closed_or_turning_path_is_rejected() {
    // Out and back: ends equal, the first pair sets the direction, the turn is found.
    let xs = [0.0, 1.0, 2.0, 3.0, 2.0, 1.0, 0.0];
    assert!(matches!(
        Parametrisation::by_x(&xs),
        Err(ParametrisationError::NotMonotonic { index: 4, .. })
    ));
    assert!(matches!(
        Parametrisation::by_x(&[5.0, 5.0]),
        Err(ParametrisationError::NotMonotonic { index: 1, .. })
    ));
}

#[test]
fn too_few_and_non_finite_samples() {
    assert_eq!(
        Parametrisation::by_x(&[]),
        Err(ParametrisationError::TooFewSamples { len: 0 })
    );
    assert_eq!(
        Parametrisation::by_x(&[1.0]),
        Err(ParametrisationError::TooFewSamples { len: 1 })
    );
    let err = Parametrisation::by_x(&[3.0, 2.0, f64::NAN, 0.0]).unwrap_err();
    assert!(matches!(
        err,
        ParametrisationError::NonFinite { index: 2, .. }
    ));
    assert_eq!(err.to_string(), "x[2] is NaN, expected a finite number");
}

#[test]
fn u_follows_eq_8_and_round_trips_through_x() {
    let xs = paper_like_x();
    let (p, u) = Parametrisation::by_x(&xs).unwrap();
    assert_eq!(u.len(), xs.len());
    assert_eq!((u[0], u[99]), (0.0, 1.0));
    assert!(u.windows(2).all(|w| w[1] > w[0]), "u rises");
    for (&x, &ui) in xs.iter().zip(&u) {
        let eq8 = (x - xs[0]) / (xs[99] - xs[0]);
        assert_eq!(ui, eq8);
        assert_eq!(p.u_from_x(x), ui);
        assert!((p.x_from_u(ui) - x).abs() < 1e-12 * 1522.5);
    }
    // Unclamped outside the seam: 10 mm before the start (in +x, the seam runs in -x).
    let before = p.u_from_x(1532.5);
    assert!((before + 10.0 / 745.271).abs() < 1e-12, "{before}");
    assert!(p.u_from_x(700.0) > 1.0);
}

#[test]
fn serialised_with_a_kind_tag_and_validated_on_the_way_in() {
    let p = Parametrisation::x_span(1522.5, 777.229).unwrap();
    let json = serde_json::to_value(p).unwrap();
    assert_eq!(
        json,
        serde_json::json!({"kind": "x", "x0": 1522.5, "x1": 777.229})
    );
    let back: Parametrisation = serde_json::from_value(json).unwrap();
    assert_eq!(back, p);

    let equal_ends = serde_json::from_str::<Parametrisation>(r#"{"kind":"x","x0":1.0,"x1":1.0}"#);
    let msg = equal_ends.unwrap_err().to_string();
    assert!(msg.contains("must be finite and distinct"), "{msg}");
    let unknown_kind =
        serde_json::from_str::<Parametrisation>(r#"{"kind":"arc_length","x0":1.0,"x1":2.0}"#);
    assert!(unknown_kind.unwrap_err().to_string().contains("arc_length"));
    let missing = serde_json::from_str::<Parametrisation>(r#"{"kind":"x","x0":1.0}"#);
    assert!(missing.unwrap_err().to_string().contains("x1"));
    let typo = serde_json::from_str::<Parametrisation>(r#"{"kind":"x","x0":1.0,"x_1":2.0}"#);
    assert!(typo.unwrap_err().to_string().contains("x_1"));
}
