//! The learner's view of the project's NN engine ([`crate::nn`]): a network *shape* applied
//! to an external flat parameter slice, so that actor, log-std and critic live in one vector
//! under one Adam (skrl's `chain(policy.parameters(), value.parameters())`) and finite
//! differences can perturb any parameter.
//!
//! Parameter layout, initialisation and all arithmetic are [`crate::nn::Mlp`]'s: per layer the
//! weight `[out × in]` row-major, then the bias; PyTorch-default `U(−1/√fan_in, 1/√fan_in)`;
//! fixed-order kernels whose bytes do not depend on the thread count.

use crate::base::seed::Stream;
use crate::nn;

/// An MLP shape (ELU hidden layers, linear output) plus the thread count its passes use.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MlpShape {
    sizes: Vec<usize>,
    threads: usize,
}

/// Activations kept by [`MlpShape::forward`] for [`MlpShape::backward`].
#[derive(Default)]
pub struct ShapeWorkspace {
    inner: nn::Workspace,
    net: Option<nn::Mlp>,
}

impl MlpShape {
    /// `sizes = [input, hidden…, output]` (at least two entries, all ≥ 1); 1 thread.
    pub fn new(sizes: &[usize]) -> Self {
        assert!(
            sizes.len() >= 2 && sizes.iter().all(|&s| s > 0),
            "bad MLP sizes {sizes:?}"
        );
        MlpShape {
            sizes: sizes.to_vec(),
            threads: 1,
        }
    }
    /// Sets the threads of forward/backward passes (results do not depend on it).
    pub fn set_threads(&mut self, threads: usize) {
        self.threads = threads.max(1);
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
    /// PyTorch-default initial parameters drawn from `s` ([`nn::Mlp::new`]).
    pub fn init(&self, s: &mut Stream) -> Vec<f32> {
        nn::Mlp::new(&self.sizes, s).params().to_vec()
    }

    fn net(&self, params: &[f32]) -> nn::Mlp {
        nn::Mlp::from_params(&self.sizes, params.to_vec())
            .expect("parameter count matches the sizes")
    }

    /// Forward pass of `x` (`rows × input`); returns the output (`rows × output`), kept in `ws`.
    pub fn forward<'w>(&self, params: &[f32], x: &[f32], ws: &'w mut ShapeWorkspace) -> &'w [f32] {
        assert_eq!(x.len() % self.input(), 0);
        let rows = x.len() / self.input();
        let net = ws.net.insert(self.net(params));
        net.forward(&mut ws.inner, x, rows, self.threads)
    }

    /// Loads `params` into `ws` once, for several [`forward_loaded`](Self::forward_loaded)
    /// calls (chunks of one batch) without copying the parameters again.
    pub fn load(&self, params: &[f32], ws: &mut ShapeWorkspace) {
        ws.net = Some(self.net(params));
    }

    /// [`forward`](Self::forward) with the parameters of the last [`load`](Self::load).
    ///
    /// # Panics
    /// If nothing was loaded.
    pub fn forward_loaded<'w>(&self, x: &[f32], ws: &'w mut ShapeWorkspace) -> &'w [f32] {
        assert_eq!(x.len() % self.input(), 0);
        let rows = x.len() / self.input();
        let net = ws.net.as_ref().expect("forward_loaded needs load first");
        net.forward(&mut ws.inner, x, rows, self.threads)
    }

    /// Backward pass for the last [`forward`](Self::forward) in `ws` (same `params`): **adds**
    /// the parameter gradient for output gradient `dy` (`rows × output`) to `grad`.
    pub fn backward(&self, _params: &[f32], ws: &mut ShapeWorkspace, dy: &[f32], grad: &mut [f32]) {
        let net = ws.net.as_ref().expect("backward needs a forward first");
        net.backward(&mut ws.inner, dy, grad, None, self.threads);
    }

    /// Forward-only inference (`out` is `rows × output`), the same bytes as `forward`.
    pub fn infer(&self, params: &[f32], x: &[f32], out: &mut [f32]) {
        let rows = x.len() / self.input();
        self.net(params).infer(x, rows, out, self.threads);
    }
}
