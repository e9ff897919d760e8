//! The multi-target tracker: the radar plots and AIS reports of each sensor frame in, the
//! vessel tracks the policy and the shield read out. Invariant: fixed capacity
//! ([`TRACKER_CAPACITY`] tracks), no allocation, no panic, deterministic (the same frames
//! give the same tracks, bit for bit); a contact it cannot use is counted and dropped,
//! never trusted.
//!
//! It is the one tracker of the workspace: the simulator runs it on every USV's frames in
//! training and evaluation, the onboard autopilot on the frames it receives, so the
//! policy meets onboard exactly the tracks it learned from.
//!
//! # Filter
//!
//! Each track is a constant-velocity Kalman filter over ground in the world frame,
//! state `x = [px, py, vx, vy]` (m, m/s), with white-noise acceleration of spectral
//! density `accel_sigma^2` per axis:
//!
//! ```text
//! F = [I  dt I; 0  I]        Q = q [dt^3/3 I  dt^2/2 I; dt^2/2 I  dt I],  q = accel_sigma^2
//! ```
//!
//! * **Radar plot** `(range, bearing)` (bearing clockwise from the bow): converted to a
//!   world position `own + range (cos a, sin a)`, `a = psi - bearing`, with the converted
//!   covariance `R = Rot diag(sr^2, (range sb)^2) Rot^T` (a converted-measurement filter:
//!   linear, so no Jacobian of the polar model is needed at these ranges and accuracies).
//! * **AIS report** (the target's own GNSS position, COG and SOG, `age_s` old): the
//!   position is carried forward to the frame time along the reported velocity, and the
//!   full state is measured, `R = diag(sp^2 + (age sv)^2 I, Rv)` with `Rv` the SOG/COG
//!   errors rotated into east/north.
//!
//! Covariance updates use the Joseph form, so `P` stays symmetric positive definite.
//!
//! # Association
//!
//! 1. **AIS** reports go to the track holding their MMSI. A report without one is gated
//!    (position innovation, Mahalanobis `d^2 < gate`) against the tracks that carry no
//!    MMSI, and the nearest adopts it (a radar track identified by AIS); otherwise it
//!    starts a track, confirmed at once (an AIS station identifies itself).
//! 2. **Radar** plots and tracks are paired by global nearest neighbour: the pair with
//!    the smallest `d^2` inside the gate first, each track and plot used once.
//! 3. A plot inside no track's gate, and beyond `min_init_range_m` (the sea-clutter zone
//!    close aboard), starts a *tentative* track (position from the plot, velocity 0 with
//!    `init_vel_sigma`); a plot that lost its track to a nearer plot starts nothing (it
//!    is the same target's second return, or clutter beside it).
//!
//! # Life cycle
//!
//! A frame's [`RadarScan`] says which bearings the antenna swept since the last frame: a
//! track whose predicted bearing was swept (inside radar range) had an *opportunity*,
//! and it either got a plot (a hit) or not (a miss). Tracks outside the swept sector
//! neither gain nor lose.
//!
//! * **Confirmation**: a tentative track is confirmed at `confirm_hits` hits within its
//!   first `confirm_window` opportunities, and deleted when it can no longer reach them,
//!   or when its estimated speed passes `max_radar_speed_m_s` (random clutter seldom
//!   lines up from scan to scan at a plausible speed).
//! * **Coasting**: a confirmed track without a measurement is predicted on; its
//!   covariance grows, so the gate widens and the reported `pos_sigma_m` rises.
//! * **Deletion**: after `coast_s` without a measurement (`ais_coast_s` for a track that
//!   carries an MMSI: AIS stations report every 2-30 s, and single reports are lost),
//!   when its position standard deviation passes `max_pos_sigma_m`, or, for a track
//!   without an MMSI, when the running mean of its radar updates' normalised
//!   innovations passes `max_nis`: a track fed by clutter (a vessel's track coasting into the sea-clutter
//!   zone after the vessel has gone) is updated by plots scattered over its whole gate,
//!   a real target's plots fall near its prediction. A station silent for longer than
//!   `ais_coast_s` loses its MMSI, and the radar alone keeps the track from then on. Tentative tracks
//!   never displace confirmed ones; when the table is full a new track replaces the worst
//!   tentative one, else it is refused and counted.
//!
//! # Output
//!
//! [`Tracker::tracks`]: the [`MAX_TRACKS`] nearest confirmed tracks within
//! [`RADAR_MAX_RANGE_M`], nearest first, relative to the own ship at the frame time
//! (position and over-ground velocity differences, world-aligned axes, as [`Track`]
//! documents), with their age (time since their last measurement) and their position and
//! velocity standard deviations.

