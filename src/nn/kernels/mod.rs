//! Fixed-order matrix-product and activation kernels.
//!
//! Every output element of `gemm` is computed by the same sequence of IEEE operations,
//! whatever the tiling, the thread split or the SIMD width:
//!
//! `c = c0; for each K block [p, p + KC) in order: c = c + s_block`, where
//! `s_block = fma(a[k_last], b[k_last], … fma(a[p+1], b[p+1], fma(a[p], b[p], 0.0)))` is one
//! fused-multiply-add chain over the block in increasing `k`, and `c0` is 0, the existing value
//! of `c`, or a bias (see `Init`). Block boundaries are at multiples of [`KC`] of the `k`
//! index of the call. Lanes of a vector hold *different* output elements, never partial sums of
//! one element, so the lane width the compiler picks (8 on AVX2, 16 on AVX-512) cannot change a
//! bit. Padding is only ever added in the M and N directions (never in K).
//!
//! # Why our own kernels (and not faer, gemm, matrixmultiply or nalgebra)
//!
//! We measured candidate crates on this machine: every BLAS-like crate's result bytes change
//! between SSE-only and AVX-512 CPUs, and gemm 0.19's also follow the detected cache sizes, so
//! golden CSVs made on one machine would not match on another. Ours (`nn::kernels`) computes every
//! output as one FMA chain per fixed block of 256 products, blocks added in order, threads
//! splitting output rows or features, or whole K blocks whose sums are added in block order
//! (`Mlp::backward`), lanes holding different outputs. Register tiles are
//! 6 × 16 (AVX2) or 12 × 32 (AVX-512) written with intrinsics; operands already laid out for the
//! tile are read in place; bias and ELU are applied in registers as a tile is stored (the vector
//! ELU repeats the scalar one's operations, bit-identical, tested). The bytes do not depend on the
//! thread count, the chunking, the tile or the vector width: `tests/it/nn.rs` checks 1–4 threads × 5
//! chunk sizes against a pinned digest, a unit test runs the AVX-512 tile beside the AVX2 one on
//! every layout, and the v4 build reproduces all `ci` goldens and the `quick` goldens byte for
//! byte. faer stays in `Cargo.toml` only as the benchmark's reference. Multi-thread passes use a
//! small persistent worker pool (`nn::par`): spawning threads per call cost more than a batch-512
//! pass.
//!
//! `.cargo/config.toml` builds for x86-64-v3 (AVX2, FMA, BMI2): the binary runs on any such CPU. On
//! a CPU with AVX-512 an AVX-512 build is ≈1.4× faster in the network passes and gives the same
//! bytes (the tile is chosen at compile time; nothing dispatches at run time):
//!
//! `.ci/run` builds exactly this on a CPU with AVX-512 and runs `verify --profile ci` with it, so
//! CI checks both vector widths against the same goldens. The kernels use FMA instructions; a build
//! without FMA would fall back to `f32::mul_add` in software (correct, ~100× slower). The only
//! runtime CPU detection is in `bench nn`'s peak measurement, in one unit test that needs both
//! tiles and in `.ci/run`'s choice to run the v4 check; none produces a number any output depends
//! on.

#![allow(clippy::needless_range_loop)] // index loops over fixed-size arrays are the kernel

/// A register micro-tile: `MR × NR` outputs, one FMA chain each over the `kc` products of
/// [`Operands`], then `c = c0 + chain` into [`Dest`].
pub(crate) trait Tile {
    /// Rows of the tile.
    const MR: usize;
    /// Columns of the tile.
    const NR: usize;
    /// Computes and stores one tile.
    ///
    /// # Safety
    /// `o` and `d` must describe valid memory (see [`gemm`]).
    unsafe fn run(o: Operands, d: Dest);
}

/// One micro-tile's operands: `a[i·a_rs + k·a_cs]` (`i < MR`) and `b[k·b_rs + j]` (`j < NR`)
/// for `k < kc`. Packed panels have `a_rs = 1, a_cs = MR` and `b_rs = NR`.
#[derive(Clone, Copy)]
pub(crate) struct Operands {
    kc: usize,
    a: *const f32,
    a_rs: usize,
    a_cs: usize,
    b: *const f32,
    b_rs: usize,
}

