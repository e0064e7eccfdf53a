//! Synthetic data with a known ground truth: calibration-sphere profiles (the calibration poses
//! of T2 (docs/finishing.md) and validation sweeps, T3), a corner-joint scan with flash, tool marks,
//! noise and spikes (T4), and FRFs (T5). Used by the tests, the benchmark and
//! `fsw-rsi finishing-gen-data`. Lengths mm, angles degrees only where a name says so.
//!
//! The laser model is idealised: a profile is a set of points of the laser plane `y_L = 0`; the
//! sphere generator places `n` points uniformly in angle on the visible arc (±60° about the
//! direction towards the sensor, `−z_L`); the corner generator casts parallel rays along `z_L`
//! at fixed lateral positions `x_L` (the pixel grid) and takes the first intersection with the
//! part. Noise is Gaussian on `x_L` and `z_L`; spikes displace `z_L` (reflections).

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;

use crate::calib::HandEye;
use crate::profile::{LaserPoint, Profile};

fn iso(r: &Rotation3<f64>, t: &Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(*t),
        UnitQuaternion::from_rotation_matrix(r),
    )
}

/// Zero-mean Gaussian; a negative or non-finite σ counts as 0.
fn normal(sigma: f64) -> Normal<f64> {
    let s = if sigma.is_finite() {
        sigma.max(0.0)
    } else {
        0.0
    };
    Normal::new(0.0, s).expect("a finite, non-negative standard deviation")
}

/// The spec's ground-truth hand-eye transform: `R_L = Rx(180°)·Rz(90°)·Ry(2°)`,
/// `t_L = (0, −120, 150)` mm.
pub fn spec_hand_eye() -> HandEye {
    let r = Rotation3::from_axis_angle(&Vector3::x_axis(), 180f64.to_radians())
        * Rotation3::from_axis_angle(&Vector3::z_axis(), 90f64.to_radians())
        * Rotation3::from_axis_angle(&Vector3::y_axis(), 2f64.to_radians());
    HandEye {
        rotation: r,
        translation: Vector3::new(0.0, -120.0, 150.0),
    }
}

/// Calibration-sphere set-up (T2/T3 in docs/finishing.md).
#[derive(Debug, Clone, PartialEq)]
pub struct SphereSetup {
    /// True X (L → F).
    pub hand_eye: HandEye,
    /// Sphere centre c_B, mm.
    pub sphere_centre: Vector3<f64>,
    /// Sphere radius R_s, mm.
    pub sphere_radius_mm: f64,
    /// Sphere centre in L at the reference pose, mm (y sets the side of the laser plane).
    pub reference_centre_l: Vector3<f64>,
    /// Flange orientation at the reference pose (F → B).
    pub reference_rotation: Rotation3<f64>,
    /// Visible arc half angle, degrees.
    pub arc_half_angle_deg: f64,
    /// Points per calibration profile.
    pub points_per_profile: usize,
    /// Profile noise σ on x_L and z_L, mm.
    pub profile_noise_mm: f64,
    /// Robot position error σ per axis, mm (the profile is taken at the perturbed pose, the
    /// nominal pose is reported).
    pub robot_noise_mm: f64,
    /// Translation moves of the sphere in L for stage 1, mm.
    pub translation_moves_l: Vec<Vector3<f64>>,
    /// Rotation poses for stage 2: (β, θ) in degrees, axis `cos β â + sin β b̂` with â the
    /// direction flange → sphere and b̂ the laser y axis, both in F; angle θ.
    pub rotations_deg: Vec<(f64, f64)>,
}

