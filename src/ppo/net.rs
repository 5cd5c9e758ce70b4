//! A small fixed-order MLP, Adam and global grad-norm clipping: the PPO learner's stand-in for
//! the project's NN engine (`crate::nn`, issue 5) until that lands; the interface is kept
//! narrow (flat `f32` parameter vector, batched forward/backward with a workspace) so the swap
//! is local to this file.
//!
//! Determinism: every output element and every gradient element is one sequential f32 sum in
//! a fixed index order (lanes of a vector, if the compiler vectorises, hold different
//! elements), single-threaded, so results do not depend on thread count or CPU.
//!
//! Parameter layout per layer `l` (`fan_in → fan_out`): the weight transposed, `Wᵀ[in][out]`
//! (row-major), then the bias `[out]`. Initialisation is PyTorch's `nn.Linear` default
//! (Kaiming-uniform with a = √5): `W, b ~ U(−1/√fan_in, 1/√fan_in)`, drawn in PyTorch's
//! order (W row-major `[out][in]`, then b) from the given stream.

use crate::seed::Stream;

/// A multilayer perceptron with ELU (α = 1) on hidden layers and a linear output.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mlp {
    sizes: Vec<usize>,
}

/// Activations kept by [`Mlp::forward`] for [`Mlp::backward`].
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    rows: usize,
    acts: Vec<Vec<f32>>,
    grad: Vec<f32>,
    grad2: Vec<f32>,
}

impl Mlp {
    /// `sizes = [input, hidden…, output]` (at least two entries, all ≥ 1).
    pub fn new(sizes: &[usize]) -> Self {
        assert!(
            sizes.len() >= 2 && sizes.iter().all(|&s| s > 0),
            "bad MLP sizes {sizes:?}"
        );
        Mlp {
            sizes: sizes.to_vec(),
        }
    }
    /// Layer sizes `[input, hidden…, output]`.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }
    /// Input width.
    pub fn input(&self) -> usize {
        self.sizes[0]
    }
    /// Output width.
    pub fn output(&self) -> usize {
        *self.sizes.last().unwrap()
    }
    /// Total parameter count.
    pub fn num_params(&self) -> usize {
        self.sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
    }
    /// PyTorch-default initial parameters drawn from `s`.
    pub fn init(&self, s: &mut Stream) -> Vec<f32> {
        let mut p = vec![0.0f32; self.num_params()];
        let mut off = 0;
        for w in self.sizes.windows(2) {
            let (fi, fo) = (w[0], w[1]);
            let bound = 1.0 / (fi as f32).sqrt();
            for j in 0..fo {
                for k in 0..fi {
                    p[off + k * fo + j] = s.range_f32(-bound, bound);
                }
            }
            for j in 0..fo {
                p[off + fi * fo + j] = s.range_f32(-bound, bound);
            }
            off += fi * fo + fo;
        }
        p
    }

