//! Fixed-order matrix-product and activation kernels.
//!
//! Every output element of [`gemm`] is computed by the same sequence of IEEE operations,
//! whatever the tiling, the thread split or the SIMD width:
//!
//! `c = c0; for each K block [p, p + KC) in order: c = c + s_block`, where
//! `s_block = fma(a[k_last], b[k_last], … fma(a[p+1], b[p+1], fma(a[p], b[p], 0.0)))` is one
//! fused-multiply-add chain over the block in increasing `k`, and `c0` is 0, the existing value
//! of `c`, or a bias (see [`Init`]). Block boundaries are at multiples of [`KC`] of the `k`
//! index of the call. Lanes of a vector hold *different* output elements, never partial sums of
//! one element, so the lane width the compiler picks (8 on AVX2, 16 on AVX-512) cannot change a
//! bit. Padding is only ever added in the M and N directions (never in K).

#![allow(clippy::needless_range_loop)] // index loops over fixed-size arrays are the kernel

/// Rows of the register micro-tile.
pub const MR: usize = 6;
/// Columns of the register micro-tile: two AVX2 vectors (12 accumulator registers). Tiling
/// never changes a bit: a `-C target-cpu=x86-64-v4` build with 32 columns gave the same pinned
/// digest, but LLVM did not keep that tile in registers, so 16 is used everywhere.
pub const NR: usize = 16;
/// Reduction block: one FMA chain per block of `KC` products, blocks added in order.
pub const KC: usize = 256;
/// Rows of A packed at a time (A block `MC × KC` stays in L2).
pub const MC: usize = 96;
/// Columns of B packed at a time.
pub const NC: usize = 512;

/// A read-only strided matrix view: element `(i, j)` at `ptr + i*rs + j*cs`.
#[derive(Clone, Copy)]
pub(crate) struct View {
    pub ptr: *const f32,
    pub rs: usize,
    pub cs: usize,
}

/// A writable strided matrix view.
#[derive(Clone, Copy)]
pub(crate) struct ViewMut {
    pub ptr: *mut f32,
    pub rs: usize,
    pub cs: usize,
}

// SAFETY: views are plain pointers; the callers guarantee disjoint writes between threads.
unsafe impl Send for View {}
unsafe impl Sync for View {}
unsafe impl Send for ViewMut {}
unsafe impl Sync for ViewMut {}

impl View {
    #[inline]
    pub(crate) unsafe fn at(self, i: usize, j: usize) -> View {
        View {
            ptr: self.ptr.add(i * self.rs + j * self.cs),
            ..self
        }
    }
}
impl ViewMut {
    #[inline]
    pub(crate) unsafe fn at(self, i: usize, j: usize) -> ViewMut {
        ViewMut {
            ptr: self.ptr.add(i * self.rs + j * self.cs),
            ..self
        }
    }
}

/// What the first K block is added to.
#[derive(Clone, Copy)]
pub(crate) enum Init {
    /// `c0 = 0.0` (the output is overwritten).
    Zero,
    /// `c0 = c` (accumulate into the output).
    Accumulate,
    /// `c0 = bias[j]` for output column `j` (pointer to `n` values, indexed by column).
    Bias(*const f32),
}
unsafe impl Send for Init {}
unsafe impl Sync for Init {}

/// Per-thread packing buffers for [`gemm`].
#[derive(Default)]
pub(crate) struct Scratch {
    a: Vec<f32>,
    b: Vec<f32>,
}

/// Packs `A[0..mc, 0..kc]` into panels of `MR` rows: panel `p`, then `k`, then row in panel.
#[inline(never)]
unsafe fn pack_a(mc: usize, kc: usize, a: View, dst: &mut [f32]) {
    let panels = mc.div_ceil(MR);
    for p in 0..panels {
        let out = &mut dst[p * MR * kc..(p + 1) * MR * kc];
        let rows = (mc - p * MR).min(MR);
        let ap = a.at(p * MR, 0);
        if rows == MR && ap.rs == 1 {
            for k in 0..kc {
                let src = ap.ptr.add(k * ap.cs);
                for i in 0..MR {
                    *out.get_unchecked_mut(k * MR + i) = *src.add(i);
                }
            }
        } else if rows == MR {
            for i in 0..MR {
                let src = ap.ptr.add(i * ap.rs);
                for k in 0..kc {
                    *out.get_unchecked_mut(k * MR + i) = *src.add(k * ap.cs);
                }
            }
        } else {
            for k in 0..kc {
                for i in 0..MR {
                    out[k * MR + i] = if i < rows {
                        *ap.ptr.add(i * ap.rs + k * ap.cs)
                    } else {
                        0.0
                    };
                }
            }
        }
    }
}