impl Default for SphereSetup {
    /// The spec's T2 set-up: c_B = (1033.5, 661.9, 297.9), R_s = 15, 12 µm noise, 1280 points on
    /// ±60°, 6 translations (±25 mm in laser x/z, ±4 mm in y) and 10 rotations (±8°).
    fn default() -> Self {
        Self {
            hand_eye: spec_hand_eye(),
            sphere_centre: Vector3::new(1033.5, 661.9, 297.9),
            sphere_radius_mm: 15.0,
            reference_centre_l: Vector3::new(0.0, 8.0, 100.0),
            reference_rotation: Rotation3::from_axis_angle(&Vector3::z_axis(), 15f64.to_radians())
                * Rotation3::from_axis_angle(&Vector3::y_axis(), 5f64.to_radians()),
            arc_half_angle_deg: 60.0,
            points_per_profile: 1280,
            profile_noise_mm: 0.012,
            robot_noise_mm: 0.0,
            translation_moves_l: vec![
                Vector3::new(25.0, 0.0, 0.0),
                Vector3::new(0.0, 0.0, 25.0),
                Vector3::new(-25.0, 0.0, 0.0),
                Vector3::new(0.0, 4.0, 0.0),
                Vector3::new(0.0, 0.0, -25.0),
                Vector3::new(0.0, -4.0, 0.0),
            ],
            rotations_deg: (0..10)
                .map(|n| (n as f64 * 18.0, if n % 2 == 0 { 8.0 } else { -8.0 }))
                .collect(),
        }
    }
}

impl SphereSetup {
    /// The flange pose at which the sphere centre is at `p_l` in L with orientation `r`.
    pub fn pose_for(&self, r: &Rotation3<f64>, p_l: &Vector3<f64>) -> Isometry3<f64> {
        let x = &self.hand_eye;
        let t = self.sphere_centre - r * (x.rotation * p_l + x.translation);
        iso(r, &t)
    }

    /// The reference flange pose.
    pub fn reference_pose(&self) -> Isometry3<f64> {
        self.pose_for(&self.reference_rotation, &self.reference_centre_l)
    }

    /// Stage 1 poses: the reference orientation, the sphere moved by each translation move.
    pub fn translation_poses(&self) -> Vec<Isometry3<f64>> {
        self.translation_moves_l
            .iter()
            .map(|d| self.pose_for(&self.reference_rotation, &(self.reference_centre_l + d)))
            .collect()
    }

    /// Stage 2 poses: the reference position, rotated about axes through the flange origin.
    pub fn rotation_poses(&self) -> Vec<Isometry3<f64>> {
        let x = &self.hand_eye;
        let r_f = x.rotation * self.reference_centre_l + x.translation;
        let a = r_f.normalize();
        let b = x.rotation * Vector3::y();
        let t = self.reference_pose().translation.vector;
        self.rotations_deg
            .iter()
            .map(|&(beta, theta)| {
                let (sb, cb) = beta.to_radians().sin_cos();
                let axis = Unit::new_normalize(cb * a + sb * b);
                let q = Rotation3::from_axis_angle(&axis, theta.to_radians());
                iso(&(self.reference_rotation * q), &t)
            })
            .collect()
    }

    /// The sphere centre in L at an actual flange pose, mm.
    pub fn centre_in_laser(&self, flange: &Isometry3<f64>) -> Vector3<f64> {
        let x = self.hand_eye.isometry();
        (flange * x)
            .inverse_transform_point(&Point3::from(self.sphere_centre))
            .coords
    }

    /// A profile of the sphere taken at the reported pose `flange` (the robot error of the set-up
    /// is applied to the actual pose). `n` points on the visible arc; empty if the laser plane
    /// misses the sphere.
    pub fn profile<R: Rng>(
        &self,
        scan: &str,
        index: u32,
        flange: &Isometry3<f64>,
        n: usize,
        rng: &mut R,
    ) -> Profile {
        let robot = normal(self.robot_noise_mm);
        let mut actual = *flange;
        actual.translation.vector +=
            Vector3::new(robot.sample(rng), robot.sample(rng), robot.sample(rng));
        let c = self.centre_in_laser(&actual);
        let rs = self.sphere_radius_mm;
        let mut points = Vec::with_capacity(n);
        if c.y.abs() < rs {
            let rc = (rs * rs - c.y * c.y).sqrt();
            let alpha = self.arc_half_angle_deg.to_radians();
            let noise = normal(self.profile_noise_mm);
            for j in 0..n {
                let phi = if n > 1 {
                    -alpha + 2.0 * alpha * j as f64 / (n - 1) as f64
                } else {
                    0.0
                };
                points.push(LaserPoint::new(
                    c.x + rc * phi.sin() + noise.sample(rng),
                    c.z - rc * phi.cos() + noise.sample(rng),
                ));
            }
        }
        Profile {
            scan: scan.to_string(),
            index,
            flange: *flange,
            points,
        }
    }

