//! The step path allocates nothing: a counting global allocator around many batch steps
//! (with resets, terminations and sensing) sees zero allocations, and the counter is
//! shown to be live by an allocation it must see.
#![allow(unsafe_code)] // the counting allocator is the one place that needs it

use portpilot_protocol::ActionSpec;
use portpilot_sim::batch::Batch;
use portpilot_sim::{map, stage, world::WorldConfig};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;
static ALLOCS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn batch_steps_do_not_allocate() {
    for name in ["1b", "1c", "3"] {
        let st = stage::by_name(name).unwrap();
        let m = Arc::new(map::builtin(&st.map).unwrap());
        // Two threads: the worker path is covered too.
        let mut b = Batch::new(
            st,
            m,
            &WorldConfig::default(),
            ActionSpec::default(),
            4,
            2,
            9,
        );
        let n = b.n_agents();
        let mut actions = vec![0.0f32; n * 2];
        let mut finished = Vec::with_capacity(10_000);
        for _ in 0..50 {
            b.step(&actions);
        }
        b.drain_finished(&mut finished);
        let before = ALLOCS.load(Ordering::SeqCst);
        let mut k = 0u32;
        for step in 0..3000 {
            for (i, a) in actions.iter_mut().enumerate() {
                k = k
                    .wrapping_mul(1_664_525)
                    .wrapping_add(1_013_904_223 + i as u32);
                *a = (k >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0;
            }
            b.step(&actions);
            if step % 100 == 0 {
                b.drain_finished(&mut finished);
            }
        }
        let after = ALLOCS.load(Ordering::SeqCst);
        assert!(
            finished.len() > 4,
            "stage {name}: episodes must end and reset within the window"
        );
        assert_eq!(
            after - before,
            0,
            "stage {name}: {} allocations in 3000 steps",
            after - before
        );
        // The counter is live.
        let v: Vec<u8> = Vec::with_capacity(16);
        assert!(ALLOCS.load(Ordering::SeqCst) > after);
        drop(v);
    }
}
