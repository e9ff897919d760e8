//! Data-parallel forward/backward: the `B` sequences of a minibatch split across threads,
//! each shard with its own [`Cache`] and gradient arena, gradients summed at the end.
//!
//! Sequences are independent, so a shard computes exactly what the single-threaded
//! kernels compute on its slots; only the order of the final gradient sum differs.
//! Threads are scoped (`std::thread::scope`) and spawned per call, tens of microseconds
//! against the milliseconds of a minibatch; spawning allocates, so unlike the bare
//! kernels this runner is not allocation-free. Shard 0 runs on the calling thread and
//! adds straight into the caller's gradient arena. Measurements: `net` module docs.

use super::Dims;
use super::arena::{Grads, Params};
use super::lstm::{Cache, Outputs, Sequences, StateGrads, backward, forward};

/// One shard: slots `b0..b1` of the minibatch, gathered into contiguous buffers.
#[derive(Debug, Clone)]
struct Shard {
    /// First slot of the minibatch.
    b0: usize,
    /// One past the last slot.
    b1: usize,
    /// Sequences `B` of the whole minibatch.
    b: usize,
    cache: Cache,
    /// `[T, Bk, I0]` this shard's observations.
    obs: Vec<f32>,
    /// `[T, Bk]` reset flags.
    first: Vec<bool>,
    /// `[Bk, H]` initial hidden state.
    h0: Vec<f32>,
    /// `[Bk, H]` initial cell state.
    c0: Vec<f32>,
    /// `[T, Bk, A]` upstream gradient at the means.
    d_mean: Vec<f32>,
    /// `[T, Bk]` upstream gradient at the values.
    d_value: Vec<f32>,
    /// This shard's gradients (unused by shard 0, which adds into the caller's).
    grads: Grads,
}

/// Copies rows `b0..b1` of every time step of `src [T, B, w]` into `dst [T, Bk, w]`.
fn gather<T: Copy + Default>(
    dst: &mut Vec<T>,
    src: &[T],
    t: usize,
    b: usize,
    w: usize,
    b0: usize,
    b1: usize,
) {
    let bk = b1 - b0;
    dst.resize(t * bk * w, T::default());
    for s in 0..t {
        dst[s * bk * w..(s + 1) * bk * w].copy_from_slice(&src[(s * b + b0) * w..(s * b + b1) * w]);
    }
}

/// The inverse of [`gather`].
fn scatter(dst: &mut [f32], src: &[f32], t: usize, b: usize, w: usize, b0: usize, b1: usize) {
    let bk = b1 - b0;
    for s in 0..t {
        dst[(s * b + b0) * w..(s * b + b1) * w].copy_from_slice(&src[s * bk * w..(s + 1) * bk * w]);
    }
}

impl Shard {
    fn forward(&mut self, p: &Params, seq: &Sequences<'_>) {
        let (t, b, d) = (seq.t, seq.b, p.dims());
        let (b0, b1) = (self.b0, self.b1);
        self.b = b;
        gather(&mut self.obs, seq.obs, t, b, d.i0, b0, b1);
        gather(&mut self.first, seq.first, t, b, 1, b0, b1);
        gather(&mut self.h0, seq.h0, 1, b, d.h, b0, b1);
        gather(&mut self.c0, seq.c0, 1, b, d.h, b0, b1);
        let local = Sequences {
            t,
            b: b1 - b0,
            obs: &self.obs,
            first: &self.first,
            h0: &self.h0,
            c0: &self.c0,
        };
        forward(p, &local, &mut self.cache);
    }

    /// Backward into `grads` (the shard's own arena when `None`).
    fn backward(
        &mut self,
        p: &Params,
        d_mean: &[f32],
        d_value: &[f32],
        d_log_std: &[f32],
        grads: Option<&mut Grads>,
    ) {
        let (t, b, d) = (self.cache.t(), self.b, p.dims());
        let (b0, b1) = (self.b0, self.b1);
        gather(&mut self.d_mean, d_mean, t, b, d.a, b0, b1);
        gather(&mut self.d_value, d_value, t, b, 1, b0, b1);
        let g = match grads {
            Some(g) => g,
            None => {
                self.grads.fill_zero();
                &mut self.grads
            }
        };
        backward(
            p,
            &mut self.cache,
            &self.d_mean,
            &self.d_value,
            d_log_std,
            g,
        );
    }
}

/// Forward/backward over a minibatch with its `B` sequences split across threads.
#[derive(Debug, Clone)]
pub struct ShardedNet {
    dims: Dims,
    threads: usize,
    t: usize,
    b: usize,
    shards: Vec<Shard>,
    /// `[A]` zeros: the `log_std` gradient is added once, by shard 0.
    zeros_a: Vec<f32>,
    /// `[T, B, A]`.
    mean: Vec<f32>,
    /// `[T, B]`.
    value: Vec<f32>,
    /// `[B, H]`.
    h_last: Vec<f32>,
    /// `[B, H]`.
    c_last: Vec<f32>,
    /// `[B, H]`.
    d_h0: Vec<f32>,
    /// `[B, H]`.
    d_c0: Vec<f32>,
}

