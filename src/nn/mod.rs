//! Deterministic MLP engine: forward/backward, Adam, grad clipping, save/load.
//!
//! * [`Mlp`]: `in → hidden… → out`, ELU (α = 1) on hidden layers, linear output, PyTorch
//!   default init from a [`crate::base::seed::Stream`], parameters and gradients as one flat `f32`
//!   vector each.
//! * [`Mlp::forward`] + [`Mlp::backward`] with a reusable [`Workspace`]; [`Mlp::infer`] for
//!   forward-only use. All take `threads` (1 = the calling thread only).
//! * [`Adam`], [`clip_grad_norm`], [`polyak_update`]; [`io`] for parameter files.
//!
//! **Determinism.** Each output number is produced by an operation sequence fixed in the
//! source ([`kernels`]): one FMA chain per block of 256 products, blocks added in order, lanes
//! always holding different output elements. Threads split only independent outputs (rows of
//! activations, output features of weight gradients); the batch reduction of the weight
//! gradient uses fixed 256-row blocks in order. So the bytes are the same for any thread
//! count, any chunk size and any x86_64 CPU with FMA, and also for a build with AVX-512
//! enabled (`-C target-cpu=x86-64-v4`), which selects the 12 × 32 AVX-512 register tile at
//! compile time (tested against the AVX2 tile byte for byte). No runtime CPU-feature
//! dispatch; ELU's `expm1` is own fixed-operation code ([`kernels::expm1_nonpos`]).
//! The crate's baseline is x86-64-v3 (AVX2 + FMA): `mul_add` is then one instruction.

pub mod adam;
pub mod io;
pub mod kernels;
pub mod mlp;
pub mod par;
pub mod shape;

pub use adam::{clip_grad_norm, polyak_update, Adam};
pub use mlp::{Mlp, Workspace, DEFAULT_CHUNK_ROWS};