/// Packs `B[0..kc, 0..nc]` into panels of `NR` columns: panel `q`, then `k`, then column.
#[inline(never)]
unsafe fn pack_b(kc: usize, nc: usize, b: View, dst: &mut [f32]) {
    let panels = nc.div_ceil(NR);
    for q in 0..panels {
        let out = &mut dst[q * NR * kc..(q + 1) * NR * kc];
        let cols = (nc - q * NR).min(NR);
        let bp = b.at(0, q * NR);
        if cols == NR && bp.cs == 1 {
            for k in 0..kc {
                let src = bp.ptr.add(k * bp.rs);
                for j in 0..NR {
                    *out.get_unchecked_mut(k * NR + j) = *src.add(j);
                }
            }
        } else if cols == NR {
            for j in 0..NR {
                let src = bp.ptr.add(j * bp.cs);
                for k in 0..kc {
                    *out.get_unchecked_mut(k * NR + j) = *src.add(k * bp.rs);
                }
            }
        } else {
            for k in 0..kc {
                for j in 0..NR {
                    out[k * NR + j] = if j < cols {
                        *bp.ptr.add(k * bp.rs + j * bp.cs)
                    } else {
                        0.0
                    };
                }
            }
        }
    }
}

/// The register micro-kernel: one FMA chain per output element over `kc` packed products.
#[inline(always)]
unsafe fn ukernel(kc: usize, a: *const f32, b: *const f32) -> [[f32; NR]; MR] {
    let mut acc = [[0.0f32; NR]; MR];
    for k in 0..kc {
        let bv = *(b.add(k * NR) as *const [f32; NR]);
        let av = *(a.add(k * MR) as *const [f32; MR]);
        for i in 0..MR {
            for j in 0..NR {
                acc[i][j] = av[i].mul_add(bv[j], acc[i][j]);
            }
        }
    }
    acc
}

/// Adds a micro-tile to `c` (`mr × nr` valid entries), starting from `c0` per [`Init`] on the
/// first K block.
#[inline(always)]
unsafe fn store(
    acc: &[[f32; NR]; MR],
    mr: usize,
    nr: usize,
    c: ViewMut,
    init: Init,
    col0: usize,
    first: bool,
) {
    if mr == MR && nr == NR && c.cs == 1 {
        for (i, row) in acc.iter().enumerate() {
            let p = c.ptr.add(i * c.rs);
            let dst = &mut *(p as *mut [f32; NR]);
            match (first, init) {
                (true, Init::Zero) => {
                    for j in 0..NR {
                        dst[j] = 0.0 + row[j];
                    }
                }
                (true, Init::Bias(b)) => {
                    let bv = &*(b.add(col0) as *const [f32; NR]);
                    for j in 0..NR {
                        dst[j] = bv[j] + row[j];
                    }
                }
                _ => {
                    for j in 0..NR {
                        dst[j] += row[j];
                    }
                }
            }
        }
        return;
    }
    for (i, row) in acc.iter().enumerate().take(mr) {
        for (j, &s) in row.iter().enumerate().take(nr) {
            let p = c.ptr.add(i * c.rs + j * c.cs);
            let c0 = match (first, init) {
                (true, Init::Zero) => 0.0,
                (true, Init::Bias(b)) => *b.add(col0 + j),
                _ => *p,
            };
            *p = c0 + s;
        }
    }
}

/// `C[m × n] = c0 + A[m × k] · B[k × n]` in the fixed order described in the module docs.
///
/// # Safety
/// The views must cover the given shapes; `c` must not alias `a` or `b`; no other thread may
/// touch the `m × n` region of `c` during the call.
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn gemm(
    m: usize,
    n: usize,
    k: usize,
    a: View,
    b: View,
    c: ViewMut,
    init: Init,
    s: &mut Scratch,
) {
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        for i in 0..m {
            for j in 0..n {
                let p = c.ptr.add(i * c.rs + j * c.cs);
                *p = match init {
                    Init::Zero => 0.0,
                    Init::Accumulate => *p,
                    Init::Bias(b) => *b.add(j),
                };
            }
        }
        return;
    }
    let kc_max = k.min(KC);
    let need_a = MC.min(m).div_ceil(MR) * MR * kc_max;
    let need_b = NC.min(n).div_ceil(NR) * NR * kc_max;
    if s.a.len() < need_a {
        s.a.resize(need_a, 0.0);
    }
    if s.b.len() < need_b {
        s.b.resize(need_b, 0.0);
    }
    let mut jc = 0;
    while jc < n {
        let nc = NC.min(n - jc);
        let mut pc = 0;
        while pc < k {
            let kc = KC.min(k - pc);
            let first = pc == 0;
            pack_b(kc, nc, b.at(pc, jc), &mut s.b);
            let mut ic = 0;
            while ic < m {
                let mc = MC.min(m - ic);
                pack_a(mc, kc, a.at(ic, pc), &mut s.a);
                let mut jr = 0;
                while jr < nc {
                    let nr = NR.min(nc - jr);
                    let bp = s.b.as_ptr().add(jr * kc);
                    let mut ir = 0;
                    while ir < mc {
                        let mr = MR.min(mc - ir);
                        let acc = ukernel(kc, s.a.as_ptr().add(ir * kc), bp);
                        store(&acc, mr, nr, c.at(ic + ir, jc + jr), init, jc + jr, first);
                        ir += MR;
                    }
                    jr += NR;
                }
                ic += MC;
            }
            pc += KC;
        }
        jc += NC;
    }
}