impl ShardedNet {
    /// A sharded runner for networks shaped like `params`, on `threads` threads (at
    /// least 1; a minibatch with fewer sequences than threads uses fewer).
    pub fn new(params: &Params, threads: usize) -> Self {
        let dims = params.dims();
        let threads = threads.max(1);
        let shards = (0..threads)
            .map(|_| Shard {
                b0: 0,
                b1: 0,
                b: 0,
                cache: Cache::new(dims),
                obs: Vec::new(),
                first: Vec::new(),
                h0: Vec::new(),
                c0: Vec::new(),
                d_mean: Vec::new(),
                d_value: Vec::new(),
                grads: params.zeros_like(),
            })
            .collect();
        Self {
            dims,
            threads,
            t: 0,
            b: 0,
            shards,
            zeros_a: vec![0.0; dims.a],
            mean: Vec::new(),
            value: Vec::new(),
            h_last: Vec::new(),
            c_last: Vec::new(),
            d_h0: Vec::new(),
            d_c0: Vec::new(),
        }
    }

    /// Threads this runner splits a minibatch across.
    pub fn threads(&self) -> usize {
        self.threads
    }

    fn active(&self) -> usize {
        self.threads.min(self.b).max(1)
    }

    /// [`forward`] over the minibatch, sequences split across the threads; outputs
    /// gathered back in the minibatch's `[T, B, ...]` order.
    ///
    /// # Panics
    ///
    /// As [`forward`].
    pub fn forward(&mut self, p: &Params, seq: &Sequences<'_>) -> Outputs<'_> {
        let d = self.dims;
        assert_eq!(p.dims(), d, "runner built for other dimensions");
        let (t, b) = (seq.t, seq.b);
        assert!(t * b > 0, "empty minibatch");
        assert_eq!(seq.obs.len(), t * b * d.i0, "obs is not [T, B, I0]");
        assert_eq!(seq.first.len(), t * b, "first is not [T, B]");
        assert_eq!(seq.h0.len(), b * d.h, "h0 is not [B, H]");
        assert_eq!(seq.c0.len(), b * d.h, "c0 is not [B, H]");
        self.t = t;
        self.b = b;
        let k = self.active();
        for (j, sh) in self.shards.iter_mut().enumerate() {
            sh.b0 = (j * b / k).min(b);
            sh.b1 = ((j + 1) * b / k).min(b);
        }
        let (first, rest) = self.shards[..k].split_at_mut(1);
        std::thread::scope(|s| {
            for sh in rest.iter_mut() {
                s.spawn(|| sh.forward(p, seq));
            }
            first[0].forward(p, seq);
        });
        self.mean.resize(t * b * d.a, 0.0);
        self.value.resize(t * b, 0.0);
        self.h_last.resize(b * d.h, 0.0);
        self.c_last.resize(b * d.h, 0.0);
        for sh in &self.shards[..k] {
            let o = sh.cache.outputs();
            scatter(&mut self.mean, o.mean, t, b, d.a, sh.b0, sh.b1);
            scatter(&mut self.value, o.value, t, b, 1, sh.b0, sh.b1);
            scatter(&mut self.h_last, o.h_last, 1, b, d.h, sh.b0, sh.b1);
            scatter(&mut self.c_last, o.c_last, 1, b, d.h, sh.b0, sh.b1);
        }
        Outputs {
            mean: &self.mean,
            value: &self.value,
            h_last: &self.h_last,
            c_last: &self.c_last,
        }
    }

    /// [`backward`] of the last [`ShardedNet::forward`]: **adds** the minibatch's
    /// parameter gradients into `grads` and returns the initial-state gradients.
    ///
    /// # Panics
    ///
    /// As [`backward`].
    pub fn backward(
        &mut self,
        p: &Params,
        d_mean: &[f32],
        d_value: &[f32],
        d_log_std: &[f32],
        grads: &mut Grads,
    ) -> StateGrads<'_> {
        let d = self.dims;
        let (t, b) = (self.t, self.b);
        assert!(t * b > 0, "backward before forward");
        assert_eq!(d_mean.len(), t * b * d.a, "d_mean is not [T, B, A]");
        assert_eq!(d_value.len(), t * b, "d_value is not [T, B]");
        assert_eq!(d_log_std.len(), d.a, "d_log_std is not [A]");
        let k = self.active();
        let zeros = &self.zeros_a;
        let (first, rest) = self.shards[..k].split_at_mut(1);
        std::thread::scope(|s| {
            for sh in rest.iter_mut() {
                s.spawn(|| sh.backward(p, d_mean, d_value, zeros, None));
            }
            first[0].backward(p, d_mean, d_value, d_log_std, Some(&mut *grads));
        });
        for sh in &self.shards[1..k] {
            grads.add_assign(&sh.grads);
        }
        self.d_h0.resize(b * d.h, 0.0);
        self.d_c0.resize(b * d.h, 0.0);
        for sh in &self.shards[..k] {
            let sg = sh.cache.state_grads();
            self.d_h0[sh.b0 * d.h..sh.b1 * d.h].copy_from_slice(sg.d_h0);
            self.d_c0[sh.b0 * d.h..sh.b1 * d.h].copy_from_slice(sg.d_c0);
        }
        StateGrads {
            d_h0: &self.d_h0,
            d_c0: &self.d_c0,
        }
    }
}
