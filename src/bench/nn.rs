//! `ductbench bench nn`: forward+backward GFLOP/s of the actor and the critic, beside the
//! machine's FMA peak and the same matrix products through faer 0.24.4 (a fast,
//! runtime-dispatching, not-guaranteed-deterministic library) as a reference.
//!
//! FLOPs per case = 2 · batch · (Σ in·out (forward) + Σ in·out (weight gradients) +
//! Σ over layers after the first of in·out (input gradients)) — perf.md §5.3; biases, ELU and
//! packing are done but not counted. The faer reference does the same whole step: its
//! matmul (`Par::Seq`; for 2 threads the rows, or the weight-gradient output columns, are
//! split over two scoped threads) for the products, and this crate's own element-wise code
//! for bias, ELU, ELU′ and bias gradients;
//! `reference_products_gflops` times faer's products alone.

use crate::base::error::Result;
use crate::base::seed::{stream, Component};
use crate::nn::mlp::{Mlp, Workspace};
use std::time::Instant;

/// One measured case.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Case {
    /// `actor` (20→256→128→4) or `critic` (20→256→128→1).
    pub net: String,
    /// Rows per forward+backward.
    pub batch: usize,
    /// Threads.
    pub threads: usize,
    /// Deterministic engine, GFLOP/s (best of the repetitions).
    pub gflops: f64,
    /// faer's matmul on the same products, plus the same bias/ELU work, GFLOP/s.
    pub reference_gflops: f64,
    /// faer's products alone (no bias, ELU or bias gradients), GFLOP/s.
    pub reference_products_gflops: f64,
    /// `gflops / reference_gflops`.
    pub ratio_to_reference: f64,
    /// `gflops` as a fraction of the FMA peak at the kernels' width for `threads` threads
    /// (the report's `build_peak_gflops` or `build_peak2_gflops`; the target is ≥ 0.8).
    pub fraction_of_peak: f64,
}

/// The whole report.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Report {
    /// Where it ran.
    pub machine: super::machine::Machine,
    /// All cases.
    pub cases: Vec<Case>,
    /// The machine's single-thread FMA peak with its widest vectors, GFLOP/s
    /// ([`measure_machine_peak`]; ≈208 with AVX-512 on this project's machine).
    pub peak_gflops: f64,
    /// The single-thread FMA peak at the kernels' width, GFLOP/s ([`measure_peak`]; the
    /// higher of a measurement before the cases and one after).
    pub build_peak_gflops: f64,
    /// The two-thread FMA peak at the kernels' width, GFLOP/s ([`measure_peak_threads`]; the
    /// higher of one before the cases and one after).
    pub build_peak2_gflops: f64,
    /// Lanes of the kernels' vectors in this build (8 = AVX2, 16 = AVX-512).
    pub peak_lanes: usize,
    /// Every product of the forward+backward at batch 4096, one by one, on one thread.
    pub shapes: Vec<super::shapes::ShapeCase>,
}

/// Networks of the benchmark: `(name, sizes)`.
pub const NETS: [(&str, [usize; 4]); 2] =
    [("actor", [20, 256, 128, 4]), ("critic", [20, 256, 128, 1])];

/// FLOPs of one forward+backward of `sizes` at `batch` (see module docs).
pub fn fwd_bwd_flops(sizes: &[usize], batch: usize) -> f64 {
    let macs: usize = sizes
        .windows(2)
        .enumerate()
        .map(|(l, w)| w[0] * w[1] * if l == 0 { 2 } else { 3 })
        .sum();
    2.0 * batch as f64 * macs as f64
}

/// Lanes of the vectors the deterministic kernels use in this build: 8 (AVX2, the
/// x86-64-v3 baseline) or 16 (a build with `avx512f` enabled).
pub const PEAK_LANES: usize = crate::nn::kernels::NR / 2;

