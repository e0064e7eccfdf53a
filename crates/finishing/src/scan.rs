//! Scan processing: the median filter along the scan direction (docs/finishing.md, S6) and the
//! mapping of profiles to a point cloud in the base frame (S4).

use nalgebra::{Isometry3, Point3};

use crate::profile::{LaserPoint, Profile};

/// Window of the median filter across consecutive profiles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MedianWindow {
    /// No filtering.
    Off,
    /// 3 profiles (the paper's "3rd order").
    #[default]
    Three,
    /// 5 profiles.
    Five,
}

impl MedianWindow {
    /// Half width (0, 1 or 2 profiles).
    pub fn half(self) -> usize {
        match self {
            MedianWindow::Off => 0,
            MedianWindow::Three => 1,
            MedianWindow::Five => 2,
        }
    }

    /// From a window length 0/1 (off), 3 or 5.
    pub fn from_len(n: usize) -> Option<Self> {
        match n {
            0 | 1 => Some(MedianWindow::Off),
            3 => Some(MedianWindow::Three),
            5 => Some(MedianWindow::Five),
            _ => None,
        }
    }
}

/// Median filter along the scan direction, per point index and per coordinate (x_L and z_L
/// separately, mm).
///
/// For profile `k` and point index `j` the output is the median of point `j` of profiles
/// `k−h … k+h`. NaN (missing) neighbours are skipped; a missing centre stays missing (no data
/// is invented). The window shrinks symmetrically at the ends of the scan (profile 0 and the
/// last one are unchanged with window 3), so a scan whose points vary monotonically or not at all
/// along the scan direction is left exactly unchanged. With an even number of valid values the
/// mean of the two middle ones is taken. Poses and labels are copied.
pub fn median_filter(profiles: &[Profile], window: MedianWindow) -> Vec<Profile> {
    let mut buf = Vec::new();
    (0..profiles.len())
        .map(|k| {
            median_profile(profiles, k, window, &mut buf);
            Profile {
                scan: profiles[k].scan.clone(),
                index: profiles[k].index,
                flange: profiles[k].flange,
                points: buf.clone(),
            }
        })
        .collect()
}

/// The points of profile `k` after [`median_filter`], written into `out` (cleared first), without
/// filtering the whole scan.
pub fn median_profile(
    profiles: &[Profile],
    k: usize,
    window: MedianWindow,
    out: &mut Vec<LaserPoint>,
) {
    out.clear();
    let n = profiles.len();
    let centre = &profiles[k].points;
    let hk = window.half().min(k).min(n.saturating_sub(1) - k);
    if hk == 0 {
        out.extend_from_slice(centre);
        return;
    }
    let (lo, hi) = (k - hk, k + hk);
    if hk == 1 {
        let (a, c) = (&profiles[lo].points, &profiles[hi].points);
        out.extend(centre.iter().enumerate().map(|(j, b)| {
            if !b.is_valid() {
                return *b;
            }
            match (a.get(j), c.get(j)) {
                (Some(a), Some(c)) if a.is_valid() && c.is_valid() => {
                    LaserPoint::new(med3(a.x, b.x, c.x), med3(a.z, b.z, c.z))
                }
                _ => general(&profiles[lo..=hi], j),
            }
        }));
    } else {
        out.extend(centre.iter().enumerate().map(|(j, b)| {
            if b.is_valid() {
                general(&profiles[lo..=hi], j)
            } else {
                *b
            }
        }));
    }
}

#[inline]
fn med3(a: f64, b: f64, c: f64) -> f64 {
    a.min(b).max(a.max(b).min(c))
}

/// Median over the valid points `j` of a window of at most five profiles.
fn general(window: &[Profile], j: usize) -> LaserPoint {
    let mut xs = [0.0f64; 5];
    let mut zs = [0.0f64; 5];
    let mut m = 0;
    for prof in window {
        if let Some(p) = prof.points.get(j)
            && p.is_valid()
        {
            xs[m] = p.x;
            zs[m] = p.z;
            m += 1;
        }
    }
    LaserPoint::new(small_median(&mut xs[..m]), small_median(&mut zs[..m]))
}

/// Median of at most five values (sorts in place).
fn small_median(v: &mut [f64]) -> f64 {
    // Insertion sort: at most 5 elements.
    for i in 1..v.len() {
        let mut j = i;
        while j > 0 && v[j - 1] > v[j] {
            v.swap(j - 1, j);
            j -= 1;
        }
    }
    let m = v.len();
    if m % 2 == 1 {
        v[m / 2]
    } else {
        0.5 * (v[m / 2 - 1] + v[m / 2])
    }
}

