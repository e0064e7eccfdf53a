//! The serialised forms of curves and fits: plain JSON arrays of control points, validated.

use bezier::{BezierCurve, FitOptions, fit_to_tolerance};

#[test]
fn a_curve_is_a_plain_array_of_control_points() {
    let c = BezierCurve::new(vec![880.257, 850.144, 835.477]).unwrap();
    assert_eq!(
        serde_json::to_string(&c).unwrap(),
        "[880.257,850.144,835.477]"
    );
    let back: BezierCurve = serde_json::from_str("[880.257,850.144,835.477]").unwrap();
    assert_eq!(back.order(), 2);
    assert_eq!(back, c);
}

#[test]
fn invalid_arrays_are_rejected_with_the_reason() {
    let empty = serde_json::from_str::<BezierCurve>("[]")
        .unwrap_err()
        .to_string();
    assert!(empty.contains("at least 1 control point"), "{empty}");
    let too_many = format!("[{}]", vec!["0.0"; 34].join(","));
    let err = serde_json::from_str::<BezierCurve>(&too_many)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("at most 33 control points (order 32), got 34"),
        "{err}"
    );
    let not_numbers = serde_json::from_str::<BezierCurve>(r#"["a"]"#)
        .unwrap_err()
        .to_string();
    assert!(not_numbers.contains("invalid type"), "{not_numbers}");
}

#[test]
fn a_fit_serialises_its_curve_and_errors() {
    let u: Vec<f64> = (0..20).map(|k| k as f64 / 19.0).collect();
    let v: Vec<f64> = u.iter().map(|u| 2.0 * u - 1.0).collect();
    let f = fit_to_tolerance(&u, &v, &FitOptions::new(1e-9)).unwrap();
    let json = serde_json::to_value(&f).unwrap();
    assert_eq!(json["curve"].as_array().unwrap().len(), 2);
    assert!(json["max_error"].as_f64().unwrap() <= 1e-9);
    assert!(json["rms_error"].is_number());
    let options = serde_json::to_value(FitOptions::new(0.01)).unwrap();
    assert_eq!(
        options,
        serde_json::json!({"tolerance": 0.01, "min_order": 0, "max_order": 20})
    );
}
