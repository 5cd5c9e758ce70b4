//! Four f64 lanes: the vector and quaternion math of [`crate::base::math`], one independent value per
//! lane, for stepping four envs at once.
//!
//! Every operation is the scalar operation of [`crate::base::math`] applied lane by lane, in the same
//! order (no fused multiply-add, no reassociation), so lane `k` of a result equals, bit for
//! bit, the scalar code run on lane `k`'s inputs. The compiler turns the lane loops into SIMD
//! of whatever width the build targets; the bits do not depend on it.
//!
//! # Why our own lanes (and not nalgebra/simba, `wide` or `std::simd`)
//!
//! The lanes must reproduce the scalar f64 code bit for bit, operation by operation, including our
//! `fmin`/`fmax` (`if a < b { a } else { b }`: `vminpd`'s exact semantics, which `f64::min` is
//! not), ordered compares and blends; `std::simd` is unstable and the crates' vector types choose
//! their own min/max and reduction semantics. `base::lanes` (≈740 lines with its tests): AVX
//! intrinsics where the build targets AVX (a compile-time choice, no run-time dispatch), plain per-
//! lane code otherwise. Measured with 256 envs (in cache): 294 → 212 ns per env step for the lanes
//! and the four-segment probe together, the same bytes (envprobe digests of 3000 batch steps, all
//! `ci` and `quick` goldens).

use crate::base::math::{Quat, Vec3};
use std::ops::{Add, Div, Mul, Neg, Sub};

/// Number of lanes.
pub(crate) const LANES: usize = 4;

/// Arithmetic shared by `f64` and [`F4`], for code written once for the scalar and the
/// four-lane path (the same operations in the same order, so the same bits per lane).
pub(crate) trait Lane:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    /// The value `x` (every lane).
    fn splat(x: f64) -> Self;
}

impl Lane for f64 {
    #[inline(always)]
    fn splat(x: f64) -> f64 {
        x
    }
}

impl Lane for F4 {
    #[inline(always)]
    fn splat(x: f64) -> F4 {
        F4([x; LANES])
    }
}

/// Four f64 values.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(32))]
pub(crate) struct F4(pub [f64; LANES]);

/// A per-lane condition: each lane all ones (true) or all zeros (false), as an f64 bit pattern.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub(crate) struct M4([u64; LANES]);

impl M4 {
    /// From four booleans.
    #[inline(always)]
    pub fn from_bools(b: [bool; LANES]) -> M4 {
        M4(b.map(|x| if x { u64::MAX } else { 0 }))
    }
    /// Lane `k`.
    #[inline(always)]
    pub fn get(self, k: usize) -> bool {
        self.0[k] != 0
    }
    /// Bit k set where lane k is true.
    #[inline(always)]
    pub fn bits(self) -> u32 {
        imp::mbits(self)
    }
    /// Every lane true.
    #[inline(always)]
    pub fn all(self) -> bool {
        self.bits() == (1 << LANES) - 1
    }
    /// Any lane true.
    #[inline(always)]
    pub fn any(self) -> bool {
        self.bits() != 0
    }
    /// `a & b` per lane.
    #[inline(always)]
    pub fn and(self, o: M4) -> M4 {
        imp::mand(self, o)
    }
    /// `a | b` per lane.
    #[inline(always)]
    pub fn or(self, o: M4) -> M4 {
        imp::mor(self, o)
    }
}

/// The lane operations: AVX instructions where the build targets AVX (the default build does;
/// chosen when compiling, never at run time), plain per-lane code otherwise. Both are the IEEE
/// operations of each lane: `vmaxpd a, b` is `if a > b { a } else { b }` and `vminpd`
/// `if a < b { a } else { b }` (the duct queries' `fmax`/`fmin`), the compares are the
/// ordered quiet ones (false on NaN, as Rust's `<`).
#[cfg(target_feature = "avx")]
mod avx {
    use super::{F4, M4};
    use std::arch::x86_64::*;