    /// Profiles at the stage 1 poses (scan `t`) and stage 2 poses (scan `r`).
    pub fn calibration_profiles<R: Rng>(&self, rng: &mut R) -> (Vec<Profile>, Vec<Profile>) {
        let n = self.points_per_profile;
        let t = self
            .translation_poses()
            .iter()
            .enumerate()
            .map(|(i, p)| self.profile("t", i as u32, p, n, rng))
            .collect();
        let r = self
            .rotation_poses()
            .iter()
            .enumerate()
            .map(|(i, p)| self.profile("r", i as u32, p, n, rng))
            .collect();
        (t, r)
    }

    /// Validation sweeps (S5/T3 in docs/finishing.md): at each orientation (F → B), the laser is
    /// translated along its own y axis so that the sphere centre's `y_L` runs from
    /// `−(R_s − 0.5)` to `+(R_s − 0.5)` in steps of `step_mm`; scans are labelled `v1`, `v2`, ….
    pub fn validation_sweeps<R: Rng>(
        &self,
        orientations: &[Rotation3<f64>],
        step_mm: f64,
        points_per_profile: usize,
        rng: &mut R,
    ) -> Vec<Profile> {
        let mut out = Vec::new();
        let half = self.sphere_radius_mm - 0.5;
        let n = (2.0 * half / step_mm).floor() as usize + 1;
        for (s, r) in orientations.iter().enumerate() {
            for k in 0..n {
                let y = -half + k as f64 * step_mm;
                let p_l = Vector3::new(self.reference_centre_l.x, y, self.reference_centre_l.z);
                let pose = self.pose_for(r, &p_l);
                out.push(self.profile(
                    &format!("v{}", s + 1),
                    k as u32,
                    &pose,
                    points_per_profile,
                    rng,
                ));
            }
        }
        out
    }

    /// Three validation orientations (F → B): the reference and two rotated by 40° about
    /// different flange axes, like the paper's three distinct robot poses.
    pub fn validation_orientations(&self) -> Vec<Rotation3<f64>> {
        let r = self.reference_rotation;
        vec![
            r,
            r * Rotation3::from_axis_angle(&Vector3::x_axis(), 40f64.to_radians()),
            r * Rotation3::from_axis_angle(&Vector3::y_axis(), -40f64.to_radians())
                * Rotation3::from_axis_angle(&Vector3::z_axis(), 60f64.to_radians()),
        ]
    }
}

/// Distance of the flash ridge's crest from the corner edge, inside the marked band: `w − 3.5` mm.
const FLASH_OFFSET_MM: f64 = 3.5;
/// Half width of the flash ridge (a cos² bump), mm.
const FLASH_HALF_WIDTH_MM: f64 = 3.0;

