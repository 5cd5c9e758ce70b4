//! The multilayer perceptron: ELU (α = 1) hidden layers, linear output, f32 parameters in one
//! flat vector.

use super::kernels::{self, gemm, gemm_elu, Init, Scratch, View, ViewMut, KC, MR, NR};
use super::par::{governor, split, team, Pieces};
use crate::base::seed::Stream;
use std::sync::Mutex;

/// Default rows per cache chunk of [`Workspace`] (a multiple of [`KC`]).
pub const DEFAULT_CHUNK_ROWS: usize = 512;

/// [`Mlp::infer`]'s per-thread temporaries, kept between calls: two chunk-sized activation
/// buffers and the packing buffers (allocating them per call cost page faults and zeroing in
/// SAC, which infers several times per timestep). They hold no state across calls: every
/// value read is written first in the same call, and packed weights are forgotten at the start
/// of each pass.
#[derive(Default)]
struct InferBuffers {
    tmp: [Vec<f32>; 2],
    scratch: Scratch,
}

/// The smallest piece of rows a thread of a team takes in a forward pass (a multiple of every
/// tile's MR): smaller pieces cost more in per-call overhead than they gain in balance.
const PIECE_MIN_ROWS: usize = 48;

/// Partial-gradient slots per team thread in the block-split backward: how far a thread may
/// run ahead of a slower one's block (each slot holds one copy of the parameters).
const PARTIAL_SLOTS_PER_THREAD: usize = 4;

/// The pieces of rows of one forward pass of `batch` rows: on one thread pieces of `chunk`; on
/// a team guided pieces ([`super::par::guided_pieces`]), so a thread that a busy machine slows
/// takes fewer. Rows are independent in a forward pass, so who computes a piece changes no bit.
fn row_pieces(batch: usize, threads: usize, chunk: usize) -> Pieces {
    Pieces::new(if threads <= 1 {
        (0..batch)
            .step_by(chunk.max(1))
            .map(|c0| (c0, chunk.min(batch - c0)))
            .collect()
    } else {
        super::par::guided_pieces(batch, threads, PIECE_MIN_ROWS, chunk, MR)
    })
}

thread_local! {
    static INFER_BUFFERS: std::cell::RefCell<InferBuffers> = std::cell::RefCell::default();
}

/// A fully connected network `sizes[0] → sizes[1] → … → sizes[L]` with ELU (α = 1) after
/// every hidden layer and a linear output layer (the paper's 20 → 256 → 128 → out).
///
/// **Parameter layout** (the same for [`Mlp::params`] and every gradient vector): for each
/// layer `l` in order, the weight `W_l` as `[out × in]` row-major (PyTorch's `nn.Linear.weight`
/// layout), then the bias `b_l` (`out` values). [`Mlp::layer_offsets`] gives the offsets.
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp {
    sizes: Vec<usize>,
    params: Vec<f32>,
}

#[derive(Clone, Copy)]
struct Ptr(*mut f32);
// SAFETY: used only to hand disjoint regions to the team's threads.
unsafe impl Send for Ptr {}
unsafe impl Sync for Ptr {}
impl Ptr {
    #[inline]
    fn get(self) -> *mut f32 {
        self.0
    }
}

fn count_params(sizes: &[usize]) -> usize {
    sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
}

impl Mlp {
    /// A network with all parameters zero.
    ///
    /// # Panics
    /// If `sizes` has fewer than two entries or any entry is 0.
    pub fn zeros(sizes: &[usize]) -> Mlp {
        assert!(
            sizes.len() >= 2,
            "an Mlp needs at least an input and an output size"
        );
        assert!(
            sizes.iter().all(|&s| s > 0),
            "layer sizes must be positive: {sizes:?}"
        );
        Mlp {
            sizes: sizes.to_vec(),
            params: vec![0.0; count_params(sizes)],
        }
    }