    #[inline(always)]
    pub fn ld(a: &F4) -> __m256d {
        // SAFETY: `F4` is 32-byte aligned and holds four f64.
        unsafe { _mm256_load_pd(a.0.as_ptr()) }
    }
    #[inline(always)]
    pub fn st(v: __m256d) -> F4 {
        let mut r = F4([0.0; 4]);
        // SAFETY: as in `ld`.
        unsafe { _mm256_store_pd(r.0.as_mut_ptr(), v) };
        r
    }
    #[inline(always)]
    fn ldm(m: &M4) -> __m256d {
        // SAFETY: `M4` is 32-byte aligned and holds four u64.
        unsafe { _mm256_load_pd(m.0.as_ptr() as *const f64) }
    }
    #[inline(always)]
    fn stm(v: __m256d) -> M4 {
        let mut r = M4([0; 4]);
        // SAFETY: as in `ldm`.
        unsafe { _mm256_store_pd(r.0.as_mut_ptr() as *mut f64, v) };
        r
    }
    macro_rules! bin {
        ($name:ident, $op:ident) => {
            #[inline(always)]
            pub fn $name(a: F4, b: F4) -> F4 {
                st(unsafe { $op(ld(&a), ld(&b)) })
            }
        };
    }
    bin!(add, _mm256_add_pd);
    bin!(sub, _mm256_sub_pd);
    bin!(mul, _mm256_mul_pd);
    bin!(div, _mm256_div_pd);
    bin!(fmax, _mm256_max_pd);
    bin!(fmin, _mm256_min_pd);
    #[inline(always)]
    pub fn sqrt(a: F4) -> F4 {
        st(unsafe { _mm256_sqrt_pd(ld(&a)) })
    }
    #[inline(always)]
    pub fn trunc(a: F4) -> F4 {
        st(unsafe { _mm256_round_pd::<{ _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC }>(ld(&a)) })
    }
    #[inline(always)]
    pub fn abs(a: F4) -> F4 {
        st(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), ld(&a)) })
    }
    #[inline(always)]
    pub fn neg(a: F4) -> F4 {
        st(unsafe { _mm256_xor_pd(_mm256_set1_pd(-0.0), ld(&a)) })
    }
    macro_rules! cmp {
        ($name:ident, $pred:ident) => {
            #[inline(always)]
            pub fn $name(a: F4, b: F4) -> M4 {
                stm(unsafe { _mm256_cmp_pd::<$pred>(ld(&a), ld(&b)) })
            }
        };
    }
    cmp!(lt, _CMP_LT_OQ);
    cmp!(gt, _CMP_GT_OQ);
    cmp!(le, _CMP_LE_OQ);
    cmp!(ge, _CMP_GE_OQ);
    #[inline(always)]
    pub fn select(m: M4, a: F4, b: F4) -> F4 {
        st(unsafe { _mm256_blendv_pd(ld(&b), ld(&a), ldm(&m)) })
    }
    #[inline(always)]
    pub fn mand(a: M4, b: M4) -> M4 {
        stm(unsafe { _mm256_and_pd(ldm(&a), ldm(&b)) })
    }
    #[inline(always)]
    pub fn mor(a: M4, b: M4) -> M4 {
        stm(unsafe { _mm256_or_pd(ldm(&a), ldm(&b)) })
    }
    #[inline(always)]
    pub fn mbits(m: M4) -> u32 {
        unsafe { _mm256_movemask_pd(ldm(&m)) as u32 }
    }
    /// See [`super::rows16`]: `vcvtpd2ps` (round to nearest, as `as f32`) of each column, a
    /// 4 × 4 transpose per four columns, and the finiteness of each lane's sixteen values.
    #[inline(always)]
    pub fn rows16(cols: &[F4; 16], out: &mut [f32], stride: usize) -> u32 {
        assert!(out.len() >= 3 * stride + 16, "four rows of sixteen");
        // SAFETY: AVX is enabled (cfg); the stores stay inside `out` (checked above).
        unsafe {
            let c: [__m128; 16] = std::array::from_fn(|i| _mm256_cvtpd_ps(ld(&cols[i])));
            let abs = _mm_castsi128_ps(_mm_set1_epi32(0x7fff_ffff));
            let inf = _mm_set1_ps(f32::INFINITY);
            let mut fin = _mm_castsi128_ps(_mm_set1_epi32(-1));
            for x in &c {
                fin = _mm_and_ps(fin, _mm_cmplt_ps(_mm_and_ps(*x, abs), inf));
            }
            let o = out.as_mut_ptr();
            for g in 0..4 {
                let (c0, c1, c2, c3) = (c[4 * g], c[4 * g + 1], c[4 * g + 2], c[4 * g + 3]);
                let t0 = _mm_unpacklo_ps(c0, c1);
                let t1 = _mm_unpacklo_ps(c2, c3);
                let t2 = _mm_unpackhi_ps(c0, c1);
                let t3 = _mm_unpackhi_ps(c2, c3);
                _mm_storeu_ps(o.add(4 * g), _mm_movelh_ps(t0, t1));
                _mm_storeu_ps(o.add(stride + 4 * g), _mm_movehl_ps(t1, t0));
                _mm_storeu_ps(o.add(2 * stride + 4 * g), _mm_movelh_ps(t2, t3));
                _mm_storeu_ps(o.add(3 * stride + 4 * g), _mm_movehl_ps(t3, t2));
            }
            _mm_movemask_ps(fin) as u32
        }
    }
}

