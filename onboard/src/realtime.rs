//! Real-time scheduling of a portpilot process: `SCHED_FIFO` at a given priority and
//! every page locked in memory, the usual settings of a control process on a vessel
//! computer shared with other work.
//!
//! Under the default time-sharing scheduler a woken autopilot competes with every other
//! runnable thread and can be preempted part-way through its tick; under `SCHED_FIFO` it
//! runs to completion ahead of all time-shared work, and with its pages locked it never
//! waits on a page fault. Call [`enter`] first thing in `main`, before zenoh starts its
//! threads: Linux applies the policy to the calling thread, and threads (and child
//! processes) created afterwards inherit it. The kernel's real-time throttling
//! (`/proc/sys/kernel/sched_rt_runtime_us`) still keeps a share of every second for
//! ordinary processes.

#![allow(unsafe_code)] // std has no scheduler or memory-locking API: two libc calls

use std::fmt;

/// The lowest and highest `SCHED_FIFO` priorities Linux accepts.
pub const PRIORITIES: std::ops::RangeInclusive<i32> = 1..=99;

/// Why real-time scheduling could not be entered.
#[derive(Debug)]
pub enum RealtimeError {
    /// The priority is outside [`PRIORITIES`].
    Priority(i32),
    /// `sched_setscheduler` refused.
    Scheduler(i32, std::io::Error),
    /// `mlockall` refused.
    Lock(std::io::Error),
}

impl fmt::Display for RealtimeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let permission = |e: &std::io::Error| {
            if e.kind() == std::io::ErrorKind::PermissionDenied {
                " (needs root or CAP_SYS_NICE and CAP_IPC_LOCK, or `ulimit -r` and `ulimit -l` \
                 high enough)"
            } else {
                ""
            }
        };
        match self {
            Self::Priority(p) => write!(
                f,
                "real-time priority {p} is outside {}..={}",
                PRIORITIES.start(),
                PRIORITIES.end()
            ),
            Self::Scheduler(p, e) => write!(
                f,
                "cannot enter SCHED_FIFO at priority {p}: {e}{}",
                permission(e)
            ),
            Self::Lock(e) => write!(f, "cannot lock the process's memory: {e}{}", permission(e)),
        }
    }
}

impl std::error::Error for RealtimeError {}

/// Puts the calling thread (and every thread or process it creates afterwards) under
/// `SCHED_FIFO` at `priority`, and locks the process's current and future pages.
///
/// # Errors
///
/// If the priority is out of range or the kernel refuses either call (typically for want
/// of privilege); nothing is changed when the scheduler call fails.
pub fn enter(priority: i32) -> Result<(), RealtimeError> {
    if !PRIORITIES.contains(&priority) {
        return Err(RealtimeError::Priority(priority));
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid, initialised `sched_param` that outlives the call; pid 0
    // is the calling thread.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
        return Err(RealtimeError::Scheduler(
            priority,
            std::io::Error::last_os_error(),
        ));
    }
    // SAFETY: `mlockall` takes flags only and touches no memory of ours.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        return Err(RealtimeError::Lock(std::io::Error::last_os_error()));
    }
    Ok(())
}

/// The calling thread's scheduling policy and priority: `(libc::SCHED_*, priority)`.
pub fn current() -> (i32, i32) {
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pid 0 is the calling thread; `param` is a valid out-pointer.
    let policy = unsafe { libc::sched_getscheduler(0) };
    // SAFETY: as above.
    unsafe { libc::sched_getparam(0, &mut param) };
    (policy, param.sched_priority)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn out_of_range_priorities_are_refused_before_any_system_call() {
        for p in [0, -1, 100] {
            let e = enter(p).unwrap_err();
            assert!(matches!(e, RealtimeError::Priority(q) if q == p));
            assert!(e.to_string().contains("outside 1..=99"), "{e}");
        }
        assert_eq!(current().0, libc::SCHED_OTHER);
    }

    #[test]
    fn a_thread_enters_fifo_or_is_told_why_not_and_its_children_inherit() {
        // In a thread of its own, so the test harness's other threads stay time-shared.
        std::thread::spawn(|| match enter(7) {
            Ok(()) => {
                assert_eq!(current(), (libc::SCHED_FIFO, 7));
                let child = std::thread::spawn(current).join().unwrap();
                assert_eq!(child, (libc::SCHED_FIFO, 7));
            }
            Err(RealtimeError::Scheduler(7, e)) => {
                assert_eq!(e.kind(), std::io::ErrorKind::PermissionDenied, "{e}");
                let msg = RealtimeError::Scheduler(7, e).to_string();
                assert!(msg.contains("CAP_SYS_NICE"), "{msg}");
                assert_eq!(current().0, libc::SCHED_OTHER);
            }
            Err(e) => panic!("unexpected: {e}"),
        })
        .join()
        .unwrap();
    }
}