    /// PyTorch-default initialisation (`nn.Linear.reset_parameters`): every weight and bias of
    /// a layer with `fan_in` inputs is `U(−1/√fan_in, 1/√fan_in)` (Kaiming-uniform with
    /// a = √5), drawn with [`Stream::range_f32`] in parameter-layout order (layer 0 weights
    /// row-major, layer 0 bias, layer 1 weights, …).
    ///
    /// # Panics
    /// As [`Mlp::zeros`].
    pub fn new(sizes: &[usize], rng: &mut Stream) -> Mlp {
        let mut m = Mlp::zeros(sizes);
        let mut off = 0;
        for w in sizes.windows(2) {
            let bound = (1.0 / (w[0] as f64).sqrt()) as f32;
            for p in &mut m.params[off..off + w[0] * w[1] + w[1]] {
                *p = rng.range_f32(-bound, bound);
            }
            off += w[0] * w[1] + w[1];
        }
        m
    }

    /// A network from sizes and a parameter vector in the layout above; `None` if the length
    /// does not match or a size is invalid.
    pub fn from_params(sizes: &[usize], params: Vec<f32>) -> Option<Mlp> {
        if sizes.len() < 2 || sizes.contains(&0) || params.len() != count_params(sizes) {
            return None;
        }
        Some(Mlp {
            sizes: sizes.to_vec(),
            params,
        })
    }