#[cfg(target_feature = "avx")]
use avx as imp;
#[cfg(not(target_feature = "avx"))]
use portable as imp;

/// Writes lane `k` of the sixteen columns, each value `as f32`, to
/// `out[k·stride .. k·stride + 16]`; bit `k` of the result is set where those sixteen values
/// are all finite.
#[inline(always)]
pub(crate) fn rows16(cols: &[F4; 16], out: &mut [f32], stride: usize) -> u32 {
    imp::rows16(cols, out, stride)
}

/// The per-lane reference: the build's lanes where it has no AVX, and what the tests hold the
/// AVX lanes to.
#[cfg_attr(target_feature = "avx", allow(dead_code))]
mod portable {
    use super::{F4, LANES, M4};
    #[inline(always)]
    fn zip(a: F4, b: F4, f: impl Fn(f64, f64) -> f64) -> F4 {
        F4(std::array::from_fn(|k| f(a.0[k], b.0[k])))
    }
    #[inline(always)]
    fn cmpf(a: F4, b: F4, f: impl Fn(f64, f64) -> bool) -> M4 {
        M4::from_bools(std::array::from_fn(|k| f(a.0[k], b.0[k])))
    }
    pub fn add(a: F4, b: F4) -> F4 {
        zip(a, b, |x, y| x + y)
    }
    pub fn sub(a: F4, b: F4) -> F4 {
        zip(a, b, |x, y| x - y)
    }
    pub fn mul(a: F4, b: F4) -> F4 {
        zip(a, b, |x, y| x * y)
    }
    pub fn div(a: F4, b: F4) -> F4 {
        zip(a, b, |x, y| x / y)
    }
    pub fn fmax(a: F4, b: F4) -> F4 {
        zip(a, b, |x, y| if x > y { x } else { y })
    }
    pub fn fmin(a: F4, b: F4) -> F4 {
        zip(a, b, |x, y| if x < y { x } else { y })
    }
    pub fn sqrt(a: F4) -> F4 {
        F4(a.0.map(f64::sqrt))
    }
    pub fn abs(a: F4) -> F4 {
        F4(a.0.map(f64::abs))
    }
    pub fn trunc(a: F4) -> F4 {
        F4(a.0.map(f64::trunc))
    }
    pub fn neg(a: F4) -> F4 {
        F4(a.0.map(|x| -x))
    }
    pub fn lt(a: F4, b: F4) -> M4 {
        cmpf(a, b, |x, y| x < y)
    }
    pub fn gt(a: F4, b: F4) -> M4 {
        cmpf(a, b, |x, y| x > y)
    }
    pub fn le(a: F4, b: F4) -> M4 {
        cmpf(a, b, |x, y| x <= y)
    }
    pub fn ge(a: F4, b: F4) -> M4 {
        cmpf(a, b, |x, y| x >= y)
    }
    pub fn select(m: M4, a: F4, b: F4) -> F4 {
        F4(std::array::from_fn(
            |k| if m.get(k) { a.0[k] } else { b.0[k] },
        ))
    }
    pub fn mand(a: M4, b: M4) -> M4 {
        M4(std::array::from_fn(|k| a.0[k] & b.0[k]))
    }
    pub fn mor(a: M4, b: M4) -> M4 {
        M4(std::array::from_fn(|k| a.0[k] | b.0[k]))
    }
    pub fn mbits(m: M4) -> u32 {
        (0..LANES).fold(0, |r, k| r | (((m.0[k] >> 63) as u32) << k))
    }
    pub fn rows16(cols: &[F4; 16], out: &mut [f32], stride: usize) -> u32 {
        let mut fin = 0;
        for k in 0..LANES {
            let row = &mut out[k * stride..k * stride + 16];
            for (x, c) in row.iter_mut().zip(cols) {
                *x = c.0[k] as f32;
            }
            fin |= (row.iter().all(|x| x.is_finite()) as u32) << k;
        }
        fin
    }
}

