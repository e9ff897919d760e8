//! Procedurally generated harbours: a coast with piers, a breakwater with an entrance
//! (a plain gap or two overlapping arms), basins, an island mole and buoys, drawn from
//! a seed. They teach the policy to follow a route through a port rather than to learn
//! three maps, and they give held-out ports no training run has seen.
//!
//! # Families
//!
//! * **Training** harbours are seeds `0..TRAINING_POOL` (map names `harbour_0` ...). The
//!   stage map `"harbour"` draws one of them per episode ([`training_pool`]).
//! * **Held-out** harbours are seeds from [`HELD_OUT_BASE`] on, a range training never
//!   draws from. The stage map `"harbour_heldout"` draws one of [`HELD_OUT_POOL`] of them
//!   per episode ([`held_out_pool`]); `portpilot-sim harbour --seed N` writes any one as a
//!   map file.
//!
//! # Layout
//!
//! The world frame has its origin at the harbour mouth: open sea to the south
//! (`y < 0`), the harbour to the north, the coast along the northern edge. The
//! breakwater lies along `y = 0`; its entrance is at a random `x`. Piers run south
//! from the coast; zones for starts and goals lie in the sea and in the basins between
//! the piers, and every basin zone is routed to the sea and to the other basins.
//! Everything is written as map TOML ([`toml`]) and loaded through the map's own
//! validation, so a generated harbour is exactly as trustworthy as a hand-drawn one.

use crate::map::{self, Map, MapError};
use rand::{Rng, RngExt, SeedableRng};
use rand_pcg::Pcg64;
use std::fmt::Write as _;
use std::sync::{Arc, OnceLock};

/// Training harbours: seeds `0..TRAINING_POOL`.
pub const TRAINING_POOL: u64 = 32;

/// First seed of the held-out harbours.
pub const HELD_OUT_BASE: u64 = 1_000_000;

/// Held-out harbours the `"harbour_heldout"` stage map draws from.
pub const HELD_OUT_POOL: u64 = 16;

/// The prefix of generated map names: `harbour_<seed>`.
pub const NAME_PREFIX: &str = "harbour_";

/// An axis-aligned rectangle `[x0, x1] x [y0, y1]`.
#[derive(Debug, Clone, Copy)]
struct Block {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
}

impl Block {
    fn distance(&self, x: f64, y: f64) -> f64 {
        let dx = (self.x0 - x).max(x - self.x1).max(0.0);
        let dy = (self.y0 - y).max(y - self.y1).max(0.0);
        dx.hypot(dy)
    }

    fn write(&self, out: &mut String, name: &str) {
        let _ = write!(
            out,
            "\n[[land]]\nname = \"{name}\"\npoints = [[{:.1}, {:.1}], [{:.1}, {:.1}], [{:.1}, {:.1}], [{:.1}, {:.1}]]\n",
            self.x0, self.y0, self.x1, self.y0, self.x1, self.y1, self.x0, self.y1
        );
    }
}