    /// Layer sizes `[in, hidden…, out]`.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }
    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.sizes[0]
    }
    /// Output width.
    pub fn output_dim(&self) -> usize {
        *self.sizes.last().unwrap()
    }
    /// Number of linear layers (`sizes.len() − 1`).
    pub fn num_layers(&self) -> usize {
        self.sizes.len() - 1
    }
    /// Total number of parameters.
    pub fn num_params(&self) -> usize {
        self.params.len()
    }
    /// All parameters, flat (layout in the type docs).
    pub fn params(&self) -> &[f32] {
        &self.params
    }
    /// All parameters, flat and writable (for the optimiser, polyak averaging, loading).
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }
    /// A zeroed gradient vector of the parameter layout.
    pub fn zero_grads(&self) -> Vec<f32> {
        vec![0.0; self.params.len()]
    }
    /// `(weight offset, bias offset)` of layer `l` in the flat layout.
    ///
    /// # Panics
    /// If `l >= num_layers()`.
    pub fn layer_offsets(&self, l: usize) -> (usize, usize) {
        assert!(l < self.num_layers());
        let off = count_params(&self.sizes[..=l]);
        (off, off + self.sizes[l] * self.sizes[l + 1])
    }
    /// Weight of layer `l`, `[out × in]` row-major.
    pub fn weight(&self, l: usize) -> &[f32] {
        let (w, b) = self.layer_offsets(l);
        &self.params[w..b]
    }
    /// Bias of layer `l`.
    pub fn bias(&self, l: usize) -> &[f32] {
        let (_, b) = self.layer_offsets(l);
        &self.params[b..b + self.sizes[l + 1]]
    }

    fn max_hidden(&self) -> usize {
        self.sizes[1..self.sizes.len() - 1]
            .iter()
            .copied()
            .max()
            .unwrap_or(0)
    }

    /// Runs every layer over each piece of rows `(c0, rows)` that `next()` hands out, until it
    /// answers `None`. `io(l, c0)`: pointers to the input / output of layer `l` for the piece
    /// starting at row `c0`.
    unsafe fn forward_rows(
        &self,
        next: &dyn Fn() -> Option<(usize, usize)>,
        s: &mut Scratch,
        io: &dyn Fn(usize, usize) -> (*const f32, *mut f32),
    ) {
        let l_count = self.num_layers();
        // The weights are constant during the pass: each layer's packed B is reused by every
        // piece (and forgotten first: the weights may have changed since the last pass).
        s.forget_packed();
        s.b_is_constant = true;
        while let Some((c0, rows)) = next() {
            for l in 0..l_count {
                let (k, n) = (self.sizes[l], self.sizes[l + 1]);
                let (wo, bo) = self.layer_offsets(l);
                let w = self.params.as_ptr().add(wo);
                let (src, dst) = io(l, c0);
                let bias = self.params.as_ptr().add(bo);
                // Hidden layers: ELU applied as each tile is stored.
                let f = if l + 1 < l_count { gemm_elu } else { gemm };
                f(
                    rows,
                    n,
                    k,
                    View {
                        ptr: src,
                        rs: k,
                        cs: 1,
                    },
                    View {
                        ptr: w,
                        rs: 1,
                        cs: k,
                    },
                    ViewMut {
                        ptr: dst,
                        rs: n,
                        cs: 1,
                    },
                    Init::Bias(bias),
                    s,
                );
            }
        }
        s.b_is_constant = false;
    }

    /// Forward pass of `batch` rows `x` (`[batch × in]` row-major) keeping the activations in
    /// `ws` for [`Mlp::backward`]; returns the output `[batch × out]`. `threads` counts the
    /// calling thread (0 is taken as 1); the bytes are identical for any `threads` and any
    /// chunk size.
    ///
    /// # Panics
    /// If `x.len() != batch * input_dim()`.
    pub fn forward<'w>(
        &self,
        ws: &'w mut Workspace,
        x: &[f32],
        batch: usize,
        threads: usize,
    ) -> &'w [f32] {
        assert_eq!(
            x.len(),
            batch * self.input_dim(),
            "input must be [batch × in]"
        );
        let threads = governor::effective(threads.max(1));
        ws.prepare(self, batch, threads);
        ws.acts[0].copy_from_slice(x);
        let ptrs: Vec<Ptr> = ws.acts.iter_mut().map(|a| Ptr(a.as_mut_ptr())).collect();
        let pieces = row_pieces(batch, threads, ws.chunk_rows);
        let scratch = &ws.scratch;
        let sizes = &self.sizes;
        team(threads, |tid, _| {
            let mut s = scratch[tid].lock().unwrap();
            let io = |l: usize, c0: usize| {
                (
                    ptrs[l].get().wrapping_add(c0 * sizes[l]) as *const f32,
                    ptrs[l + 1].get().wrapping_add(c0 * sizes[l + 1]),
                )
            };
            // SAFETY: each piece of rows goes to one thread, which alone writes its rows of
            // the activation buffers.
            pieces.take(tid, |next| unsafe { self.forward_rows(next, &mut s, &io) });
        });
        ws.has_forward = true;
        &ws.acts[self.num_layers()]
    }

    /// Forward-only inference into `out` (`[batch × out]`), no workspace needed; the same
    /// bytes as [`Mlp::forward`].
    ///
    /// # Panics
    /// If the slice lengths do not match `batch`.
    pub fn infer(&self, x: &[f32], batch: usize, out: &mut [f32], threads: usize) {
        assert_eq!(
            x.len(),
            batch * self.input_dim(),
            "input must be [batch × in]"
        );
        assert_eq!(
            out.len(),
            batch * self.output_dim(),
            "output must be [batch × out]"
        );
        let threads = governor::effective(threads.max(1));
        let chunk = DEFAULT_CHUNK_ROWS.min(batch.max(1));
        let pieces = row_pieces(batch, threads, chunk);
        let hidden = self.max_hidden();
        let xp = Ptr(x.as_ptr() as *mut f32);
        let op = Ptr(out.as_mut_ptr());
        let l_count = self.num_layers();
        let sizes = &self.sizes;
        team(threads, |tid, _| {
            INFER_BUFFERS.with_borrow_mut(|bufs| {
                let InferBuffers { tmp, scratch: s } = bufs;
                for t in tmp.iter_mut() {
                    if t.len() < chunk * hidden {
                        t.resize(chunk * hidden, 0.0);
                    }
                }
                let t = [Ptr(tmp[0].as_mut_ptr()), Ptr(tmp[1].as_mut_ptr())];
                let io = |l: usize, c0: usize| {
                    let src = if l == 0 {
                        xp.get().wrapping_add(c0 * sizes[0])
                    } else {
                        t[(l - 1) % 2].get()
                    };
                    let dst = if l + 1 == l_count {
                        op.get().wrapping_add(c0 * sizes[l_count])
                    } else {
                        t[l % 2].get()
                    };
                    (src as *const f32, dst)
                };
                // SAFETY: each piece of rows goes to one thread, which alone writes its rows of
                // `out`; the temporaries are the thread's own.
                pieces.take(tid, |next| unsafe { self.forward_rows(next, s, &io) });
            });
        });
    }

    /// Backward pass after [`Mlp::forward`] on the same `ws`: given `dout = ∂L/∂output`
    /// (`[batch × out]`), **adds** `∂L/∂θ` to `grads` (parameter layout; zero it first with
    /// `grads.fill(0.0)` or [`Mlp::zero_grads`]), and if `dinput` is given **overwrites** it
    /// with `∂L/∂input` (`[batch × in]`).
    ///
    /// The weight gradient reduces over the batch in fixed blocks of [`KC`] rows, added in
    /// order. On one thread, or for a batch of fewer than `threads` blocks, threads split
    /// output features; otherwise each claims whole blocks as it becomes free and the block
    /// sums are added in block order (see `backward_by_blocks`). Either way every gradient
    /// element sees the same operations, so the bytes do not depend on `threads` or the
    /// workspace's chunk size.
    ///
    /// # Panics
    /// If `ws` holds no forward pass of this network's shape, or slice lengths are wrong.
    pub fn backward(
        &self,
        ws: &mut Workspace,
        dout: &[f32],
        grads: &mut [f32],
        dinput: Option<&mut [f32]>,
        threads: usize,
    ) {
        self.check_backward_args(ws, dout, grads, dinput.as_deref());
        let batch = ws.batch;
        let threads = governor::effective(threads.max(1));
        ws.prepare_backward(self, threads);
        if threads > 1 && batch >= threads * KC {
            self.backward_by_blocks(ws, dout, grads, dinput, threads);
            return;
        }
        let want_dx = dinput.is_some();
        let dx = Ptr(dinput.map_or(std::ptr::null_mut(), |d| d.as_mut_ptr()));
        let acts: Vec<Ptr> = ws.acts.iter_mut().map(|a| Ptr(a.as_mut_ptr())).collect();
        let gb = [Ptr(ws.gbuf[0].as_mut_ptr()), Ptr(ws.gbuf[1].as_mut_ptr())];
        let gp = Ptr(grads.as_mut_ptr());
        let dp = Ptr(dout.as_ptr() as *mut f32);
        let chunk = ws.chunk_rows;
        let scratch = &ws.scratch;
        let sizes = &self.sizes;
        let l_count = self.num_layers();
        let wp = Ptr(self.params.as_ptr() as *mut f32);
        team(threads, |tid, bar| {
            let mut s = scratch[tid].lock().unwrap();
            // Phase C's B operand (the weights) is constant during the pass; see forward_rows.
            s.forget_packed();
            let mut c0 = 0;
            while c0 < batch {
                let rows = chunk.min(batch - c0);
                for l in (0..l_count).rev() {
                    let (k_in, n_out) = (sizes[l], sizes[l + 1]);
                    let (wo, bo) = self.layer_offsets(l);
                    // dZ of layer l for this chunk, `rows × n_out`.
                    let dz = if l + 1 == l_count {
                        dp.get().wrapping_add(c0 * n_out)
                    } else {
                        gb[l % 2].get()
                    };
                    let a_in = acts[l].get().wrapping_add(c0 * k_in);
                    let layer = LayerChunk {
                        rows,
                        k_in,
                        n_out,
                        dz,
                        a_in,
                        threads,
                        tid,
                    };
                    // SAFETY: phase B writes only this thread's output features of dW/db;
                    // phase C only this thread's rows of the next dZ (or dinput). All reads
                    // of a dZ buffer finish before the barrier that precedes its next write.
                    unsafe {
                        // Phase B: dW += dZᵀ·A, db += colsum(dZ), split over output features.
                        layer.weight_grad(gp.get().add(wo), gp.get().add(bo), &mut s);
                        // Phase C: dA = dZ·W over this thread's rows, then ELU'.
                        if l > 0 || want_dx {
                            let dst = if l > 0 {
                                gb[(l - 1) % 2].get()
                            } else {
                                dx.get().add(c0 * k_in)
                            };
                            layer.input_grad(wp.get().add(wo), dst, l > 0, &mut s);
                        }
                    }
                    bar.wait();
                }
                c0 += rows;
            }
        });
    }

    /// [`Mlp::backward`] on `threads` > 1 threads for a batch of at least `threads` blocks of
    /// [`KC`] rows: each thread takes the next unclaimed block from a shared counter, runs
    /// every layer's backward step on that block alone, its weight and bias gradients stored
    /// into a partial (one of [`PARTIAL_SLOTS_PER_THREAD`]` · threads` slots, block `b` in slot
    /// `b mod slots`). The partials are added to `grads` in block order, by whichever thread
    /// finds the next one finished (never waiting for it). That is the
    /// operation sequence of the one-thread pass (`c = c + chain` per block in order, the chain
    /// starting from +0.0, so `0.0 + chain` stored in a partial is the chain itself), so the
    /// bytes are those of any other team size or order of claims.
    ///
    /// Against splitting every product between the threads, no thread waits between layers
    /// and none packs the other's activations. Against handing the blocks out in turn, a
    /// thread that a busy machine slows takes fewer blocks instead of holding the other at a
    /// barrier. A thread waits only for its slot to be free (the block `slots` earlier added).
    fn backward_by_blocks(
        &self,
        ws: &mut Workspace,
        dout: &[f32],
        grads: &mut [f32],
        dinput: Option<&mut [f32]>,
        threads: usize,
    ) {
        use std::sync::atomic::{AtomicUsize, Ordering};
        let batch = ws.batch;
        let p_len = self.num_params();
        ws.prepare_partials(threads, p_len);
        let want_dx = dinput.is_some();
        let dx = Ptr(dinput.map_or(std::ptr::null_mut(), |d| d.as_mut_ptr()));
        let acts: Vec<Ptr> = ws.acts.iter_mut().map(|a| Ptr(a.as_mut_ptr())).collect();
        let parts: Vec<Ptr> = ws
            .partials
            .iter_mut()
            .map(|p| Ptr(p.as_mut_ptr()))
            .collect();
        let slots = parts.len();
        let gb = [Ptr(ws.gbuf[0].as_mut_ptr()), Ptr(ws.gbuf[1].as_mut_ptr())];
        let gp = Ptr(grads.as_mut_ptr());
        let dp = Ptr(dout.as_ptr() as *mut f32);
        let scratch = &ws.scratch;
        let sizes = &self.sizes;
        let l_count = self.num_layers();
        let hidden = self.max_hidden();
        let wp = Ptr(self.params.as_ptr() as *mut f32);
        let blocks = batch.div_ceil(KC);
        let pieces = Pieces::new(
            (0..blocks)
                .map(|b| (b * KC, KC.min(batch - b * KC)))
                .collect(),
        );
        // The blocks added to `grads` so far (in order); per slot, 1 + the block whose partial
        // it holds complete; who adds.
        let added = AtomicUsize::new(0);
        let done: Vec<AtomicUsize> = (0..slots).map(|_| AtomicUsize::new(0)).collect();
        let adder = Mutex::new(());
        team(threads, |tid, bar| {
            let mut s = scratch[tid].lock().unwrap();
            s.forget_packed();
            // This thread's rows of the dZ buffers: its own, whatever layer the others are at.
            let own = tid * KC * hidden;
            // Whether the next block in order is finished and not yet added.
            let next_ready = || {
                let a = added.load(Ordering::SeqCst);
                a < blocks && done[a % slots].load(Ordering::SeqCst) == a + 1
            };
            pieces.take(tid, |next| {
                while let Some((r0, rows)) = next() {
                    let b = r0 / KC;
                    let part = parts[b % slots].get();
                    // The slot's previous block must have been added.
                    bar.wait_until(|| added.load(Ordering::Acquire) + slots > b);
                    for l in (0..l_count).rev() {
                        let (k_in, n_out) = (sizes[l], sizes[l + 1]);
                        let (wo, bo) = self.layer_offsets(l);
                        let dz = if l + 1 == l_count {
                            dp.get().wrapping_add(r0 * n_out)
                        } else {
                            gb[l % 2].get().wrapping_add(own)
                        };
                        let layer = LayerChunk {
                            rows,
                            k_in,
                            n_out,
                            dz,
                            a_in: acts[l].get().wrapping_add(r0 * k_in),
                            threads: 1,
                            tid: 0,
                        };
                        // SAFETY: the partial slot (free: its last block was added, Acquire above),
                        // the dZ rows and the dinput rows written here are this thread's alone.
                        unsafe {
                            let (dw, db) = (part.add(wo), part.add(bo));
                            std::ptr::write_bytes(db, 0, n_out);
                            weight_grad_product(
                                n_out,
                                n_out,
                                k_in,
                                rows,
                                dz,
                                layer.a_in,
                                dw,
                                Init::Zero,
                                &mut s,
                            );
                            let dzv = View {
                                ptr: dz,
                                rs: n_out,
                                cs: 1,
                            };
                            kernels::colsum_acc(rows, n_out, dzv, db);
                            if l > 0 || want_dx {
                                let dst = if l > 0 {
                                    gb[(l - 1) % 2].get().add(own)
                                } else {
                                    dx.get().add(r0 * k_in)
                                };
                                layer.input_grad(wp.get().add(wo), dst, l > 0, &mut s);
                            }
                        }
                    }
                    done[b % slots].store(b + 1, Ordering::SeqCst);
                    // Whoever holds the adder adds every finished block in order. One that finds it
                    // held leaves the work to the holder, which looks again after letting go (so a
                    // block finished meanwhile is not left behind).
                    loop {
                        let Ok(_adding) = adder.try_lock() else { break };
                        while next_ready() {
                            let a = added.load(Ordering::SeqCst);
                            // SAFETY: the adder alone writes `grads`; block `a`'s partial is
                            // complete (its `done` mark) and its slot is not reused before
                            // `added` passes `a`.
                            unsafe {
                                let g = std::slice::from_raw_parts_mut(gp.get(), p_len);
                                let p = std::slice::from_raw_parts(parts[a % slots].get(), p_len);
                                for (g, &p) in g.iter_mut().zip(p) {
                                    *g += p;
                                }
                            }
                            added.store(a + 1, Ordering::SeqCst);
                        }
                        drop(_adding);
                        if !next_ready() {
                            break;
                        }
                    }
                }
            });
        });
        assert_eq!(
            added.load(Ordering::SeqCst),
            blocks,
            "every block's gradient is added"
        );
    }

    /// The checks of [`Mlp::backward`]'s arguments (see its panics).
    fn check_backward_args(
        &self,
        ws: &Workspace,
        dout: &[f32],
        grads: &[f32],
        dinput: Option<&[f32]>,
    ) {
        assert!(
            ws.has_forward && ws.sizes == self.sizes,
            "backward needs a forward pass of this network in the workspace"
        );
        let batch = ws.batch;
        assert_eq!(
            dout.len(),
            batch * self.output_dim(),
            "dout must be [batch × out]"
        );
        assert_eq!(
            grads.len(),
            self.num_params(),
            "grads must have num_params() entries"
        );
        if let Some(d) = dinput {
            assert_eq!(
                d.len(),
                batch * self.input_dim(),
                "dinput must be [batch × in]"
            );
        }
    }
}