impl F4 {
    /// All lanes `x`.
    #[inline(always)]
    pub fn splat(x: f64) -> F4 {
        F4([x; LANES])
    }
    /// Lane `k` from `f(k)`.
    #[inline(always)]
    pub fn from_fn(f: impl FnMut(usize) -> f64) -> F4 {
        F4(std::array::from_fn(f))
    }
    /// IEEE square root per lane.
    #[inline(always)]
    pub fn sqrt(self) -> F4 {
        imp::sqrt(self)
    }
    /// `libm::exp` of each lane, bit for bit: musl's argument reduction and polynomial as
    /// lane operations in their order, its branches as selects (the high-word tests become
    /// compares of |x| with the same thresholds), `scalbn` as the one product by 2^k it is for
    /// these k. Lanes with |x| > 700 or NaN make all four take `libm::exp`.
    #[inline]
    pub fn exp(self) -> F4 {
        // musl's constants, by their bits.
        const LN2HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
        const LN2LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
        const INVLN2: f64 = f64::from_bits(0x3ff7_1547_652b_82fe);
        const P1: f64 = f64::from_bits(0x3fc5_5555_5555_553e);
        const P2: f64 = f64::from_bits(0xbf66_c16c_16be_bd93);
        const P3: f64 = f64::from_bits(0x3f11_566a_af25_de2c);
        const P4: f64 = f64::from_bits(0xbebb_bd41_c5d2_6bf1);
        const P5: f64 = f64::from_bits(0x3e66_3769_72be_a4d0);
        let sp = F4::splat;
        let ax = self.abs();
        if !ax.le(sp(700.0)).all() {
            return F4(self.0.map(libm::exp));
        }
        // musl: `hx <= 0x3e300000` (1 + x), `hx > 0x3fd62e42` (reduce), `hx >= 0x3ff0a2b2`.
        let tiny = ax.lt(sp(f64::from_bits(0x3e30_0001_0000_0000)));
        let reduce = ax.ge(sp(f64::from_bits(0x3fd6_2e43_0000_0000)));
        let big = ax.ge(sp(f64::from_bits(0x3ff0_a2b2_0000_0000)));
        let neg = self.lt(sp(0.0));
        let kbig = (sp(INVLN2) * self + F4::select(neg, sp(-0.5), sp(0.5))).trunc();
        let k = F4::select(
            reduce,
            F4::select(big, kbig, F4::select(neg, sp(-1.0), sp(1.0))),
            sp(0.0),
        );
        // With k = 0 these are musl's `hi = x, lo = 0` and x unchanged, to the bit.
        let hi = self - k * sp(LN2HI);
        let lo = k * sp(LN2LO);
        let x = hi - lo;
        let xx = x * x;
        let c = x - xx * (sp(P1) + xx * (sp(P2) + xx * (sp(P3) + xx * (sp(P4) + xx * sp(P5)))));
        let y = sp(1.0) + (x * c / (sp(2.0) - c) - lo + hi);
        // |k| ≤ 1010: 2^k is normal and so is y·2^k (scalbn's single product).
        let scale = F4::from_fn(|i| f64::from_bits(((0x3ff + k.0[i] as i64) as u64) << 52));
        F4::select(tiny, sp(1.0) + self, y * scale)
    }
    /// Rounds each lane toward zero (`f64::trunc`).
    #[inline(always)]
    pub fn trunc(self) -> F4 {
        imp::trunc(self)
    }
    /// `|x|` per lane.
    #[inline(always)]
    pub fn abs(self) -> F4 {
        imp::abs(self)
    }
    /// `if a > b { a } else { b }` per lane (the duct queries' `fmax`).
    #[inline(always)]
    pub fn fmax(self, o: F4) -> F4 {
        imp::fmax(self, o)
    }
    /// `if a < b { a } else { b }` per lane (the duct queries' `fmin`).
    #[inline(always)]
    pub fn fmin(self, o: F4) -> F4 {
        imp::fmin(self, o)
    }
    /// `self < o` per lane.
    #[inline(always)]
    pub fn lt(self, o: F4) -> M4 {
        imp::lt(self, o)
    }
    /// `self > o` per lane.
    #[inline(always)]
    pub fn gt(self, o: F4) -> M4 {
        imp::gt(self, o)
    }
    /// `self <= o` per lane.
    #[inline(always)]
    pub fn le(self, o: F4) -> M4 {
        imp::le(self, o)
    }
    /// `self >= o` per lane.
    #[inline(always)]
    pub fn ge(self, o: F4) -> M4 {
        imp::ge(self, o)
    }
    /// `if m { a } else { b }` per lane.
    #[inline(always)]
    pub fn select(m: M4, a: F4, b: F4) -> F4 {
        imp::select(m, a, b)
    }
}

