//! Fuzz target: the policy-file loader, the protocol's reader and the onboard loader
//! with its self-test. Nothing may panic; a file the reader accepts writes back to a
//! file it accepts again, with the same tensors.
#![no_main]

use libfuzzer_sys::fuzz_target;
use portpilot_onboard::autopilot::{Autopilot, AutopilotConfig};
use portpilot_protocol::policy::{Expect, Policy};

fuzz_target!(|data: &[u8]| {
    if let Ok(p) = Policy::from_bytes(data, &Expect::default()) {
        let again = p.to_bytes().expect("an accepted policy writes");
        let q = Policy::from_bytes(&again, &Expect::default()).expect("and reads back");
        assert_eq!(p.tensors, q.tensors);
    }
    let _ = Autopilot::new(data, AutopilotConfig::default());
});