/// One layer's backward step on one chunk of rows, as thread `tid` of a team of `threads`
/// sees it ([`Mlp::backward`]).
#[derive(Clone, Copy)]
struct LayerChunk {
    /// Rows in the chunk.
    rows: usize,
    /// Input features of the layer.
    k_in: usize,
    /// Output features of the layer.
    n_out: usize,
    /// dZ of the layer for the chunk, `rows × n_out` row-major.
    dz: *const f32,
    /// The layer's input activations for the chunk, `rows × k_in` row-major.
    a_in: *const f32,
    threads: usize,
    tid: usize,
}

/// Whether a layer's weight gradient `dW += dZᵀ·A` runs with the output features as the
/// product's rows (M = `n_out`, N = `k_in`), else as its columns (storing dWᵀ): the orientation
/// of less padded tile work, the second needing to win by more than 10 % because it stores with
/// a stride (element by element).
pub(crate) fn weight_grad_outputs_as_rows(n_out: usize, k_in: usize) -> bool {
    let cost1 = n_out.div_ceil(MR) * MR * k_in.div_ceil(NR) * NR * 9;
    let cost2 = k_in.div_ceil(MR) * MR * n_out.div_ceil(NR) * NR * 10;
    cost1 <= cost2
}

/// `dW[nj × k_in] += dZᵀ·A` for `nj` output features of a layer of `n_out` outputs over `rows`
/// rows, in the orientation [`weight_grad_outputs_as_rows`] picks for the whole layer: `dz`
/// points at the first feature's column of `dZ` (`rows × n_out` row-major), `a_in` at `A`
/// (`rows × k_in`), `dw` at the first feature's row of `dW`. `init`: [`Init::Accumulate`]
/// (`dW +=`) or [`Init::Zero`] (`dW =`, a partial that is added to the gradient later).
///
/// # Safety
/// The pointers must cover those shapes; `dw` must alias neither input.
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn weight_grad_product(
    nj: usize,
    n_out: usize,
    k_in: usize,
    rows: usize,
    dz: *const f32,
    a_in: *const f32,
    dw: *mut f32,
    init: Init,
    s: &mut Scratch,
) {
    let dz = View {
        ptr: dz,
        rs: n_out,
        cs: 1,
    };
    let a = View {
        ptr: a_in,
        rs: k_in,
        cs: 1,
    };
    let dw = ViewMut {
        ptr: dw,
        rs: k_in,
        cs: 1,
    };
    if weight_grad_outputs_as_rows(n_out, k_in) {
        // M = out features, N = in features.
        gemm(nj, k_in, rows, dz.t(), a, dw, init, s);
    } else {
        // M = in features, N = out features (dWᵀ = Aᵀ·dZ).
        gemm(k_in, nj, rows, a.t(), dz, dw.t(), init, s);
    }
}

