//! Every kernel path against the scalar reference, bit for bit.

use super::*;

fn data(n: usize, seed: u32) -> Vec<f32> {
    let mut s = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            // Values in [-4, 4) with both signs, so ELU takes both branches.
            (s as f32 / u32::MAX as f32) * 8.0 - 4.0
        })
        .collect()
}

/// The AVX-512 tile (what a `-C target-cpu=x86-64-v4` build uses) gives the bytes of this
/// build's tile for every layout, init, ELU flag and edge shape. Skipped (passes) on CPUs
/// without AVX-512: the check needs both paths.
#[cfg(target_arch = "x86_64")]
#[test]
fn avx512_tile_matches_native_tile_bytes() {
    if !std::arch::is_x86_feature_detected!("avx512f") {
        eprintln!("no AVX-512 on this CPU: cross-check skipped");
        return;
    }
    let (mut s1, mut s2) = (Scratch::default(), Scratch::default());
    let mut seed = 1;
    let mut cases = 0;
    for &(m, n, k) in &[
        (1, 1, 1),
        (5, 17, 3),
        (13, 33, 20),
        (20, 256, 300),
        (97, 130, 257),
        (4, 128, 512),
        (512, 128, 256),
        (50, 4, 128),
    ] {
        for lay in 0..8u32 {
            let (ar, ac) = if lay & 1 == 0 { (k, 1) } else { (1, m) };
            let (br, bc) = if lay & 2 == 0 { (n, 1) } else { (1, k) };
            let (cr, cc) = if lay & 4 == 0 { (n, 1) } else { (1, m) };
            seed += 1;
            let a = data(m * k, seed);
            let b = data(k * n, seed + 100);
            let bias = data(n, seed + 200);
            for init in 0..3 {
                for elu in [false, true] {
                    let c0 = data(m * n, seed + 300);
                    let (mut c1, mut c2) = (c0.clone(), c0);
                    let init = match init {
                        0 => Init::Zero,
                        1 => Init::Accumulate,
                        _ => Init::Bias(bias.as_ptr()),
                    };
                    let av = View {
                        ptr: a.as_ptr(),
                        rs: ar,
                        cs: ac,
                    };
                    let bv = View {
                        ptr: b.as_ptr(),
                        rs: br,
                        cs: bc,
                    };
                    // SAFETY: the views cover the buffers; AVX-512F was detected above.
                    unsafe {
                        let f = if elu { gemm_elu } else { gemm };
                        f(m, n, k, av, bv, out(&mut c1, cr, cc), init, &mut s1);
                        gemm_avx512(m, n, k, av, bv, out(&mut c2, cr, cc), init, elu, &mut s2);
                    }
                    let same = c1.iter().zip(&c2).all(|(x, y)| x.to_bits() == y.to_bits());
                    assert!(same, "m{m} n{n} k{k} layout {lay} elu {elu}: bytes differ");
                    cases += 1;
                }
            }
        }
    }
    assert_eq!(cases, 8 * 8 * 6);
}

/// Packed B kept across calls (`b_is_constant`) gives the bytes of packing every call, for
/// several operands and layouts in turn; after `forget_packed`, a changed operand at the
/// same address is packed anew (its new result, not the stale one).
#[test]
fn kept_packed_b_gives_the_same_bytes_and_is_forgotten() {
    let (m, k) = (100, 300);
    let mut fresh = Scratch::default();
    let mut kept = Scratch {
        b_is_constant: true,
        ..Scratch::default()
    };
    let a = data(m * k, 1);
    let mut b = data(k * 260, 2);
    let run = |s: &mut Scratch, b: &[f32], n: usize, lay: usize| {
        let mut c = vec![0.0f32; m * n];
        let bv = if lay == 0 {
            View {
                ptr: b.as_ptr(),
                rs: n,
                cs: 1,
            }
        } else {
            View {
                ptr: b.as_ptr(),
                rs: 1,
                cs: k,
            }
        };
        let av = View {
            ptr: a.as_ptr(),
            rs: k,
            cs: 1,
        };
        // SAFETY: the views cover the buffers.
        unsafe { gemm_elu(m, n, k, av, bv, out(&mut c, n, 1), Init::Zero, s) };
        c.iter().map(|x| x.to_bits()).collect::<Vec<u32>>()
    };
    for round in 0..3 {
        for (n, lay) in [(260, 0), (130, 1), (260, 1), (7, 0)] {
            assert_eq!(
                run(&mut kept, &b, n, lay),
                run(&mut fresh, &b, n, lay),
                "{round} {n} {lay}"
            );
        }
    }
    let before = run(&mut kept, &b, 260, 0);
    b.iter_mut().for_each(|x| *x = -*x);
    kept.forget_packed();
    let after = run(&mut kept, &b, 260, 0);
    assert_ne!(after, before);
    assert_eq!(after, run(&mut fresh, &b, 260, 0));
}