/// The map TOML of harbour `seed` (see the module docs).
pub fn toml(seed: u64) -> String {
    let mut rng = Pcg64::seed_from_u64(seed ^ 0x4A2B_0C0D_4E5F_6071);
    let half_w = rng.random_range(500.0..700.0);
    let north = rng.random_range(520.0..720.0);
    let south = -rng.random_range(380.0..520.0);
    let t = rng.random_range(14.0..24.0);
    let gap_x = rng.random_range(-0.45 * half_w..0.45 * half_w);
    let gap_w = rng.random_range(70.0..130.0);
    let overlapping = rng.random::<f64>() < 0.4;

    let mut land: Vec<(String, Block)> = Vec::new();
    let far = half_w + 60.0;
    if overlapping {
        // Two arms overlapping by `lap`, an entrance channel `gap_w` wide between them.
        let lap = rng.random_range(60.0..140.0);
        let west_end = gap_x + lap / 2.0;
        let east_start = gap_x - lap / 2.0;
        land.push((
            "west arm".into(),
            Block {
                x0: -far,
                x1: west_end,
                y0: 0.0,
                y1: t,
            },
        ));
        land.push((
            "east arm".into(),
            Block {
                x0: east_start,
                x1: far,
                y0: t + gap_w,
                y1: 2.0 * t + gap_w,
            },
        ));
    } else {
        land.push((
            "west breakwater".into(),
            Block {
                x0: -far,
                x1: gap_x - gap_w / 2.0,
                y0: 0.0,
                y1: t,
            },
        ));
        land.push((
            "east breakwater".into(),
            Block {
                x0: gap_x + gap_w / 2.0,
                x1: far,
                y0: 0.0,
                y1: t,
            },
        ));
    }
    let inner = if overlapping { 2.0 * t + gap_w } else { t };

    // The coast: a quay line with a few steps, beyond the northern edge.
    let coast_y = north - rng.random_range(40.0..90.0);
    land.push((
        "quay".into(),
        Block {
            x0: -far,
            x1: far,
            y0: coast_y,
            y1: north + 60.0,
        },
    ));
    // Piers south from the quay, with basins between them.
    let n_piers = rng.random_range(1..=3usize);
    let mut piers = Vec::new();
    for k in 0..n_piers {
        let slot = 2.0 * half_w / n_piers as f64;
        let cx = -half_w + slot * (k as f64 + 0.5) + rng.random_range(-0.2..0.2) * slot;
        let w = rng.random_range(20.0..36.0);
        let len = rng.random_range(0.25..0.5) * (coast_y - inner);
        let b = Block {
            x0: cx - w / 2.0,
            x1: cx + w / 2.0,
            y0: coast_y - len,
            y1: coast_y + 1.0,
        };
        piers.push(b);
        land.push((format!("pier {}", k + 1), b));
    }
    // An island mole in the harbour, sometimes.
    if rng.random::<f64>() < 0.5 {
        let cx = rng.random_range(-0.6 * half_w..0.6 * half_w);
        let cy = rng
            .random_range(inner + 120.0..(inner + 200.0).max(coast_y - 200.0).max(inner + 121.0));
        let (hw, hh) = (rng.random_range(30.0..90.0), rng.random_range(12.0..30.0));
        let b = Block {
            x0: cx - hw,
            x1: cx + hw,
            y0: cy - hh,
            y1: cy + hh,
        };
        if piers.iter().all(|p| p.distance(cx, cy) > hw + 80.0) && (cx - gap_x).abs() > hw + 40.0 {
            land.push(("mole".into(), b));
        }
    }

    let mut out = String::new();
    let _ = write!(
        out,
        "name = \"{NAME_PREFIX}{seed}\"\ndescription = \"A generated harbour ({}).\"\norigin = {{ lat_deg = 45.0, lon_deg = 5.0 }}\n\n[bounds]\npoints = [[{:.1}, {:.1}], [{:.1}, {:.1}], [{:.1}, {:.1}], [{:.1}, {:.1}]]\n",
        if overlapping {
            "overlapping breakwater arms"
        } else {
            "breakwater gap"
        },
        -half_w,
        south,
        half_w,
        south,
        half_w,
        north,
        -half_w,
        north
    );
    for (name, b) in &land {
        b.write(&mut out, name);
    }
    // Entrance buoys, just seaward of the breakwater: one off each end of a gap, one
    // below the middle of an overlapping entrance.
    let buoys_x = if overlapping {
        [gap_x, gap_x]
    } else {
        [gap_x - gap_w / 2.0 + 6.0, gap_x + gap_w / 2.0 - 6.0]
    };
    let n_buoys = if overlapping { 1 } else { 2 };
    for (k, x) in buoys_x.into_iter().take(n_buoys).enumerate() {
        let _ = write!(
            out,
            "\n[[obstacles]]\nname = \"entrance buoy {}\"\nkind = \"buoy\"\ncircle = {{ x = {x:.1}, y = -25.0, radius = 0.8 }}\n",
            k + 1
        );
    }

    // Zones: the sea, and basins clear of the land.
    let clear_of_land = |x: f64, y: f64, r: f64| {
        land.iter().all(|(_, b)| b.distance(x, y) > r)
            && x.abs() < half_w - r
            && y > south + r
            && y < north - r
    };
    let mut zones: Vec<(String, f64, f64)> = Vec::new();
    for (k, fx) in [-0.55, 0.0, 0.55].into_iter().enumerate() {
        let x = fx * half_w;
        let y = south + rng.random_range(0.35..0.55) * (-south);
        zones.push((format!("sea {}", k + 1), x, y));
    }
    let n_sea = zones.len();
    let mut tries = 0;
    while zones.len() < n_sea + 4 && tries < 400 {
        tries += 1;
        let x = rng.random_range(-half_w..half_w);
        let y = rng.random_range(inner + 60.0..coast_y - 30.0);
        if clear_of_land(x, y, 55.0)
            && zones
                .iter()
                .skip(n_sea)
                .all(|(_, zx, zy)| (zx - x).hypot(zy - y) > 180.0)
        {
            zones.push((format!("basin {}", zones.len() - n_sea + 1), x, y));
        }
    }
    for (name, x, y) in &zones {
        let _ = write!(
            out,
            "\n[[zones]]\nname = \"{name}\"\ncircle = {{ x = {x:.1}, y = {y:.1}, radius = 30.0 }}\n"
        );
    }
    for (b, _, _) in zones.iter().skip(n_sea) {
        for (s, _, _) in zones.iter().take(n_sea) {
            let _ = write!(out, "\n[[routes]]\nstart = \"{s}\"\ngoal = \"{b}\"\n");
        }
    }
    for (i, (a, _, _)) in zones.iter().enumerate().skip(n_sea) {
        for (b, _, _) in zones.iter().skip(i + 1) {
            let _ = write!(out, "\n[[routes]]\nstart = \"{a}\"\ngoal = \"{b}\"\n");
        }
    }
    out
}