impl LayerChunk {
    /// Phase B: `dW += dZᵀ·A` into `dw` (`[n_out × k_in]`), `db += colsum(dZ)` into `db`,
    /// over this thread's output features.
    ///
    /// Safety: the pointers are valid for the layer's shapes; no other thread writes this
    /// thread's output features.
    #[inline]
    unsafe fn weight_grad(self, dw: *mut f32, db: *mut f32, s: &mut Scratch) {
        let LayerChunk {
            rows,
            k_in,
            n_out,
            dz,
            a_in,
            threads,
            tid,
        } = self;
        let outputs_as_rows = weight_grad_outputs_as_rows(n_out, k_in);
        let (j0, j1) = if outputs_as_rows {
            split(n_out, threads, tid, MR)
        } else {
            split(n_out, threads, tid, NR)
        };
        if j1 > j0 {
            let nj = j1 - j0;
            weight_grad_product(
                nj,
                n_out,
                k_in,
                rows,
                dz.add(j0),
                a_in,
                dw.add(j0 * k_in),
                Init::Accumulate,
                s,
            );
            kernels::colsum_acc(
                rows,
                nj,
                View {
                    ptr: dz.add(j0),
                    rs: n_out,
                    cs: 1,
                },
                db.add(j0),
            );
        }
    }

