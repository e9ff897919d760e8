//! The paper's composite reward, every weight in config, and the ablation variants.
//!
//! `r_t = r_yaw + r_dist + r_xte + r_reg + r_prox`, plus terminal rewards:
//!
//! * `r_yaw = lambda_yaw * cos(psi - psi_d)`: heading alignment with the course to the
//!   route's line-of-sight point, [`RewardConfig::look_ahead_m`] along the active leg
//!   beyond the vessel's projection on it (the paper's bearing to the goal, on a route:
//!   on the leg it is the leg's course, off it the course back to it).
//! * `r_dist = lambda_dist * (Dist_{t-1} - Dist_t)`, `Dist` the distance still to sail
//!   along the route, normalised by its initial value, so a whole transit earns
//!   `lambda_dist` in total.
//! * `r_xte = -lambda_xte * clamp((|e| - xte_free_m) / (xte_full_m - xte_free_m), 0, 1)`,
//!   `e` the cross-track distance from the active leg: free within `xte_free_m` of the
//!   leg, where keeping clear of others sails, rising to its full weight at `xte_full_m`.
//!   The route keeps its clearance from land and charted obstacles; a vessel that stays
//!   far to one side of it after keeping clear has given that clearance away. Not in the
//!   paper, whose vessels steer for the goal; part of the navigation terms with `r_yaw`
//!   and `r_dist`.
//! * `r_reg = sum_j f_type(j)` over vessels inside the own ship's domain, the type from
//!   the COLREG classifier (`portpilot_onboard::colreg`), each term scaled by the
//!   intrusion depth `iota = 1 - n` (`n` the normalised domain distance, < 1 inside):
//!   - head-on: `-w_reg * iota * (1 + wrong_side)`, `wrong_side = 1` when the other vessel
//!     is on the own starboard side (Rule 14 wants port-to-port passing: lateral separation);
//!   - crossing give-way: `-w_reg * iota * (1 + turning_port)`, `turning_port = 1` when the
//!     own yaw rate turns to port (Rule 15/16 want a starboard alteration and passing astern);
//!   - crossing stand-on: `-w_reg * iota * (1 + |r| / r_max)` (Rule 17: keep course and speed);
//!   - overtaking / overtaken: `-w_reg * iota * (1 + ahead)`, `ahead = 1` when the other
//!     vessel is ahead of the own beam (longitudinal clearance, Rule 13);
//!   - parallel: `-w_reg * iota` (lateral spacing).
//!
//!   and, from the onset of risk of collision (the classifier's CPA/TCPA gate, which
//!   fires at 100-200 m, long before the domain is entered, when the passing side is
//!   decided), a signed early term for every vessel still approaching (TCPA > 0), with
//!   `rho = clamp(r / r_max, -1, 1)` the own yaw rate as a fraction of the turn-rate
//!   scale (positive to port):
//!   - head-on and crossing give-way: `-w_action * rho`, a reward for altering to
//!     starboard and a penalty for altering to port while the risk lasts (Rules 14, 15,
//!     16: "alter her course to starboard", "take early and substantial action"); the
//!     term ends when the alteration has removed the risk, so it never pays for circling;
//!   - crossing give-way: `-w_cross_ahead` per tick while the predicted closest approach
//!     puts the own ship ahead of the other vessel's bow (Rule 15: "avoid crossing ahead
//!     of the other vessel");
//!   - crossing stand-on and being overtaken: `-w_stand_on * |rho|` while the closest
//!     approach is not yet in extremis (Rule 17(a)(i): "keep her course and speed"); once
//!     the predicted DCPA is below [`STAND_ON_RELEASE_DCPA_M`] with at most
//!     [`STAND_ON_RELEASE_TCPA_S`] to go, the give-way vessel has plainly not acted and
//!     the own ship is free to (Rule 17(a)(ii), (b)), and the clearance term below
//!     takes over;
//!   - overtaking, sailing alongside, and a released stand-on: `-w_clearance *
//!     clamp(1 - DCPA / clearance_m, 0, 1)`, a charge on a predicted closest approach
//!     short of `clearance_m` (Rule 13: "keep out of the way of the vessel being
//!     overtaken"; lateral spacing alongside; Rule 17(b): "take such action as will
//!     best aid to avoid collision"). A target converging slowly from the beam is the
//!     case it is for: such a target is the partner in half of stage 2's vessel
//!     collisions. Off by default (`w_clearance = 0`).
//! * `r_prox = -lambda_prox * (1 - d / d_min)` for the nearest vessel at `d < d_min`.
//! * `r_risk = -lambda_risk * clamp(1 - m_v, 0, 1) - lambda_risk_land * clamp(1 - m_l, 0,
//!   1)`, `m_v`, `m_l` the onboard safety shield's vessel and land margins of the command
//!   just given (see [`RewardConfig::lambda_risk`]): added by the batch, which holds the
//!   frame the command was chosen on.
//! * Terminal: `+1` goal, `-1` collision or leaving navigable water, `-0.6` timeout.
//!
//! The paper gives the form but not the coefficients. At `lambda_yaw = 1` the per-tick
//! alignment term would outweigh every terminal reward over a ~600-tick transit and pay
//! a policy for loitering pointed at its goal, so the default scales it to 0.002.

