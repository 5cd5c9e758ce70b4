//! Small f64 vector and quaternion math shared by geometry and dynamics.
//!
//! Transcendentals go through `libm`; `sqrt` is IEEE-exact and may use std.

use serde::{Deserialize, Serialize};
use std::ops::{Add, AddAssign, Mul, Neg, Sub, SubAssign};

/// A 3-vector (metres, m/s, … as the caller's field says).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vec3 {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component.
    pub z: f64,
}

impl Vec3 {
    /// The zero vector.
    pub const ZERO: Vec3 = Vec3 {
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };
    /// World x.
    pub const X: Vec3 = Vec3 {
        x: 1.0,
        y: 0.0,
        z: 0.0,
    };
    /// World y.
    pub const Y: Vec3 = Vec3 {
        x: 0.0,
        y: 1.0,
        z: 0.0,
    };
    /// World z (up).
    pub const Z: Vec3 = Vec3 {
        x: 0.0,
        y: 0.0,
        z: 1.0,
    };

    /// Builds a vector.
    #[inline]
    pub const fn new(x: f64, y: f64, z: f64) -> Vec3 {
        Vec3 { x, y, z }
    }
    /// From an array.
    #[inline]
    pub const fn from_array(a: [f64; 3]) -> Vec3 {
        Vec3 {
            x: a[0],
            y: a[1],
            z: a[2],
        }
    }
    /// To an array.
    #[inline]
    pub const fn to_array(self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
    /// Dot product.
    #[inline]
    pub fn dot(self, o: Vec3) -> f64 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    /// Cross product.
    #[inline]
    pub fn cross(self, o: Vec3) -> Vec3 {
        Vec3::new(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }
    /// Squared norm.
    #[inline]
    pub fn norm2(self) -> f64 {
        self.dot(self)
    }
    /// Euclidean norm.
    #[inline]
    pub fn norm(self) -> f64 {
        self.norm2().sqrt()
    }
    /// Unit vector (zero stays zero).
    #[inline]
    pub fn normalize(self) -> Vec3 {
        let n = self.norm();
        if n > 0.0 {
            self * (1.0 / n)
        } else {
            self
        }
    }
    /// Component-wise product.
    #[inline]
    pub fn mul_elem(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x * o.x, self.y * o.y, self.z * o.z)
    }
    /// True when every component is finite.
    #[inline]
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
    /// Rodrigues' rotation (paper Eq. 4) of `self` about unit axis `k` by `theta` radians:
    /// v cosθ + (k × v) sinθ + k (k·v)(1 − cosθ).
    pub fn rotate_about(self, k: Vec3, theta: f64) -> Vec3 {
        self.rotate_about_sc(k, libm::sin(theta), libm::cos(theta))
    }
    /// [`rotate_about`](Self::rotate_about) with `sin θ`, `cos θ` given (to rotate several
    /// vectors by one angle with one evaluation of each).
    #[inline]
    pub fn rotate_about_sc(self, k: Vec3, s: f64, c: f64) -> Vec3 {
        self * c + k.cross(self) * s + k * (k.dot(self) * (1.0 - c))
    }
}

impl Add for Vec3 {
    type Output = Vec3;
    #[inline]
    fn add(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}
impl AddAssign for Vec3 {
    #[inline]
    fn add_assign(&mut self, o: Vec3) {
        *self = *self + o;
    }
}
impl Sub for Vec3 {
    type Output = Vec3;
    #[inline]
    fn sub(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}
impl SubAssign for Vec3 {
    #[inline]
    fn sub_assign(&mut self, o: Vec3) {
        *self = *self - o;
    }
}
impl Mul<f64> for Vec3 {
    type Output = Vec3;
    #[inline]
    fn mul(self, s: f64) -> Vec3 {
        Vec3::new(self.x * s, self.y * s, self.z * s)
    }
}
impl Neg for Vec3 {
    type Output = Vec3;
    #[inline]
    fn neg(self) -> Vec3 {
        Vec3::new(-self.x, -self.y, -self.z)
    }
}

/// A unit quaternion (w first) that rotates body-frame vectors into the world frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quat {
    /// Scalar part.
    pub w: f64,
    /// i part.
    pub x: f64,
    /// j part.
    pub y: f64,
    /// k part.
    pub z: f64,
}

impl Default for Quat {
    fn default() -> Self {
        Quat::IDENTITY
    }
}

impl Quat {
    /// No rotation.
    pub const IDENTITY: Quat = Quat {
        w: 1.0,
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };

    /// Builds a quaternion (not normalised).
    #[inline]
    pub const fn new(w: f64, x: f64, y: f64, z: f64) -> Quat {
        Quat { w, x, y, z }
    }
    /// Rotation by `angle` radians about unit `axis`.
    pub fn from_axis_angle(axis: Vec3, angle: f64) -> Quat {
        let (s, c) = (libm::sin(0.5 * angle), libm::cos(0.5 * angle));
        Quat::new(c, axis.x * s, axis.y * s, axis.z * s)
    }
    /// Hamilton product `self ⊗ o`.
    #[inline]
    #[allow(clippy::should_implement_trait)]
    pub fn mul(self, o: Quat) -> Quat {
        Quat::new(
            self.w * o.w - self.x * o.x - self.y * o.y - self.z * o.z,
            self.w * o.x + self.x * o.w + self.y * o.z - self.z * o.y,
            self.w * o.y - self.x * o.z + self.y * o.w + self.z * o.x,
            self.w * o.z + self.x * o.y - self.y * o.x + self.z * o.w,
        )
    }
    /// Conjugate (the inverse of a unit quaternion).
    #[inline]
    pub fn conj(self) -> Quat {
        Quat::new(self.w, -self.x, -self.y, -self.z)
    }
    /// Norm.
    #[inline]
    pub fn norm(self) -> f64 {
        (self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z).sqrt()
    }
    /// Unit quaternion in the same direction.
    #[inline]
    pub fn normalize(self) -> Quat {
        let s = 1.0 / self.norm();
        Quat::new(self.w * s, self.x * s, self.y * s, self.z * s)
    }
    /// Rotates body vector `v` into the world frame: q v q*.
    #[inline]
    pub fn rotate(self, v: Vec3) -> Vec3 {
        let u = Vec3::new(self.x, self.y, self.z);
        let t = u.cross(v) * 2.0;
        v + t * self.w + u.cross(t)
    }
    /// Rotates world vector `v` into the body frame: q* v q.
    #[inline]
    pub fn inverse_rotate(self, v: Vec3) -> Vec3 {
        self.conj().rotate(v)
    }
    /// Body z axis in the world frame.
    #[inline]
    pub fn body_z(self) -> Vec3 {
        Vec3::new(
            2.0 * (self.x * self.z + self.w * self.y),
            2.0 * (self.y * self.z - self.w * self.x),
            1.0 - 2.0 * (self.x * self.x + self.y * self.y),
        )
    }
    /// Body x axis (forward) in the world frame.
    #[inline]
    pub fn body_x(self) -> Vec3 {
        Vec3::new(
            1.0 - 2.0 * (self.y * self.y + self.z * self.z),
            2.0 * (self.x * self.y + self.w * self.z),
            2.0 * (self.x * self.z - self.w * self.y),
        )
    }
    /// As `[w, x, y, z]`.
    #[inline]
    pub fn to_array(self) -> [f64; 4] {
        [self.w, self.x, self.y, self.z]
    }
    /// True when every component is finite.
    #[inline]
    pub fn is_finite(self) -> bool {
        self.w.is_finite() && self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotate_matches_axes_and_rodrigues() {
        let q = Quat::from_axis_angle(Vec3::Z, 0.3).mul(Quat::from_axis_angle(Vec3::X, -0.7));
        let d = q.rotate(Vec3::Z) - q.body_z();
        assert!(d.norm() < 1e-15);
        let d = q.rotate(Vec3::X) - q.body_x();
        assert!(d.norm() < 1e-15);
        let v = Vec3::new(0.2, -1.0, 0.5);
        let r = Quat::from_axis_angle(Vec3::Z, 0.4).rotate(v) - v.rotate_about(Vec3::Z, 0.4);
        assert!(r.norm() < 1e-15);
        let back = q.inverse_rotate(q.rotate(v)) - v;
        assert!(back.norm() < 1e-15);
    }

    /// The duct generator and the attitude map rely on `libm::sincos` giving `libm::sin`'s and
    /// `libm::cos`'s bits: checked over turn-sized angles, a wide range, and the special values.
    #[test]
    fn sincos_is_sin_and_cos_bit_for_bit() {
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let check = |t: f64| {
            let (s, c) = libm::sincos(t);
            assert_eq!(s.to_bits(), libm::sin(t).to_bits(), "sin {t:e}");
            assert_eq!(c.to_bits(), libm::cos(t).to_bits(), "cos {t:e}");
        };
        for i in 0..200_000u32 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let u = (x >> 11) as f64 / (1u64 << 53) as f64;
            let scale = [1.6, 3.2, 100.0, 1e-8][i as usize % 4];
            check((2.0 * u - 1.0) * scale);
        }
        for t in [
            0.0,
            -0.0,
            1e-300,
            f64::MIN_POSITIVE,
            std::f64::consts::FRAC_PI_4,
            1e22,
            f64::MAX,
        ] {
            check(t);
            check(-t);
        }
        let (s, c) = libm::sincos(f64::NAN);
        assert!(s.is_nan() && c.is_nan() && libm::sin(f64::NAN).is_nan());
    }
}
