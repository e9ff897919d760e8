//! The 3-DOF vessel model and its low-level controller.