    /// Phase C: `dA = dZ·W` (`w`: `[n_out × k_in]`) into `dst` (`rows × k_in`) over this
    /// thread's rows, then ELU' in place where `elu`.
    ///
    /// Safety: the pointers are valid for the layer's shapes; no other thread writes this
    /// thread's rows of `dst`.
    #[inline]
    unsafe fn input_grad(self, w: *const f32, dst: *mut f32, elu: bool, s: &mut Scratch) {
        let LayerChunk {
            rows,
            k_in,
            n_out,
            dz,
            a_in,
            threads,
            tid,
        } = self;
        let (i0, i1) = split(rows, threads, tid, MR);
        if i1 > i0 {
            s.b_is_constant = true;
            gemm(
                i1 - i0,
                k_in,
                n_out,
                View {
                    ptr: dz.add(i0 * n_out),
                    rs: n_out,
                    cs: 1,
                },
                View {
                    ptr: w,
                    rs: k_in,
                    cs: 1,
                },
                ViewMut {
                    ptr: dst.add(i0 * k_in),
                    rs: k_in,
                    cs: 1,
                },
                Init::Zero,
                s,
            );
            s.b_is_constant = false;
            if elu {
                let g = std::slice::from_raw_parts_mut(dst.add(i0 * k_in), (i1 - i0) * k_in);
                let a = std::slice::from_raw_parts(a_in.add(i0 * k_in), (i1 - i0) * k_in);
                kernels::elu_backward_inplace(g, a);
            }
        }
    }
}

