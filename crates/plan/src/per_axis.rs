//! Six values that travel together, one per Cartesian axis of a KUKA pose, indexed by [`Axis`]
//! rather than by a bare number, so that mm (x, y, z) and degrees (A, B, C) are never mixed up
//! by an index.

use std::ops::{Index, IndexMut};

use serde::{Deserialize, Serialize};

use crate::axis::Axis;

/// One value per axis x, y, z (mm), A, B, C (degrees), in [`Axis::ALL`] order.
///
/// ```
/// use plan::{Axis, PerAxis};
/// let mut v = PerAxis::splat(0.0);
/// v[Axis::Z] = -4.95;
/// assert_eq!(v.map(|x| 2.0 * x)[Axis::Z], -9.9);
/// assert_eq!(v.iter().filter(|(_, x)| **x != 0.0).count(), 1);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(transparent)]
pub struct PerAxis<T>([T; 6]);

impl<T> PerAxis<T> {
    /// From values in [`Axis::ALL`] order (x, y, z, A, B, C).
    pub const fn new(values: [T; 6]) -> Self {
        Self(values)
    }

    /// The value of each axis from a function of the axis.
    pub fn from_fn(mut f: impl FnMut(Axis) -> T) -> Self {
        Self(Axis::ALL.map(&mut f))
    }

    /// The values in [`Axis::ALL`] order.
    pub fn into_array(self) -> [T; 6] {
        self.0
    }

    /// The values in [`Axis::ALL`] order, borrowed.
    pub fn as_array(&self) -> &[T; 6] {
        &self.0
    }

    /// Each value transformed.
    pub fn map<U>(self, f: impl FnMut(T) -> U) -> PerAxis<U> {
        PerAxis(self.0.map(f))
    }

    /// Axis by axis, with the values of another.
    pub fn zip_map<U, V>(self, other: PerAxis<U>, mut f: impl FnMut(T, U) -> V) -> PerAxis<V> {
        let mut b = other.0.into_iter();
        PerAxis(self.0.map(|a| f(a, b.next().expect("six values"))))
    }

    /// (axis, value) pairs in [`Axis::ALL`] order.
    pub fn iter(&self) -> impl Iterator<Item = (Axis, &T)> {
        Axis::ALL.into_iter().zip(self.0.iter())
    }

    /// (axis, value) pairs, mutable.
    pub fn iter_mut(&mut self) -> impl Iterator<Item = (Axis, &mut T)> {
        Axis::ALL.into_iter().zip(self.0.iter_mut())
    }

    /// Whether every value passes `f`.
    pub fn all(&self, f: impl FnMut(&T) -> bool) -> bool {
        self.0.iter().all(f)
    }
}

impl<T: Copy> PerAxis<T> {
    /// The same value on every axis.
    pub const fn splat(value: T) -> Self {
        Self([value; 6])
    }
}

impl PerAxis<f64> {
    /// Whether every value is finite.
    pub fn is_finite(&self) -> bool {
        self.0.iter().all(|v| v.is_finite())
    }
}

impl<T> From<[T; 6]> for PerAxis<T> {
    fn from(values: [T; 6]) -> Self {
        Self(values)
    }
}

impl<T> From<PerAxis<T>> for [T; 6] {
    fn from(v: PerAxis<T>) -> Self {
        v.0
    }
}

impl<T> Index<Axis> for PerAxis<T> {
    type Output = T;
    #[inline]
    fn index(&self, axis: Axis) -> &T {
        &self.0[axis.index()]
    }
}

impl<T> IndexMut<Axis> for PerAxis<T> {
    #[inline]
    fn index_mut(&mut self, axis: Axis) -> &mut T {
        &mut self.0[axis.index()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indexing_follows_the_axis_order() {
        let v = PerAxis::new([1, 2, 3, 4, 5, 6]);
        for (i, axis) in Axis::ALL.into_iter().enumerate() {
            assert_eq!(v[axis], i + 1);
        }
        let w = PerAxis::from_fn(|a| a.index() * 10);
        assert_eq!(
            v.zip_map(w, |a, b| a + b).into_array(),
            [1, 12, 23, 34, 45, 56]
        );
        assert_eq!(serde_json::to_string(&v).unwrap(), "[1,2,3,4,5,6]");
    }
}
