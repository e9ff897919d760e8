//! Curriculum stages as data (`sim/stages.toml`, built into the binary): which port,
//! how many USVs and target ships, which encounters, behaviours, disturbances, obstacle
//! density, timeout and route lengths.

use serde::Deserialize;
use std::sync::OnceLock;

/// How the encounter type of each target ship is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EncounterMode {
    /// No target ships.
    None,
    /// One type per episode, cycling through the five types by episode index.
    Fixed,
    /// Each target draws a type uniformly.
    Random,
    /// Each target draws a type uniformly, with mixed behaviours.
    Mixed,
}

/// A curriculum stage (see `sim/stages.toml` for the meaning of each field).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stage {
    /// Stage id, e.g. `"2b"`.
    pub name: String,
    /// Built-in map name.
    pub map: String,
    /// Learning vessels.
    pub usvs: usize,
    /// Scripted target ships.
    pub targets: usize,
    /// How encounter types are chosen.
    pub encounters: EncounterMode,
    /// Weights of target behaviours `[keep course, follow COLREGs, erratic]`.
    pub behaviours: [f64; 3],
    /// Disturbance preset name.
    pub disturbance: String,
    /// Random buoys added per episode.
    pub extra_buoys: usize,
    /// Timeout, decision ticks.
    pub max_ticks: u32,
    /// `[min, max]` straight-line route length, m.
    pub route_m: [f64; 2],
    /// Sensor preset name (`crate::sensors::SENSOR_PRESETS`).
    pub sensors: String,
    /// Evaluation-only (generalisation) stage.
    pub eval_only: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StagesFile {
    stage: Vec<Stage>,
}

/// The stages the trainer's curriculum walks through, in order.
pub const CURRICULUM: [&str; 6] = ["1a", "1b", "1c", "2a", "2b", "3"];

/// Every built-in stage, parsed once.
pub fn all() -> &'static [Stage] {
    static STAGES: OnceLock<Vec<Stage>> = OnceLock::new();
    STAGES.get_or_init(|| {
        // The file is part of the source tree and covered by tests; a parse failure is
        // a build defect, reported loudly.
        match toml::from_str::<StagesFile>(include_str!("../stages.toml")) {
            Ok(f) => f.stage,
            Err(e) => panic!("sim/stages.toml is invalid: {e}"),
        }
    })
}

/// The stage of a name. `"1"`, `"2"` and `"3"` mean the hardest sub-stage of each
/// stage (`1b`, `2b`, `3`), as in the paper's results table.
pub fn by_name(name: &str) -> Option<&'static Stage> {
    let name = match name {
        "1" => "1b",
        "2" => "2b",
        other => other,
    };
    all().iter().find(|s| s.name == name)
}

/// Every stage name, for error messages.
pub fn names() -> Vec<&'static str> {
    all().iter().map(|s| s.name.as_str()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_matches_the_paper() {
        let rows: Vec<(&str, usize, usize)> = all()
            .iter()
            .map(|s| (s.name.as_str(), s.usvs, s.targets))
            .collect();
        assert_eq!(
            rows,
            [
                ("1a", 1, 0),
                ("1b", 1, 1),
                ("1c", 1, 1),
                ("2a", 2, 2),
                ("2b", 2, 4),
                ("3", 4, 4),
                ("3-6v6", 6, 6),
                ("3-12v12", 12, 12),
                ("3-mirrored", 4, 4),
                ("1b-mirrored", 1, 1),
                ("2b-mirrored", 2, 4),
                ("harbours", 2, 2)
            ]
        );
        assert_eq!(by_name("1").unwrap().name, "1b");
        assert_eq!(by_name("2").unwrap().name, "2b");
        assert_eq!(by_name("3").unwrap().name, "3");
        assert!(by_name("4").is_none());
        for name in CURRICULUM {
            assert!(!by_name(name).unwrap().eval_only);
        }
        assert_eq!(by_name("1a").unwrap().disturbance, "calm");
        assert_eq!(by_name("3").unwrap().disturbance, "wind_and_waves");
        for s in all() {
            assert!(
                crate::sensors::SensorModel::preset(&s.sensors).is_some(),
                "stage {}: unknown sensor preset {}",
                s.name,
                s.sensors
            );
        }
        assert_eq!(by_name("1b").unwrap().sensors, "clean");
        assert_eq!(by_name("2a").unwrap().sensors, "full");
        assert_eq!(by_name("3").unwrap().sensors, "full");
    }
}