/// Reusable buffers for [`Mlp::forward`] / [`Mlp::backward`]: the activations of the last
/// forward pass (`batch × width` per layer), chunk-sized gradient buffers and per-thread
/// packing buffers. Grows as needed; one workspace per network (or reuse it sequentially).
pub struct Workspace {
    chunk_rows: usize,
    batch: usize,
    sizes: Vec<usize>,
    has_forward: bool,
    acts: Vec<Vec<f32>>,
    gbuf: [Vec<f32>; 2],
    /// Partial gradients of the block-split backward, [`PARTIAL_SLOTS_PER_THREAD`] per thread.
    partials: Vec<Vec<f32>>,
    scratch: Vec<Mutex<Scratch>>,
}

impl Default for Workspace {
    fn default() -> Self {
        Workspace::new()
    }
}

impl Workspace {
    /// A workspace with the default chunk of [`DEFAULT_CHUNK_ROWS`] rows.
    pub fn new() -> Workspace {
        Workspace::with_chunk_rows(DEFAULT_CHUNK_ROWS)
    }

    /// A workspace processing batches in chunks of `chunk_rows` rows (cache blocking). The
    /// results are the same bytes for every allowed value.
    ///
    /// # Panics
    /// If `chunk_rows` is 0 or not a multiple of [`KC`] (256).
    pub fn with_chunk_rows(chunk_rows: usize) -> Workspace {
        assert!(
            chunk_rows > 0 && chunk_rows.is_multiple_of(KC),
            "chunk_rows must be a positive multiple of {KC}"
        );
        Workspace {
            chunk_rows,
            batch: 0,
            sizes: Vec::new(),
            has_forward: false,
            acts: Vec::new(),
            gbuf: [Vec::new(), Vec::new()],
            partials: Vec::new(),
            scratch: Vec::new(),
        }
    }

