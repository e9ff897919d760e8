//! Environmental disturbances: wind, waves and current acting on a vessel.