/// Corner-joint scan set-up (T4 in docs/finishing.md). Part frame: the corner line is the part y axis,
/// the top face `z = 0` (outward +z), the side face through the corner line (outward +x for a
/// 90° corner), material at x < 0, z < 0. The laser looks at the corner from 45° above-outside
/// (`z_L = (−1, 0, −1)/√2`, `x_L = (−1, 0, 1)/√2` in the part frame), the laser plane normal to
/// the corner line, and moves along +y.
#[derive(Debug, Clone, PartialEq)]
pub struct CornerSetup {
    /// Hand-eye transform used to make the flange poses.
    pub hand_eye: HandEye,
    /// Part frame → B.
    pub part_pose: Isometry3<f64>,
    /// Scan length along the corner, mm.
    pub length_mm: f64,
    /// Profile spacing, mm (25 mm/s at 300 Hz = 0.083).
    pub pitch_mm: f64,
    /// Points (pixels) per profile.
    pub points_per_profile: usize,
    /// Lateral field of view [min, max] in x_L, mm.
    pub fov_mm: [f64; 2],
    /// Distance of the laser origin from the corner along z_L, mm.
    pub standoff_mm: f64,
    /// d: maximum depth of the tool marks, mm.
    pub mark_depth_mm: f64,
    /// w: width of the marked band from the corner edge, mm.
    pub mark_width_mm: f64,
    /// Amplitude of the feed-mark ripple in the groove (depth varies d·(1 − r..1)), mm.
    pub mark_ripple_mm: f64,
    /// Pitch of the feed marks along the corner, mm.
    pub mark_pitch_mm: f64,
    /// h_f: the flash ridge's maximum height above the top face, mm.
    pub flash_height_mm: f64,
    /// Position of the flash maximum along the corner from the scan start, mm.
    pub flash_peak_mm: f64,
    /// Relative variation of the flash height along the corner (0: constant).
    pub flash_variation: f64,
    /// Height of the lip at the corner edge, mm.
    pub lip_height_mm: f64,
    /// Interior angle of the corner, degrees (90: square).
    pub corner_angle_deg: f64,
    /// Noise σ on x_L and z_L, mm.
    pub noise_mm: f64,
    /// Fraction of points turned into spikes.
    pub spike_fraction: f64,
    /// Spike magnitude range along z_L, mm (random sign).
    pub spike_mm: [f64; 2],
    /// Never put two spikes at the same pixel less than 3 profiles apart (so every window of a
    /// median-3 filter holds at most one spike).
    pub isolated_spikes: bool,
}

impl Default for CornerSetup {
    /// The spec's T4: 200 mm at 0.083 mm (2,410 profiles) × 1280 points, d = 0.5, w = 20,
    /// h_f = 2.5, 12 µm noise, 1 % spikes, a 90° corner.
    fn default() -> Self {
        Self {
            hand_eye: spec_hand_eye(),
            part_pose: Isometry3::from_parts(
                Translation3::new(1200.0, -150.0, 420.0),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians()),
            ),
            length_mm: 200.0,
            pitch_mm: 0.083,
            points_per_profile: 1280,
            fov_mm: [-50.0, 50.0],
            standoff_mm: 100.0,
            mark_depth_mm: 0.5,
            mark_width_mm: 20.0,
            mark_ripple_mm: 0.05,
            mark_pitch_mm: 1.0,
            flash_height_mm: 2.5,
            flash_peak_mm: 120.0,
            flash_variation: 0.4,
            lip_height_mm: 0.8,
            corner_angle_deg: 90.0,
            noise_mm: 0.012,
            spike_fraction: 0.01,
            spike_mm: [0.3, 3.0],
            isolated_spikes: false,
        }
    }
}

/// Ground truth of a generated corner scan, in B (mm).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CornerTruth {
    /// Outward top normal.
    pub top_normal: [f64; 3],
    /// Outward side normal.
    pub side_normal: [f64; 3],
    /// Corner-line direction (scan direction, part +y).
    pub corner_direction: [f64; 3],
    /// A point of the corner line (the part origin), mm.
    pub corner_origin_mm: [f64; 3],
    /// h_f of the surface model, mm.
    pub flash_height_mm: f64,
    /// Location of the model's flash maximum, mm.
    pub flash_point_mm: [f64; 3],
    /// Largest height of the noise-free sampled band points, mm.
    pub flash_height_sampled_mm: f64,
    /// Where it was sampled, mm.
    pub flash_point_sampled_mm: [f64; 3],
    /// d, mm.
    pub mark_depth_mm: f64,
    /// w, mm.
    pub mark_width_mm: f64,
    /// Number of profiles.
    pub profiles: usize,
    /// Number of spikes injected.
    pub spikes: usize,
}

impl CornerSetup {
    /// Outward side normal in the part frame.
    pub fn side_normal_part(&self) -> Vector3<f64> {
        let d = (self.corner_angle_deg - 90.0).to_radians();
        Vector3::new(d.cos(), 0.0, d.sin())
    }