/// The affine map L → B of one profile, `p_B = T X (x, 0, z)`: only the x and z columns and the
/// translation, row-major `[a0, c0, t0, a1, c1, t1, a2, c2, t2]` (scalar code, fast everywhere).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaserToBase([f64; 9]);

impl LaserToBase {
    /// For a profile's flange pose and the hand-eye transform L → F.
    pub fn new(flange: &Isometry3<f64>, laser_to_flange: &Isometry3<f64>) -> Self {
        let m = (flange * laser_to_flange).to_homogeneous();
        Self([
            m[(0, 0)],
            m[(0, 2)],
            m[(0, 3)],
            m[(1, 0)],
            m[(1, 2)],
            m[(1, 3)],
            m[(2, 0)],
            m[(2, 2)],
            m[(2, 3)],
        ])
    }

    /// Map a laser point (NaN stays NaN), mm.
    #[inline]
    pub fn apply(&self, p: &LaserPoint) -> Point3<f64> {
        let m = &self.0;
        Point3::new(
            m[0] * p.x + m[1] * p.z + m[2],
            m[3] * p.x + m[4] * p.z + m[5],
            m[6] * p.x + m[7] * p.z + m[8],
        )
    }
}

/// A scan mapped to the base frame: one point per laser point (NaN where missing), in profile
/// order, with the index of the first point of each profile.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseCloud {
    /// Points in B, mm.
    pub points: Vec<Point3<f64>>,
    /// `offsets[k]..offsets[k + 1]` are the points of profile `k` (length = profiles + 1).
    pub offsets: Vec<usize>,
}

impl BaseCloud {
    /// Map every profile to B with the hand-eye transform `laser_to_flange` (L → F):
    /// `P_B = T_k X P_L`.
    pub fn from_profiles(profiles: &[Profile], laser_to_flange: &Isometry3<f64>) -> Self {
        let total: usize = profiles.iter().map(|p| p.points.len()).sum();
        let mut points = Vec::with_capacity(total);
        let mut offsets = Vec::with_capacity(profiles.len() + 1);
        for p in profiles {
            offsets.push(points.len());
            let t = LaserToBase::new(&p.flange, laser_to_flange);
            points.extend(p.points.iter().map(|q| t.apply(q)));
        }
        offsets.push(points.len());
        Self { points, offsets }
    }

    /// Points of profile `k`.
    pub fn profile(&self, k: usize) -> &[Point3<f64>] {
        &self.points[self.offsets[k]..self.offsets[k + 1]]
    }

    /// Number of profiles.
    pub fn n_profiles(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Isometry3;

    fn scan(values: &[f64]) -> Vec<Profile> {
        values
            .iter()
            .enumerate()
            .map(|(k, &z)| Profile {
                scan: "s".into(),
                index: k as u32,
                flange: Isometry3::identity(),
                points: vec![LaserPoint::new(1.0, z), LaserPoint::new(2.0, 2.0 * z)],
            })
            .collect()
    }

    #[test]
    fn removes_isolated_spike_and_keeps_monotone_data() {
        let clean = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let out = median_filter(&scan(&clean), MedianWindow::Three);
        assert_eq!(out, scan(&clean));
        let spiky = [1.0, 2.0, 30.0, 4.0, 5.0, 6.0];
        let out = median_filter(&scan(&spiky), MedianWindow::Three);
        assert_eq!(out[2].points[0].z, 4.0);
        // A spike pair survives median-3 but not median-5.
        let pair = [1.0, 2.0, 30.0, 31.0, 5.0, 6.0, 7.0];
        let out3 = median_filter(&scan(&pair), MedianWindow::Three);
        assert!(out3[2].points[0].z > 10.0);
        let out5 = median_filter(&scan(&pair), MedianWindow::Five);
        assert!(out5[2].points[0].z < 10.0 && out5[3].points[0].z < 10.0);
    }

    #[test]
    fn skips_nan_neighbours_and_keeps_missing_centre() {
        let mut s = scan(&[1.0, 2.0, 3.0, 4.0]);
        s[1].points[0] = LaserPoint::missing();
        let out = median_filter(&s, MedianWindow::Three);
        assert!(!out[1].points[0].is_valid());
        // Profile 2: neighbours {missing, 3, 4} -> median of (3, 4) = 3.5.
        assert_eq!(out[2].points[0].z, 3.5);
    }
}
