//! Tests of the deterministic NN engine (issue 5): gradients against finite differences,
//! thread/chunk invariance, a pinned digest, Adam by hand, init, save/load, accuracy.

use ductbench::base::hash::Fnv1a;
use ductbench::base::seed::{stream, Component, Stream};
use ductbench::nn::kernels::{elu_backward_inplace, elu_inplace, expm1_nonpos};
use ductbench::nn::{clip_grad_norm, io, polyak_update, Adam, Mlp, Workspace};
use std::path::Path;

const PAPER_ACTOR: [usize; 4] = [20, 256, 128, 4];

fn rand_vec(s: &mut Stream, n: usize, lo: f32, hi: f32) -> Vec<f32> {
    (0..n).map(|_| s.range_f32(lo, hi)).collect()
}

/// The same network in f64 with a naive triple loop: returns all layer outputs (index 0 =
/// input).
fn ref_forward(sizes: &[usize], p: &[f64], x: &[f64], batch: usize) -> Vec<Vec<f64>> {
    let mut acts = vec![x.to_vec()];
    let mut off = 0;
    for l in 0..sizes.len() - 1 {
        let (k, n) = (sizes[l], sizes[l + 1]);
        let w = &p[off..off + n * k];
        let b = &p[off + n * k..off + n * k + n];
        off += n * k + n;
        let a = &acts[l];
        let mut y = vec![0.0; batch * n];
        for r in 0..batch {
            for j in 0..n {
                let mut s = b[j];
                for i in 0..k {
                    s += a[r * k + i] * w[j * k + i];
                }
                y[r * n + j] = if l + 2 < sizes.len() && s <= 0.0 {
                    libm::expm1(s)
                } else {
                    s
                };
            }
        }
        acts.push(y);
    }
    acts
}