/// Where a micro-tile goes: `mr × nr` valid entries of `c`, starting from `c0` per [`Init`]
/// on the first K block (`first`), else accumulating.
#[derive(Clone, Copy)]
pub(crate) struct Dest {
    c: ViewMut,
    mr: usize,
    nr: usize,
    init: Init,
    col0: usize,
    first: bool,
    /// Apply ELU to the result (set only on the last K block).
    elu: bool,
}

/// Scalar store of a spilled micro-tile (row `i` at `acc + i·row_len`; partial tiles and
/// strided outputs).
#[inline(never)]
unsafe fn store_scalar(acc: *const f32, row_len: usize, d: Dest) {
    for i in 0..d.mr {
        for j in 0..d.nr {
            let s = *acc.add(i * row_len + j);
            let p = d.c.ptr.add(i * d.c.rs + j * d.c.cs);
            let c0 = match (d.first, d.init) {
                (true, Init::Zero) => 0.0,
                (true, Init::Bias(b)) => *b.add(d.col0 + j),
                _ => *p,
            };
            let v = c0 + s;
            *p = if d.elu { elu1(v) } else { v };
        }
    }
}

/// ELU (α = 1) of one value, the operations of [`elu_inplace`].
#[inline(always)]
fn elu1(z: f32) -> f32 {
    let zn = if z > 0.0 { 0.0 } else { z };
    let e = expm1_nonpos(zn);
    if z > 0.0 {
        z
    } else {
        e
    }
}

/// The vector operations the tiles need, for one register width.
pub(crate) trait Lanes: Copy {
    /// f32 lanes per register.
    const N: usize;
    unsafe fn zero() -> Self;
    unsafe fn splat(x: f32) -> Self;
    unsafe fn load(p: *const f32) -> Self;
    unsafe fn store(p: *mut f32, v: Self);
    unsafe fn add(a: Self, b: Self) -> Self;
    unsafe fn sub(a: Self, b: Self) -> Self;
    unsafe fn mul(a: Self, b: Self) -> Self;
    /// `a·b + c`, one rounding.
    unsafe fn fma(a: Self, b: Self, c: Self) -> Self;
    /// x86 `max`: `a > b ? a : b`, so `b` when either is NaN.
    unsafe fn max(a: Self, b: Self) -> Self;
    /// `from_bits((bits(t) + k) << 23)` per lane (wrapping).
    unsafe fn exp2_bits(t: Self, k: u32) -> Self;
    /// `z > 0 ? z : e` per lane (`e` for NaN `z`).
    unsafe fn select_pos(z: Self, e: Self) -> Self;
}

/// Implements [`Lanes`] for one register type from its intrinsics; the last argument is the
/// body of `select_pos` over `(z, e)`.
macro_rules! lanes_impl {
    ($ty:ident, $n:literal, $zero:ident, $set1:ident, $load:ident, $store:ident, $add:ident,
     $sub:ident, $mul:ident, $fma:ident, $max:ident, $cast_i:ident, $cast_f:ident,
     $add_i:ident, $set1_i:ident, $sll:ident, |$z:ident, $e:ident| $select:block) => {
        impl Lanes for std::arch::x86_64::$ty {
            const N: usize = $n;
            #[inline(always)]
            unsafe fn zero() -> Self {
                std::arch::x86_64::$zero()
            }
            #[inline(always)]
            unsafe fn splat(x: f32) -> Self {
                std::arch::x86_64::$set1(x)
            }
            #[inline(always)]
            unsafe fn load(p: *const f32) -> Self {
                std::arch::x86_64::$load(p)
            }
            #[inline(always)]
            unsafe fn store(p: *mut f32, v: Self) {
                std::arch::x86_64::$store(p, v)
            }
            #[inline(always)]
            unsafe fn add(a: Self, b: Self) -> Self {
                std::arch::x86_64::$add(a, b)
            }
            #[inline(always)]
            unsafe fn sub(a: Self, b: Self) -> Self {
                std::arch::x86_64::$sub(a, b)
            }
            #[inline(always)]
            unsafe fn mul(a: Self, b: Self) -> Self {
                std::arch::x86_64::$mul(a, b)
            }
            #[inline(always)]
            unsafe fn fma(a: Self, b: Self, c: Self) -> Self {
                std::arch::x86_64::$fma(a, b, c)
            }
            #[inline(always)]
            unsafe fn max(a: Self, b: Self) -> Self {
                std::arch::x86_64::$max(a, b)
            }
            #[inline(always)]
            unsafe fn exp2_bits(t: Self, k: u32) -> Self {
                use std::arch::x86_64::*;
                $cast_f($sll::<23>($add_i($cast_i(t), $set1_i(k as i32))))
            }
            #[inline(always)]
            unsafe fn select_pos($z: Self, $e: Self) -> Self {
                use std::arch::x86_64::*;
                $select
            }
        }
    };
}

