//! Adam, global grad-norm clipping and polyak averaging on flat f32 slices.

/// Adam with PyTorch's update (`torch.optim.Adam`, no weight decay, no amsgrad), per element
/// in f32, in this exact order (no fused multiply-add):
///
/// ```text
/// t += 1
/// m = β1·m + (1−β1)·g
/// v = β2·v + ((1−β2)·g)·g
/// bc1 = 1 − β1^t,  bc2 = 1 − β2^t            (f64, libm::pow)
/// step = f32(lr / bc1),  s2 = f32(√bc2)
/// p = p + (−step·m) / (√v / s2 + ε)
/// ```
///
/// β1, β2 and ε are f64 settings rounded to f32 where PyTorch rounds them (`β1`, `1−β1`, …).
/// Defaults: β1 0.9, β2 0.999, ε 1e-8.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    t: u64,
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Adam {
    /// Adam for `num_params` parameters with learning rate `lr` and the default β and ε.
    pub fn new(num_params: usize, lr: f64) -> Adam {
        Adam::with_hyper(num_params, lr, 0.9, 0.999, 1e-8)
    }

    /// Adam with explicit `beta1`, `beta2`, `eps`.
    pub fn with_hyper(num_params: usize, lr: f64, beta1: f64, beta2: f64, eps: f64) -> Adam {
        Adam {
            lr,
            beta1,
            beta2,
            eps,
            t: 0,
            m: vec![0.0; num_params],
            v: vec![0.0; num_params],
        }
    }

    /// Rebuilds an optimiser from saved state; `None` if `m` and `v` differ in length.
    pub fn from_state(
        lr: f64,
        beta1: f64,
        beta2: f64,
        eps: f64,
        t: u64,
        m: Vec<f32>,
        v: Vec<f32>,
    ) -> Option<Adam> {
        (m.len() == v.len()).then_some(Adam {
            lr,
            beta1,
            beta2,
            eps,
            t,
            m,
            v,
        })
    }

    /// Current learning rate.
    pub fn lr(&self) -> f64 {
        self.lr
    }
    /// Sets the learning rate (schedulers call this between steps).
    pub fn set_lr(&mut self, lr: f64) {
        self.lr = lr;
    }
    /// `(β1, β2, ε)`.
    pub fn hyper(&self) -> (f64, f64, f64) {
        (self.beta1, self.beta2, self.eps)
    }
    /// Steps taken so far.
    pub fn t(&self) -> u64 {
        self.t
    }
    /// First-moment estimates.
    pub fn m(&self) -> &[f32] {
        &self.m
    }
    /// Second-moment estimates.
    pub fn v(&self) -> &[f32] {
        &self.v
    }
    /// Number of parameters this optimiser was made for.
    pub fn len(&self) -> usize {
        self.m.len()
    }
    /// True for an optimiser of zero parameters.
    pub fn is_empty(&self) -> bool {
        self.m.is_empty()
    }

    /// One update of `params` with `grads`.
    ///
    /// # Panics
    /// If the slice lengths differ from [`Adam::len`].
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        assert_eq!(params.len(), self.m.len(), "params length");
        assert_eq!(grads.len(), self.m.len(), "grads length");
        self.t += 1;
        let b1 = self.beta1 as f32;
        let omb1 = (1.0 - self.beta1) as f32;
        let b2 = self.beta2 as f32;
        let omb2 = (1.0 - self.beta2) as f32;
        let eps = self.eps as f32;
        let t = self.t as f64;
        let bc1 = 1.0 - libm::pow(self.beta1, t);
        let bc2 = 1.0 - libm::pow(self.beta2, t);
        let neg_step = -((self.lr / bc1) as f32);
        let s2 = libm::sqrt(bc2) as f32;
        for (((p, &g), m), v) in params
            .iter_mut()
            .zip(grads)
            .zip(&mut self.m)
            .zip(&mut self.v)
        {
            *m = b1 * *m + omb1 * g;
            *v = b2 * *v + (omb2 * g) * g;
            let denom = v.sqrt() / s2 + eps;
            *p += (neg_step * *m) / denom;
        }
    }
}

/// Global L2 grad-norm clipping as `torch.nn.utils.clip_grad_norm_`: the norm of all of
/// `grads` (sum of squares in f64, in index order, then √), and if it exceeds `max_norm` every
/// gradient is multiplied by `f32(max_norm / (norm + 1e-6))`. Returns the norm before clipping.
pub fn clip_grad_norm(grads: &mut [f32], max_norm: f32) -> f32 {
    let mut ss = 0.0f64;
    for &g in grads.iter() {
        let g = g as f64;
        ss += g * g;
    }
    let norm = ss.sqrt();
    let coef = max_norm as f64 / (norm + 1e-6);
    if coef < 1.0 {
        let c = coef as f32;
        for g in grads.iter_mut() {
            *g *= c;
        }
    }
    norm as f32
}

/// Polyak (soft) target update as skrl: `target = target·(1−τ) + τ·source`, elementwise.
///
/// # Panics
/// If the lengths differ.
pub fn polyak_update(target: &mut [f32], source: &[f32], tau: f32) {
    assert_eq!(target.len(), source.len(), "polyak: length mismatch");
    let keep = 1.0 - tau;
    for (t, &s) in target.iter_mut().zip(source) {
        *t = *t * keep + tau * s;
    }
}