/// Harbour `seed`, loaded and validated.
pub fn generate(seed: u64) -> Result<Map, MapError> {
    map::from_toml_str(&toml(seed))
}

/// The seed of a generated map name `harbour_<seed>`.
pub fn seed_of(name: &str) -> Option<u64> {
    name.strip_prefix(NAME_PREFIX)?.parse().ok()
}

fn pool(base: u64, n: u64) -> Vec<Arc<Map>> {
    (base..base + n)
        .filter_map(|s| generate(s).ok().map(Arc::new))
        .collect()
}

/// The training harbours, generated once per process and shared.
pub fn training_pool() -> &'static [Arc<Map>] {
    static POOL: OnceLock<Vec<Arc<Map>>> = OnceLock::new();
    POOL.get_or_init(|| pool(0, TRAINING_POOL))
}

/// The held-out harbours, generated once per process and shared.
pub fn held_out_pool() -> &'static [Arc<Map>] {
    static POOL: OnceLock<Vec<Arc<Map>>> = OnceLock::new();
    POOL.get_or_init(|| pool(HELD_OUT_BASE, HELD_OUT_POOL))
}

/// The pool a stage map name draws from per episode (`"harbour"`, `"harbour_heldout"`),
/// if it names one.
pub fn pool_of(stage_map: &str) -> Option<&'static [Arc<Map>]> {
    match stage_map {
        "harbour" => Some(training_pool()),
        "harbour_heldout" => Some(held_out_pool()),
        _ => None,
    }
}

/// Draws a map of `pool` for an episode.
pub fn draw<R: Rng + ?Sized>(pool: &[Arc<Map>], rng: &mut R) -> Option<Arc<Map>> {
    if pool.is_empty() {
        return None;
    }
    pool.get(rng.random_range(0..pool.len())).cloned()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::routing::{self, PlanConfig};

    #[test]
    fn every_generated_harbour_loads_and_routes_every_zone_pair() {
        for seed in (0..TRAINING_POOL).chain(HELD_OUT_BASE..HELD_OUT_BASE + HELD_OUT_POOL) {
            let m =
                generate(seed).unwrap_or_else(|e| panic!("harbour {seed}: {e}\n{}", toml(seed)));
            assert!(
                m.routes().len() >= 6,
                "harbour {seed}: {} routes",
                m.routes().len()
            );
            let mut turning = 0;
            for r in m.routes() {
                let (a, b) = (m.zone(&r.start).unwrap(), m.zone(&r.goal).unwrap());
                let plan = routing::plan(&m, a.centre(), b.centre(), &PlanConfig::default())
                    .unwrap_or_else(|e| panic!("harbour {seed} {} -> {}: {e}", r.start, r.goal));
                turning += usize::from(!plan.waypoints().is_empty());
            }
            // Sea-to-basin routes pass the entrance: most need waypoints.
            assert!(
                turning * 3 >= m.routes().len(),
                "harbour {seed}: {turning} routed"
            );
        }
    }

    #[test]
    fn generation_is_deterministic_and_seeds_differ() {
        assert_eq!(toml(5), toml(5));
        assert_ne!(toml(5), toml(6));
        assert_eq!(seed_of("harbour_17"), Some(17));
        assert_eq!(seed_of("harbour_x"), None);
    }
}
