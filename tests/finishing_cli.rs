//! End-to-end tests of the finishing commands: `finishing-gen-data`, `calibrate`, `finish-path`,
//! `cutting`, run through the `fsw-rsi` binary.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_fsw-rsi"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("run fsw-rsi")
}

fn ok(args: &[&str]) -> String {
    let out = run(args);
    assert!(
        out.status.success(),
        "fsw-rsi {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn fail(args: &[&str]) -> String {
    let out = run(args);
    assert!(!out.status.success(), "fsw-rsi {args:?} should fail");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn vec3(v: &serde_json::Value) -> [f64; 3] {
    let a = v.as_array().unwrap();
    [0, 1, 2].map(|i| a[i].as_f64().unwrap())
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

fn committed_data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/finishing/data")
}

/// calibrate → finish-path on a data directory; checks against its truth.json.
fn pipeline(data: &Path, work: &Path, extra_cal: &[&str]) {
    let truth = json(&data.join("truth.json"));
    let cal = work.join("calib.json");
    let files = [
        "calibrate".to_string(),
        "--translations".into(),
        s(&data.join("sphere-translations.csv")).into(),
        "--rotations".into(),
        s(&data.join("sphere-rotations.csv")).into(),
        "--validation".into(),
        s(&data.join("sphere-validation.csv")).into(),
        "--out".into(),
        s(&cal).into(),
    ];
    let mut args: Vec<&str> = files.iter().map(String::as_str).collect();
    args.extend_from_slice(extra_cal);
    let stdout = ok(&args);
    assert!(stdout.contains("validation"), "{stdout}");
    let c = json(&cal);
    let t_true = vec3(&truth["hand_eye"]["translation_mm"]);
    let t_est = vec3(&c["hand_eye"]["translation_mm"]);
    assert!(dist(t_true, t_est) < 0.05, "t_L {t_est:?} vs {t_true:?}");
    assert!(c["joint"]["rms_mm"].as_f64().unwrap() < 0.015);
    let std = c["validation"]["std_mm"].as_array().unwrap();
    assert!(std.iter().all(|v| v.as_f64().unwrap() < 0.05), "{std:?}");
    let centre = vec3(&c["validation"]["rows"][0]["centre_mm"]);
    assert!(dist(centre, vec3(&truth["sphere_centre_mm"])) < 0.05);

    let path = work.join("path.csv");
    let rep = work.join("path.json");
    let stdout = ok(&[
        "finish-path",
        "--scan",
        s(&data.join("corner-scan.csv")),
        "--calibration",
        s(&cal),
        "--depth",
        "0.5",
        "--width",
        "20",
        "--radial-depth",
        "0.5",
        "--out",
        s(&path),
        "--report",
        s(&rep),
    ]);
    assert!(stdout.contains("6 passes"), "{stdout}");
    let r = json(&rep);
    assert!((r["depth_of_cut_mm"].as_f64().unwrap() - 3.0).abs() < 0.05);
    let nt = vec3(&r["top_normal"]);
    assert!(dist(nt, vec3(&truth["corner"]["top_normal"])) < 1e-3);
    let text = std::fs::read_to_string(&path).unwrap();
    let rows: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
    assert!(
        rows[0].starts_with("pass,kind,level_mm,x_mm,y_mm,z_mm,"),
        "{}",
        rows[0]
    );
    assert_eq!(rows.len(), 1 + 6 * 6);
    assert!(rows[3].starts_with("1,entry,"));
}

#[test]
fn committed_example_data_runs_end_to_end() {
    let work = tempfile::tempdir().unwrap();
    pipeline(&committed_data(), work.path(), &[]);
}

#[test]
fn generated_kuka_data_and_joint_method() {
    let work = tempfile::tempdir().unwrap();
    let data = work.path().join("data");
    let stdout = ok(&[
        "finishing-gen-data",
        "--out",
        s(&data),
        "--seed",
        "3",
        "--euler",
        "kuka",
        "--calibration-points",
        "400",
        "--corner-length",
        "30",
    ]);
    assert!(stdout.contains("corner-scan.csv"));
    let head = std::fs::read_to_string(data.join("corner-scan.csv")).unwrap();
    assert!(head.contains("A_deg,B_deg,C_deg"));
    pipeline(&data, work.path(), &["--use", "joint", "--euler", "kuka"]);
    let c = json(&work.path().join("calib.json"));
    assert_eq!(c["method"], "joint");
    assert_eq!(c["hand_eye"]["convention"], "kuka_abc");
}

#[test]
fn cutting_writes_choice_and_svg() {
    let work = tempfile::tempdir().unwrap();
    let svg = work.path().join("lobes.svg");
    let out = work.path().join("cutting.json");
    let frf = committed_data().join("frf.csv");
    let stdout = ok(&[
        "cutting",
        "--frf",
        s(&frf),
        "--kt",
        "796",
        "--kr",
        "0.212",
        "--width",
        "2",
        "--depth",
        "3",
        "--safety",
        "1.5",
        "--method",
        "zoa",
        "--svg",
        s(&svg),
        "--out",
        s(&out),
    ]);
    assert!(stdout.contains("a_e ="), "{stdout}");
    let c = json(&out);
    let ae = c["radial_depth_mm"].as_f64().unwrap();
    let acrit = c["critical_axial_mm"].as_f64().unwrap();
    assert!(acrit >= 3.0 && ae > 0.0);
    // The T5 figures from the table: slot 0.374 mm, half immersion 0.978 mm (2 Hz FRF grid).
    let table = c["table"].as_array().unwrap();
    let at = |a: f64| {
        table
            .iter()
            .find(|r| (r["radial_depth_mm"].as_f64().unwrap() - a).abs() < 1e-9)
            .unwrap()["critical_axial_mm"]
            .as_f64()
            .unwrap()
    };
    assert!((at(6.0) / 0.374 - 1.0).abs() < 0.01, "{}", at(6.0));
    assert!((at(3.0) / 0.978 - 1.0).abs() < 0.01, "{}", at(3.0));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("<svg") && text.contains("critical depth"));
}

#[test]
fn bad_inputs_name_file_line_and_field() {
    let work = tempfile::tempdir().unwrap();
    let bad = work.path().join("bad.csv");
    std::fs::write(
        &bad,
        "scan,profile,x_mm,y_mm,z_mm,rx_deg,ry_deg,rz_deg,xl_mm,zl_mm\n\
         t,0,1,2,3,0,0,0,1.0,2.0\n\
         t,0,,,,,,,1.0,oops\n",
    )
    .unwrap();
    let out = work.path().join("c.json");
    let err = fail(&[
        "calibrate",
        "--translations",
        s(&bad),
        "--rotations",
        s(&bad),
        "--out",
        s(&out),
    ]);
    assert!(err.contains("bad.csv:3") && err.contains("zl_mm"), "{err}");

    // Too few usable stage-1 poses is a typed error, not a panic.
    let data = committed_data();
    let t = std::fs::read_to_string(data.join("sphere-translations.csv")).unwrap();
    let keep: Vec<&str> = t
        .lines()
        .filter(|l| {
            !(l.starts_with("t,1,")
                || l.starts_with("t,3,")
                || l.starts_with("t,4,")
                || l.starts_with("t,5,"))
        })
        .collect();
    // Profiles 0 and 2 (±25 mm in laser x) only.
    let two = work.path().join("two.csv");
    std::fs::write(&two, keep.join("\n")).unwrap();
    let err = fail(&[
        "calibrate",
        "--translations",
        s(&two),
        "--rotations",
        s(&data.join("sphere-rotations.csv")),
        "--out",
        s(&out),
    ]);
    assert!(err.contains("need at least 3"), "{err}");

    let badjson = work.path().join("cal.json");
    std::fs::write(&badjson, "{\"hand_eye\": {\"translation_mm\": [0, 0]}}").unwrap();
    let err = fail(&[
        "finish-path",
        "--scan",
        s(&data.join("corner-scan.csv")),
        "--calibration",
        s(&badjson),
        "--depth",
        "0.5",
        "--width",
        "20",
        "--radial-depth",
        "0.5",
        "--out",
        s(&work.path().join("p.csv")),
    ]);
    assert!(
        err.contains("cal.json:1") && err.contains("hand_eye"),
        "{err}"
    );

    let err = fail(&[
        "finish-path",
        "--scan",
        s(&data.join("corner-scan.csv")),
        "--calibration",
        s(&data.join("calibration-true.json")),
        "--depth",
        "0.5",
        "--width",
        "20",
        "--radial-depth",
        "0.5",
        "--median",
        "4",
        "--out",
        s(&work.path().join("p.csv")),
    ]);
    assert!(err.contains("--median 4"), "{err}");

    let frf = work.path().join("frf.csv");
    std::fs::write(
        &frf,
        "freq_hz,gxx_re,gxx_im,gyy_re,gyy_im\n10,1e-7,0,1e-7,0\n5,1e-7,0,1e-7,0\n",
    )
    .unwrap();
    let err = fail(&[
        "cutting",
        "--frf",
        s(&frf),
        "--kt",
        "796",
        "--kr",
        "0.2",
        "--width",
        "2",
        "--depth",
        "3",
    ]);
    assert!(
        err.contains("frf.csv:3") && err.contains("freq_hz"),
        "{err}"
    );
}