fn to64(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

/// Composite loss on the output, in f64: mean over rows of ½‖y − t‖² plus 0.1·Σ y³ / batch.
fn loss64(y: &[f64], t: &[f64], batch: usize) -> f64 {
    y.iter()
        .zip(t)
        .map(|(&y, &t)| 0.5 * (y - t) * (y - t) + 0.1 * y * y * y)
        .sum::<f64>()
        / batch as f64
}

/// Its gradient with respect to y, in f32 from the f32 output.
fn dloss(y: &[f32], t: &[f32], batch: usize) -> Vec<f32> {
    y.iter()
        .zip(t)
        .map(|(&y, &t)| ((y - t) + 0.3 * y * y) / batch as f32)
        .collect()
}

/// Checks parameter and input gradients of `sizes` against central differences of the f64
/// reference (h = 1e-5 on the f64 function), tolerance 2e-4·(|g| + scale).
fn gradcheck(sizes: &[usize], batch: usize, seed: u64) {
    let mlp = Mlp::new(sizes, &mut stream(seed, Component::Test, 0, 0));
    let mut s = stream(seed, Component::Test, 1, 0);
    let x = rand_vec(&mut s, batch * sizes[0], -2.0, 2.0);
    let t = rand_vec(&mut s, batch * sizes[sizes.len() - 1], -1.0, 1.0);
    let mut ws = Workspace::new();
    let y = mlp.forward(&mut ws, &x, batch, 1).to_vec();
    let dy = dloss(&y, &t, batch);
    let mut g = mlp.zero_grads();
    let mut dx = vec![0.0f32; x.len()];
    mlp.backward(&mut ws, &dy, &mut g, Some(&mut dx), 1);

    let p64 = to64(mlp.params());
    let x64 = to64(&x);
    let t64 = to64(&t);
    let f =
        |p: &[f64], x: &[f64]| loss64(ref_forward(sizes, p, x, batch).last().unwrap(), &t64, batch);
    let h = 1e-5;
    let scale = g.iter().map(|v| v.abs()).fold(0.0f32, f32::max) as f64;
    let check = |what: &str, i: usize, analytic: f32, numeric: f64| {
        let tol = 2e-4 * (numeric.abs() + scale) + 1e-7;
        assert!(
            (analytic as f64 - numeric).abs() <= tol,
            "{sizes:?} {what}[{i}]: analytic {analytic} vs numeric {numeric} (tol {tol})"
        );
    };
    // Every parameter for small nets, a deterministic sample of 400 for large ones.
    let n = p64.len();
    let idx: Vec<usize> = if n <= 400 {
        (0..n).collect()
    } else {
        (0..400).map(|i| (i * 7919) % n).collect()
    };
    for &i in &idx {
        let mut pp = p64.clone();
        pp[i] += h;
        let fp = f(&pp, &x64);
        pp[i] -= 2.0 * h;
        let fm = f(&pp, &x64);
        check("param", i, g[i], (fp - fm) / (2.0 * h));
    }
    for i in 0..x64.len().min(200) {
        let mut xx = x64.clone();
        xx[i] += h;
        let fp = f(&p64, &xx);
        xx[i] -= 2.0 * h;
        let fm = f(&p64, &xx);
        check("input", i, dx[i], (fp - fm) / (2.0 * h));
    }
}

#[test]
fn gradcheck_linear_layer() {
    gradcheck(&[4, 3], 5, 1);
}

#[test]
fn gradcheck_elu_hidden_layers_and_input() {
    gradcheck(&[5, 7, 6, 3], 9, 2);
}

#[test]
fn gradcheck_paper_actor_composite_loss() {
    gradcheck(&PAPER_ACTOR, 6, 3);
}

#[test]
fn gradcheck_critic_with_action_input() {
    gradcheck(&[24, 256, 128, 1], 4, 4);
}

#[test]
fn elu_matches_libm_and_its_derivative() {
    let mut worst = 0.0f64;
    let mut xs: Vec<f32> = (0..200_001)
        .map(|i| -25.0 + 25.0 * i as f32 / 200_000.0)
        .collect();
    xs.extend([
        -0.0,
        0.0,
        1e-30,
        -1e-30,
        -1e-7,
        3.5,
        f32::MIN_POSITIVE,
        -f32::MIN_POSITIVE,
    ]);
    let mut ys = xs.clone();
    elu_inplace(&mut ys);
    for (&x, &y) in xs.iter().zip(&ys) {
        let want = if x > 0.0 {
            x as f64
        } else {
            libm::expm1(x as f64)
        };
        let ulp = (want.abs() as f32).max(f32::MIN_POSITIVE);
        let ulp = (f32::from_bits(ulp.to_bits() + 1) - ulp) as f64;
        let err = (y as f64 - want).abs() / ulp;
        worst = worst.max(err);
        assert!(err <= 2.0, "elu({x}) = {y}, want {want} ({err} ulp)");
    }
    assert!(worst > 0.0);
    // Scalar and vectorised paths agree bit for bit.
    for &x in &xs[..1000] {
        let mut one = [x];
        elu_inplace(&mut one);
        let want = if x > 0.0 { x } else { expm1_nonpos(x) };
        assert_eq!(one[0].to_bits(), want.to_bits());
    }
    let mut nan = [f32::NAN; 9];
    elu_inplace(&mut nan);
    assert!(nan.iter().all(|v| v.is_nan()), "NaN must propagate");
    // Derivative from the output, against central differences of libm's expm1.
    for &x in &[-3.0f32, -1.0, -0.25, -1e-3, 0.5, 2.0] {
        let mut a = [x];
        elu_inplace(&mut a);
        let mut g = [1.0f32];
        elu_backward_inplace(&mut g, &a);
        let e = |z: f64| if z > 0.0 { z } else { libm::expm1(z) };
        let num = (e(x as f64 + 1e-6) - e(x as f64 - 1e-6)) / 2e-6;
        assert!(
            (g[0] as f64 - num).abs() < 1e-5,
            "elu'({x}) = {} vs {num}",
            g[0]
        );
    }
}

/// Runs forward + backward (with input gradients) and returns (out, grads, dinput) bytes.
fn run_fb(
    mlp: &Mlp,
    x: &[f32],
    batch: usize,
    threads: usize,
    chunk: usize,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let mut ws = Workspace::with_chunk_rows(chunk);
    let y = mlp.forward(&mut ws, x, batch, threads).to_vec();
    let dy: Vec<f32> = y.iter().map(|v| v * 0.5 - 0.1).collect();
    let mut g = mlp.zero_grads();
    let mut dx = vec![0.0; x.len()];
    mlp.backward(&mut ws, &dy, &mut g, Some(&mut dx), threads);
    (y, g, dx)
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn threads_and_chunks_give_identical_bytes() {
    for sizes in [&PAPER_ACTOR[..], &[24, 256, 128, 1], &[3, 40, 2]] {
        let mlp = Mlp::new(sizes, &mut stream(5, Component::PolicyInit, 0, 0));
        let batch = 1300; // several chunks and blocks, last ones partial
        let x = rand_vec(
            &mut stream(5, Component::Test, 0, 0),
            batch * sizes[0],
            -3.0,
            3.0,
        );
        let (y1, g1, d1) = run_fb(&mlp, &x, batch, 1, 512);
        for (threads, chunk) in [
            (2, 512),
            (3, 512),
            (1, 256),
            (2, 256),
            (1, 1024),
            (2, 2048),
            (4, 768),
        ] {
            let (y, g, d) = run_fb(&mlp, &x, batch, threads, chunk);
            assert_eq!(
                bits(&y),
                bits(&y1),
                "{sizes:?} output: {threads} threads, chunk {chunk}"
            );
            assert_eq!(
                bits(&g),
                bits(&g1),
                "{sizes:?} grads: {threads} threads, chunk {chunk}"
            );
            assert_eq!(
                bits(&d),
                bits(&d1),
                "{sizes:?} dinput: {threads} threads, chunk {chunk}"
            );
        }
        for threads in [1, 2, 3] {
            let mut out = vec![0.0; batch * sizes[sizes.len() - 1]];
            mlp.infer(&x, batch, &mut out, threads);
            assert_eq!(
                bits(&out),
                bits(&y1),
                "{sizes:?} infer with {threads} threads"
            );
        }
    }
}

/// `backward` adds to the gradient it is given; on two threads (batch 600: the batch's 256-row
/// blocks split between the threads) it adds the same bytes to a nonzero gradient as one
/// thread does.
#[test]
fn backward_accumulates() {
    let mlp = Mlp::new(&[6, 10, 2], &mut stream(9, Component::Test, 0, 0));
    let x = rand_vec(&mut stream(9, Component::Test, 1, 0), 30, -1.0, 1.0);
    let mut ws = Workspace::new();
    mlp.forward(&mut ws, &x, 5, 1);
    let dy = vec![0.25f32; 10];
    let mut g1 = mlp.zero_grads();
    mlp.backward(&mut ws, &dy, &mut g1, None, 1);
    let mut g2 = g1.clone();
    mlp.backward(&mut ws, &dy, &mut g2, None, 1);
    for (a, b) in g1.iter().zip(&g2) {
        assert_eq!(*b, *a + *a);
    }

    let batch = 600;
    let x = rand_vec(&mut stream(9, Component::Test, 2, 0), 6 * batch, -1.0, 1.0);
    let dy = rand_vec(&mut stream(9, Component::Test, 3, 0), 2 * batch, -1.0, 1.0);
    let twice = |threads: usize| {
        let mut ws = Workspace::new();
        mlp.forward(&mut ws, &x, batch, threads);
        let mut g = mlp.zero_grads();
        mlp.backward(&mut ws, &dy, &mut g, None, threads);
        mlp.backward(&mut ws, &dy, &mut g, None, threads);
        bits(&g)
    };
    assert_eq!(twice(2), twice(1));
}

/// The pinned digest of one fixed training step of the paper's actor (forward at batch 700,
/// composite-loss backward, grad-norm clip 0.5, one Adam step at lr 1e-3): FNV-1a of the
/// output, gradient and updated-parameter bytes.
///
/// Any change to the order of a floating-point operation in the engine changes it. To
/// re-derive: run this test, copy the `got` value from the failure message. That is allowed
/// only for a deliberate, reviewed change of the arithmetic (kernel order, ELU, Adam or init
/// formula), never to make a refactor pass; say so in the commit message, because every
/// golden training output changes with it.
#[test]
fn pinned_digest_of_a_training_step() {
    const PINNED: u64 = 0x84a2_812f_3cd9_89c5;
    let mlp0 = Mlp::new(&PAPER_ACTOR, &mut stream(2024, Component::PolicyInit, 0, 0));
    let batch = 700;
    let mut s = stream(2024, Component::Test, 0, 0);
    let x = rand_vec(&mut s, batch * 20, -2.0, 2.0);
    let t = rand_vec(&mut s, batch * 4, -1.0, 1.0);
    let mut digests = Vec::new();
    for threads in [1, 2] {
        let mut mlp = mlp0.clone();
        let mut ws = Workspace::new();
        let y = mlp.forward(&mut ws, &x, batch, threads).to_vec();
        let dy = dloss(&y, &t, batch);
        let mut g = mlp.zero_grads();
        mlp.backward(&mut ws, &dy, &mut g, None, threads);
        let norm = clip_grad_norm(&mut g, 0.5);
        let mut adam = Adam::new(mlp.num_params(), 1e-3);
        adam.step(mlp.params_mut(), &g);
        let mut h = Fnv1a::default();
        h.update_f32(&y);
        h.update_f32(&g);
        h.update_f32(&[norm]);
        h.update_f32(mlp.params());
        digests.push(h.finish());
    }
    assert_eq!(digests[0], digests[1], "1 vs 2 threads");
    assert_eq!(digests[0], PINNED, "got {:#018x}", digests[0]);
}

#[test]
fn adam_two_steps_by_hand() {
    // p0 = [1, -2], lr 0.1, g1 = [1, 0.5], g2 = [-0.5, 0.5]. By hand (f64, then compared with
    // a tolerance of a few f32 ulps):
    // step 1: m = 0.1·g1 = [0.1, 0.05]; v = 0.001·g1² = [0.001, 0.00025]; bc1 = 0.1,
    //   bc2 = 0.001; m̂ = g1, √v̂ = |g1| ⇒ p1 = p0 − 0.1·g1/(|g1| + 1e-8·…) ≈ [0.9, −2.1].
    // step 2 (element 0): m = 0.09 − 0.05 = 0.04; v = 0.000999 + 0.00025 = 0.001249;
    //   bc1 = 0.19; bc2 = 0.001999; m̂ = 0.2105263; √v̂ = √0.6248124 = 0.7904508;
    //   p2 = 0.9 − 0.1·0.2105263/0.7904508 = 0.8733664.
    // step 2 (element 1): m = 0.045 + 0.05 = 0.095; v = 0.00024975 + 0.00025 = 0.00049975;
    //   m̂ = 0.5, √v̂ = √0.25 = 0.5 ⇒ p2 = −2.1 − 0.1 = −2.2.
    let mut p = [1.0f32, -2.0];
    let mut adam = Adam::new(2, 0.1);
    adam.step(&mut p, &[1.0, 0.5]);
    assert!(
        (p[0] - 0.9).abs() < 2e-7 && (p[1] + 2.1).abs() < 3e-7,
        "{p:?}"
    );
    adam.step(&mut p, &[-0.5, 0.5]);
    assert!((p[0] - 0.873_366_4).abs() < 3e-7, "{}", p[0]);
    assert!((p[1] + 2.2).abs() < 3e-7, "{}", p[1]);
    assert_eq!(adam.t(), 2);
    assert!((adam.m()[0] - 0.04).abs() < 1e-8 && (adam.v()[0] - 0.001249).abs() < 1e-9);
    // Learning-rate setter takes effect on the next step only.
    adam.set_lr(0.0);
    assert_eq!(adam.lr(), 0.0);
    let before = p;
    adam.step(&mut p, &[1.0, 1.0]);
    assert_eq!(p, before);
}

#[test]
fn clip_and_polyak() {
    let mut g = vec![3.0f32, 4.0];
    let n = clip_grad_norm(&mut g, 1.0);
    assert_eq!(n, 5.0);
    let c = (1.0f64 / (5.0 + 1e-6)) as f32;
    assert_eq!(g, vec![3.0 * c, 4.0 * c]);
    let mut small = vec![0.1f32, 0.2];
    assert!((clip_grad_norm(&mut small, 1.0) - 0.223_606_8).abs() < 1e-7);
    assert_eq!(small, vec![0.1, 0.2], "below max_norm: unchanged");
    let mut t = vec![1.0f32, 2.0];
    polyak_update(&mut t, &[3.0, 4.0], 0.5);
    assert_eq!(t, vec![2.0, 3.0]);
}

#[test]
fn init_bounds_and_pinned_values() {
    let mlp = Mlp::new(&PAPER_ACTOR, &mut stream(42, Component::PolicyInit, 0, 0));
    assert_eq!(
        mlp.num_params(),
        20 * 256 + 256 + 256 * 128 + 128 + 128 * 4 + 4
    );
    for (l, &fan_in) in PAPER_ACTOR[..3].iter().enumerate() {
        let bound = 1.0 / (fan_in as f32).sqrt();
        for v in mlp.weight(l).iter().chain(mlp.bias(l)) {
            assert!(v.abs() <= bound, "layer {l}: {v} outside ±{bound}");
        }
        let w = mlp.weight(l);
        let mean = w.iter().map(|&v| v as f64).sum::<f64>() / w.len() as f64;
        let var = w.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / w.len() as f64;
        // U(−b, b) has variance b²/3.
        let want = (bound as f64).powi(2) / 3.0;
        assert!(mean.abs() < 0.05 * bound as f64, "layer {l} mean {mean}");
        assert!(
            (var / want - 1.0).abs() < 0.1,
            "layer {l} variance {var} vs {want}"
        );
    }
    // Value stability: the first values of the stream are pinned (re-derive only when the
    // init formula or the seed streams change on purpose).
    let first: Vec<u32> = mlp.params()[..4].iter().map(|v| v.to_bits()).collect();
    assert_eq!(
        first,
        vec![1015145760, 3181694404, 3191367558, 1028812496],
        "first params {:?}",
        &mlp.params()[..4]
    );
    let again = Mlp::new(&PAPER_ACTOR, &mut stream(42, Component::PolicyInit, 0, 0));
    assert_eq!(mlp, again);
    let other = Mlp::new(&PAPER_ACTOR, &mut stream(42, Component::PolicyInit, 1, 0));
    assert_ne!(mlp.params()[..8], other.params()[..8]);
}

#[test]
fn layout_offsets() {
    let mlp = Mlp::new(&[3, 4, 2], &mut stream(1, Component::Test, 0, 0));
    assert_eq!(mlp.layer_offsets(0), (0, 12));
    assert_eq!(mlp.layer_offsets(1), (16, 24));
    assert_eq!(mlp.num_params(), 26);
    assert_eq!(mlp.sizes(), &[3, 4, 2]);
    assert_eq!(
        (mlp.input_dim(), mlp.output_dim(), mlp.num_layers()),
        (3, 2, 2)
    );
}

#[test]
fn accuracy_against_naive_f64() {
    // A 700-wide input crosses the 256-product K blocks; 1000 rows cross the batch blocks
    // of the weight gradient.
    let sizes = [700, 33, 5];
    let batch = 1000;
    let mlp = Mlp::new(&sizes, &mut stream(8, Component::Test, 0, 0));
    let x = rand_vec(
        &mut stream(8, Component::Test, 1, 0),
        batch * 700,
        -1.0,
        1.0,
    );
    let mut ws = Workspace::new();
    let y = mlp.forward(&mut ws, &x, batch, 2).to_vec();
    let r = ref_forward(&sizes, &to64(mlp.params()), &to64(&x), batch);
    for (l, (got, want)) in ws.activations().iter().zip(&r).enumerate().skip(1) {
        let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let err = got
            .iter()
            .zip(want)
            .fold(0.0f64, |m, (&g, &w)| m.max((g as f64 - w).abs()));
        assert!(
            err <= 2e-6 * scale.max(1.0),
            "layer {l}: max error {err} (scale {scale})"
        );
    }
    // Weight gradient of the last layer vs f64: dW = dYᵀ·A over 1000 rows.
    let dy: Vec<f32> = y.iter().map(|v| v - 0.25).collect();
    let mut g = mlp.zero_grads();
    mlp.backward(&mut ws, &dy, &mut g, None, 2);
    let (wo, _) = mlp.layer_offsets(1);
    let a = &r[1];
    for j in 0..5 {
        for i in 0..33 {
            let want: f64 = (0..batch)
                .map(|b| (y[b * 5 + j] as f64 - 0.25) * a[b * 33 + i])
                .sum();
            let got = g[wo + j * 33 + i] as f64;
            assert!(
                (got - want).abs() <= 1e-5 * (1.0 + want.abs()),
                "dW[{j},{i}] {got} vs {want}"
            );
        }
    }
}

#[test]
fn save_load_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let mlp = Mlp::new(&[24, 16, 8, 1], &mut stream(3, Component::PolicyInit, 2, 0));
    let mut adam = Adam::new(mlp.num_params(), 3e-4);
    let mut p = mlp.clone();
    adam.step(p.params_mut(), &vec![0.5; mlp.num_params()]);
    let path = dir.path().join("a/net.dbnn");
    io::save(&path, &p, Some(&adam)).unwrap();
    let (q, a2) = io::load(&path).unwrap();
    assert_eq!(bits(q.params()), bits(p.params()));
    assert_eq!(q.sizes(), p.sizes());
    assert_eq!(a2.as_ref(), Some(&adam));
    let path2 = dir.path().join("b.dbnn");
    io::save(&path2, &mlp, None).unwrap();
    let (r, none) = io::load(&path2).unwrap();
    assert_eq!(r, mlp);
    assert!(none.is_none());
    assert_eq!(io::encode(&r, None), std::fs::read(&path2).unwrap());
}

#[test]
fn bad_files_are_errors_not_panics() {
    use ductbench::base::error::Error;
    let p = Path::new("x.dbnn");
    let mlp = Mlp::new(&[3, 4, 2], &mut stream(1, Component::Test, 0, 0));
    let good = io::encode(&mlp, Some(&Adam::new(mlp.num_params(), 1e-3)));
    let reseal = |mut b: Vec<u8>| {
        let n = b.len() - 8;
        let h = ductbench::base::hash::fnv1a64(&b[..n]);
        b[n..].copy_from_slice(&h.to_le_bytes());
        b
    };
    let mut cases: Vec<(&str, Vec<u8>)> = vec![
        ("empty", vec![]),
        ("magic only", b"DBNNPARM".to_vec()),
        ("bad magic", {
            let mut b = good.clone();
            b[0] = b'X';
            b
        }),
        ("flipped byte", {
            let mut b = good.clone();
            b[40] ^= 1;
            b
        }),
    ];
    for cut in [9, 20, 30, good.len() / 2, good.len() - 1] {
        cases.push(("truncated", good[..cut].to_vec()));
    }
    let mut v = good.clone();
    v[8] = 2;
    cases.push(("version", reseal(v)));
    let mut v = good.clone();
    v[12] = 4;
    cases.push(("flags", reseal(v)));
    let mut v = good.clone();
    v[20] = 200; // size count
    cases.push(("size count", reseal(v)));
    let mut v = good.clone();
    v[24] = 0; // first size 0
    cases.push(("zero size", reseal(v)));
    let mut v = good.clone();
    v[36] += 1; // parameter count
    cases.push(("count", reseal(v)));
    let mut v = good.clone();
    v.truncate(v.len() - 12);
    v.extend_from_slice(&[0; 8]);
    cases.push(("short Adam state", reseal(v)));
    let mut v = good.clone();
    v.splice(good.len() - 8..good.len() - 8, [1u8, 2, 3, 4]);
    cases.push(("trailing bytes", reseal(v)));
    for (what, bytes) in cases {
        match io::decode(&bytes, p) {
            Err(Error::Parse { message, .. }) => {
                assert!(message.contains("nn parameter file"), "{what}: {message}")
            }
            other => panic!("{what}: expected a parse error, got {other:?}"),
        }
    }
    assert!(io::decode(&good, p).is_ok());
    match io::load(Path::new("/nonexistent/dir/net.dbnn")) {
        Err(Error::Read { .. }) => {}
        other => panic!("missing file: {other:?}"),
    }
}

#[test]
fn bench_quick_report_has_the_schema() {
    let r = ductbench::bench::nn::measure(true);
    let v = serde_json::to_value(&r).unwrap();
    assert!(v["peak_gflops"].as_f64().unwrap() > 0.0);
    let cases = v["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 2 * 2 * 2);
    for c in cases {
        for k in ["net", "batch", "threads", "gflops", "reference_gflops"] {
            assert!(!c[k].is_null(), "missing {k}");
        }
        assert!(c["gflops"].as_f64().unwrap() > 0.0);
    }
}

/// The full `bench nn` table (slow; run with `--ignored --nocapture`).
#[test]
#[ignore]
fn bench_table() {
    ductbench::bench::nn::run_bench(false, std::env::var("QUICK").is_ok()).unwrap();
}