/// `impl $Trait for F4` by the lane operation `imp::$f`.
macro_rules! f4_op {
    ($($Trait:ident $method:ident $f:ident),*) => {$(
        impl $Trait for F4 {
            type Output = F4;
            #[inline(always)]
            fn $method(self, o: F4) -> F4 {
                imp::$f(self, o)
            }
        }
    )*};
}
f4_op!(Add add add, Sub sub sub, Mul mul mul, Div div div);

impl Mul<f64> for F4 {
    type Output = F4;
    #[inline(always)]
    fn mul(self, s: f64) -> F4 {
        imp::mul(self, F4::splat(s))
    }
}
impl Neg for F4 {
    type Output = F4;
    #[inline(always)]
    fn neg(self) -> F4 {
        imp::neg(self)
    }
}

/// Four [`Vec3`]s, one per lane.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct V3 {
    pub x: F4,
    pub y: F4,
    pub z: F4,
}

impl V3 {
    /// From four vectors.
    #[inline(always)]
    pub fn gather(v: [Vec3; LANES]) -> V3 {
        V3 {
            x: F4::from_fn(|k| v[k].x),
            y: F4::from_fn(|k| v[k].y),
            z: F4::from_fn(|k| v[k].z),
        }
    }
    /// All lanes `v`.
    #[inline(always)]
    pub fn splat(v: Vec3) -> V3 {
        V3 {
            x: F4::splat(v.x),
            y: F4::splat(v.y),
            z: F4::splat(v.z),
        }
    }
    /// Lane `k`.
    #[inline(always)]
    pub fn lane(&self, k: usize) -> Vec3 {
        Vec3::new(self.x.0[k], self.y.0[k], self.z.0[k])
    }
    /// [`Vec3::dot`].
    #[inline(always)]
    pub fn dot(self, o: V3) -> F4 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    /// [`Vec3::cross`].
    #[inline(always)]
    pub fn cross(self, o: V3) -> V3 {
        V3 {
            x: self.y * o.z - self.z * o.y,
            y: self.z * o.x - self.x * o.z,
            z: self.x * o.y - self.y * o.x,
        }
    }
    /// [`Vec3::norm2`].
    #[inline(always)]
    pub fn norm2(self) -> F4 {
        self.dot(self)
    }
    /// [`Vec3::norm`].
    #[inline(always)]
    pub fn norm(self) -> F4 {
        self.norm2().sqrt()
    }
    /// [`Vec3::mul_elem`] by one vector for all lanes.
    #[inline(always)]
    pub fn mul_elem(self, o: Vec3) -> V3 {
        V3 {
            x: self.x * o.x,
            y: self.y * o.y,
            z: self.z * o.z,
        }
    }
    /// `v * s` with a per-lane scalar.
    #[inline(always)]
    pub fn scale(self, s: F4) -> V3 {
        V3 {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }
    /// `if m { a } else { b }` per lane.
    #[inline(always)]
    pub fn select(m: M4, a: V3, b: V3) -> V3 {
        V3 {
            x: F4::select(m, a.x, b.x),
            y: F4::select(m, a.y, b.y),
            z: F4::select(m, a.z, b.z),
        }
    }
}

impl Add for V3 {
    type Output = V3;
    #[inline(always)]
    fn add(self, o: V3) -> V3 {
        V3 {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }
}
impl Sub for V3 {
    type Output = V3;
    #[inline(always)]
    fn sub(self, o: V3) -> V3 {
        V3 {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }
}
impl Mul<f64> for V3 {
    type Output = V3;
    #[inline(always)]
    fn mul(self, s: f64) -> V3 {
        V3 {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }
}

/// Four [`Quat`]s, one per lane.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Q4 {
    pub w: F4,
    pub x: F4,
    pub y: F4,
    pub z: F4,
}

impl Q4 {
    /// From four quaternions.
    #[inline(always)]
    pub fn gather(q: [Quat; LANES]) -> Q4 {
        Q4 {
            w: F4::from_fn(|k| q[k].w),
            x: F4::from_fn(|k| q[k].x),
            y: F4::from_fn(|k| q[k].y),
            z: F4::from_fn(|k| q[k].z),
        }
    }
    /// Lane `k`.
    #[inline(always)]
    pub fn lane(&self, k: usize) -> Quat {
        Quat::new(self.w.0[k], self.x.0[k], self.y.0[k], self.z.0[k])
    }
    /// [`Quat::mul`].
    #[inline(always)]
    pub fn mul(self, o: Q4) -> Q4 {
        Q4 {
            w: self.w * o.w - self.x * o.x - self.y * o.y - self.z * o.z,
            x: self.w * o.x + self.x * o.w + self.y * o.z - self.z * o.y,
            y: self.w * o.y - self.x * o.z + self.y * o.w + self.z * o.x,
            z: self.w * o.z + self.x * o.y - self.y * o.x + self.z * o.w,
        }
    }
    /// [`Quat::normalize`].
    #[inline(always)]
    pub fn normalize(self) -> Q4 {
        let n = (self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z).sqrt();
        let s = F4::splat(1.0) / n;
        Q4 {
            w: self.w * s,
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }
    /// [`Quat::inverse_rotate`].
    #[inline(always)]
    pub fn inverse_rotate(self, v: V3) -> V3 {
        // conj().rotate(v)
        let u = V3 {
            x: -self.x,
            y: -self.y,
            z: -self.z,
        };
        let t = u.cross(v) * 2.0;
        v + t.scale(self.w) + u.cross(t)
    }
    /// [`Quat::body_z`].
    #[inline(always)]
    pub fn body_z(self) -> V3 {
        let two = F4::splat(2.0);
        V3 {
            x: two * (self.x * self.z + self.w * self.y),
            y: two * (self.y * self.z - self.w * self.x),
            z: F4::splat(1.0) - two * (self.x * self.x + self.y * self.y),
        }
    }
    /// [`Quat::body_x`].
    #[inline(always)]
    pub fn body_x(self) -> V3 {
        let two = F4::splat(2.0);
        V3 {
            x: F4::splat(1.0) - two * (self.y * self.y + self.z * self.z),
            y: two * (self.x * self.y + self.w * self.z),
            z: two * (self.x * self.z - self.w * self.y),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX lanes equal the portable per-lane code on every operation, bit for bit, NaN,
    /// ±0 and ±∞ included (so a build without AVX gives the same bytes).
    #[cfg(target_feature = "avx")]
    #[test]
    fn avx_lanes_equal_the_portable_ones() {
        let special = [
            0.0,
            -0.0,
            1.0,
            -1.5,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            1e-310,
        ];
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        let mut next = |i: usize| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            if i.is_multiple_of(3) {
                special[(x % 8) as usize]
            } else {
                ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 8.0
            }
        };
        let bits = |v: F4| v.0.map(f64::to_bits);
        let mbits = |m: M4| std::array::from_fn::<bool, LANES, _>(|k| m.get(k));
        for i in 0..20_000 {
            let a = F4::from_fn(|k| next(i + k));
            let b = F4::from_fn(|k| next(i + 2 * k + 1));
            for (f, g) in [
                (
                    avx::add as fn(F4, F4) -> F4,
                    portable::add as fn(F4, F4) -> F4,
                ),
                (avx::sub, portable::sub),
                (avx::mul, portable::mul),
                (avx::div, portable::div),
                (avx::fmax, portable::fmax),
                (avx::fmin, portable::fmin),
            ] {
                assert_eq!(bits(f(a, b)), bits(g(a, b)), "{a:?} {b:?}");
            }
            for (f, g) in [
                (avx::sqrt as fn(F4) -> F4, portable::sqrt as fn(F4) -> F4),
                (avx::abs, portable::abs),
                (avx::neg, portable::neg),
                (avx::trunc, portable::trunc),
            ] {
                assert_eq!(bits(f(a)), bits(g(a)), "{a:?}");
            }
            for (f, g) in [
                (
                    avx::lt as fn(F4, F4) -> M4,
                    portable::lt as fn(F4, F4) -> M4,
                ),
                (avx::gt, portable::gt),
                (avx::le, portable::le),
                (avx::ge, portable::ge),
            ] {
                assert_eq!(mbits(f(a, b)), mbits(g(a, b)), "{a:?} {b:?}");
            }
            let m = portable::lt(a, b);
            assert_eq!(bits(avx::select(m, a, b)), bits(portable::select(m, a, b)));
            let m2 = portable::ge(a, F4::splat(0.0));
            assert_eq!(mbits(avx::mand(m, m2)), mbits(portable::mand(m, m2)));
            assert_eq!(mbits(avx::mor(m, m2)), mbits(portable::mor(m, m2)));
            assert_eq!(avx::mbits(m), portable::mbits(m));
            assert_eq!(
                avx::mbits(m),
                (0..LANES).fold(0, |r, k| r | (u32::from(m.get(k)) << k))
            );
        }
        // The observation rows: values that round to f32's largest finite value or overflow
        // it (f32 ±∞: not finite), subnormals, NaN; a stride with a gap after each row.
        let edge = [3.402_823_466e38, 3.402_823_467e38, 3.5e38, -1e39, 1e-46];
        let mut finite_rows = [0usize; 2];
        for i in 0..4_000 {
            let cols: [F4; 16] = std::array::from_fn(|c| {
                F4::from_fn(|k| {
                    let v = next(i * 64 + c * 4 + k);
                    if (i + c + k) % 97 == 5 {
                        edge[(i + c) % edge.len()]
                    } else {
                        v
                    }
                })
            });
            let (mut a, mut b) = ([7.0f32; 80], [7.0f32; 80]);
            let fa = avx::rows16(&cols, &mut a, 20);
            let fb = portable::rows16(&cols, &mut b, 20);
            assert_eq!(fa, fb, "{cols:?}");
            assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits), "{cols:?}");
            for k in 0..LANES {
                finite_rows[(fa >> k & 1) as usize] += 1;
            }
        }
        // Both outcomes occur.
        assert!(finite_rows.iter().all(|&n| n > 100), "{finite_rows:?}");
    }

