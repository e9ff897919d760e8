//! COLREG encounter geometry: closest point of approach and encounter classification.
