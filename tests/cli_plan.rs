//! End-to-end tests of `fsw-rsi deflect` and `fsw-rsi plan` (the acceptance of issue 2).

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_fsw-rsi");
const CAD: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/paper-weld-path-cad.csv");

fn run(args: &[&str]) -> std::process::Output {
    Command::new(BIN).args(args).output().expect("run fsw-rsi")
}

fn control_points(plan: &serde_json::Value, axis: &str) -> Vec<f64> {
    plan["axes"][axis]["control_points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect()
}

#[test]
fn plan_at_order_5_reproduces_table_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("plan.json");
    // The paper's figures: its LIN program, parametrised by x.
    let o = run(&[
        "plan",
        "--poses",
        CAD,
        "--program",
        "lin",
        "--param",
        "x",
        "--axes",
        "y,z,b",
        "--compensate",
        "y,z",
        "--order",
        "5",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(plan["parametrisation"]["kind"], "x");
    assert_eq!(plan["parametrisation"]["x0"], 1522.5);
    let table2 = [
        (
            "y",
            [2005.373, 2005.526, 2005.643, 2005.737, 2005.817, 2005.893],
            0.1,
        ),
        (
            "z",
            [880.257, 850.144, 835.477, 835.048, 848.825, 877.899],
            0.3,
        ),
        ("b", [-9.130, -4.564, -0.092, 4.353, 8.820, 13.374], 0.01),
    ];
    for (axis, want, tol) in table2 {
        assert_eq!(plan["axes"][axis]["order"], 5);
        let got = control_points(&plan, axis);
        for i in 0..6 {
            assert!(
                (got[i] - want[i]).abs() <= tol,
                "{axis} P{i}: {} vs {}",
                got[i],
                want[i]
            );
        }
    }
    // The inputs are recorded.
    assert_eq!(plan["inputs"]["wrench"]["force_n"][2], 8000.0);
    assert_eq!(plan["inputs"]["tolerance"], 0.01);
    assert_eq!(plan["inputs"]["poses"]["count"], 100);
    let summary = String::from_utf8_lossy(&o.stdout);
    assert!(
        summary.contains("axis") && summary.contains("order"),
        "{summary}"
    );
}

#[test]
fn automatic_order_meets_the_tolerance() {
    let o = run(&[
        "plan",
        "--poses",
        CAD,
        "--program",
        "lin",
        "--param",
        "x",
        "--tolerance",
        "0.01",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let plan: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for axis in ["y", "z", "b"] {
        assert!(plan["axes"][axis]["max_error"].as_f64().unwrap() <= 0.01);
    }
    assert_eq!(plan["axes"]["z"]["order"], 4);
    // An unreachable tolerance within the order limit is an error that says so.
    let o = run(&["plan", "--tolerance", "1e-9", "--max-order", "3"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("axis") && err.contains('3'), "{err}");
}

#[test]
fn negative_vector_options_in_both_spellings() {
    let a = run(&["deflect", "--force=-420,-150,8000", "--torque=0,0,-75"]);
    let b = run(&[
        "deflect",
        "--force",
        "-420,-150,8000",
        "--torque",
        "0,0,-75",
    ]);
    let c = run(&["deflect"]);
    assert!(a.status.success() && b.status.success() && c.status.success());
    assert_eq!(a.stdout, b.stdout);
    assert_eq!(a.stdout, c.stdout, "the defaults are the paper's wrench");
    let d = run(&["deflect", "--force", "420,150,-8000", "--torque", "0,0,75"]);
    assert!(d.status.success());
    assert_ne!(a.stdout, d.stdout);
    let e = run(&["deflect", "--force", "1,2"]);
    assert!(!e.status.success());
    assert!(String::from_utf8_lossy(&e.stderr).contains("three comma-separated numbers"));
}

#[test]
fn deflect_writes_the_documented_columns() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.csv");
    let o = run(&["deflect", "--poses", CAD, "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "x,y,z,a,b,c,a1,a2,a3,a4,a5,a6,dx,dy,dz,da,db,dc"
    );
    let first: Vec<f64> = lines
        .next()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(first.len(), 18);
    assert!((first[6] - -55.19).abs() < 0.01, "a1 {}", first[6]);
    assert!((first[13] - -2.65).abs() < 0.05, "dy {}", first[13]);
    assert!((first[14] - -7.29).abs() < 0.05, "dz {}", first[14]);
    assert_eq!(text.lines().count(), 101);
}

#[test]
fn bad_input_names_the_line_and_leaves_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "x,y,z,A,B,C\n1500,2008,887,0,-9,180\n1400,2008,88x,0,-8,180\n",
            "line 3",
        ),
        ("1500,2008,887,0,-9,180\n1400,2008,887,0,-8\n", "line 2"),
        (
            "1500,2008,887,0,-9,180\n1400,2008,880,0,-8,180\n1450,2008,880,0,-8,180\n",
            "line 3",
        ),
        (
            "1500,2008,887,0,-9,180\n9000,2008,880,0,-8,180\n",
            "unreachable",
        ),
    ];
    for (i, (csv, needle)) in cases.iter().enumerate() {
        let input = dir.path().join(format!("bad{i}.csv"));
        std::fs::write(&input, csv).unwrap();
        for cmd in ["plan", "deflect"] {
            let out = dir.path().join(format!("{cmd}{i}.out"));
            let o = run(&[
                cmd,
                "--poses",
                input.to_str().unwrap(),
                "-o",
                out.to_str().unwrap(),
            ]);
            let err = String::from_utf8_lossy(&o.stderr);
            if cmd == "deflect" && i == 2 {
                // deflect does not need x to be monotonic.
                assert!(o.status.success(), "{err}");
                continue;
            }
            assert!(!o.status.success(), "{cmd} case {i} succeeded");
            assert!(
                err.contains(input.to_str().unwrap()) && err.contains(needle),
                "{cmd} {i}: {err}"
            );
            assert!(!out.exists(), "{cmd} case {i} left {}", out.display());
        }
    }
    let o = run(&["plan", "--poses", "/nonexistent.csv"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent.csv"));
}