    #[test]
    fn exp_lanes_equal_libm_exp_bit_for_bit() {
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut unit = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut vals = vec![
            0.0,
            -0.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            700.0,
            -700.0,
            700.000_000_000_1,
            -745.2,
            1e-300,
        ];
        // musl's branch thresholds (high words), a few ulps either side, both signs.
        for hw in [
            0x3e30_0000u64,
            0x3e30_0001,
            0x3fd6_2e42,
            0x3fd6_2e43,
            0x3ff0_a2b2,
        ] {
            for d in -3i64..=3 {
                let b = ((hw << 32) as i64 + d) as u64;
                vals.extend([f64::from_bits(b), -f64::from_bits(b)]);
            }
        }
        for _ in 0..40_000 {
            let u = unit();
            vals.push((u - 0.5) * 1500.0);
            vals.push((unit() - 0.5) * 6.0);
            vals.push((unit() - 0.5) * 1e-7);
            vals.push(-(unit() * 30.0));
        }
        for c in vals.chunks(LANES) {
            let a = F4::from_fn(|k| c[k % c.len()]);
            let e = a.exp();
            for k in 0..LANES {
                assert_eq!(
                    e.0[k].to_bits(),
                    libm::exp(a.0[k]).to_bits(),
                    "exp({:e})",
                    a.0[k]
                );
            }
        }
    }