    fn n_profiles(&self) -> usize {
        (self.length_mm / self.pitch_mm).floor() as usize + 1
    }

    /// Height of the top surface above z = 0 at distance `u` ≥ 0 from the corner edge and
    /// along-corner position `y`, mm.
    pub fn top_height(&self, u: f64, y: f64) -> f64 {
        let (ripple, amp) = self.along(y);
        self.height_at(u, ripple, amp)
    }

    /// The along-corner factors at `y`: feed-mark ripple (0..1) and flash amplitude.
    fn along(&self, y: f64) -> (f64, f64) {
        let ripple = 0.5 * (1.0 + (2.0 * std::f64::consts::PI * y / self.mark_pitch_mm).cos());
        let amp = 1.0 - self.flash_variation
            + self.flash_variation * (-((y - self.flash_peak_mm) / 15.0).powi(2)).exp();
        (ripple, amp)
    }

    fn height_at(&self, u: f64, ripple: f64, amp: f64) -> f64 {
        use std::f64::consts::PI;
        let w = self.mark_width_mm;
        let ramp = 1.0;
        let groove_w = if u <= w - ramp {
            1.0
        } else if u < w {
            0.5 * (1.0 + (PI * (u - (w - ramp)) / ramp).cos())
        } else {
            0.0
        };
        let depth = self.mark_depth_mm - self.mark_ripple_mm * (1.0 - ripple);
        let lip = if (0.0..1.5).contains(&u) {
            self.lip_height_mm * (PI * u / 3.0).cos().powi(2)
        } else {
            0.0
        };
        let base = -depth * groove_w + lip;
        let uf = w - FLASH_OFFSET_MM;
        let hw = FLASH_HALF_WIDTH_MM;
        let bump = if (u - uf).abs() < hw {
            (PI * (u - uf) / (2.0 * hw)).cos().powi(2)
        } else {
            0.0
        };
        (1.0 - bump) * base + bump * self.flash_height_mm * amp
    }

    /// The flange pose F → B with the laser at `y_mm` along the corner (the scan start is 0).
    pub fn flange_at(&self, y_mm: f64) -> Isometry3<f64> {
        let s2 = std::f64::consts::SQRT_2;
        let xh = Vector3::new(-1.0, 0.0, 1.0) / s2;
        let zh = Vector3::new(-1.0, 0.0, -1.0) / s2;
        let r_part_l = Rotation3::from_basis_unchecked(&[xh, Vector3::y(), zh]);
        let o = Vector3::new(self.standoff_mm / s2, y_mm, self.standoff_mm / s2);
        self.part_pose * iso(&r_part_l, &o) * self.hand_eye.isometry().inverse()
    }