use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};
use portpilot_protocol::frame::{body_to_world, wrap_2pi};
use portpilot_protocol::messages::{
    AisReport, MAX_ABS_POSITION_M, MAX_TRACKS, RADAR_MAX_RANGE_M, RadarPlot, RadarScan,
    SensorFrame, Track,
};

/// Tracks held at once (confirmed and tentative). A 12 v 12 world has 23 other vessels;
/// the rest is room for buoys, obstacles and tentative tracks of clutter.
pub const TRACKER_CAPACITY: usize = 48;

/// Tracker parameters: meaning, unit and default on each field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// White-noise acceleration of the constant-velocity model, m/s^2 per axis. Default
    /// 0.15: a 2 m/s target turning at 0.075 rad/s (the target ships' half rate) or
    /// braking at 0.15 m/s^2 stays within one sigma.
    pub accel_sigma: f64,
    /// Radar range standard deviation assumed by the filter, m. Default 2.0.
    pub radar_range_sigma_m: f64,
    /// Radar bearing standard deviation assumed by the filter, rad. Default 1.2 deg.
    pub radar_bearing_sigma: f64,
    /// AIS position (the target's GNSS) standard deviation, m. Default 5.
    pub ais_pos_sigma_m: f64,
    /// AIS speed-over-ground standard deviation, m/s. Default 0.2.
    pub ais_sog_sigma: f64,
    /// AIS course-over-ground standard deviation, rad. Default 4 deg.
    pub ais_cog_sigma: f64,
    /// Association gate on the squared Mahalanobis distance of the position innovation
    /// (2 degrees of freedom). Default 13.8: the 99.9 % point of chi-square(2).
    pub gate: f64,
    /// Hits needed to confirm a radar-born track. Default 4.
    pub confirm_hits: u8,
    /// Opportunities within which those hits must come. Default 5 ("4 of 5 scans": a
    /// track in 7.5-10 s at 24 rpm; 3 of 4 confirms too much sea clutter close aboard).
    pub confirm_window: u8,
    /// Velocity standard deviation of a new radar-born track, m/s. Default 2.0 (port
    /// traffic moves at up to about 3 m/s).
    pub init_vel_sigma: f64,
    /// A track without an MMSI is deleted after this long without a measurement, s.
    /// Default 8: three sweeps of a 2.5 s antenna missed in a row.
    pub coast_s: f64,
    /// A track with an MMSI is deleted after this long without a measurement, s. Default
    /// 40: a class B station reports every 30 s, so a track the radar cannot see lives
    /// from report to report, and a station that has gone quiet (left, or switched off)
    /// is forgotten within 40 s.
    pub ais_coast_s: f64,
    /// A track whose position standard deviation exceeds this is deleted, m. Default 40.
    pub max_pos_sigma_m: f64,
    /// Fastest plausible target speed over ground, m/s: AIS reports above it are dropped.
    /// Default 15.
    pub max_speed_m_s: f64,
    /// A tentative radar track whose estimated speed exceeds this is deleted, m/s
    /// (scan-to-scan clutter seldom lines up at a harbour craft's speed). Default 5.
    pub max_radar_speed_m_s: f64,
    /// Plots nearer than this start no track, m: the sea-clutter zone of a small radar,
    /// where a real vessel would already be tracked. Default 10.
    pub min_init_range_m: f64,
    /// A track without an MMSI whose running mean of normalised innovations squared
    /// (position, 2 degrees of freedom; mean 2 for a real target) passes this is deleted:
    /// plots that fall anywhere in the gate, as clutter does, average about `gate / 2`.
    /// Default 5.
    pub max_nis: f64,
    /// AIS reports older than this (time since their position fix) are dropped as
    /// stale, s. Default 30.
    pub ais_max_age_s: f64,
    /// Longest time between two frames that is predicted across, s; a longer gap (or a
    /// clock that goes backwards) clears the tracker. Default 120.
    pub max_gap_s: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            accel_sigma: 0.15,
            radar_range_sigma_m: 2.0,
            radar_bearing_sigma: 1.2f64.to_radians(),
            ais_pos_sigma_m: 5.0,
            ais_sog_sigma: 0.2,
            ais_cog_sigma: 4.0f64.to_radians(),
            gate: 13.8,
            confirm_hits: 4,
            confirm_window: 5,
            init_vel_sigma: 1.0,
            coast_s: 8.0,
            ais_coast_s: 40.0,
            max_pos_sigma_m: 40.0,
            max_speed_m_s: 15.0,
            max_radar_speed_m_s: 5.0,
            min_init_range_m: 10.0,
            max_nis: 5.0,
            ais_max_age_s: 30.0,
            max_gap_s: 120.0,
        }
    }
}