use serde::{Deserialize, Serialize};

/// Which reward is used (the paper's composite and the ablations' variants).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RewardVariant {
    /// All terms (the proposed method).
    #[default]
    Composite,
    /// Only the regulation-aware and proximity terms and the terminals.
    ColregsOnly,
    /// Only heading alignment, distance progress and the terminals.
    DistanceOnly,
}

impl RewardVariant {
    /// Whether the variant has the safety terms (`r_prox`, `r_risk`).
    pub fn has_safety(self) -> bool {
        !matches!(self, Self::DistanceOnly)
    }
}

/// Reward weights. Defaults documented per field.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardConfig {
    /// Variant (ablations).
    pub variant: RewardVariant,
    /// `lambda_yaw`, weight of `cos(psi - psi_d)`. Default 0.002.
    pub lambda_yaw: f64,
    /// `lambda_dist`, weight of the normalised distance progress. Default 1.0.
    pub lambda_dist: f64,
    /// Look-ahead of the line-of-sight point `r_yaw` steers for, m. Default
    /// `route::LOOK_AHEAD_M` (40 m), the teacher's.
    pub look_ahead_m: f64,
    /// `lambda_xte`, full weight of the cross-track penalty per tick. Default 0.002, the
    /// heading term's: a vessel held at `xte_full_m` off its leg loses per tick what one
    /// on course earns.
    pub lambda_xte: f64,
    /// Cross-track distance within which `r_xte` is zero, m. Default 20: room for the
    /// starboard alteration of a head-on or a give-way crossing (with 10 m, stage 1's
    /// vessel collisions were several times as many, `docs/routes.md`).
    pub xte_free_m: f64,
    /// Cross-track distance at which `r_xte` reaches `lambda_xte`, m. Default 50: twice
    /// the planner's 25 m clearance preference.
    pub xte_full_m: f64,
    /// `w_reg`, scale of the regulation-aware terms. Default 0.05.
    pub w_reg: f64,
    /// `lambda_prox`, weight of the proximity penalty. Default 0.05.
    pub lambda_prox: f64,
    /// `d_min`, proximity threshold, m (centre to centre). Default 10 m.
    pub d_min: f64,
    /// `lambda_risk`, weight of the predicted vessel-risk penalty `-lambda_risk *
    /// clamp(1 - m_v, 0, 1)`, `m_v` the safety shield's vessel margin of the command just
    /// given (the smallest normalised ship-domain distance of its predicted track over
    /// the shield's horizon, `>= 1` safe): the ship-domain intrusion of `r_reg`, seen
    /// ahead. Part of the safety terms (composite and COLREGs-only rewards). Default 0
    /// (off: the paper's reward has no such term).
    pub lambda_risk: f64,
    /// `lambda_risk_land`, the same for the shield's land margin `m_l` (clearance from
    /// radar returns and boundary in units of its land margin). Default 0 (off).
    pub lambda_risk_land: f64,
    /// `w_action`, weight of the early signed alteration term in head-on and give-way
    /// crossing encounters (per tick, times the yaw-rate fraction). Default 0.01: a
    /// starboard alteration at the full turn-rate scale held over the ~20 ticks it takes
    /// earns 0.2, a fifth of the goal reward.
    pub w_action: f64,
    /// `w_cross_ahead`, penalty per tick of a give-way crossing in which the predicted
    /// closest approach has the own ship ahead of the other's bow. Default 0.005.
    pub w_cross_ahead: f64,
    /// `w_stand_on`, weight of the stand-on term (per tick, times `|rho|`). Default 0.005.
    pub w_stand_on: f64,
    /// `w_clearance`, full weight per tick of the predicted-clearance term of overtaking,
    /// alongside and released stand-on encounters. Default 0 (off): at 0.005, the
    /// stand-on term's weight, one training run moved no collision rate beyond its
    /// interval (`docs/colreg.md`).
    pub w_clearance: f64,
    /// Predicted closest approach below which the clearance term charges, m (centre to
    /// centre). Default 20: two and a half times the ship domain's 8 m beam radius.
    pub clearance_m: f64,
    /// Terminal reward for reaching the goal. Default +1.
    pub success: f64,
    /// Terminal reward for a collision or leaving navigable water. Default -1.
    pub collision: f64,
    /// Terminal reward for a timeout. Default -0.6.
    pub timeout: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            variant: RewardVariant::Composite,
            lambda_yaw: 0.002,
            lambda_dist: 1.0,
            look_ahead_m: f64::from(portpilot_protocol::route::LOOK_AHEAD_M),
            lambda_xte: 0.002,
            xte_free_m: 20.0,
            xte_full_m: 50.0,
            w_reg: 0.05,
            lambda_prox: 0.05,
            d_min: 10.0,
            lambda_risk: 0.0,
            lambda_risk_land: 0.0,
            w_action: 0.01,
            w_cross_ahead: 0.005,
            w_stand_on: 0.005,
            w_clearance: 0.0,
            clearance_m: 20.0,
            success: 1.0,
            collision: -1.0,
            timeout: -0.6,
        }
    }
}