#[cfg(all(target_arch = "x86_64", target_feature = "fma"))]
lanes_impl!(
    __m256,
    8,
    _mm256_setzero_ps,
    _mm256_set1_ps,
    _mm256_loadu_ps,
    _mm256_storeu_ps,
    _mm256_add_ps,
    _mm256_sub_ps,
    _mm256_mul_ps,
    _mm256_fmadd_ps,
    _mm256_max_ps,
    _mm256_castps_si256,
    _mm256_castsi256_ps,
    _mm256_add_epi32,
    _mm256_set1_epi32,
    _mm256_slli_epi32,
    |z, e| {
        let m = _mm256_cmp_ps::<_CMP_GT_OQ>(z, _mm256_setzero_ps());
        _mm256_blendv_ps(e, z, m)
    }
);

#[cfg(target_arch = "x86_64")]
lanes_impl!(
    __m512,
    16,
    _mm512_setzero_ps,
    _mm512_set1_ps,
    _mm512_loadu_ps,
    _mm512_storeu_ps,
    _mm512_add_ps,
    _mm512_sub_ps,
    _mm512_mul_ps,
    _mm512_fmadd_ps,
    _mm512_max_ps,
    _mm512_castps_si512,
    _mm512_castsi512_ps,
    _mm512_add_epi32,
    _mm512_set1_epi32,
    _mm512_slli_epi32,
    |z, e| {
        let m = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(z, _mm512_setzero_ps());
        _mm512_mask_blend_ps(m, e, z)
    }
);

/// ELU of a vector: exactly the operations of [`expm1_nonpos`] and [`elu_inplace`] per lane
/// (the clamp at −20 as `max(−20, z)`, which keeps NaN), so the same bits.
#[inline(always)]
unsafe fn elu_v<V: Lanes>(z: V) -> V {
    let x = V::max(V::splat(-20.0), z);
    let t = V::add(V::mul(x, V::splat(LOG2E)), V::splat(ROUND_MAGIC));
    let nf = V::sub(t, V::splat(ROUND_MAGIC));
    let r = V::fma(nf, V::splat(-LN2_HI), x);
    let r = V::fma(nf, V::splat(-LN2_LO), r);
    let q = V::fma(V::splat(1.0 / 40320.0), r, V::splat(1.0 / 5040.0));
    let q = V::fma(q, r, V::splat(1.0 / 720.0));
    let q = V::fma(q, r, V::splat(1.0 / 120.0));
    let q = V::fma(q, r, V::splat(1.0 / 24.0));
    let q = V::fma(q, r, V::splat(1.0 / 6.0));
    let q = V::fma(q, r, V::splat(0.5));
    let p = V::fma(V::mul(r, r), q, r);
    let two_n = V::exp2_bits(t, 127u32.wrapping_sub(ROUND_MAGIC.to_bits()));
    let e = V::fma(two_n, p, V::sub(two_n, V::splat(1.0)));
    V::select_pos(z, e)
}

/// A SIMD register tile: `R` rows × two vectors of `V`'s lanes, `2R` accumulators.
pub(crate) struct SimdTile<V, const R: usize>(std::marker::PhantomData<V>);