impl TrackerConfig {
    /// Checks every field; the message names the first field out of its range.
    pub fn check(&self) -> Result<(), &'static str> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.accel_sigma) {
            return Err("tracker.accel_sigma must be finite and > 0");
        }
        if !pos(self.radar_range_sigma_m) {
            return Err("tracker.radar_range_sigma_m must be finite and > 0");
        }
        if !pos(self.radar_bearing_sigma) {
            return Err("tracker.radar_bearing_sigma must be finite and > 0");
        }
        if !pos(self.ais_pos_sigma_m) {
            return Err("tracker.ais_pos_sigma_m must be finite and > 0");
        }
        if !pos(self.ais_sog_sigma) {
            return Err("tracker.ais_sog_sigma must be finite and > 0");
        }
        if !pos(self.ais_cog_sigma) {
            return Err("tracker.ais_cog_sigma must be finite and > 0");
        }
        if !(pos(self.gate) && self.gate <= 100.0) {
            return Err("tracker.gate must be in (0, 100]");
        }
        if !(1..=8).contains(&self.confirm_window)
            || self.confirm_hits == 0
            || self.confirm_hits > self.confirm_window
        {
            return Err(
                "tracker.confirm_hits must be in 1..=confirm_window, confirm_window in 1..=8",
            );
        }
        if !pos(self.init_vel_sigma) {
            return Err("tracker.init_vel_sigma must be finite and > 0");
        }
        if !pos(self.coast_s) || !pos(self.ais_coast_s) {
            return Err("tracker.coast_s and tracker.ais_coast_s must be finite and > 0");
        }
        if !pos(self.max_pos_sigma_m) {
            return Err("tracker.max_pos_sigma_m must be finite and > 0");
        }
        if !pos(self.max_speed_m_s) || !pos(self.max_radar_speed_m_s) {
            return Err("tracker.max_speed_m_s and max_radar_speed_m_s must be finite and > 0");
        }
        if !(self.min_init_range_m.is_finite() && (0.0..100.0).contains(&self.min_init_range_m)) {
            return Err("tracker.min_init_range_m must be in [0, 100) m");
        }
        if !pos(self.ais_max_age_s) {
            return Err("tracker.ais_max_age_s must be finite and > 0");
        }
        if !(pos(self.max_nis) && self.max_nis < self.gate) {
            return Err("tracker.max_nis must be in (0, gate)");
        }
        if !pos(self.max_gap_s) {
            return Err("tracker.max_gap_s must be finite and > 0");
        }
        Ok(())
    }
}

/// What the tracker did since it was built (never reset, not even by a new mission).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TrackerCounters {
    /// Radar plots used (associated or starting a track).
    pub plots: u64,
    /// AIS reports used.
    pub ais_reports: u64,
    /// Contacts dropped for a non-finite, out-of-range or stale field.
    pub contacts_rejected: u64,
    /// New tracks refused because the table was full of confirmed tracks.
    pub overflow: u64,
    /// Tracks started (tentative or, from AIS, confirmed).
    pub initiated: u64,
    /// Tentative tracks confirmed.
    pub confirmed: u64,
    /// Tracks deleted (coasted out, too uncertain, or failed confirmation).
    pub deleted: u64,
}

/// One track of the table.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Slot {
    /// `[px, py, vx, vy]`, world, m and m/s.
    x: Vector4<f64>,
    /// Covariance of `x`.
    p: Matrix4<f64>,
    /// Time since the last measurement, s.
    age_s: f64,
    /// Time since the last AIS report, s (meaningful with an MMSI).
    ais_age_s: f64,
    /// Identifier, unique within the tracker's life (1, 2, ...).
    id: u32,
    /// The AIS station's MMSI, 0 when none.
    mmsi: u32,
    confirmed: bool,
    /// Radar opportunities and hits while tentative.
    opportunities: u8,
    hits: u8,
    /// Updated by a radar plot in the current frame.
    plotted: bool,
    /// Running mean (weight 0.3 on the newest) of the radar updates' normalised
    /// innovation squared.
    nis: f64,
}

