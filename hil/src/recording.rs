//! The SIL recorder: the simulator node's [`Observer`] that writes a run to MCAP through
//! [`Recorder`] — every mission sent, every delivered frame, every received command and
//! status (raw), the
//! world's vessels after every tick (Foxglove scene, transforms, fixes), and a log line
//! at every episode start.

use std::path::Path;

use portpilot_sim::world::World;

use crate::record::{
    LogLevel, RecordError, RecordSummary, Recorder, RecordingInfo, VesselSnapshot, world_snapshots,
};
use crate::simnode::{NodeConfig, Observer};

/// Records a SIL run.
pub struct SilRecorder {
    rec: Recorder,
    snapshots: Vec<VesselSnapshot>,
    error: Option<RecordError>,
    episodes: u64,
    last_ticks: u64,
}

impl SilRecorder {
    /// Creates the file for a run of `cfg`.
    pub fn create(path: &Path, cfg: &NodeConfig) -> anyhow::Result<Self> {
        let map = cfg.source.map();
        let usvs = cfg.source.usvs() as u32;
        let vessels: Vec<u32> = (0..usvs).collect();
        // Every target slot a world of this source can hold.
        let probe = cfg.source.world(&cfg.world, 0);
        let targets: Vec<u32> = (0..probe.targets.len() as u32).collect();
        let seed = cfg.seed.to_string();
        let episodes = cfg.episodes.to_string();
        let run = [("seed", seed.as_str()), ("episodes", episodes.as_str())];
        let info = RecordingInfo {
            targets: &targets,
            run: &run,
            ..RecordingInfo::new(&map, &vessels)
        };
        let rec = Recorder::create(path, &info)
            .map_err(|e| anyhow::anyhow!("cannot record to {}: {e}", path.display()))?;
        Ok(Self {
            rec,
            snapshots: Vec::new(),
            error: None,
            episodes: 0,
            last_ticks: u64::MAX,
        })
    }

    fn keep(&mut self, r: Result<(), RecordError>) {
        if let Err(e) = r {
            self.error.get_or_insert(e);
        }
    }

    /// Finishes the file (summary, footer); the first recording error, if any.
    pub fn finish(self) -> anyhow::Result<RecordSummary> {
        if let Some(e) = self.error {
            anyhow::bail!("recording failed: {e}");
        }
        self.rec
            .finish()
            .map_err(|e| anyhow::anyhow!("finishing the recording: {e}"))
    }
}

impl Observer for SilRecorder {
    fn sensor(&mut self, vessel: u32, t_ns: u64, bytes: &[u8]) {
        let r = self.rec.record_sensor(vessel, t_ns, bytes);
        self.keep(r);
    }

    fn mission(&mut self, vessel: u32, t_ns: u64, bytes: &[u8]) {
        let r = self.rec.record_mission(vessel, t_ns, bytes);
        self.keep(r);
    }

    fn command(&mut self, vessel: u32, t_ns: u64, bytes: &[u8]) {
        let r = self.rec.record_command(vessel, t_ns, bytes);
        self.keep(r);
    }

    fn status(&mut self, vessel: u32, t_ns: u64, bytes: &[u8]) {
        let r = self.rec.record_status(vessel, t_ns, bytes);
        self.keep(r);
    }

    fn world(&mut self, t_ns: u64, world: &World) {
        if u64::from(world.tick) < self.last_ticks {
            self.episodes += 1;
            let text = format!("episode {} starts", self.episodes);
            let r = self.rec.record_event(t_ns, LogLevel::Info, "sim", &text);
            self.keep(r);
        }
        self.last_ticks = u64::from(world.tick);
        world_snapshots(world, &mut self.snapshots);
        let r = self.rec.record_scene(t_ns, &self.snapshots);
        self.keep(r);
    }
}