/// Column sums accumulated into `out`: `out[j] += s_block[j]` for each block of [`KC`] rows in
/// order, `s_block[j] = ((0 + x[r0][j]) + x[r0+1][j]) + …` (the same blocking as [`gemm`]).
///
/// # Safety
/// `x` covers `rows × n`; `out` points to `n` writable values not touched by other threads.
pub(crate) unsafe fn colsum_acc(rows: usize, n: usize, x: View, out: *mut f32) {
    const W: usize = 64;
    let mut j0 = 0;
    while j0 < n {
        let w = W.min(n - j0);
        let mut p = 0;
        while p < rows {
            let kc = KC.min(rows - p);
            let mut s = [0.0f32; W];
            for r in p..p + kc {
                let src = x.ptr.add(r * x.rs + j0 * x.cs);
                if x.cs == 1 && w == W {
                    let v = &*(src as *const [f32; W]);
                    for j in 0..W {
                        s[j] += v[j];
                    }
                } else {
                    for (j, sj) in s.iter_mut().enumerate().take(w) {
                        *sj += *src.add(j * x.cs);
                    }
                }
            }
            for (j, sj) in s.iter().enumerate().take(w) {
                *out.add(j0 + j) += *sj;
            }
            p += KC;
        }
        j0 += W;
    }
}

const LOG2E: f32 = std::f32::consts::LOG2_E;
const LN2_HI: f32 = 0.693_145_75; // ln 2 rounded to 16 significant bits (exact products with n)
const LN2_LO: f32 = 1.428_606_8e-6; // ln 2 − LN2_HI
const ROUND_MAGIC: f32 = 12_582_912.0; // 1.5 · 2^23: (t + M) − M rounds t to the nearest integer

/// `exp(x) − 1` for `x ≤ 0` (and NaN), in fixed f32 operations (no table, no branch), so the
/// compiler vectorises it and every CPU gives the same bits. Maximum error ≈ 2 ulp (tested
/// against `libm::expm1`). Inputs below −20 give the value at −20 (which rounds to −1).
#[inline(always)]
pub fn expm1_nonpos(x: f32) -> f32 {
    let x = if x < -20.0 { -20.0 } else { x };
    let nf = (x * LOG2E + ROUND_MAGIC) - ROUND_MAGIC;
    let r = nf.mul_add(-LN2_HI, x);
    let r = nf.mul_add(-LN2_LO, r);
    // expm1(r) on |r| ≤ ln2/2: Taylor to r^8.
    let q = (1.0 / 40320.0f32).mul_add(r, 1.0 / 5040.0);
    let q = q.mul_add(r, 1.0 / 720.0);
    let q = q.mul_add(r, 1.0 / 120.0);
    let q = q.mul_add(r, 1.0 / 24.0);
    let q = q.mul_add(r, 1.0 / 6.0);
    let q = q.mul_add(r, 0.5);
    let p = (r * r).mul_add(q, r);
    let n = nf as i32;
    let two_n = f32::from_bits(((n + 127) as u32) << 23);
    two_n.mul_add(p, two_n - 1.0)
}

/// ELU with α = 1, in place: `x > 0 ? x : expm1(x)`.
pub fn elu_inplace(xs: &mut [f32]) {
    let mut chunks = xs.chunks_exact_mut(8);
    for c in &mut chunks {
        let c: &mut [f32; 8] = c.try_into().unwrap();
        for x in c.iter_mut() {
            let z = *x;
            let zn = if z > 0.0 { 0.0 } else { z };
            let e = expm1_nonpos(zn);
            *x = if z > 0.0 { z } else { e };
        }
    }
    for x in chunks.into_remainder() {
        let z = *x;
        *x = if z > 0.0 { z } else { expm1_nonpos(z) };
    }
}

/// ELU backward from the ELU *output* `a`: `g *= (a > 0 ? 1 : a + 1)` (for α = 1,
/// `a > 0 ⇔ z > 0` and `d/dz expm1(z) = a + 1`).
pub fn elu_backward_inplace(g: &mut [f32], a: &[f32]) {
    for (g, &a) in g.iter_mut().zip(a) {
        let d = if a > 0.0 { 1.0 } else { a + 1.0 };
        *g *= d;
    }
}