const EMPTY: Slot = Slot {
    x: Vector4::new(0.0, 0.0, 0.0, 0.0),
    p: Matrix4::new(
        0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
    ),
    age_s: 0.0,
    ais_age_s: 0.0,
    id: 0,
    mmsi: 0,
    confirmed: false,
    opportunities: 0,
    hits: 0,
    plotted: false,
    nis: 2.0,
};

impl Slot {
    fn pos_var(&self) -> f64 {
        0.5 * (self.p.m11 + self.p.m22)
    }
    fn vel_var(&self) -> f64 {
        0.5 * (self.p.m33 + self.p.m44)
    }
    /// Worst tentative first: fewest hits, then oldest.
    fn tentative_rank(&self) -> (u8, f64) {
        (self.hits, -self.age_s)
    }
}

/// A radar plot or AIS report as a world measurement.
#[derive(Debug, Clone, Copy)]
struct Measured {
    z: Vector2<f64>,
    r: Matrix2<f64>,
    range: f64,
}

/// The tracker (see the module docs).
#[derive(Debug, Clone)]
pub struct Tracker {
    config: TrackerConfig,
    slots: [Slot; TRACKER_CAPACITY],
    used: [bool; TRACKER_CAPACITY],
    /// Stamp of the last frame, ns; `None` before the first.
    last_ns: Option<u64>,
    mission: u32,
    next_id: u32,
    counters: TrackerCounters,
    /// Own position, heading and over-ground velocity at the last frame.
    own: (f64, f64, f64, f64, f64),
    /// The radar plots of the frame being processed, as world measurements.
    plots: [Option<Measured>; portpilot_protocol::messages::MAX_PLOTS],
}

/// Squared Mahalanobis distance `v^T S^-1 v`, `None` when `S` is singular.
#[inline]
fn mahalanobis2(v: &Vector2<f64>, s: &Matrix2<f64>) -> Option<f64> {
    let inv = s.try_inverse()?;
    let d = (v.transpose() * inv * v).x;
    d.is_finite().then_some(d)
}

/// Room for every (track, plot) pair.
const MAX_PAIRS: usize = TRACKER_CAPACITY * portpilot_protocol::messages::MAX_PLOTS;

const H_POS: Matrix2x4<f64> = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);

