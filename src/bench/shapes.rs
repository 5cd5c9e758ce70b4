//! `ductbench bench nn --shapes`: the matrix products of one forward+backward of the paper's
//! actor and critic, one by one, each at the operand layout the network uses, with its GFLOP/s
//! on one thread, its fraction of the FMA peak and its share of the step's FLOPs: where the
//! network's time goes, by layer shape (a profile, not a figure of the network itself: the
//! network interleaves its layers by row chunks and runs bias, ELU and packing around them).
//! A hidden layer's forward is also timed without its fused ELU, so the ELU's part of it shows:
//! at K = 20 (the input layer) the ELU of the 256 outputs costs about as much as their products.

use crate::nn::kernels::{gemm, gemm_elu, Init, Scratch, View, ViewMut};
use serde::Serialize;
use std::time::Instant;

/// One product.
#[derive(Clone, Debug, Serialize)]
pub struct ShapeCase {
    /// `actor` or `critic`.
    pub net: String,
    /// Layer index (0: the input layer).
    pub layer: usize,
    /// `forward` (`Z = A·Wᵀ + b`, ELU in the hidden layers), `input_grad` (`dA = dZ·W`) or
    /// `weight_grad` (`dW += dZᵀ·A`).
    pub phase: String,
    /// The product's M, N and K.
    pub mnk: [usize; 3],
    /// GFLOP/s on one thread (best of the repetitions).
    pub gflops: f64,
    /// `gflops` over the one-thread FMA peak of the same run.
    pub fraction_of_peak: f64,
    /// This product's share of the forward+backward FLOPs of all the cases.
    pub share_of_flops: f64,
    /// Its share of their summed time.
    pub share_of_time: f64,
    /// For a hidden layer's forward: the fused ELU's share of its time, `1 − t(product
    /// alone) / t(product + ELU)`, both best of the same repetitions (so timing noise can
    /// make a share near 0 slightly negative); `None` for the other products (no ELU).
    pub elu_share: Option<f64>,
}

/// Times every product of a forward+backward of each `(name, layer widths)` of `nets` at
/// `batch` rows on one thread (`peak`: the one-thread FMA peak, GFLOP/s).
pub fn measure(
    nets: &[(&str, [usize; 4])],
    batch: usize,
    quick: bool,
    peak: f64,
) -> Vec<ShapeCase> {
    let mut s = crate::base::seed::stream(3, crate::base::seed::Component::Test, 0, 0);
    let mut fill = |n: usize| -> Vec<f32> { (0..n).map(|_| s.range_f32(-1.0, 1.0)).collect() };
    let reps = if quick { 3 } else { 10 };
    let mut cases = Vec::new();
    let mut scratch = Scratch::default();
    for &(name, sizes) in nets {
        for layer in 0..sizes.len() - 1 {
            let (k_in, n_out) = (sizes[layer], sizes[layer + 1]);
            let a_in = fill(batch * k_in);
            let w = fill(n_out * k_in);
            let bias = fill(n_out);
            let dz = fill(batch * n_out);
            let mut out = vec![0.0f32; batch * n_out.max(k_in)];
            let mut dw = vec![0.0f32; n_out * k_in];
            let hidden = layer + 2 < sizes.len();
            let mut phases: Vec<(&str, [usize; 3])> = vec![("forward", [batch, n_out, k_in])];
            if layer > 0 {
                phases.push(("input_grad", [batch, k_in, n_out]));
            }
            phases.push(("weight_grad", [n_out, k_in, batch]));
            for (phase, mnk) in phases {
                let [m, n, k] = mnk;
                let run = |sc: &mut Scratch, out: &mut [f32], dw: &mut [f32], elu: bool| unsafe {
                    // SAFETY: every view covers its buffer's shape; outputs alias no input.
                    match phase {
                        "forward" => {
                            sc.forget_packed();
                            sc.b_is_constant = true;
                            let f = if elu { gemm_elu } else { gemm };
                            f(
                                m,
                                n,
                                k,
                                View {
                                    ptr: a_in.as_ptr(),
                                    rs: k,
                                    cs: 1,
                                },
                                View {
                                    ptr: w.as_ptr(),
                                    rs: 1,
                                    cs: k,
                                },
                                ViewMut {
                                    ptr: out.as_mut_ptr(),
                                    rs: n,
                                    cs: 1,
                                },
                                Init::Bias(bias.as_ptr()),
                                sc,
                            );
                            sc.b_is_constant = false;
                        }
                        "input_grad" => {
                            sc.forget_packed();
                            sc.b_is_constant = true;
                            gemm(
                                m,
                                n,
                                k,
                                View {
                                    ptr: dz.as_ptr(),
                                    rs: k,
                                    cs: 1,
                                },
                                View {
                                    ptr: w.as_ptr(),
                                    rs: n,
                                    cs: 1,
                                },
                                ViewMut {
                                    ptr: out.as_mut_ptr(),
                                    rs: n,
                                    cs: 1,
                                },
                                Init::Zero,
                                sc,
                            );
                            sc.b_is_constant = false;
                        }
                        _ => weight_grad(n_out, k_in, batch, &dz, &a_in, dw, sc),
                    }
                };
                let fused = hidden && phase == "forward";
                run(&mut scratch, &mut out, &mut dw, fused);
                // Best of the repetitions, with the ELU and (hidden forward only) without, in turns.
                let (mut best, mut bare) = (f64::INFINITY, f64::INFINITY);
                for _ in 0..reps {
                    let t = Instant::now();
                    run(&mut scratch, &mut out, &mut dw, fused);
                    best = best.min(t.elapsed().as_secs_f64());
                    if fused {
                        let t = Instant::now();
                        run(&mut scratch, &mut out, &mut dw, false);
                        bare = bare.min(t.elapsed().as_secs_f64());
                    }
                }
                let flops = 2.0 * (m * n * k) as f64;
                cases.push(ShapeCase {
                    net: name.into(),
                    layer,
                    phase: phase.into(),
                    mnk,
                    gflops: flops / best / 1e9,
                    fraction_of_peak: flops / best / 1e9 / peak,
                    share_of_flops: flops,
                    share_of_time: best,
                    elu_share: fused.then(|| 1.0 - bare / best),
                });
            }
        }
    }
    let (flops, time): (f64, f64) = cases.iter().fold((0.0, 0.0), |(f, t), c| {
        (f + c.share_of_flops, t + c.share_of_time)
    });
    for c in &mut cases {
        c.share_of_flops /= flops;
        c.share_of_time /= time;
    }
    cases
}

/// `dW += dZᵀ·A` of a whole layer, as the network runs it
/// ([`weight_grad_product`](crate::nn::mlp::weight_grad_product)).
fn weight_grad(
    n_out: usize,
    k_in: usize,
    rows: usize,
    dz: &[f32],
    a_in: &[f32],
    dw: &mut [f32],
    s: &mut Scratch,
) {
    // SAFETY: `dz` is rows × n_out, `a_in` rows × k_in, `dw` n_out × k_in, all distinct.
    unsafe {
        crate::nn::mlp::weight_grad_product(
            n_out,
            n_out,
            k_in,
            rows,
            dz.as_ptr(),
            a_in.as_ptr(),
            dw.as_mut_ptr(),
            Init::Accumulate,
            s,
        )
    }
}