/// The dense terms of one tick, before the variant's selection.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RewardTerms {
    /// Heading alignment term.
    pub yaw: f64,
    /// Distance progress term.
    pub dist: f64,
    /// Cross-track penalty.
    pub xte: f64,
    /// Regulation-aware interaction term.
    pub reg: f64,
    /// Proximity penalty.
    pub prox: f64,
    /// Terminal reward (0 when not terminal).
    pub terminal: f64,
}

impl RewardTerms {
    /// The tick's reward under a variant.
    pub fn total(&self, variant: RewardVariant) -> f64 {
        match variant {
            RewardVariant::Composite => {
                self.yaw + self.dist + self.xte + self.reg + self.prox + self.terminal
            }
            RewardVariant::ColregsOnly => self.reg + self.prox + self.terminal,
            RewardVariant::DistanceOnly => self.yaw + self.dist + self.xte + self.terminal,
        }
    }
}

/// Predicted DCPA below which the stand-on term frees the own ship, m: the Rule 17
/// metric's release distance (`metrics::RELEASE_DCPA_M`).
pub use crate::metrics::RELEASE_DCPA_M as STAND_ON_RELEASE_DCPA_M;
/// Time to the closest approach within which the stand-on term frees the own ship, s.
/// Later than the metric's release point (`metrics::RELEASE_TCPA_S`, 45 s), which
/// permits action from then on: the term keeps the own ship on its course until about
/// when the teacher acts (`classical::VoParams::stand_on_act_s`), so the two signals
/// agree, and acting then is compliant.
pub const STAND_ON_RELEASE_TCPA_S: f64 = 30.0;
/// Yaw rate of `rho = 1` in the early terms, rad/s (the scale of the stand-on factor of
/// the domain term).
pub const TURN_RATE_SCALE: f64 = 0.35;

