//! `portpilot-tests`: end-to-end tests across the workspace live in `tests/tests/`; this
//! library holds only the reusable drivers of those tests that are studies in their own
//! right ([`shield_study`]: the shielded-vs-unshielded encounter study).

pub mod shield_study;