    /// Generate the scan (profiles in scan order) and its ground truth.
    pub fn generate<R: Rng>(&self, rng: &mut R) -> (Vec<Profile>, CornerTruth) {
        let s2 = std::f64::consts::SQRT_2;
        let xh = Vector3::new(-1.0, 0.0, 1.0) / s2;
        let zh = Vector3::new(-1.0, 0.0, -1.0) / s2;
        let ns = self.side_normal_part();
        let n = self.n_profiles();
        let m = self.points_per_profile;
        let noise = normal(self.noise_mm);
        let w = self.mark_width_mm;
        let hmax = self.flash_height_mm.max(self.lip_height_mm) + 0.3;
        // Last profile with a spike at each pixel.
        let mut last_spike: Vec<Option<usize>> = vec![None; m];
        let mut spikes = 0usize;
        let mut best = (f64::NEG_INFINITY, Vector3::zeros());
        let mut profiles = Vec::with_capacity(n);
        for k in 0..n {
            let y = k as f64 * self.pitch_mm;
            let o = Vector3::new(self.standoff_mm / s2, y, self.standoff_mm / s2);
            let flange = self.flange_at(y);
            let (ripple, amp) = self.along(y);
            let mut points = Vec::with_capacity(m);
            for (j, last) in last_spike.iter_mut().enumerate() {
                let xj = self.fov_mm[0]
                    + (self.fov_mm[1] - self.fov_mm[0]) * j as f64 / (m.max(2) - 1) as f64;
                // Ray start in the part frame (scalar code: fast in debug builds too).
                let (ax, az) = (o.x + xj * xh.x, o.z + xj * xh.z);
                let s = if xj >= 0.0 {
                    // Top face: plane crossing, refined on the height field near the band.
                    let s_t = s2 * az;
                    let u_t = -(ax + s_t * zh.x);
                    if u_t <= w + 3.0 {
                        let g = |s: f64| {
                            let (px, pz) = (ax + s * zh.x, az + s * zh.z);
                            pz - self.height_at((-px).max(0.0), ripple, amp)
                        };
                        let mut lo = s_t - s2 * hmax;
                        // Features are ≥ 1.5 mm wide: a 0.25 mm march cannot step over one.
                        let step = 0.25;
                        let end = s_t + s2 * (self.mark_depth_mm + 0.5);
                        let mut hi = lo;
                        while hi < end {
                            hi += step;
                            if g(hi) <= 0.0 {
                                break;
                            }
                            lo = hi;
                        }
                        for _ in 0..32 {
                            let mid = 0.5 * (lo + hi);
                            if g(mid) > 0.0 {
                                lo = mid;
                            } else {
                                hi = mid;
                            }
                        }
                        0.5 * (lo + hi)
                    } else {
                        s_t
                    }
                } else {
                    -(ns.x * ax + ns.y * y + ns.z * az) / ns.dot(&zh)
                };
                let (px, pz) = (ax + s * zh.x, az + s * zh.z);
                let lateral = -(ns.x * px + ns.y * y + ns.z * pz);
                if (-1.0..=w).contains(&lateral) && pz > best.0 {
                    best = (pz, Vector3::new(px, y, pz));
                }
                let (xl, mut zl) = if self.noise_mm > 0.0 {
                    (xj + noise.sample(rng), s + noise.sample(rng))
                } else {
                    (xj, s)
                };
                let spike = self.spike_fraction > 0.0
                    && rng.random::<f64>() < self.spike_fraction
                    && !(self.isolated_spikes && last.is_some_and(|l| k - l < 3));
                if spike {
                    *last = Some(k);
                    spikes += 1;
                    let mag = rng.random_range(self.spike_mm[0]..=self.spike_mm[1]);
                    zl += if rng.random::<bool>() { mag } else { -mag };
                }
                points.push(LaserPoint::new(xl, zl));
            }
            profiles.push(Profile {
                scan: "corner".into(),
                index: k as u32,
                flange,
                points,
            });
        }
        let pp = &self.part_pose;
        let v = |x: Vector3<f64>| [x.x, x.y, x.z];
        let pt = |x: Vector3<f64>| v((pp * Point3::from(x)).coords);
        let peak = Vector3::new(
            -(w - FLASH_OFFSET_MM),
            self.flash_peak_mm,
            self.flash_height_mm,
        );
        let truth = CornerTruth {
            top_normal: v(pp.rotation * Vector3::z()),
            side_normal: v(pp.rotation * ns),
            corner_direction: v(pp.rotation * Vector3::y()),
            corner_origin_mm: pt(Vector3::zeros()),
            flash_height_mm: self.flash_height_mm,
            flash_point_mm: pt(peak),
            flash_height_sampled_mm: best.0,
            flash_point_sampled_mm: pt(best.1),
            mark_depth_mm: self.mark_depth_mm,
            mark_width_mm: w,
            profiles: n,
            spikes,
        };
        (profiles, truth)
    }
}

/// The spec's T5 single-mode FRF (f_n 1 kHz, ζ 0.03, k 1e7 N/m in x and y), 1 Hz to 5 kHz at
/// `df_hz`.
pub fn spec_frf(df_hz: f64) -> crate::cutting::Frf {
    let m = crate::cutting::Mode {
        natural_hz: 1000.0,
        damping: 0.03,
        stiffness_n_per_m: 1e7,
    };
    crate::cutting::Frf::from_modes(&[m], &[m], 1.0, 5000.0, df_hz)
}

