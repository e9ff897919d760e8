//! The kernels' no-allocation contract: once a `Cache` / `StepWorkspace` is sized,
//! `forward`, `backward` and `step` do not touch the heap.
//!
//! Counting needs a global allocator, which is `unsafe` to implement; this test binary
//! is the only place in the crate that allows it. Counts are per thread, so other tests
//! running concurrently do not disturb them.
#![allow(unsafe_code)]

use portpilot_protocol::policy::Architecture;
use portpilot_protocol::{ACTION_DIM, OBS_DIM};
use portpilot_trainer::net::{
    Cache, Params, Sequences, StepWorkspace, backward, forward, reset_state,
};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

fn bump() {
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        bump();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_during(f: impl FnOnce()) -> u64 {
    let before = ALLOCS.with(Cell::get);
    f();
    ALLOCS.with(Cell::get) - before
}

#[test]
fn forward_backward_and_step_do_not_allocate_once_sized() {
    let arch = Architecture::new(OBS_DIM as u32, 128, 128, [128, 128], ACTION_DIM as u32);
    let p = Params::init(&arch, 3);
    let d = p.dims();
    let (t, b) = (16, 64);
    let n = t * b;
    let obs: Vec<f32> = (0..n * d.i0)
        .map(|k| (k % 101) as f32 / 50.0 - 1.0)
        .collect();
    let mut first = vec![false; n];
    first[5 * b + 3] = true;
    let (h0, c0) = (vec![0.1f32; b * d.h], vec![-0.2f32; b * d.h]);
    let seq = Sequences {
        t,
        b,
        obs: &obs,
        first: &first,
        h0: &h0,
        c0: &c0,
    };
    let (d_mean, d_value, d_ls) = (vec![0.1f32; n * d.a], vec![0.2f32; n], vec![0.0f32; d.a]);
    // The counter sees allocations (so a zero below means something).
    assert!(allocations_during(|| drop(std::hint::black_box(vec![0u8; 64]))) > 0);
    let mut cache = Cache::new(d);
    let mut g = p.zeros_like();
    // Sizing run.
    forward(&p, &seq, &mut cache);
    backward(&p, &mut cache, &d_mean, &d_value, &d_ls, &mut g);
    let count = allocations_during(|| {
        for _ in 0..3 {
            forward(&p, &seq, &mut cache);
            backward(&p, &mut cache, &d_mean, &d_value, &d_ls, &mut g);
        }
        // A smaller minibatch reuses the buffers too.
        let small = Sequences {
            t: 4,
            b,
            obs: &obs[..4 * b * d.i0],
            first: &first[..4 * b],
            h0: &h0,
            c0: &c0,
        };
        forward(&p, &small, &mut cache);
        backward(
            &p,
            &mut cache,
            &d_mean[..4 * b * d.a],
            &d_value[..4 * b],
            &d_ls,
            &mut g,
        );
    });
    assert_eq!(count, 0, "forward/backward allocated {count} times");

    let mut ws = StepWorkspace::new(d, b);
    let (mut h, mut c) = (h0.clone(), c0.clone());
    let count = allocations_during(|| {
        for s in 0..t {
            reset_state(&first[s * b..(s + 1) * b], &mut h, &mut c);
            ws.step(&p, &obs[s * b * d.i0..(s + 1) * b * d.i0], &mut h, &mut c);
        }
    });
    assert_eq!(count, 0, "step allocated {count} times");
}