/// The role the own ship holds in an encounter, as the early regulation term sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Head-on: both alter to starboard.
    HeadOn,
    /// Crossing with the other on the own starboard side: keep out of the way.
    GiveWayCrossing,
    /// Crossing stand-on, or being overtaken: keep course and speed.
    StandOn,
    /// Overtaking, or sailing alongside: keep a clear distance.
    KeepClear,
    /// Any other: no early term.
    Other,
}

/// The early signed regulation term for one vessel still approaching (TCPA > 0): `role`
/// of the own ship, own yaw rate `r` (rad/s, positive to port), whether the predicted
/// closest approach has the own ship ahead of the other's bow, and the predicted DCPA and
/// TCPA (see the module docs).
pub fn early_regulation(
    cfg: &RewardConfig,
    role: Role,
    r: f64,
    crossing_ahead: bool,
    dcpa_m: f64,
    tcpa_s: f64,
) -> f64 {
    let rho = (r / TURN_RATE_SCALE).clamp(-1.0, 1.0);
    match role {
        Role::HeadOn => -cfg.w_action * rho,
        Role::GiveWayCrossing => {
            -cfg.w_action * rho
                - if crossing_ahead {
                    cfg.w_cross_ahead
                } else {
                    0.0
                }
        }
        Role::StandOn => {
            let released = dcpa_m < STAND_ON_RELEASE_DCPA_M && tcpa_s <= STAND_ON_RELEASE_TCPA_S;
            if released {
                clearance(cfg, dcpa_m)
            } else {
                -cfg.w_stand_on * rho.abs()
            }
        }
        Role::KeepClear => clearance(cfg, dcpa_m),
        Role::Other => 0.0,
    }
}

/// The predicted-clearance charge for a closest approach of `dcpa_m` (see the module
/// docs).
fn clearance(cfg: &RewardConfig, dcpa_m: f64) -> f64 {
    -cfg.w_clearance * (1.0 - dcpa_m / cfg.clearance_m.max(1e-9)).clamp(0.0, 1.0)
}

/// `r_prox` for the nearest vessel at centre distance `d`.
pub fn proximity(cfg: &RewardConfig, d: f64) -> f64 {
    if d < cfg.d_min {
        -cfg.lambda_prox * (1.0 - d / cfg.d_min)
    } else {
        0.0
    }
}

/// `r_yaw` for heading `psi` and goal bearing `psi_d` (both CCW from east).
pub fn heading(cfg: &RewardConfig, psi: f64, psi_d: f64) -> f64 {
    cfg.lambda_yaw * (psi - psi_d).cos()
}

/// `r_xte` for the cross-track distance `e` from the active leg, m (either sign).
pub fn cross_track(cfg: &RewardConfig, e: f64) -> f64 {
    let span = (cfg.xte_full_m - cfg.xte_free_m).max(1e-9);
    -cfg.lambda_xte * ((e.abs() - cfg.xte_free_m) / span).clamp(0.0, 1.0)
}

