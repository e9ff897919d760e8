//! A stop request a thread can sleep on: SIGINT, SIGTERM, or the process itself (a tick
//! limit reached).
//!
//! The autopilot's threads sleep until their next deadline, or until a stop, without
//! waking up in between to look at a flag: on a host running a dozen autopilots every
//! such wake-up lands, now and then, in the middle of another vessel's tick and delays
//! it. The signal handler only writes to a socket (async-signal-safe); one thread, asleep
//! in a blocking read, turns that byte into the request and wakes every sleeper.

use std::io::Read;
use std::os::unix::net::UnixStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::time::Duration;

#[derive(Default)]
struct Inner {
    requested: AtomicBool,
    lock: Mutex<()>,
    woken: Condvar,
}

/// A shared stop request (cheap to clone: every clone is the same request).
#[derive(Clone, Default)]
pub struct Stop(Arc<Inner>);

impl Stop {
    /// A request that only [`Stop::request`] raises.
    pub fn new() -> Self {
        Self::default()
    }

    /// A request raised by SIGINT or SIGTERM (or [`Stop::request`]).
    ///
    /// # Errors
    ///
    /// If the socket pair, the signal handlers or the listening thread cannot be set up.
    pub fn on_signals() -> std::io::Result<Self> {
        let stop = Self::new();
        let (mut rx, tx) = UnixStream::pair()?;
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::low_level::pipe::register(sig, tx.try_clone()?)?;
        }
        drop(tx);
        let s = stop.clone();
        std::thread::Builder::new()
            .name("signals".into())
            .spawn(move || {
                let mut b = [0u8; 1];
                // Any byte, or the socket failing, means stop.
                let _ = rx.read(&mut b);
                s.request();
            })?;
        Ok(stop)
    }

    /// Raises the request and wakes every thread sleeping on it.
    pub fn request(&self) {
        self.0.requested.store(true, Ordering::Release);
        let _g = self.0.lock.lock().unwrap_or_else(PoisonError::into_inner);
        self.0.woken.notify_all();
    }

    /// Whether the request has been raised.
    pub fn requested(&self) -> bool {
        self.0.requested.load(Ordering::Acquire)
    }

    /// Sleeps for `d` (forever for `Duration::MAX`) or until the request is raised;
    /// returns whether it has been.
    pub fn sleep(&self, d: Duration) -> bool {
        let g = self.0.lock.lock().unwrap_or_else(PoisonError::into_inner);
        let pending = |_: &mut ()| !self.requested();
        // Beyond a century is forever (and keeps the deadline arithmetic in range).
        if d < Duration::from_secs(u64::from(u32::MAX)) {
            drop(
                self.0
                    .woken
                    .wait_timeout_while(g, d, pending)
                    .unwrap_or_else(PoisonError::into_inner),
            );
        } else {
            drop(
                self.0
                    .woken
                    .wait_while(g, pending)
                    .unwrap_or_else(PoisonError::into_inner),
            );
        }
        self.requested()
    }

    /// Sleeps until the request is raised.
    pub fn wait(&self) {
        self.sleep(Duration::MAX);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    #[test]
    fn a_sleeper_wakes_at_its_timeout_or_at_the_request() {
        let stop = Stop::new();
        let t = Instant::now();
        assert!(!stop.sleep(Duration::from_millis(30)));
        assert!(t.elapsed() >= Duration::from_millis(30));
        let s = stop.clone();
        let sleeper = std::thread::spawn(move || {
            let t = Instant::now();
            s.wait();
            t.elapsed()
        });
        std::thread::sleep(Duration::from_millis(50));
        stop.request();
        let slept = sleeper.join().unwrap();
        assert!(slept >= Duration::from_millis(40), "{slept:?}");
        assert!(slept < Duration::from_secs(5), "{slept:?}");
        // Raised stays raised: no sleep after it.
        let t = Instant::now();
        assert!(stop.sleep(Duration::from_secs(10)));
        assert!(t.elapsed() < Duration::from_secs(1));
    }
}
