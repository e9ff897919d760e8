//! Ship domain: the anisotropic elliptical safety region around a vessel.