    fn quats() -> [Quat; LANES] {
        [
            Quat::new(0.9, 0.1, -0.3, 0.2).normalize(),
            Quat::new(-0.2, 0.7, 0.1, 0.5).normalize(),
            Quat::IDENTITY,
            Quat::new(0.3, -0.3, 0.8, -0.1).normalize(),
        ]
    }

    #[test]
    fn lanes_equal_the_scalar_math_bit_for_bit() {
        let q = quats();
        let v = [
            Vec3::new(0.3, -1.7, 2.2),
            Vec3::new(1e-3, 4.0, -0.25),
            Vec3::ZERO,
            Vec3::new(-7.5, 0.125, 3.3),
        ];
        let (q4, v4) = (Q4::gather(q), V3::gather(v));
        let w4 = V3::gather([v[3], v[0], v[1], v[2]]);
        let bits = |a: Vec3| a.to_array().map(f64::to_bits);
        for k in 0..LANES {
            let w = w4.lane(k);
            assert_eq!(
                bits(q4.inverse_rotate(v4).lane(k)),
                bits(q[k].inverse_rotate(v[k]))
            );
            assert_eq!(bits(q4.body_z().lane(k)), bits(q[k].body_z()));
            assert_eq!(bits(q4.body_x().lane(k)), bits(q[k].body_x()));
            assert_eq!(bits(v4.cross(w4).lane(k)), bits(v[k].cross(w)));
            assert_eq!(v4.norm().0[k].to_bits(), v[k].norm().to_bits());
            let m = q4.mul(Q4::gather(quats().map(|x| x.conj()))).normalize();
            let s = q[k].mul(quats()[k].conj()).normalize();
            assert_eq!(
                m.lane(k).to_array().map(f64::to_bits),
                s.to_array().map(f64::to_bits)
            );
        }
    }
}
