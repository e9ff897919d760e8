//! Zenoh key expressions of a SIL or vessel network, defined once (plain strings; this
//! crate does not depend on zenoh).
//!
//! ```text
//! portpilot/<vessel>/mission   Mission       mission authority -> autopilot (put, and a
//!                                            queryable answering with the active one)
//! portpilot/<vessel>/sensors   SensorFrame   simulator or sensor bridge -> autopilot
//! portpilot/<vessel>/cmd       Command       autopilot -> vessel / simulator
//! portpilot/<vessel>/status    Status        autopilot -> monitor
//! portpilot/<vessel>/alive     liveliness token of the vessel's autopilot
//! portpilot/sim/alive          liveliness token of the simulator node
//! ```
//!
//! `<vessel>` is the decimal vessel id (`0`, `1`, ...).
//!
//! The mission has a key of its own so that changing it is an act of the mission
//! authority (the simulator node in SIL, the sensor bridge on a vessel), which an access
//! list can grant alone, rather than a field any sensor frame could flip. The authority
//! puts each new mission and answers queries on the key with the vessel's active one, so
//! an autopilot that starts late asks for its orders instead of waiting for the next.

/// Root of every key.
pub const ROOT: &str = "portpilot";

/// The topics of one vessel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    /// Missions for the vessel's autopilot, from the mission authority.
    Mission,
    /// Sensor frames for the vessel's autopilot.
    Sensors,
    /// Commands from the vessel's autopilot.
    Cmd,
    /// Status reports from the vessel's autopilot.
    Status,
    /// Liveliness token of the vessel's autopilot.
    Alive,
}

impl Topic {
    /// The key's last chunk.
    pub const fn suffix(self) -> &'static str {
        match self {
            Self::Mission => "mission",
            Self::Sensors => "sensors",
            Self::Cmd => "cmd",
            Self::Status => "status",
            Self::Alive => "alive",
        }
    }

    fn from_suffix(s: &str) -> Option<Self> {
        match s {
            "mission" => Some(Self::Mission),
            "sensors" => Some(Self::Sensors),
            "cmd" => Some(Self::Cmd),
            "status" => Some(Self::Status),
            "alive" => Some(Self::Alive),
            _ => None,
        }
    }
}

/// The key of one vessel's topic, e.g. `portpilot/3/cmd`.
pub fn key(vessel: u32, topic: Topic) -> String {
    format!("{ROOT}/{vessel}/{}", topic.suffix())
}

/// The key matching a topic of every vessel, e.g. `portpilot/*/cmd`.
pub fn key_all(topic: Topic) -> String {
    format!("{ROOT}/*/{}", topic.suffix())
}

/// The simulator node's liveliness key.
pub const SIM_ALIVE: &str = "portpilot/sim/alive";

/// Splits a concrete key into its vessel id and topic; `None` for any other key.
pub fn parse(key: &str) -> Option<(u32, Topic)> {
    let mut parts = key.split('/');
    let (root, vessel, topic) = (parts.next()?, parts.next()?, parts.next()?);
    if root != ROOT || parts.next().is_some() {
        return None;
    }
    // Decimal digits only: "+3" or " 3" are not keys this module writes.
    if vessel.is_empty() || !vessel.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some((vessel.parse().ok()?, Topic::from_suffix(topic)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_round_trip() {
        for v in [0u32, 7, 123, u32::MAX] {
            for t in [
                Topic::Mission,
                Topic::Sensors,
                Topic::Cmd,
                Topic::Status,
                Topic::Alive,
            ] {
                assert_eq!(parse(&key(v, t)), Some((v, t)));
            }
        }
        assert_eq!(key(3, Topic::Cmd), "portpilot/3/cmd");
        assert_eq!(key_all(Topic::Sensors), "portpilot/*/sensors");
        assert_eq!(key(0, Topic::Mission), "portpilot/0/mission");
    }

    #[test]
    fn foreign_keys_are_not_parsed() {
        for k in [
            "portpilot/x/cmd",
            "portpilot/3/steer",
            "other/3/cmd",
            "portpilot/3/cmd/extra",
            "portpilot/+3/cmd",
            "portpilot//cmd",
            "portpilot/99999999999/cmd",
            SIM_ALIVE,
        ] {
            assert_eq!(parse(k), None, "{k}");
        }
    }
}