/// Length of the time-stamped example scan (`corner-stream.csv`), mm.
pub const STREAM_LENGTH_MM: f64 = 20.0;
/// Scanning speed of the time-stamped example, mm/s (the paper's 25 mm/s).
pub const STREAM_SPEED_MM_S: f64 = 25.0;
/// Profile rate of the time-stamped example, Hz (the paper's sensor: 300 Hz).
pub const STREAM_PROFILE_HZ: f64 = 300.0;
/// Pose period of the example's robot pose stream, s (a KUKA RSI cycle of 12 ms).
pub const STREAM_POSE_PERIOD_S: f64 = 0.012;

/// Sizes and seed of the example data set written by [`write_example`].
#[derive(Debug, Clone, PartialEq)]
pub struct ExampleOptions {
    /// RNG seed (ChaCha8).
    pub seed: u64,
    /// Euler convention of the poses in the CSV files.
    pub convention: crate::euler::EulerConvention,
    /// Points per calibration profile (default 640).
    pub calibration_points: usize,
    /// Validation sweep step, mm (default 0.5).
    pub validation_step_mm: f64,
    /// Points per validation profile (default 100).
    pub validation_points: usize,
    /// Corner scan length, mm (default 50).
    pub corner_length_mm: f64,
    /// Corner profile pitch, mm (default 0.5).
    pub corner_pitch_mm: f64,
    /// Corner pixels per profile (default 640).
    pub corner_points: usize,
}

impl Default for ExampleOptions {
    fn default() -> Self {
        Self {
            seed: 7,
            convention: crate::euler::EulerConvention::StaubliXyz,
            calibration_points: 640,
            validation_step_mm: 0.5,
            validation_points: 100,
            corner_length_mm: 50.0,
            corner_pitch_mm: 0.5,
            corner_points: 640,
        }
    }
}

/// Ground truth written beside the example data (`truth.json`), mm and degrees.
#[derive(Debug, Clone, Serialize)]
pub struct ExampleTruth {
    /// Seed used.
    pub seed: u64,
    /// True X.
    pub hand_eye: crate::calib::HandEyeFile,
    /// Sphere centre in B, mm.
    pub sphere_centre_mm: [f64; 3],
    /// Sphere radius, mm.
    pub sphere_radius_mm: f64,
    /// Profile noise σ, mm.
    pub profile_noise_mm: f64,
    /// Corner scan truth.
    pub corner: CornerTruth,
    /// FRF mode (x and y).
    pub frf_mode: crate::cutting::Mode,
}