impl<V: Lanes, const R: usize> Tile for SimdTile<V, R> {
    const MR: usize = R;
    const NR: usize = 2 * V::N;
    #[inline(always)]
    unsafe fn run(o: Operands, d: Dest) {
        let n = V::N;
        let mut acc = [[V::zero(); 2]; R];
        // Rows in groups of 6 from one moving base each, at loop-invariant offsets: every
        // address is `base + offset` (stepping one pointer row by row made a dependent chain
        // of R additions per k).
        let rs = o.a_rs;
        let off = std::hint::black_box([0, rs, 2 * rs, 3 * rs, 4 * rs, 5 * rs]);
        let mut base = [o.a, o.a.wrapping_add(6 * rs)]; // the second group only when R > 6
        let mut bp = o.b;
        for _ in 0..o.kc {
            let b0 = V::load(bp);
            let b1 = V::load(bp.add(n));
            for (i, row) in acc.iter_mut().enumerate() {
                let av = V::splat(*base[i / 6].add(off[i % 6]));
                row[0] = V::fma(av, b0, row[0]);
                row[1] = V::fma(av, b1, row[1]);
            }
            base[0] = base[0].add(o.a_cs);
            if R > 6 {
                base[1] = base[1].wrapping_add(o.a_cs);
            }
            bp = bp.add(o.b_rs);
        }
        // One move of all accumulators to memory; indexing only the copy keeps the loop's
        // accumulators in registers (indexing `acc` itself made LLVM store every FMA result
        // to the stack).
        let tile: [[V; 2]; R] = acc;
        let tp = tile.as_ptr() as *const f32;
        if d.mr == R && d.nr == 2 * n && d.c.cs == 1 {
            for i in 0..R {
                let p = d.c.ptr.add(i * d.c.rs);
                for h in 0..2 {
                    let s = V::load(tp.add(2 * n * i + n * h));
                    let c0 = match (d.first, d.init) {
                        (true, Init::Zero) => V::zero(),
                        (true, Init::Bias(b)) => V::load(b.add(d.col0 + n * h)),
                        _ => V::load(p.add(n * h)),
                    };
                    let v = V::add(c0, s);
                    V::store(p.add(n * h), if d.elu { elu_v(v) } else { v });
                }
            }
        } else {
            store_scalar(tp, 2 * n, d);
        }
    }
}

/// 6 × 16 outputs in 12 AVX2 registers (the x86-64-v3 build's tile).
#[cfg(all(target_arch = "x86_64", target_feature = "fma"))]
#[cfg_attr(target_feature = "avx512f", allow(dead_code))]
pub(crate) type Avx2Tile = SimdTile<std::arch::x86_64::__m256, 6>;
/// 12 × 32 outputs in 24 AVX-512 registers (the tile of a build with `avx512f` enabled;
/// elsewhere usable only inside [`gemm_avx512`]).
#[cfg(target_arch = "x86_64")]
#[cfg_attr(not(any(test, target_feature = "avx512f")), allow(dead_code))]
pub(crate) type Avx512Tile = SimdTile<std::arch::x86_64::__m512, 12>;

/// Portable tile for builds without FMA: the same operations through `f32::mul_add`.
#[cfg(not(all(target_arch = "x86_64", target_feature = "fma")))]
pub(crate) struct PortableTile;
#[cfg(not(all(target_arch = "x86_64", target_feature = "fma")))]
impl Tile for PortableTile {
    const MR: usize = 6;
    const NR: usize = 16;
    #[inline(always)]
    unsafe fn run(o: Operands, d: Dest) {
        let mut acc = [[0.0f32; 16]; 6];
        for k in 0..o.kc {
            for (i, row) in acc.iter_mut().enumerate() {
                let av = *o.a.add(k * o.a_cs + i * o.a_rs);
                for (j, c) in row.iter_mut().enumerate() {
                    *c = av.mul_add(*o.b.add(k * o.b_rs + j), *c);
                }
            }
        }
        store_scalar(acc.as_ptr() as *const f32, 16, d);
    }
}

/// The tile this build uses, chosen at compile time (never at run time): AVX-512 when the
/// build enables `avx512f` (`-C target-cpu=x86-64-v4`), else AVX2.
#[cfg(all(target_arch = "x86_64", target_feature = "avx512f"))]
pub(crate) type NativeTile = Avx512Tile;
/// The tile this build uses, chosen at compile time (never at run time): AVX-512 when the
/// build enables `avx512f` (`-C target-cpu=x86-64-v4`), else AVX2.
#[cfg(all(
    target_arch = "x86_64",
    target_feature = "fma",
    not(target_feature = "avx512f")
))]
pub(crate) type NativeTile = Avx2Tile;
/// The tile this build uses (no FMA hardware assumed).
#[cfg(not(all(target_arch = "x86_64", target_feature = "fma")))]
pub(crate) type NativeTile = PortableTile;

