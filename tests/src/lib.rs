//! `portpilot-tests`: end-to-end tests across the workspace live in `tests/tests/`; this library is empty by design.
