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

/// `finish-path` with the example's d = 0.5 mm and w = 20 mm, output `out`, then `extra`.
fn finish_path(scan: &str, cal: &str, out: &Path, extra: &[&str]) -> Output {
    let mut a = vec![
        "finish-path",
        "--scan",
        scan,
        "--calibration",
        cal,
        "--depth",
        "0.5",
        "--width",
        "20",
        "-o",
        s(out),
    ];
    a.extend_from_slice(extra);
    run(&a)
}

fn stdout_of(out: Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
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
    let stdout = stdout_of(finish_path(
        s(&data.join("corner-scan.csv")),
        s(&cal),
        &path,
        &["--radial-depth", "0.5", "--report", s(&rep)],
    ));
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

fn data(name: &str) -> String {
    s(&committed_data().join(name)).to_string()
}

/// R from three angles, written here: Stäubli Rx·Ry·Rz or KUKA Rz(A)·Ry(B)·Rx(C), degrees.
fn rot(kuka: bool, a: [f64; 3]) -> [[f64; 3]; 3] {
    let [a, b, c] = a.map(f64::to_radians);
    let rx = |t: f64| {
        [
            [1.0, 0.0, 0.0],
            [0.0, t.cos(), -t.sin()],
            [0.0, t.sin(), t.cos()],
        ]
    };
    let ry = |t: f64| {
        [
            [t.cos(), 0.0, t.sin()],
            [0.0, 1.0, 0.0],
            [-t.sin(), 0.0, t.cos()],
        ]
    };
    let rz = |t: f64| {
        [
            [t.cos(), -t.sin(), 0.0],
            [t.sin(), t.cos(), 0.0],
            [0.0, 0.0, 1.0],
        ]
    };
    let mul = |p: [[f64; 3]; 3], q: [[f64; 3]; 3]| {
        let mut r = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                r[i][j] = (0..3).map(|k| p[i][k] * q[k][j]).sum();
            }
        }
        r
    };
    if kuka {
        mul(mul(rz(a), ry(b)), rx(c))
    } else {
        mul(mul(rx(a), ry(b)), rz(c))
    }
}