/// Rows of this build's register micro-tile (6 with AVX2, 12 with AVX-512 enabled).
pub const MR: usize = NativeTile::MR;
/// Columns of this build's register micro-tile (16 with AVX2, 32 with AVX-512 enabled).
pub const NR: usize = NativeTile::NR;
/// Reduction block: one FMA chain per block of `KC` products, blocks added in order.
pub const KC: usize = 256;
/// Rows of A per block (a multiple of every tile's `MR`).
pub const MC: usize = 96;
/// Columns of B per block (a multiple of every tile's `NR`).
pub const NC: usize = 512;
/// Largest other dimension for which a column-major A or row-major B is read in place rather
/// than packed: in-place panels stream through more cache lines, which pays only when they
/// are reused little.
pub const DIRECT_MAX: usize = 48;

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
    /// The transposed matrix (the same memory).
    #[inline]
    pub(crate) fn t(self) -> View {
        View {
            ptr: self.ptr,
            rs: self.cs,
            cs: self.rs,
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
    /// The transposed matrix (the same memory).
    #[inline]
    pub(crate) fn t(self) -> ViewMut {
        ViewMut {
            ptr: self.ptr,
            rs: self.cs,
            cs: self.rs,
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
    /// While set, the B operand of the calls is constant memory (a layer's weights during a
    /// pass): its packed panels are kept in `packed_b` and reused by later calls with the same
    /// operand. Packing is a copy, so this never changes a number.
    pub(crate) b_is_constant: bool,
    /// Packed B panels by (source address, strides, K block, columns, panel width); `None`:
    /// forgotten, its buffer kept for reuse.
    packed_b: Vec<(Option<PackKey>, Vec<f32>)>,
}

/// What determines a packed B block's content, given constant memory.
#[derive(Clone, Copy, PartialEq, Eq)]
struct PackKey {
    ptr: usize,
    rs: usize,
    cs: usize,
    kc: usize,
    nc: usize,
    nr: usize,
}

impl Scratch {
    /// Forgets every kept packed B block (call when the memory they came from may change,
    /// e.g. at the start of each pass over updated weights).
    pub(crate) fn forget_packed(&mut self) {
        for e in &mut self.packed_b {
            e.0 = None;
        }
    }
}

/// Packs `A[0..mc, 0..kc]` into panels of `mr_t` rows: panel `p`, then `k`, then row in panel
/// (the B packing of Aᵀ).
#[inline(never)]
unsafe fn pack_a<T: Tile>(mc: usize, kc: usize, a: View, dst: &mut [f32]) {
    pack_panels(T::MR, kc, mc, a.t(), dst);
}

/// Packs `B[0..kc, 0..nc]` into panels of `nr_t` columns: panel `q`, then `k`, then column.
#[inline(never)]
unsafe fn pack_b<T: Tile>(kc: usize, nc: usize, b: View, dst: &mut [f32]) {
    pack_panels(T::NR, kc, nc, b, dst);
}

/// Packs `B[0..kc, 0..nc]` into panels of `w` columns (`dst[q·w·kc + k·w + j] = B[k][q·w + j]`),
/// zero-padding the last panel.
#[inline(always)]
unsafe fn pack_panels(w: usize, kc: usize, nc: usize, b: View, dst: &mut [f32]) {
    let panels = nc.div_ceil(w);
    assert!(dst.len() >= panels * w * kc);
    // Row-major B: the full panels row by row, so the source is read in address order (a
    // block spanning whole rows is one contiguous run), which the hardware prefetcher follows;
    // panel by panel it was read at a stride of one row, one cache line a row, mostly from DRAM
    // (activations of a large batch).
    let full = if b.cs == 1 { nc / w } else { 0 };
    for k in 0..kc {
        let src = b.ptr.add(k * b.rs);
        for q in 0..full {
            let out = dst.as_mut_ptr().add(q * w * kc + k * w);
            std::ptr::copy_nonoverlapping(src.add(q * w), out, w);
        }
    }
    for q in full..panels {
        let out = &mut dst[q * w * kc..(q + 1) * w * kc];
        let cols = (nc - q * w).min(w);
        let bp = b.at(0, q * w);
        if cols == w {
            for j in 0..w {
                let src = bp.ptr.add(j * bp.cs);
                for k in 0..kc {
                    *out.get_unchecked_mut(k * w + j) = *src.add(k * bp.rs);
                }
            }
        } else {
            for k in 0..kc {
                for j in 0..w {
                    out[k * w + j] = if j < cols {
                        *bp.ptr.add(k * bp.rs + j * bp.cs)
                    } else {
                        0.0
                    };
                }
            }
        }
    }
}

/// `C[m × n] = c0 + A[m × k] · B[k × n]` in the fixed order described in the module docs,
/// with this build's [`NativeTile`].
///
/// Row-major A is read in place; column-major A and row-major B are read in place when the
/// other dimension is at most [`DIRECT_MAX`]; everything else, and partial edge panels, is
/// packed first. None of this changes a bit.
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
    gemm_with::<NativeTile>(m, n, k, a, b, c, init, false, s)
}

/// [`gemm`] followed by ELU (α = 1, [`elu_inplace`]'s operations) on every output, applied
/// in registers as the last K block is stored.
///
/// # Safety
/// As [`gemm`].
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn gemm_elu(
    m: usize,
    n: usize,
    k: usize,
    a: View,
    b: View,
    c: ViewMut,
    init: Init,
    s: &mut Scratch,
) {
    gemm_with::<NativeTile>(m, n, k, a, b, c, init, true, s)
}

/// [`gemm`] with the AVX-512 tile, for the test that checks it gives the same bytes as this
/// build's tile (on CPUs that have AVX-512; the caller checks).
///
/// # Safety
/// As [`gemm`]; the CPU must support AVX-512F.
#[cfg(target_arch = "x86_64")]
#[cfg_attr(not(test), allow(dead_code))]
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx512f,avx2,fma")]
pub(crate) unsafe fn gemm_avx512(
    m: usize,
    n: usize,
    k: usize,
    a: View,
    b: View,
    c: ViewMut,
    init: Init,
    elu: bool,
    s: &mut Scratch,
) {
    gemm_with::<Avx512Tile>(m, n, k, a, b, c, init, elu, s)
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn gemm_with<T: Tile>(
    m: usize,
    n: usize,
    k: usize,
    a: View,
    b: View,
    c: ViewMut,
    init: Init,
    elu: bool,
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
                if elu {
                    *p = elu1(*p);
                }
            }
        }
        return;
    }
    let (mr_t, nr_t) = (T::MR, T::NR);
    let a_direct = a.cs == 1 || (a.rs == 1 && n <= DIRECT_MAX);
    let b_direct = b.cs == 1 && m <= DIRECT_MAX;
    let kc_max = k.min(KC);
    let need_a = MC.min(m).div_ceil(mr_t) * mr_t * kc_max;
    let need_b = NC.min(n).div_ceil(nr_t) * nr_t * kc_max;
    if s.a.len() < need_a {
        s.a.resize(need_a, 0.0);
    }
    if s.b.len() < need_b {
        s.b.resize(need_b, 0.0);
    }
    let mut jc = 0;
    while jc < n {
        let nc = NC.min(n - jc);
        // Full panels of B read in place; the rest (all of it unless direct) is packed.
        let nc_direct = if b_direct { nc / nr_t * nr_t } else { 0 };
        let mut pc = 0;
        while pc < k {
            let kc = KC.min(k - pc);
            let first = pc == 0;
            let last_elu = elu && pc + kc == k;
            // The packed panels of this block: packed now, or kept from an earlier call.
            let mut bbuf = s.b.as_ptr();
            if nc_direct < nc {
                let src = b.at(pc, jc + nc_direct);
                if s.b_is_constant {
                    let key = PackKey {
                        ptr: src.ptr as usize,
                        rs: src.rs,
                        cs: src.cs,
                        kc,
                        nc: nc - nc_direct,
                        nr: nr_t,
                    };
                    let at = match s.packed_b.iter().position(|(k, _)| *k == Some(key)) {
                        Some(at) => at,
                        None => {
                            let at = match s.packed_b.iter().position(|(k, _)| k.is_none()) {
                                Some(at) => at,
                                None => {
                                    s.packed_b.push((None, Vec::new()));
                                    s.packed_b.len() - 1
                                }
                            };
                            let need = (nc - nc_direct).div_ceil(nr_t) * nr_t * kc;
                            let buf = &mut s.packed_b[at].1;
                            if buf.len() < need {
                                buf.resize(need, 0.0);
                            }
                            pack_b::<T>(kc, nc - nc_direct, src, buf);
                            s.packed_b[at].0 = Some(key);
                            at
                        }
                    };
                    bbuf = s.packed_b[at].1.as_ptr();
                } else {
                    pack_b::<T>(kc, nc - nc_direct, src, &mut s.b);
                }
            }
            let mut ic = 0;
            while ic < m {
                let mc = MC.min(m - ic);
                let mc_direct = if a_direct { mc / mr_t * mr_t } else { 0 };
                if mc_direct < mc {
                    pack_a::<T>(mc - mc_direct, kc, a.at(ic + mc_direct, pc), &mut s.a);
                }
                let mut jr = 0;
                while jr < nc {
                    let nr = nr_t.min(nc - jr);
                    let (bp, b_rs) = if jr < nc_direct {
                        (b.at(pc, jc + jr).ptr, b.rs)
                    } else {
                        (bbuf.add((jr - nc_direct) * kc), nr_t)
                    };
                    let mut ir = 0;
                    while ir < mc {
                        let (ap, a_rs, a_cs) = if ir < mc_direct {
                            (a.at(ic + ir, pc).ptr, a.rs, a.cs)
                        } else {
                            (s.a.as_ptr().add((ir - mc_direct) * kc), 1, mr_t)
                        };
                        T::run(
                            Operands {
                                kc,
                                a: ap,
                                a_rs,
                                a_cs,
                                b: bp,
                                b_rs,
                            },
                            Dest {
                                c: c.at(ic + ir, jc + jr),
                                mr: mr_t.min(mc - ir),
                                nr,
                                init,
                                col0: jc + jr,
                                first,
                                elu: last_elu,
                            },
                        );
                        ir += mr_t;
                    }
                    jr += nr_t;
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

pub(crate) const LOG2E: f32 = std::f32::consts::LOG2_E;
pub(crate) const LN2_HI: f32 = 0.693_145_75; // ln 2 rounded to 16 significant bits (exact products with n)
pub(crate) const LN2_LO: f32 = 1.428_606_8e-6; // ln 2 − LN2_HI
pub(crate) const ROUND_MAGIC: f32 = 12_582_912.0; // 1.5 · 2^23: (t + M) − M rounds t to the nearest integer

/// `exp(x) − 1` for `x ≤ 0` (and NaN), in fixed f32 operations (no table, no branch), so the
/// compiler vectorises it and every CPU gives the same bits. Maximum error ≈ 2 ulp (tested
/// against `libm::expm1`). Inputs below −20 give the value at −20 (which rounds to −1).
#[inline(always)]
pub fn expm1_nonpos(x: f32) -> f32 {
    let x = if x < -20.0 { -20.0 } else { x };
    // t = n + 1.5·2^23 exactly, so its low mantissa bits hold the integer n (−29 ≤ n ≤ 0).
    let t = x * LOG2E + ROUND_MAGIC;
    let nf = t - ROUND_MAGIC;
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
    // 2^n from n's bits (no float→int conversion, whose NaN/saturation rules cost branches);
    // for NaN input `p` is NaN and so is the result.
    let two_n = f32::from_bits(
        t.to_bits()
            .wrapping_sub(ROUND_MAGIC.to_bits())
            .wrapping_add(127)
            << 23,
    );
    two_n.mul_add(p, two_n - 1.0)
}

/// ELU with α = 1, in place: `x > 0 ? x : expm1(x)` (the operations the tiles' fused ELU
/// repeats).
pub fn elu_inplace(xs: &mut [f32]) {
    for x in xs.iter_mut() {
        *x = elu1(*x);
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

#[cfg(test)]
mod tests;
