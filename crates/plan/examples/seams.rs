//! Writes the test seams of `data/seams/` (CSV x,y,z (mm), A,B,C (degrees), base frame):
//!
//! ```sh
//! cargo run -p plan --example seams -- data/seams
//! ```
//!
//! All lie near the paper's seam (x 800-1500 mm, y 2000 mm, z 850 mm, tool pointing down) and
//! keep the tool's x axis as close to base +x as the tool axis allows (the tool does not turn
//! about its own axis while the seam turns; the process wrench follows the seam frame).
//!
//! - `circle.csv`: a closed circle in the horizontal plane z = 850 mm, centre (1150, 2000),
//!   radius 200 mm, counter-clockwise seen from above, 360 chords (the last pose is the first);
//!   the tool tilted 2.5° toward travel (its tip ahead), so it tilts in two angles (B and C) as
//!   the travel direction turns.
//! - `line-y.csv`: a straight seam along base +y at x = 1150 mm, z = 850 mm, y 1700 to 2300 mm,
//!   5 mm apart, tilted 2.5° toward travel.
//! - `s-curve.csv`: x = 1150 + 150 sin(2π (y - 1700) / 600) mm for y 1700 to 2300 mm: x goes
//!   back and forth; poses 4 mm apart along the curve, tilted 2.5° toward travel.
//! - `cylinder-sine.csv`: a sinusoid on a cylinder of radius 590 mm whose axis runs along base x
//!   at y = 2000 mm, z = 260 mm (its top at z = 850 mm): at x the seam is at the angle
//!   φ = 8° sin(2π (1450 - x) / 300) round the axis (y = 2000 + 590 sin φ, ±82 mm), travelled in
//!   -x from x = 1450 to 850 mm, 3 mm apart, the tool normal to the surface (C = 180° - φ).

use std::f64::consts::TAU;
use std::io::Write;

use deflection::KukaPose;
use deflection::pose::rotation_to_abc;
use nalgebra::{Matrix3, Rotation3, Vector3};

const TILT_DEG: f64 = 2.5;

/// The pose at `p` with tool axis `a` (into the workpiece), tool x as near base +x as possible.
fn pose(p: Vector3<f64>, a: Vector3<f64>) -> [f64; 6] {
    let a = a.normalize();
    let ex = Vector3::x();
    let x = (ex - a * ex.dot(&a)).normalize();
    let y = a.cross(&x);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, a]));
    let [aa, b, c] = rotation_to_abc(&r);
    let k = KukaPose::new(
        p.x,
        p.y,
        p.z,
        aa.to_degrees(),
        b.to_degrees(),
        c.to_degrees(),
    );
    k.to_array()
}

/// Tool axis for the outward surface normal `n` and travel direction `t`: the normal into the
/// workpiece, tilted toward travel by `tilt` degrees.
fn tilted(n: Vector3<f64>, t: Vector3<f64>, tilt: f64) -> Vector3<f64> {
    let t = (t - n * t.dot(&n)).normalize();
    -n * tilt.to_radians().cos() + t * tilt.to_radians().sin()
}

fn circle() -> Vec<[f64; 6]> {
    let (c, r, n) = (Vector3::new(1150.0, 2000.0, 850.0), 200.0, 360);
    (0..=n)
        .map(|k| {
            let th = TAU * f64::from(k % n) / f64::from(n);
            let p = c + Vector3::new(r * th.cos(), r * th.sin(), 0.0);
            let t = Vector3::new(-th.sin(), th.cos(), 0.0);
            pose(p, tilted(Vector3::z(), t, TILT_DEG))
        })
        .collect()
}

fn line_y() -> Vec<[f64; 6]> {
    (0..=120)
        .map(|k| {
            let p = Vector3::new(1150.0, 1700.0 + 5.0 * f64::from(k), 850.0);
            pose(p, tilted(Vector3::z(), Vector3::y(), TILT_DEG))
        })
        .collect()
}

fn s_curve() -> Vec<[f64; 6]> {
    let at = |y: f64| {
        Vector3::new(
            1150.0 + 150.0 * (TAU * (y - 1700.0) / 600.0).sin(),
            y,
            850.0,
        )
    };
    // Arc length by fine chords, then poses 4 mm apart (the last at the end).
    let fine = 60_000;
    let mut len = vec![0.0];
    for k in 1..=fine {
        let (a, b) = (
            at(1700.0 + 600.0 * f64::from(k - 1) / f64::from(fine)),
            at(1700.0 + 600.0 * f64::from(k) / f64::from(fine)),
        );
        len.push(len[len.len() - 1] + (b - a).norm());
    }
    let total = len[fine as usize];
    let n = (total / 4.0).round() as usize;
    (0..=n)
        .map(|k| {
            let target = total * k as f64 / n as f64;
            let j = len.partition_point(|&l| l < target).min(fine as usize);
            let y = 1700.0 + 600.0 * j as f64 / f64::from(fine);
            let p = at(y);
            let t = at((y + 0.01).min(2300.0)) - at((y - 0.01).max(1700.0));
            pose(p, tilted(Vector3::z(), t, TILT_DEG))
        })
        .collect()
}

fn cylinder_sine() -> Vec<[f64; 6]> {
    let (r, axis_y, axis_z) = (590.0, 2000.0, 850.0 - 590.0);
    (0..=200)
        .map(|k| {
            let x = 1450.0 - 3.0 * f64::from(k);
            let phi = 8.0_f64.to_radians() * (TAU * (1450.0 - x) / 300.0).sin();
            let n = Vector3::new(0.0, phi.sin(), phi.cos());
            let p = Vector3::new(x, axis_y, axis_z) + n * r;
            pose(p, -n)
        })
        .collect()
}

fn write(dir: &std::path::Path, name: &str, header: &str, poses: &[[f64; 6]]) {
    let path = dir.join(name);
    let mut f = std::io::BufWriter::new(std::fs::File::create(&path).expect("create"));
    writeln!(f, "# {header}").expect("write");
    writeln!(
        f,
        "# Written by `cargo run -p plan --example seams`; base frame, mm and degrees."
    )
    .expect("write");
    writeln!(f, "x_mm,y_mm,z_mm,A_deg,B_deg,C_deg").expect("write");
    for p in poses {
        let v: Vec<String> = p.iter().map(|v| format!("{v:.6}")).collect();
        writeln!(f, "{}", v.join(",")).expect("write");
    }
    eprintln!("wrote {} ({} poses)", path.display(), poses.len());
}

fn main() {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or("data/seams".into()));
    std::fs::create_dir_all(&dir).expect("create the directory");
    write(
        &dir,
        "circle.csv",
        "Closed circle, z = 850 mm, centre (1150, 2000) mm, radius 200 mm, counter-clockwise; tool tilted 2.5 deg toward travel.",
        &circle(),
    );
    write(
        &dir,
        "line-y.csv",
        "Straight seam along base +y at x = 1150 mm, z = 850 mm, y 1700 to 2300 mm; tool tilted 2.5 deg toward travel.",
        &line_y(),
    );
    write(
        &dir,
        "s-curve.csv",
        "S-curve x = 1150 + 150 sin(2 pi (y - 1700) / 600) mm, y 1700 to 2300 mm, z = 850 mm; tool tilted 2.5 deg toward travel.",
        &s_curve(),
    );
    write(
        &dir,
        "cylinder-sine.csv",
        "Sinusoid on a cylinder (radius 590 mm, axis along x at y 2000, z 260 mm): phi = 8 deg sin(2 pi (1450 - x) / 300), x 1450 to 850 mm; tool normal to the surface.",
        &cylinder_sine(),
    );
}