/// The commands of the quick start in docs/finishing.md (its first `sh` block), with `$D` the
/// committed data and `fsw-rsi` this binary, run in `dir`; returns the last command's stdout.
fn run_doc_quick_start(dir: &Path) -> String {
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/finishing.md"))
            .unwrap();
    let start = doc
        .find("## Quick start on the committed example data")
        .unwrap();
    let block = &doc[start..];
    let b0 = block.find("```sh\n").unwrap() + 6;
    let b1 = b0 + block[b0..].find("```").unwrap();
    let text = block[b0..b1].replace("\\\n", " ");
    let d = committed_data();
    let mut last = String::new();
    let mut n = 0;
    for line in text.lines().map(str::trim).filter(|l| !l.is_empty()) {
        if line.starts_with("D=") {
            continue;
        }
        let words: Vec<String> = line
            .split_whitespace()
            .map(|w| w.replace("$D", s(&d)))
            .collect();
        assert_eq!(words[0], "fsw-rsi", "{line}");
        let out = bin().args(&words[1..]).current_dir(dir).output().unwrap();
        assert!(
            out.status.success(),
            "{line}:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        last = String::from_utf8_lossy(&out.stdout).into_owned();
        n += 1;
    }
    assert_eq!(n, 3, "calibrate, cutting, finish-path");
    last
}

#[test]
fn quick_start_runs_to_a_krl_program_that_matches_the_path() {
    let work = tempfile::tempdir().unwrap();
    let w = work.path();
    let stdout = run_doc_quick_start(w);
    let (cut, path, krl, rep) = (
        w.join("cutting.json"),
        w.join("path.csv"),
        w.join("path.src"),
        w.join("path.json"),
    );
    for svg in ["profile", "validation", "lobes", "frf", "path"] {
        let t = std::fs::read_to_string(w.join(format!("{svg}.svg"))).unwrap();
        assert!(t.contains("<svg") && t.contains("<text"), "{svg}.svg");
    }
    let c = json(&cut);
    assert_eq!(c["method"], "sd");
    let rpm = c["spindle_rpm"].as_f64().unwrap();
    assert!((4000.0..=16000.0).contains(&rpm), "{rpm}");
    let steps = c["axial_steps"].as_u64().unwrap();
    assert!(
        steps >= 2,
        "w = 20 mm does not fit under a_crit / 1.5: {steps}"
    );
    assert!(stdout.contains("KRL program"), "{stdout}");
    let r = json(&rep);
    assert_eq!(r["axial_steps"].as_u64().unwrap(), steps);
    let ae = c["radial_depth_mm"].as_f64().unwrap();
    let passes = r["passes"].as_u64().unwrap();
    assert_eq!(passes, ((3.0 - 0.05) / ae).ceil() as u64, "a_e {ae}");

    // The path CSV (Stäubli angles) and the program (KUKA A, B, C), read back independently.
    let csv = std::fs::read_to_string(&path).unwrap();
    let rows: Vec<Vec<String>> = csv
        .lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    let prog = std::fs::read_to_string(&krl).unwrap();
    assert!(prog.contains("DEF path( )") && prog.trim_end().ends_with("END"));
    assert!(prog.contains("$TOOL = TOOL_DATA[1]") && prog.contains("$BASE = $ROBROOT"));
    assert!(prog.contains("$VEL.CP = 0.0600"), "feed 60 mm/s");
    assert!(prog.contains(&format!("$ANOUT[1] = {:.4}", rpm / 16000.0)));
    let field = |t: &str, k: &str| -> f64 {
        let i = t.find(&format!("{k} ")).unwrap() + k.len() + 1;
        t[i..]
            .split([',', '}'])
            .next()
            .unwrap()
            .trim()
            .parse()
            .unwrap()
    };
    let lins: Vec<&str> = prog.lines().filter(|l| l.starts_with("LIN {")).collect();
    assert_eq!(lins.len(), rows.len());
    assert_eq!(lins.len() as u64, 6 * passes * steps);
    assert!(prog.lines().any(|l| l.starts_with("PTP {")));
    let ns = vec3(&r["side_normal"]);
    for (l, row) in lins.iter().zip(&rows) {
        assert!(l.ends_with(&format!("; {}", row[1])), "{l} vs {row:?}");
        let v: Vec<f64> = row[3..9].iter().map(|x| x.parse().unwrap()).collect();
        for (k, name) in ["X", "Y", "Z"].iter().enumerate() {
            assert!(
                (field(l, name) - v[k]).abs() < 2e-4,
                "{l}: {name} vs {}",
                v[k]
            );
        }
        let abc = [field(l, "A"), field(l, "B"), field(l, "C")];
        assert!(abc[1].abs() < 60.0, "B = {} near the singularity", abc[1]);
        let rk = rot(true, abc);
        let rs = rot(false, [v[3], v[4], v[5]]);
        for i in 0..3 {
            for j in 0..3 {
                assert!((rk[i][j] - rs[i][j]).abs() < 1e-5, "{l} vs {row:?}");
            }
            // Tool z along the spindle axis, -n_s.
            assert!(
                (rk[i][2] + ns[i]).abs() < 1e-4,
                "tool z {:?} vs -n_s {ns:?}",
                rk
            );
        }
    }
}

#[test]
fn calibrate_rejects_a_wrong_y_sign_and_finish_path_refuses_a_forced_file() {
    let work = tempfile::tempdir().unwrap();
    let cal = work.path().join("bad.json");
    let args = [
        "calibrate",
        "--translations",
        &data("sphere-translations.csv"),
        "--rotations",
        &data("sphere-rotations.csv"),
        "--y-sign",
        "negative",
        "-o",
        s(&cal),
    ];
    let err = fail(&args);
    assert!(
        err.contains("reflection") && err.contains("--y-sign positive"),
        "{err}"
    );
    assert!(!cal.exists(), "nothing written without --force");
    let mut forced = args.to_vec();
    forced.push("--force");
    ok(&forced);
    let c = json(&cal);
    assert_eq!(c["quality"]["accepted"], false);
    let (scan, pcsv) = (data("corner-scan.csv"), work.path().join("p.csv"));
    let fp = |extra: &[&str]| {
        let mut a = vec!["--radial-depth", "0.5"];
        a.extend_from_slice(extra);
        finish_path(&scan, s(&cal), &pcsv, &a)
    };
    let out = fp(&[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("rejected"), "{err}");
    // With --force it is used (and the corner analysis fails or not, but not on the check).
    let out = fp(&["--force"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("using the rejected calibration"), "{err}");
}

#[test]
fn cutting_refuses_an_frf_in_mm_per_n_and_sd_rows_carry_speeds() {
    let work = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(committed_data().join("frf.csv")).unwrap();
    let mm: Vec<String> = text
        .lines()
        .map(|l| {
            if l.starts_with('#') || l.starts_with("freq") {
                return l.to_string();
            }
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            format!(
                "{},{},{},{},{}",
                v[0],
                v[1] * 1e3,
                v[2] * 1e3,
                v[3] * 1e3,
                v[4] * 1e3
            )
        })
        .collect();
    let bad = work.path().join("frf-mm.csv");
    std::fs::write(&bad, mm.join("\n")).unwrap();
    let base = [
        "--kt", "796", "--kr", "0.212", "--width", "2", "--depth", "3",
    ];
    let mut a = vec!["cutting", "--frf", s(&bad), "--method", "zoa"];
    a.extend_from_slice(&base);
    let err = fail(&a);
    assert!(err.contains("frf-mm.csv") && err.contains("mm/N"), "{err}");
    a.push("--force");
    ok(&a);

    let out = work.path().join("sd.json");
    let frf = data("frf.csv");
    let mut a = vec![
        "cutting",
        "--frf",
        &frf,
        "--ae-step",
        "0.05",
        "--ae-max",
        "0.1",
        "-o",
        s(&out),
    ];
    a.extend_from_slice(&base);
    ok(&a);
    let c = json(&out);
    assert_eq!(c["method"], "sd");
    let rows = c["table"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[0]["radial_depth_mm"].as_f64().unwrap(), 0.05);
    for r in rows {
        let n = r["spindle_rpm"].as_f64().unwrap();
        assert!((4000.0..=16000.0).contains(&n), "{r}");
        let (sd, zoa) = (
            r["critical_axial_mm"].as_f64().unwrap(),
            r["zoa_critical_axial_mm"].as_f64().unwrap(),
        );
        assert!(sd < zoa, "{r}");
    }
    // The audit's figures at a_e = 0.05: about 22.7 mm against the zero-order 33.8 mm.
    let sd = rows[0]["critical_axial_mm"].as_f64().unwrap();
    assert!((sd / 22.7 - 1.0).abs() < 0.01, "{sd}");
}

#[test]
fn time_stamped_streams_and_scanner_invalid_markers() {
    let work = tempfile::tempdir().unwrap();
    let w = work.path();
    let cal = data("calibration-true.json");
    let pcsv = w.join("p.csv");
    let fp = |scan: &str, extra: &[&str]| {
        let mut a = vec!["--radial-depth", "0.5", "--spike-step", "0.2"];
        a.extend_from_slice(extra);
        finish_path(scan, &cal, &pcsv, &a)
    };
    let stream = data("corner-stream.csv");
    let poses = data("robot-poses.csv");
    let out = fp(&stream, &["--poses", &poses]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("matched 241 profiles") && stdout.contains("6 passes"),
        "{stdout}"
    );
    let h = |t: &str| -> f64 {
        let i = t.find("h_f = ").unwrap() + 6;
        t[i..].split(' ').next().unwrap().parse().unwrap()
    };
    assert!((h(&stdout) - 2.5).abs() < 0.03, "{stdout}");
    let out = fp(&stream, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--poses"), "{err}");
    // A pose stream that ends early: the profiles after it are named.
    let text = std::fs::read_to_string(&poses).unwrap();
    let short: Vec<&str> = text.lines().take(40).collect();
    let sp = w.join("short-poses.csv");
    std::fs::write(&sp, short.join("\n")).unwrap();
    let out = fp(&stream, &["--poses", s(&sp)]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success()
            && err.contains("corner-stream.csv:")
            && err.contains("outside the pose stream"),
        "{err}"
    );
    // Scanner sentinels: the same result as NaN when marked, a different one when not.
    let scan = std::fs::read_to_string(committed_data().join("corner-scan.csv")).unwrap();
    let (mut with_nan, mut with_sentinel) = (Vec::new(), Vec::new());
    for (i, l) in scan.lines().enumerate() {
        if i > 2 && i % 7 == 0 {
            let cut = l.rsplitn(3, ',').nth(2).unwrap();
            with_nan.push(format!("{cut},nan,nan"));
            with_sentinel.push(format!("{cut},-99999.9999,-99999.9999"));
        } else {
            with_nan.push(l.to_string());
            with_sentinel.push(l.to_string());
        }
    }
    let (pn, ps) = (w.join("nan.csv"), w.join("sentinel.csv"));
    std::fs::write(&pn, with_nan.join("\n")).unwrap();
    std::fs::write(&ps, with_sentinel.join("\n")).unwrap();
    let a = fp(s(&pn), &[]);
    let b = fp(s(&ps), &["--invalid-marker", "-99999.9999"]);
    assert!(a.status.success() && b.status.success());
    assert_eq!(a.stdout, b.stdout);
    let c = fp(s(&ps), &[]);
    assert_ne!(
        a.stdout, c.stdout,
        "the sentinel points count when not marked"
    );
}
