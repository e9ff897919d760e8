//! Port maps: land and obstacle geometry, loading from TOML, and spatial queries.