/// `r_dist` for normalised distances before and after the tick.
pub fn progress(cfg: &RewardConfig, dist_before: f64, dist_after: f64) -> f64 {
    cfg.lambda_dist * (dist_before - dist_after)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn terms_against_hand_computed_values() {
        let c = RewardConfig::default();
        assert!((heading(&c, 0.0, 0.0) - 0.002).abs() < 1e-12);
        assert!((heading(&c, core::f64::consts::PI, 0.0) + 0.002).abs() < 1e-12);
        assert!((heading(&c, 1.0, 0.0) - 0.002 * 1.0f64.cos()).abs() < 1e-12);
        assert!((progress(&c, 0.50, 0.49) - 0.01).abs() < 1e-12);
        assert_eq!(cross_track(&c, 0.0), 0.0);
        assert_eq!(cross_track(&c, -20.0), 0.0);
        assert!((cross_track(&c, 35.0) + 0.001).abs() < 1e-12);
        assert!((cross_track(&c, -35.0) + 0.001).abs() < 1e-12);
        assert!((cross_track(&c, 400.0) + 0.002).abs() < 1e-12);
        assert_eq!(proximity(&c, 12.0), 0.0);
        assert!((proximity(&c, 5.0) + 0.025).abs() < 1e-12);
        assert!((proximity(&c, 0.0) + 0.05).abs() < 1e-12);
        let t = RewardTerms {
            yaw: 0.1,
            dist: 0.2,
            xte: -0.05,
            reg: -0.3,
            prox: -0.4,
            terminal: 1.0,
        };
        assert!((t.total(RewardVariant::Composite) - 0.55).abs() < 1e-12);
        assert!((t.total(RewardVariant::ColregsOnly) - 0.3).abs() < 1e-12);
        assert!((t.total(RewardVariant::DistanceOnly) - 1.25).abs() < 1e-12);
    }

    #[test]
    fn early_terms_reward_starboard_give_way_and_standing_on_until_released() {
        let c = RewardConfig {
            w_clearance: 0.005,
            ..RewardConfig::default()
        };
        let stbd = -0.35;
        // Head-on: a starboard alteration is rewarded, a port one penalised, equally.
        let h = early_regulation(&c, Role::HeadOn, stbd, false, 10.0, 40.0);
        assert!((h - 0.01).abs() < 1e-12);
        assert!((early_regulation(&c, Role::HeadOn, 0.35, false, 10.0, 40.0) + h).abs() < 1e-12);
        // The yaw fraction saturates at the scale.
        assert!((early_regulation(&c, Role::HeadOn, -2.0, false, 10.0, 40.0) - h).abs() < 1e-12);
        // Give-way: crossing ahead costs on top, whatever the turn.
        let g = early_regulation(&c, Role::GiveWayCrossing, 0.0, true, 10.0, 40.0);
        assert!((g + 0.005).abs() < 1e-12);
        let g2 = early_regulation(&c, Role::GiveWayCrossing, stbd, false, 10.0, 40.0);
        assert!((g2 - 0.01).abs() < 1e-12);
        // Stand-on: any turn costs while the pass is not in extremis...
        let s = early_regulation(&c, Role::StandOn, stbd, false, 60.0, 20.0);
        assert!((s + 0.005).abs() < 1e-12);
        assert_eq!(
            early_regulation(&c, Role::StandOn, 0.0, false, 10.0, 60.0),
            0.0
        );
        assert!(early_regulation(&c, Role::StandOn, 0.2, false, 10.0, 60.0) < 0.0);
        // ... and is free once the give-way vessel's inaction brings it close and soon,
        // when the predicted pass is charged for how close it is, whatever the turn.
        let released = early_regulation(&c, Role::StandOn, stbd, false, 10.0, 20.0);
        assert!((released + 0.0025).abs() < 1e-12);
        assert_eq!(
            early_regulation(&c, Role::StandOn, 0.0, false, 10.0, 20.0),
            released
        );
        assert_eq!(
            early_regulation(&c, Role::StandOn, 0.0, false, 25.0, 20.0),
            0.0
        );
        // Overtaking or alongside: the same charge, none from 20 m.
        assert!(
            (early_regulation(&c, Role::KeepClear, 0.0, false, 0.0, 9.0) + 0.005).abs() < 1e-12
        );
        assert!(
            (early_regulation(&c, Role::KeepClear, stbd, true, 15.0, 9.0) + 0.00125).abs() < 1e-12
        );
        assert_eq!(
            early_regulation(&c, Role::KeepClear, 0.0, false, 20.0, 9.0),
            0.0
        );
        assert_eq!(early_regulation(&c, Role::Other, stbd, true, 0.0, 1.0), 0.0);
        // Off by default: a released stand-on vessel is free, and nothing else changes.
        let d = RewardConfig::default();
        assert_eq!(
            early_regulation(&d, Role::StandOn, stbd, false, 10.0, 20.0),
            0.0
        );
        assert_eq!(
            early_regulation(&d, Role::KeepClear, 0.0, false, 0.0, 9.0),
            0.0
        );
    }
}