    /// Forward pass of `x` (`rows × input`); returns the output (`rows × output`), kept in `ws`.
    pub fn forward<'w>(&self, params: &[f32], x: &[f32], ws: &'w mut Workspace) -> &'w [f32] {
        assert_eq!(params.len(), self.num_params());
        assert_eq!(x.len() % self.input(), 0);
        let rows = x.len() / self.input();
        ws.rows = rows;
        ws.acts.resize(self.sizes.len(), Vec::new());
        ws.acts[0].clear();
        ws.acts[0].extend_from_slice(x);
        let nl = self.sizes.len() - 1;
        let mut off = 0;
        for l in 0..nl {
            let (fi, fo) = (self.sizes[l], self.sizes[l + 1]);
            let wt = &params[off..off + fi * fo];
            let b = &params[off + fi * fo..off + fi * fo + fo];
            off += fi * fo + fo;
            let (lo, hi) = ws.acts.split_at_mut(l + 1);
            let input = &lo[l];
            let out = &mut hi[0];
            out.clear();
            out.resize(rows * fo, 0.0);
            for (xr, yr) in input.chunks_exact(fi).zip(out.chunks_exact_mut(fo)) {
                yr.copy_from_slice(b);
                for (k, &xk) in xr.iter().enumerate() {
                    let wk = &wt[k * fo..(k + 1) * fo];
                    for (y, &w) in yr.iter_mut().zip(wk) {
                        *y += xk * w;
                    }
                }
            }
            if l + 1 < nl {
                for y in out.iter_mut() {
                    if *y <= 0.0 {
                        *y = libm::expm1f(*y);
                    }
                }
            }
        }
        &ws.acts[nl]
    }

    /// Backward pass for the last [`forward`](Self::forward) in `ws`: accumulates
    /// `∂L/∂params += ` the gradient for output gradient `dy` (`rows × output`) into `grad`.
    pub fn backward(&self, params: &[f32], ws: &mut Workspace, dy: &[f32], grad: &mut [f32]) {
        assert_eq!(grad.len(), self.num_params());
        let rows = ws.rows;
        assert_eq!(dy.len(), rows * self.output());
        let nl = self.sizes.len() - 1;
        let mut g = std::mem::take(&mut ws.grad);
        let mut gin = std::mem::take(&mut ws.grad2);
        g.clear();
        g.extend_from_slice(dy);
        let mut offs = Vec::with_capacity(nl);
        let mut off = 0;
        for l in 0..nl {
            offs.push(off);
            off += self.sizes[l] * self.sizes[l + 1] + self.sizes[l + 1];
        }
        for l in (0..nl).rev() {
            let (fi, fo) = (self.sizes[l], self.sizes[l + 1]);
            let off = offs[l];
            if l + 1 < nl {
                // ELU backward from the output: d = a > 0 ? 1 : a + 1.
                for (gv, &a) in g.iter_mut().zip(&ws.acts[l + 1]) {
                    *gv *= if a > 0.0 { 1.0 } else { a + 1.0 };
                }
            }
            let input = &ws.acts[l];
            {
                let (gw, gb) = grad[off..off + fi * fo + fo].split_at_mut(fi * fo);
                for (xr, gr) in input.chunks_exact(fi).zip(g.chunks_exact(fo)) {
                    for (k, &xk) in xr.iter().enumerate() {
                        for (d, &gj) in gw[k * fo..(k + 1) * fo].iter_mut().zip(gr) {
                            *d += xk * gj;
                        }
                    }
                    for (d, &gj) in gb.iter_mut().zip(gr) {
                        *d += gj;
                    }
                }
            }
            if l > 0 {
                let wt = &params[off..off + fi * fo];
                gin.clear();
                gin.resize(rows * fi, 0.0);
                for (gr, dr) in g.chunks_exact(fo).zip(gin.chunks_exact_mut(fi)) {
                    for (k, d) in dr.iter_mut().enumerate() {
                        let wk = &wt[k * fo..(k + 1) * fo];
                        let mut s = 0.0f32;
                        for (&gj, &w) in gr.iter().zip(wk) {
                            s += gj * w;
                        }
                        *d = s;
                    }
                }
                std::mem::swap(&mut g, &mut gin);
            }
        }
        ws.grad = g;
        ws.grad2 = gin;
    }
}

/// Adam with PyTorch's defaults (β = (0.9, 0.999), ε = 1e-8) and its update order:
/// `m = lerp(m, g, 1−β₁)`, `v = β₂v + (1−β₂)g²`, `p −= (lr/(1−β₁ᵗ)) · m / (√v/√(1−β₂ᵗ) + ε)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    /// First moments.
    pub m: Vec<f32>,
    /// Second moments.
    pub v: Vec<f32>,
    /// Steps taken.
    pub t: u64,
    /// β₁ (0.9).
    pub beta1: f64,
    /// β₂ (0.999).
    pub beta2: f64,
    /// ε (1e-8).
    pub eps: f64,
}

impl Adam {
    /// Zeroed state for `n` parameters.
    pub fn new(n: usize) -> Self {
        Adam {
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
    /// One step with learning rate `lr`.
    pub fn step(&mut self, params: &mut [f32], grad: &[f32], lr: f64) {
        self.t += 1;
        let bc1 = 1.0 - libm::pow(self.beta1, self.t as f64);
        let bc2 = 1.0 - libm::pow(self.beta2, self.t as f64);
        let step_size = (lr / bc1) as f32;
        let bc2_sqrt = libm::sqrt(bc2) as f32;
        let (w1, b2, w2, eps) = (
            (1.0 - self.beta1) as f32,
            self.beta2 as f32,
            (1.0 - self.beta2) as f32,
            self.eps as f32,
        );
        for i in 0..params.len() {
            let g = grad[i];
            let m = self.m[i] + w1 * (g - self.m[i]);
            let v = self.v[i] * b2 + w2 * g * g;
            self.m[i] = m;
            self.v[i] = v;
            let denom = v.sqrt() / bc2_sqrt + eps;
            params[i] -= step_size * (m / denom);
        }
    }
}

/// PyTorch's `clip_grad_norm_` over one flat gradient: `total = ‖g‖₂` (summed in index order in
/// f64), `coef = max_norm / (total + 1e-6)`, and `g *= coef` when `coef < 1`. Returns `total`.
pub fn clip_grad_norm(grad: &mut [f32], max_norm: f64) -> f64 {
    let total = libm::sqrt(grad.iter().map(|&g| g as f64 * g as f64).sum::<f64>());
    let coef = max_norm / (total + 1e-6);
    if coef < 1.0 {
        let c = coef as f32;
        for g in grad.iter_mut() {
            *g *= c;
        }
    }
    total
}