impl Tracker {
    /// A tracker with `config` (checked).
    pub fn new(config: TrackerConfig) -> Result<Self, &'static str> {
        config.check()?;
        Ok(Self {
            config,
            slots: [EMPTY; TRACKER_CAPACITY],
            used: [false; TRACKER_CAPACITY],
            last_ns: None,
            mission: 0,
            next_id: 1,
            counters: TrackerCounters::default(),
            own: (0.0, 0.0, 0.0, 0.0, 0.0),
            plots: [None; portpilot_protocol::messages::MAX_PLOTS],
        })
    }

    /// The configuration.
    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// Forgets every track (a new mission, or sensing that cannot be predicted across).
    pub fn reset(&mut self) {
        self.used = [false; TRACKER_CAPACITY];
        self.last_ns = None;
    }

    /// Counters since construction.
    pub fn counters(&self) -> TrackerCounters {
        self.counters
    }

    /// Tracks held (confirmed and tentative).
    pub fn len(&self) -> usize {
        self.used.iter().filter(|&&u| u).count()
    }

    /// Whether no track is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Takes in one frame's contacts: predict every track to the frame's time, associate
    /// and update, start, confirm and delete tracks (see the module docs). The frame's
    /// own state, stamp and mission must have been validated (the autopilot and the
    /// simulator only hand over valid frames); its contacts are checked here.
    pub fn update(&mut self, frame: &SensorFrame) {
        let t = frame.stamp_ns;
        let dt = match self.last_ns {
            Some(last) if frame.mission == self.mission && t >= last => (t - last) as f64 * 1e-9,
            _ => f64::INFINITY,
        };
        // A gap too long (or infinite: first frame, new mission, clock backwards).
        if dt.is_nan() || dt > self.config.max_gap_s {
            self.reset();
            self.mission = frame.mission;
        }
        let dt = if dt.is_finite() { dt } else { 0.0 };
        self.last_ns = Some(t);
        let o = &frame.own;
        let (ovx, ovy) = body_to_world(o.u, o.v, o.psi);
        self.own = (
            f64::from(o.x),
            f64::from(o.y),
            f64::from(o.psi),
            f64::from(ovx),
            f64::from(ovy),
        );

        self.predict(dt);
        for r in &frame.ais {
            if r.valid {
                self.ais(r);
            }
        }
        self.radar(&frame.plots, frame.scan);
        self.maintain();
    }

    fn predict(&mut self, dt: f64) {
        if dt <= 0.0 {
            for (s, _) in self.slots.iter_mut().zip(&self.used).filter(|(_, u)| **u) {
                s.plotted = false;
            }
            return;
        }
        let mut f = Matrix4::identity();
        f.m13 = dt;
        f.m24 = dt;
        let q = self.config.accel_sigma * self.config.accel_sigma;
        let (a, b, c) = (q * dt * dt * dt / 3.0, q * dt * dt / 2.0, q * dt);
        let qm = Matrix4::new(
            a, 0.0, b, 0.0, //
            0.0, a, 0.0, b, //
            b, 0.0, c, 0.0, //
            0.0, b, 0.0, c,
        );
        for (s, _) in self.slots.iter_mut().zip(&self.used).filter(|(_, u)| **u) {
            s.x = f * s.x;
            s.p = f * s.p * f.transpose() + qm;
            s.age_s += dt;
            s.ais_age_s += dt;
            s.plotted = false;
        }
    }

    /// An AIS report, checked, carried to the frame time, associated and applied.
    fn ais(&mut self, r: &AisReport) {
        let cfg = self.config;
        let ok = r.mmsi != 0
            && [r.x, r.y, r.cog, r.sog, r.age_s]
                .iter()
                .all(|v| v.is_finite())
            && r.x.abs() <= MAX_ABS_POSITION_M
            && r.y.abs() <= MAX_ABS_POSITION_M
            && r.sog >= 0.0
            && f64::from(r.sog) <= cfg.max_speed_m_s
            && r.age_s >= 0.0
            && f64::from(r.age_s) <= cfg.ais_max_age_s;
        if !ok {
            self.counters.contacts_rejected += 1;
            return;
        }
        self.counters.ais_reports += 1;
        let (sog, cog, age) = (f64::from(r.sog), f64::from(r.cog), f64::from(r.age_s));
        let (sc, cc) = cog.sin_cos();
        let (vx, vy) = (sog * cc, sog * sc);
        let z = Vector4::new(f64::from(r.x) + vx * age, f64::from(r.y) + vy * age, vx, vy);
        // Velocity errors: along track (SOG) and across (SOG x COG error).
        let (sl, sx) = (cfg.ais_sog_sigma, sog * cfg.ais_cog_sigma + 0.05);
        let rv = Matrix2::new(cc, -sc, sc, cc)
            * Matrix2::new(sl * sl, 0.0, 0.0, sx * sx)
            * Matrix2::new(cc, sc, -sc, cc);
        let pv = cfg.ais_pos_sigma_m * cfg.ais_pos_sigma_m
            + age * age * (sl * sl + sx * sx) * 0.5
            + (cfg.accel_sigma * age * age * 0.5).powi(2);
        let mut rm = Matrix4::zeros();
        rm.m11 = pv;
        rm.m22 = pv;
        rm.m33 = rv.m11;
        rm.m34 = rv.m12;
        rm.m43 = rv.m21;
        rm.m44 = rv.m22;

        let mut target = self
            .slots
            .iter()
            .zip(&self.used)
            .position(|(s, &u)| u && s.mmsi == r.mmsi);
        if target.is_none() {
            // A track without identity inside the gate adopts the nearest report.
            let zp = Vector2::new(z.x, z.y);
            let rp = Matrix2::new(pv, 0.0, 0.0, pv);
            let mut best = (cfg.gate, None);
            for (k, (s, _)) in self
                .slots
                .iter()
                .zip(&self.used)
                .enumerate()
                .filter(|(_, (s, u))| **u && s.mmsi == 0)
            {
                let v = zp - H_POS * s.x;
                let sm = H_POS * s.p * H_POS.transpose() + rp;
                if let Some(d) = mahalanobis2(&v, &sm)
                    && d < best.0
                {
                    best = (d, Some(k));
                }
            }
            target = best.1;
        }
        match target.and_then(|k| self.slots.get_mut(k).map(|s| (k, s))) {
            Some((_, s)) => {
                let sm = s.p + rm;
                if let Some(inv) = sm.try_inverse() {
                    let k = s.p * inv;
                    let ikh = Matrix4::identity() - k;
                    s.x += k * (z - s.x);
                    s.p = ikh * s.p * ikh.transpose() + k * rm * k.transpose();
                    s.age_s = 0.0;
                    s.ais_age_s = 0.0;
                    s.mmsi = r.mmsi;
                    if !s.confirmed {
                        s.confirmed = true;
                        self.counters.confirmed += 1;
                    }
                }
            }
            None => {
                let slot = Slot {
                    x: z,
                    p: rm,
                    mmsi: r.mmsi,
                    confirmed: true,
                    ..EMPTY
                };
                self.insert(slot);
            }
        }
    }

    /// Converts a plot into a world measurement, `None` (counted) when unusable.
    fn measure(&mut self, p: &RadarPlot) -> Option<Measured> {
        let ok = p.range_m.is_finite()
            && p.bearing.is_finite()
            && (0.0..=RADAR_MAX_RANGE_M).contains(&p.range_m)
            && (0.0..core::f32::consts::TAU).contains(&p.bearing);
        if !ok {
            self.counters.contacts_rejected += 1;
            return None;
        }
        let (ox, oy, psi, _, _) = self.own;
        let range = f64::from(p.range_m);
        let a = psi - f64::from(p.bearing);
        let (sa, ca) = a.sin_cos();
        let z = Vector2::new(ox + range * ca, oy + range * sa);
        let sr = self.config.radar_range_sigma_m;
        let sb = range.max(1.0) * self.config.radar_bearing_sigma;
        let rot = Matrix2::new(ca, -sa, sa, ca);
        let r = rot * Matrix2::new(sr * sr, 0.0, 0.0, sb * sb) * rot.transpose();
        Some(Measured { z, r, range })
    }

    fn radar(&mut self, plots: &[RadarPlot], scan: RadarScan) {
        let cfg = self.config;
        for k in 0..self.plots.len() {
            let m = match plots.get(k) {
                Some(p) if p.valid => self.measure(p),
                _ => None,
            };
            if let Some(slot) = self.plots.get_mut(k) {
                *slot = m;
            }
        }
        // Gated (track, plot) pairs. A pair whose squared distance exceeds the gate times
        // the trace of the innovation covariance (an upper bound of its largest
        // eigenvalue) is outside the gate without inverting it.
        const NP: usize = portpilot_protocol::messages::MAX_PLOTS;
        let mut pairs = [(0.0f64, 0u8, 0u8); MAX_PAIRS];
        let mut n_pairs = 0usize;
        let mut gated = [false; NP];
        for (ti, (s, _)) in self
            .slots
            .iter()
            .zip(&self.used)
            .enumerate()
            .filter(|(_, (_, u))| **u)
        {
            let hp = H_POS * s.p * H_POS.transpose();
            let hx = H_POS * s.x;
            for (pi, (m, g)) in self.plots.iter().zip(gated.iter_mut()).enumerate() {
                let Some(m) = m else { continue };
                let v = m.z - hx;
                let sm = hp + m.r;
                if v.norm_squared() > cfg.gate * (sm.m11 + sm.m22) {
                    continue;
                }
                if let Some(d) = mahalanobis2(&v, &sm)
                    && d < cfg.gate
                    && let Some(slot) = pairs.get_mut(n_pairs)
                {
                    // Indices fit: TRACKER_CAPACITY and MAX_PLOTS are below 256.
                    *slot = (d, ti as u8, pi as u8);
                    n_pairs += 1;
                    *g = true;
                }
            }
        }
        // Global nearest neighbour, greedily by smallest distance (ties: lower track,
        // then lower plot index).
        let pairs = pairs.get_mut(..n_pairs).unwrap_or_default();
        pairs.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut plot_used = [false; NP];
        let mut track_used = [false; TRACKER_CAPACITY];
        for &(d, ti, pi) in pairs.iter() {
            let (ti, pi) = (usize::from(ti), usize::from(pi));
            if track_used.get(ti).copied().unwrap_or(true)
                || plot_used.get(pi).copied().unwrap_or(true)
            {
                continue;
            }
            if let Some(u) = track_used.get_mut(ti) {
                *u = true;
            }
            if let Some(u) = plot_used.get_mut(pi) {
                *u = true;
            }
            let m = self.plots.get(pi).copied().flatten();
            if let (Some(m), Some(s)) = (m, self.slots.get_mut(ti)) {
                s.nis = 0.7 * s.nis + 0.3 * d;
                let sm = H_POS * s.p * H_POS.transpose() + m.r;
                if let Some(inv) = sm.try_inverse() {
                    let k = s.p * H_POS.transpose() * inv;
                    let ikh = Matrix4::identity() - k * H_POS;
                    s.x += k * (m.z - H_POS * s.x);
                    s.p = ikh * s.p * ikh.transpose() + k * m.r * k.transpose();
                    s.age_s = 0.0;
                    s.plotted = true;
                    self.counters.plots += 1;
                }
            }
        }
        // Opportunities, hits and misses of the swept sector.
        let (ox, oy, psi, _, _) = self.own;
        for (s, _) in self
            .slots
            .iter_mut()
            .zip(&self.used)
            .filter(|(s, u)| **u && !s.confirmed)
        {
            let (dx, dy) = (s.x.x - ox, s.x.y - oy);
            let range = dx.hypot(dy);
            let bearing = wrap_2pi((psi - dy.atan2(dx)) as f32);
            if s.plotted || (range <= f64::from(RADAR_MAX_RANGE_M) && scan.covers(bearing)) {
                s.opportunities = s.opportunities.saturating_add(1);
                if s.plotted {
                    s.hits = s.hits.saturating_add(1);
                }
            }
        }
        // New tentative tracks from plots inside no gate.
        let init_var = cfg.init_vel_sigma * cfg.init_vel_sigma;
        for k in 0..NP {
            let used = plot_used.get(k).copied().unwrap_or(true);
            let in_gate = gated.get(k).copied().unwrap_or(true);
            let Some(m) = self.plots.get(k).copied().flatten() else {
                continue;
            };
            if used || in_gate || m.range < cfg.min_init_range_m {
                continue;
            }
            let mut p = Matrix4::zeros();
            p.m11 = m.r.m11;
            p.m12 = m.r.m12;
            p.m21 = m.r.m21;
            p.m22 = m.r.m22;
            p.m33 = init_var;
            p.m44 = init_var;
            let slot = Slot {
                x: Vector4::new(m.z.x, m.z.y, 0.0, 0.0),
                p,
                opportunities: 1,
                hits: 1,
                plotted: true,
                ..EMPTY
            };
            self.counters.plots += 1;
            self.insert(slot);
        }
    }

    /// Puts a new track in a free slot, or in place of the worst tentative one (never a
    /// confirmed one); counts a refusal.
    fn insert(&mut self, mut slot: Slot) {
        let free = self.used.iter().position(|&u| !u);
        let k = free.or_else(|| {
            let mut worst: Option<(usize, (u8, f64))> = None;
            for (k, s) in self.slots.iter().enumerate() {
                if s.confirmed {
                    continue;
                }
                let rank = s.tentative_rank();
                if worst.is_none_or(|(_, w)| rank < w) {
                    worst = Some((k, rank));
                }
            }
            // A new radar track does not displace a tentative one that already has more
            // hits than it.
            worst
                .filter(|(_, (hits, _))| slot.confirmed || *hits <= slot.hits)
                .map(|(k, _)| k)
        });
        let Some(k) = k else {
            self.counters.overflow += 1;
            return;
        };
        if free.is_none() {
            self.counters.deleted += 1;
        }
        slot.id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1).max(1);
        if let (Some(s), Some(u)) = (self.slots.get_mut(k), self.used.get_mut(k)) {
            *s = slot;
            *u = true;
            self.counters.initiated += 1;
        }
    }

    /// Confirmation and deletion after a frame's updates.
    fn maintain(&mut self) {
        let cfg = self.config;
        let max_var = cfg.max_pos_sigma_m * cfg.max_pos_sigma_m;
        for (s, u) in self.slots.iter_mut().zip(self.used.iter_mut()) {
            if !*u {
                continue;
            }
            if !s.confirmed {
                let fast = s.hits >= 2 && s.x.z.hypot(s.x.w) > cfg.max_radar_speed_m_s;
                if fast {
                    *u = false;
                    self.counters.deleted += 1;
                    continue;
                }
                if s.hits >= cfg.confirm_hits {
                    s.confirmed = true;
                    self.counters.confirmed += 1;
                } else if s.opportunities.saturating_sub(s.hits)
                    > cfg.confirm_window - cfg.confirm_hits
                {
                    *u = false;
                    self.counters.deleted += 1;
                    continue;
                }
            }
            // A station silent for longer than AIS coasting loses its identity: from then
            // on the radar alone keeps the track (or lets it go).
            if s.mmsi != 0 && s.ais_age_s > cfg.ais_coast_s {
                s.mmsi = 0;
            }
            let coast = if s.mmsi != 0 {
                cfg.ais_coast_s
            } else {
                cfg.coast_s
            };
            let finite = s.x.iter().all(|v| v.is_finite()) && s.p.iter().all(|v| v.is_finite());
            // An identified track is not judged by its radar innovations: its station's
            // reports pull it back; once silent, it has lost its MMSI above.
            let seduced = s.mmsi == 0 && s.nis > cfg.max_nis;
            if !finite || seduced || s.age_s > coast || s.pos_var() > max_var {
                *u = false;
                self.counters.deleted += 1;
            }
        }
    }

    /// The [`MAX_TRACKS`] nearest confirmed tracks inside radar range, relative to the
    /// own ship of the last frame, nearest first; unused slots are `Track::default()`.
    pub fn tracks(&self, out: &mut [Track; MAX_TRACKS]) {
        *out = [Track::default(); MAX_TRACKS];
        let mut best = [(f64::INFINITY, usize::MAX); MAX_TRACKS];
        let (ox, oy, _, _, _) = self.own;
        let range = f64::from(RADAR_MAX_RANGE_M);
        for (k, (s, _)) in self
            .slots
            .iter()
            .zip(&self.used)
            .enumerate()
            .filter(|(_, (s, u))| **u && s.confirmed)
        {
            let d = (s.x.x - ox).hypot(s.x.y - oy);
            if d.is_nan() || d > range {
                continue;
            }
            if let Some(pos) = best.iter().position(|&(bd, _)| d < bd) {
                best.copy_within(pos..MAX_TRACKS - 1, pos + 1);
                if let Some(b) = best.get_mut(pos) {
                    *b = (d, k);
                }
            }
        }
        let (_, _, _, ovx, ovy) = self.own;
        for (o, &(_, k)) in out.iter_mut().zip(&best) {
            let Some(s) = self.slots.get(k) else { continue };
            *o = Track {
                dx: (s.x.x - ox) as f32,
                dy: (s.x.y - oy) as f32,
                dvx: (s.x.z - ovx) as f32,
                dvy: (s.x.w - ovy) as f32,
                age_s: s.age_s as f32,
                pos_sigma_m: s.pos_var().sqrt() as f32,
                vel_sigma_m_s: s.vel_var().sqrt() as f32,
                id: s.id,
                valid: true,
            };
        }
    }

    /// Every held track as world `(id, confirmed, x, y, vx, vy, pos_sigma)`, for
    /// evaluation and display (not for the policy: [`Tracker::tracks`] is its view).
    pub fn for_each_track(&self, mut f: impl FnMut(TrackView)) {
        for (s, _) in self.slots.iter().zip(&self.used).filter(|(_, u)| **u) {
            f(TrackView {
                id: s.id,
                mmsi: s.mmsi,
                confirmed: s.confirmed,
                x: s.x.x,
                y: s.x.y,
                vx: s.x.z,
                vy: s.x.w,
                pos_sigma_m: s.pos_var().sqrt(),
                age_s: s.age_s,
            });
        }
    }
}

/// One held track in world coordinates ([`Tracker::for_each_track`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackView {
    /// Track identifier.
    pub id: u32,
    /// MMSI, 0 when none.
    pub mmsi: u32,
    /// Confirmed (reported to the policy when near enough).
    pub confirmed: bool,
    /// Position east, m.
    pub x: f64,
    /// Position north, m.
    pub y: f64,
    /// Velocity east, m/s.
    pub vx: f64,
    /// Velocity north, m/s.
    pub vy: f64,
    /// Position standard deviation per axis, m.
    pub pos_sigma_m: f64,
    /// Time since the last measurement, s.
    pub age_s: f64,
}