macro_rules! peak_loop {
    ($name:ident, $feat:literal, $set1:ident, $fma:ident, $add:ident, $zero:ident, $store:ident, $lanes:literal, $ty:ty) => {
        #[target_feature(enable = $feat)]
        unsafe fn $name(iters: u64) -> f32 {
            use std::arch::x86_64::*;
            let b = $set1(std::hint::black_box(0.999));
            let c = $set1(std::hint::black_box(0.001));
            let mut a: [$ty; 12] = [$zero(); 12];
            for (i, x) in a.iter_mut().enumerate() {
                *x = $set1(i as f32);
            }
            let [mut a0, mut a1, mut a2, mut a3, mut a4, mut a5, mut a6, mut a7, mut a8, mut a9, mut a10, mut a11] = a;
            for _ in 0..iters {
                a0 = $fma(a0, b, c);
                a1 = $fma(a1, b, c);
                a2 = $fma(a2, b, c);
                a3 = $fma(a3, b, c);
                a4 = $fma(a4, b, c);
                a5 = $fma(a5, b, c);
                a6 = $fma(a6, b, c);
                a7 = $fma(a7, b, c);
                a8 = $fma(a8, b, c);
                a9 = $fma(a9, b, c);
                a10 = $fma(a10, b, c);
                a11 = $fma(a11, b, c);
            }
            let s = [a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11].iter().fold($zero(), |x, &y| $add(x, y));
            let mut o = [0f32; $lanes];
            $store(o.as_mut_ptr(), s);
            o.iter().sum()
        }
    };
}

#[cfg(target_arch = "x86_64")]
peak_loop!(
    peak256,
    "avx2,fma",
    _mm256_set1_ps,
    _mm256_fmadd_ps,
    _mm256_add_ps,
    _mm256_setzero_ps,
    _mm256_storeu_ps,
    8,
    __m256
);
#[cfg(target_arch = "x86_64")]
peak_loop!(
    peak512,
    "avx512f",
    _mm512_set1_ps,
    _mm512_fmadd_ps,
    _mm512_add_ps,
    _mm512_setzero_ps,
    _mm512_storeu_ps,
    16,
    __m512
);

fn time_peak(quick: bool, lanes: u64, f: unsafe fn(u64) -> f32) -> f64 {
    let iters: u64 = if quick { 5_000_000 } else { 50_000_000 };
    (0..3)
        .map(|_| {
            let t = Instant::now();
            // SAFETY: the caller checked the target features `f` needs.
            std::hint::black_box(unsafe { f(iters) });
            (iters * 12 * lanes * 2) as f64 / t.elapsed().as_secs_f64() / 1e9
        })
        .fold(0.0, f64::max)
}

/// Measured single-thread FMA peak at the deterministic kernels' vector width in this build
/// ([`PEAK_LANES`]), GFLOP/s: 12 independent register-only FMA chains, best of three runs.
/// Benchmark only: nothing that produces numbers depends on it.
pub fn measure_peak(quick: bool) -> f64 {
    if PEAK_LANES == 16 {
        time_peak(quick, 16, peak512)
    } else {
        time_peak(quick, 8, peak256)
    }
}

/// The machine's single-thread FMA peak with its widest vectors (AVX-512 when the CPU has it,
/// detected at run time — benchmark only), GFLOP/s.
pub fn measure_machine_peak(quick: bool) -> f64 {
    if std::is_x86_feature_detected!("avx512f") {
        time_peak(quick, 16, peak512)
    } else {
        measure_peak(quick)
    }
}

/// The FMA peak of `threads` threads running the peak loop at once (each its own chain, started
/// together), GFLOP/s summed: the real multi-thread peak (two vCPUs that share a core's FMA
/// units give about the one-thread figure, two whole cores twice it). Best of three.
pub fn measure_peak_threads(quick: bool, threads: usize) -> f64 {
    let threads = threads.max(1);
    if threads == 1 {
        return measure_peak(quick);
    }
    let (lanes, f): (u64, unsafe fn(u64) -> f32) = if PEAK_LANES == 16 {
        (16, peak512)
    } else {
        (8, peak256)
    };
    let iters: u64 = if quick { 5_000_000 } else { 50_000_000 };
    (0..3)
        .map(|_| {
            let start = std::sync::Barrier::new(threads);
            let t = std::thread::scope(|s| {
                let hs: Vec<_> = (0..threads)
                    .map(|_| {
                        s.spawn(|| {
                            start.wait();
                            let t = Instant::now();
                            // SAFETY: the build's kernels need the same target features.
                            std::hint::black_box(unsafe { f(iters) });
                            t.elapsed().as_secs_f64()
                        })
                    })
                    .collect();
                hs.into_iter()
                    .map(|h| h.join().expect("peak thread"))
                    .fold(0.0, f64::max)
            });
            (threads as u64 * iters * 12 * lanes * 2) as f64 / t / 1e9
        })
        .fold(0.0, f64::max)
}