/// A product stored per K block with `Init::Zero` and added to `c` block by block, in order,
/// gives the bytes of one accumulating call, −0.0 in `c` included: a chain starts from +0.0,
/// so it is never −0.0 and `0.0 + chain` is the chain itself. The threads' partial weight
/// gradients rely on it; the same for the column sums.
#[test]
fn chain_blocks_added_in_order_equal_one_accumulating_call() {
    for &(m, n, k) in &[(7, 19, 600), (12, 40, 256), (6, 16, 300), (3, 5, 1)] {
        for lay in 0..4u32 {
            let (ar, ac) = if lay & 1 == 0 { (k, 1) } else { (1, m) };
            let (cr, cc) = if lay & 2 == 0 { (n, 1) } else { (1, m) };
            // c0 holds −0.0 everywhere but its first entry; row 0 of A is −0.0, so its
            // products are ±0.0.
            let mut a = data(m * k, 40 + lay);
            for kk in 0..k {
                a[kk * ac] = -0.0;
            }
            let b = data(k * n, 50 + lay);
            let av = View {
                ptr: a.as_ptr(),
                rs: ar,
                cs: ac,
            };
            let bv = View {
                ptr: b.as_ptr(),
                rs: n,
                cs: 1,
            };
            let mut c0 = vec![-0.0f32; m * n];
            c0[0] = 1.5;
            let mut s = Scratch::default();
            let mut whole = c0.clone();
            let mut blocks = c0.clone();
            let mut part = vec![0.0f32; m * n];
            let mut colsum_whole = c0[..n].to_vec();
            let mut colsum_blocks = c0[..n].to_vec();
            let mut colsum_part = vec![0.0f32; n];
            // SAFETY: the views cover the buffers.
            unsafe {
                gemm(
                    m,
                    n,
                    k,
                    av,
                    bv,
                    out(&mut whole, cr, cc),
                    Init::Accumulate,
                    &mut s,
                );
                colsum_acc(k, n, bv, colsum_whole.as_mut_ptr());
                let mut p = 0;
                while p < k {
                    let kc = KC.min(k - p);
                    let ap = av.at(0, p);
                    let bp = bv.at(p, 0);
                    gemm(m, n, kc, ap, bp, out(&mut part, cr, cc), Init::Zero, &mut s);
                    for (c, x) in blocks.iter_mut().zip(&part) {
                        *c += *x;
                    }
                    colsum_part.fill(0.0);
                    colsum_acc(kc, n, bv.at(p, 0), colsum_part.as_mut_ptr());
                    for (c, x) in colsum_blocks.iter_mut().zip(&colsum_part) {
                        *c += *x;
                    }
                    p += KC;
                }
            }
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
            assert_eq!(bits(&blocks), bits(&whole), "m{m} n{n} k{k} layout {lay}");
            assert_eq!(bits(&colsum_blocks), bits(&colsum_whole), "colsum k{k}");
        }
    }
}

fn out(c: &mut [f32], rs: usize, cs: usize) -> ViewMut {
    ViewMut {
        ptr: c.as_mut_ptr(),
        rs,
        cs,
    }
}

/// The fused vector ELU equals the scalar one bit for bit, NaN and the clamp included.
#[cfg(all(target_arch = "x86_64", target_feature = "fma"))]
#[test]
fn vector_elu_matches_scalar_elu() {
    use std::arch::x86_64::__m256;
    let mut xs = data(4096, 9);
    xs.extend([
        0.0,
        -0.0,
        -20.0,
        -20.5,
        -1e30,
        1e30,
        f32::NAN,
        f32::INFINITY,
    ]);
    xs.extend([
        f32::NEG_INFINITY,
        f32::MIN_POSITIVE,
        -f32::MIN_POSITIVE,
        88.0,
    ]);
    xs.resize(xs.len().div_ceil(8) * 8, -3.0);
    for c in xs.chunks_exact(8) {
        let mut got = [0.0f32; 8];
        // SAFETY: 8 readable and writable lanes; FMA is enabled in this build.
        unsafe { __m256::store(got.as_mut_ptr(), elu_v(__m256::load(c.as_ptr()))) };
        for (g, &x) in got.iter().zip(c) {
            let want = elu1(x);
            assert!(
                g.to_bits() == want.to_bits() || (g.is_nan() && want.is_nan()),
                "elu({x}): vector {g}, scalar {want}"
            );
        }
    }
}
