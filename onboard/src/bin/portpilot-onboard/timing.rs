//! A fixed-size histogram of durations in 1 µs bins, filled on the tick path without
//! allocating and read out as percentiles when the autopilot stops.

use std::time::Duration;

/// Bins of 1 µs from 0 to `BINS - 1` µs; longer durations land in the last bin, and the
/// longest is kept exactly.
const BINS: usize = 4096;

/// Durations counted in 1 µs bins.
pub struct Histogram {
    bins: Box<[u64; BINS]>,
    n: u64,
    max_ns: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    /// An empty histogram (allocated once, before the tick loop starts).
    pub fn new() -> Self {
        Self {
            bins: Box::new([0; BINS]),
            n: 0,
            max_ns: 0,
        }
    }

    /// Counts one duration.
    pub fn record(&mut self, d: Duration) {
        let ns = u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
        let bin = usize::try_from(ns / 1000).map_or(BINS - 1, |b| b.min(BINS - 1));
        self.bins[bin] += 1;
        self.n += 1;
        self.max_ns = self.max_ns.max(ns);
    }

    /// The `q` quantile (0..=1), µs: the upper edge of the bin that holds it (the exact
    /// maximum for the last bin); `None` when empty.
    pub fn quantile_us(&self, q: f64) -> Option<f64> {
        if self.n == 0 {
            return None;
        }
        let rank = ((self.n as f64 * q).ceil() as u64).clamp(1, self.n);
        let mut seen = 0;
        for (i, &c) in self.bins.iter().enumerate() {
            seen += c;
            if seen >= rank {
                let edge = (i + 1) as f64;
                return Some(if i == BINS - 1 {
                    self.max_ns as f64 / 1e3
                } else {
                    edge.min(self.max_ns as f64 / 1e3)
                });
            }
        }
        Some(self.max_ns as f64 / 1e3)
    }

    /// `{"n", "p50", "p99", "max"}` in µs, for the autopilot's final report.
    pub fn summary(&self) -> serde_json::Value {
        serde_json::json!({
            "n": self.n,
            "p50": self.quantile_us(0.5),
            "p99": self.quantile_us(0.99),
            "max": (self.n > 0).then(|| self.max_ns as f64 / 1e3),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_bin_edges_and_the_tail_is_exact() {
        let mut h = Histogram::new();
        assert_eq!(h.quantile_us(0.5), None);
        for us in 1..=100u64 {
            h.record(Duration::from_nanos(us * 1000 - 500));
        }
        assert_eq!(h.quantile_us(0.5), Some(50.0));
        assert_eq!(h.quantile_us(0.99), Some(99.0));
        assert_eq!(h.quantile_us(1.0), Some(99.5));
        h.record(Duration::from_millis(20));
        assert_eq!(h.quantile_us(1.0), Some(20_000.0));
        assert_eq!(h.summary()["n"], 101);
    }
}