fn min(v: Vec<f64>) -> f64 {
    v.into_iter().fold(f64::INFINITY, f64::min)
}

/// Times `f` (seconds per call): `reps` timed calls after one warm-up; the fastest (the
/// machine is shared: slower calls measure other load, not the kernels).
fn time_it(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    min((0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .collect())
}

/// faer forward+backward products (row-major data): forward `Y_l = X_l·W_lᵀ`, weight
/// gradients `dW_l = dY_lᵀ·X_l`, input gradients `dX_l = dY_l·W_l` (l ≥ 1).
struct FaerCase {
    sizes: Vec<usize>,
    w: Vec<Vec<f32>>,
    b: Vec<Vec<f32>>,
    db: Vec<Vec<f32>>,
    acts: Vec<Vec<f32>>,
    grads: Vec<Vec<f32>>,
    dw: Vec<Vec<f32>>,
}

fn faer_mm(
    dst: &mut [f32],
    m: usize,
    n: usize,
    a: faer::MatRef<'_, f32>,
    b: faer::MatRef<'_, f32>,
) {
    let c = faer::MatMut::from_row_major_slice_mut(dst, m, n);
    faer::linalg::matmul::matmul(c, faer::Accum::Replace, a, b, 1.0f32, faer::Par::Seq);
}

impl FaerCase {
    fn new(sizes: &[usize], batch: usize) -> Self {
        let mut s = stream(1, Component::Test, 0, 99);
        let mut v = |n: usize| (0..n).map(|_| s.range_f32(-1.0, 1.0)).collect::<Vec<f32>>();
        FaerCase {
            sizes: sizes.to_vec(),
            w: sizes.windows(2).map(|w| v(w[0] * w[1])).collect(),
            b: sizes[1..].iter().map(|&n| v(n)).collect(),
            db: sizes[1..].iter().map(|&n| vec![0.0; n]).collect(),
            acts: sizes.iter().map(|&n| v(n * batch)).collect(),
            grads: sizes.iter().map(|&n| v(n * batch)).collect(),
            dw: sizes.windows(2).map(|w| vec![0.0; w[0] * w[1]]).collect(),
        }
    }

    /// One forward+backward; `full` adds bias, ELU, ELU′ and bias gradients (row-split like
    /// the products), else the products alone.
    fn run(&mut self, batch: usize, threads: usize, full: bool) {
        use faer::MatRef;
        let l_count = self.sizes.len() - 1;
        let rows_split = |rows: usize, t: usize| crate::nn::par::split(rows, threads, t, 16);
        for l in 0..l_count {
            let (k, n) = (self.sizes[l], self.sizes[l + 1]);
            let (lo, hi) = self.acts.split_at_mut(l + 1);
            let x = &lo[l];
            let w = &self.w[l];
            let y = &mut hi[0];
            let bias = &self.b[l];
            let hidden = l + 1 < l_count;
            par_rows(y, n, batch, threads, &rows_split, |dst, r0, r1| {
                let a = MatRef::from_row_major_slice(&x[r0 * k..r1 * k], r1 - r0, k);
                let b = MatRef::from_row_major_slice(w, n, k).transpose();
                faer_mm(dst, r1 - r0, n, a, b);
                if full {
                    for row in dst.chunks_exact_mut(n) {
                        for (v, &bj) in row.iter_mut().zip(bias) {
                            *v += bj;
                        }
                    }
                    if hidden {
                        crate::nn::kernels::elu_inplace(dst);
                    }
                }
            });
        }
        for l in (0..l_count).rev() {
            let (k, n) = (self.sizes[l], self.sizes[l + 1]);
            let x = &self.acts[l];
            let (glo, ghi) = self.grads.split_at_mut(l + 1);
            let dy = &ghi[0];
            if full {
                let db = &mut self.db[l];
                par_rows(db, 1, n, threads, &rows_split, |dst, c0, c1| {
                    for row in dy[..batch * n].chunks_exact(n) {
                        for (d, &g) in dst.iter_mut().zip(&row[c0..c1]) {
                            *d += g;
                        }
                    }
                });
            }
            // dW [n × k] = dYᵀ·X: split output columns (k) across threads via a transposed
            // product dWᵀ [k × n] = Xᵀ·dY written into a per-thread row block.
            let dwt = &mut self.dw[l];
            par_rows(dwt, n, k, threads, &rows_split, |dst, c0, c1| {
                let a = MatRef::from_row_major_slice(x, batch, k)
                    .transpose()
                    .subrows(c0, c1 - c0);
                let b = MatRef::from_row_major_slice(dy, batch, n);
                faer_mm(dst, c1 - c0, n, a, b);
            });
            if l > 0 {
                let w = &self.w[l];
                let dx = &mut glo[l];
                par_rows(dx, k, batch, threads, &rows_split, |dst, r0, r1| {
                    let a = MatRef::from_row_major_slice(&dy[r0 * n..r1 * n], r1 - r0, n);
                    let b = MatRef::from_row_major_slice(w, n, k);
                    faer_mm(dst, r1 - r0, k, a, b);
                    if full {
                        crate::nn::kernels::elu_backward_inplace(dst, &x[r0 * k..r1 * k]);
                    }
                });
            }
        }
    }
}

/// Splits the rows of a row-major `[rows × width]` buffer over `threads` scoped threads.
fn par_rows(
    buf: &mut [f32],
    width: usize,
    rows: usize,
    threads: usize,
    split: &(dyn Fn(usize, usize) -> (usize, usize) + Sync),
    f: impl Fn(&mut [f32], usize, usize) + Sync,
) {
    if threads <= 1 {
        f(&mut buf[..rows * width], 0, rows);
        return;
    }
    std::thread::scope(|s| {
        let mut rest = &mut buf[..rows * width];
        let mut handles = Vec::new();
        for t in 0..threads {
            let (r0, r1) = split(rows, t);
            let (mine, tail) = rest.split_at_mut((r1 - r0) * width);
            rest = tail;
            let f = &f;
            if t + 1 == threads {
                f(mine, r0, r1);
            } else {
                handles.push(s.spawn(move || f(mine, r0, r1)));
            }
        }
    });
}

/// Measures every case (`quick`: batches 512 and 4096 only, fewer repetitions).
pub fn measure(quick: bool) -> Report {
    let peak = measure_machine_peak(quick);
    let build_peak = measure_peak(quick);
    let build_peak2 = measure_peak_threads(quick, 2);
    let batches: &[usize] = if quick {
        &[512, 4096]
    } else {
        &[512, 4096, 65536]
    };
    let mut cases = Vec::new();
    for (name, sizes) in NETS {
        let mlp = Mlp::new(&sizes, &mut stream(1, Component::PolicyInit, 0, 0));
        for &batch in batches {
            let reps: usize = if quick {
                3
            } else if batch >= 65536 {
                5
            } else {
                15
            };
            let mut s = stream(1, Component::Test, 1, batch as u64);
            let x: Vec<f32> = (0..batch * sizes[0])
                .map(|_| s.range_f32(-1.0, 1.0))
                .collect();
            let dout: Vec<f32> = (0..batch * sizes[3])
                .map(|_| s.range_f32(-1.0, 1.0))
                .collect();
            let mut ws = Workspace::new();
            let mut grads = mlp.zero_grads();
            let mut fc = FaerCase::new(&sizes, batch);
            let flops = fwd_bwd_flops(&sizes, batch);
            for threads in [1, 2] {
                // Interleave ours and faer's repetitions so load changes hit both alike.
                let mut ours = Vec::new();
                let mut theirs = Vec::new();
                let mut products = Vec::new();
                for _ in 0..3 {
                    ours.push(time_it(reps.div_ceil(3), || {
                        mlp.forward(&mut ws, &x, batch, threads);
                        mlp.backward(&mut ws, &dout, &mut grads, None, threads);
                    }));
                    theirs.push(time_it(reps.div_ceil(3), || fc.run(batch, threads, true)));
                    products.push(time_it(reps.div_ceil(3), || fc.run(batch, threads, false)));
                }
                let (gflops, reference) = (flops / min(ours) / 1e9, flops / min(theirs) / 1e9);
                cases.push(Case {
                    net: name.to_string(),
                    batch,
                    threads,
                    gflops,
                    reference_gflops: reference,
                    reference_products_gflops: flops / min(products) / 1e9,
                    ratio_to_reference: gflops / reference,
                    fraction_of_peak: 0.0, // below, once both peak measurements are in
                });
            }
        }
    }
    // The peaks again after the cases: a neighbour that took a core during one measurement
    // lowers that one, so the higher of the two is the machine's.
    let build_peak = build_peak.max(measure_peak(quick));
    let build_peak2 = build_peak2.max(measure_peak_threads(quick, 2));
    for c in &mut cases {
        c.fraction_of_peak = c.gflops
            / if c.threads == 1 {
                build_peak
            } else {
                build_peak2
            };
    }
    Report {
        machine: super::machine::this(),
        shapes: super::shapes::measure(&NETS, 4096, quick, build_peak),
        cases,
        peak_gflops: peak,
        build_peak_gflops: build_peak,
        build_peak2_gflops: build_peak2,
        peak_lanes: PEAK_LANES,
    }
}

/// Runs the benchmark and prints a table, or with `json` one JSON object
/// `{"cases": [{net, batch, threads, gflops, reference_gflops}…], "peak_gflops", …}`.
pub fn run_bench(json: bool, quick: bool) -> Result<()> {
    let r = measure(quick);
    if json {
        println!("{}", serde_json::to_string(&r).expect("report serialises"));
        return Ok(());
    }
    println!(
        "nn forward+backward, GFLOP/s (FLOPs = 2·MACs of the products; best of the repetitions)"
    );
    println!(
        "faer = faer's matmul + the same bias/ELU/bias-gradient work; faer-mm = its products alone"
    );
    println!(
        "{:<7} {:>6} {:>7} {:>9} {:>9} {:>7} {:>9} {:>9}",
        "net", "batch", "threads", "ductbench", "faer", "ratio", "faer-mm", "%peak"
    );
    for c in &r.cases {
        println!(
            "{:<7} {:>6} {:>7} {:>9.1} {:>9.1} {:>7.2} {:>9.1} {:>8.0}%",
            c.net,
            c.batch,
            c.threads,
            c.gflops,
            c.reference_gflops,
            c.ratio_to_reference,
            c.reference_products_gflops,
            100.0 * c.fraction_of_peak
        );
    }
    let width = if r.peak_lanes == 16 {
        "AVX-512, an x86-64-v4 build"
    } else {
        "AVX2, the x86-64-v3 build"
    };
    println!(
        "FMA peak: machine {:.1} GFLOP/s on one thread (widest vectors); at the kernels' width ({} lanes, {width}) {:.1} on one thread, {:.1} on two (%peak: of the peak at the case's thread count)",
        r.peak_gflops, r.peak_lanes, r.build_peak_gflops, r.build_peak2_gflops
    );
    println!("\nthe products one by one, batch 4096, 1 thread (shares: of all the products below)");
    println!(
        "{:<7} {:>5} {:<11} {:>18} {:>9} {:>6} {:>7} {:>7} {:>6}",
        "net", "layer", "phase", "M x N x K", "GFLOP/s", "%peak", "%flops", "%time", "ELU"
    );
    for c in &r.shapes {
        let [m, n, k] = c.mnk;
        println!(
            "{:<7} {:>5} {:<11} {:>18} {:>9.1} {:>5.0}% {:>6.1}% {:>6.1}% {:>6}",
            c.net,
            c.layer,
            c.phase,
            format!("{m} x {n} x {k}"),
            c.gflops,
            100.0 * c.fraction_of_peak,
            100.0 * c.share_of_flops,
            100.0 * c.share_of_time,
            c.elu_share
                .map_or("-".to_string(), |e| format!("{:.0}%", 100.0 * e))
        );
    }
    println!("ELU: the fused ELU's share of a hidden layer's forward (timed again without it)");
    Ok(())
}