/// Write the example data set into `dir` (created if needed): `sphere-translations.csv`,
/// `sphere-rotations.csv`, `sphere-validation.csv`, `corner-scan.csv`, `frf.csv`,
/// `corner-stream.csv` and `robot-poses.csv` (a time-stamped scan and the robot's pose stream),
/// `calibration-true.json` and `truth.json`. Returns the files written with their sizes in bytes.
pub fn write_example(
    dir: &std::path::Path,
    opts: &ExampleOptions,
) -> std::io::Result<Vec<(std::path::PathBuf, u64)>> {
    use rand::SeedableRng;
    use std::io::Write;
    std::fs::create_dir_all(dir)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed);
    let sphere = SphereSetup {
        points_per_profile: opts.calibration_points,
        ..SphereSetup::default()
    };
    let (t, r) = sphere.calibration_profiles(&mut rng);
    let v = sphere.validation_sweeps(
        &sphere.validation_orientations(),
        opts.validation_step_mm,
        opts.validation_points,
        &mut rng,
    );
    let corner = CornerSetup {
        length_mm: opts.corner_length_mm,
        pitch_mm: opts.corner_pitch_mm,
        points_per_profile: opts.corner_points,
        flash_peak_mm: opts.corner_length_mm * 0.6,
        ..CornerSetup::default()
    };
    let (c, truth) = corner.generate(&mut rng);
    let mode = crate::cutting::Mode {
        natural_hz: 1000.0,
        damping: 0.03,
        stiffness_n_per_m: 1e7,
    };
    let frf = crate::cutting::Frf::from_modes(&[mode], &[mode], 1.0, 5000.0, 2.0);
    let conv = opts.convention;
    let mut written = Vec::new();
    let mut out = |name: &str, f: &dyn Fn(&std::path::Path) -> std::io::Result<()>| {
        let p = dir.join(name);
        f(&p)?;
        let n = std::fs::metadata(&p)?.len();
        written.push((p, n));
        Ok::<(), std::io::Error>(())
    };
    out("sphere-translations.csv", &|p| {
        crate::profile::write_profiles(p, &t, conv)
    })?;
    out("sphere-rotations.csv", &|p| {
        crate::profile::write_profiles(p, &r, conv)
    })?;
    out("sphere-validation.csv", &|p| {
        crate::profile::write_profiles(p, &v, conv)
    })?;
    out("corner-scan.csv", &|p| {
        crate::profile::write_profiles(p, &c, conv)
    })?;
    out("frf.csv", &|p| {
        frf.write_csv(std::io::BufWriter::new(std::fs::File::create(p)?))
    })?;
    let he = sphere.hand_eye.to_file(conv);
    out("calibration-true.json", &|p| {
        let mut f = std::fs::File::create(p)?;
        let v = serde_json::json!({ "hand_eye": he, "note": "true hand-eye transform of the synthetic data" });
        writeln!(
            f,
            "{}",
            serde_json::to_string_pretty(&v).map_err(std::io::Error::other)?
        )
    })?;
    // Time-stamped streams: a 20 mm corner scan at 300 Hz and 25 mm/s (0.083 mm apart, 320
    // pixels), the flange poses every 12 ms from 0.1 s before the first profile.
    let stream_setup = CornerSetup {
        length_mm: STREAM_LENGTH_MM,
        pitch_mm: STREAM_SPEED_MM_S / STREAM_PROFILE_HZ,
        points_per_profile: 320,
        flash_peak_mm: 12.0,
        ..CornerSetup::default()
    };
    let (sp, _) = stream_setup.generate(&mut rng);
    let t_first = 0.1;
    let timed: Vec<(f64, &Profile)> = sp
        .iter()
        .enumerate()
        .map(|(k, p)| (t_first + k as f64 / STREAM_PROFILE_HZ, p))
        .collect();
    let t_end = t_first + STREAM_LENGTH_MM / STREAM_SPEED_MM_S + 0.1;
    let n_poses = (t_end / STREAM_POSE_PERIOD_S).ceil() as usize + 1;
    let pose_stream = crate::stream::PoseStream {
        time_s: (0..n_poses)
            .map(|i| i as f64 * STREAM_POSE_PERIOD_S)
            .collect(),
        poses: (0..n_poses)
            .map(|i| {
                let t = i as f64 * STREAM_POSE_PERIOD_S;
                stream_setup.flange_at(STREAM_SPEED_MM_S * (t - t_first))
            })
            .collect(),
    };
    out("corner-stream.csv", &|p| {
        crate::stream::write_profile_stream(
            std::io::BufWriter::new(std::fs::File::create(p)?),
            &timed,
        )
    })?;
    out("robot-poses.csv", &|p| {
        crate::stream::write_pose_stream(
            std::io::BufWriter::new(std::fs::File::create(p)?),
            &pose_stream,
            conv,
        )
    })?;
    let truth = ExampleTruth {
        seed: opts.seed,
        hand_eye: sphere.hand_eye.to_file(conv),
        sphere_centre_mm: sphere.sphere_centre.into(),
        sphere_radius_mm: sphere.sphere_radius_mm,
        profile_noise_mm: sphere.profile_noise_mm,
        corner: truth,
        frf_mode: mode,
    };
    out("truth.json", &|p| {
        let mut f = std::fs::File::create(p)?;
        writeln!(
            f,
            "{}",
            serde_json::to_string_pretty(&truth).map_err(std::io::Error::other)?
        )
    })?;
    Ok(written)
}