    /// Rows per chunk.
    pub fn chunk_rows(&self) -> usize {
        self.chunk_rows
    }

    /// Activations of the last forward pass: index 0 is the input, `l + 1` the output of layer
    /// `l` (after ELU for hidden layers), each `[batch × width]`.
    pub fn activations(&self) -> &[Vec<f32>] {
        &self.acts
    }

    fn ensure_threads(&mut self, threads: usize) {
        while self.scratch.len() < threads.max(1) {
            self.scratch.push(Mutex::new(Scratch::default()));
        }
    }

    fn prepare(&mut self, mlp: &Mlp, batch: usize, threads: usize) {
        self.ensure_threads(threads);
        self.batch = batch;
        self.sizes.clear();
        self.sizes.extend_from_slice(&mlp.sizes);
        self.acts.resize_with(mlp.sizes.len(), Vec::new);
        for (a, &w) in self.acts.iter_mut().zip(&mlp.sizes) {
            a.resize(batch * w, 0.0);
        }
        self.has_forward = false;
    }

    fn prepare_partials(&mut self, threads: usize, params: usize) {
        self.partials
            .resize_with(PARTIAL_SLOTS_PER_THREAD * threads, Vec::new);
        for p in &mut self.partials {
            p.resize(params, 0.0);
        }
    }

    fn prepare_backward(&mut self, mlp: &Mlp, threads: usize) {
        self.ensure_threads(threads);
        let rows = (threads * KC).max(self.chunk_rows.min(self.batch.max(1)));
        let need = rows * mlp.max_hidden();
        for g in &mut self.gbuf {
            if g.len() < need {
                g.resize(need, 0.0);
            }
        }
    }
}
