//! One USV's perception as its autopilot runs it: sense a frame, feed the onboard tracker
//! (`portpilot_onboard::tracker`) with its contacts, build the observation from the frame
//! and the tracks. Architecture invariant: the one sensing-to-input path of the
//! simulator; training, evaluation and the study's recordings all go through
//! [`Perception::perceive`], and the onboard autopilot runs the same tracker and the
//! same `observe` on the same frames.

use crate::world::World;
use portpilot_onboard::tracker::{Tracker, TrackerConfig};
use portpilot_protocol::{MAX_TRACKS, OBS_DIM, RouteFollower, SensorFrame, Track, observe};

/// The tracker of one USV: the onboard autopilot's, with its defaults.
pub fn tracker() -> Tracker {
    match Tracker::new(TrackerConfig::default()) {
        Ok(t) => t,
        // The defaults are checked by the onboard crate's tests; failing here is a
        // build defect, reported loudly.
        Err(e) => panic!("the default tracker configuration is invalid: {e}"),
    }
}

/// A USV's tracker and its latest tracks.
#[derive(Debug, Clone)]
pub struct Perception {
    tracker: Tracker,
    /// The tracks of the latest frame.
    pub tracks: [Track; MAX_TRACKS],
    /// The route and its active leg at the latest frame.
    pub route: RouteFollower,
}

impl Default for Perception {
    fn default() -> Self {
        Self::new()
    }
}

impl Perception {
    /// An empty tracker with the onboard defaults.
    pub fn new() -> Self {
        Self {
            tracker: tracker(),
            tracks: [Track::default(); MAX_TRACKS],
            route: RouteFollower::default(),
        }
    }

    /// Senses USV `i` of `world` into `frame`, updates the tracks, takes the USV's route
    /// and writes the policy input into `obs`. A new mission (episode) in the frame empties the tracker.
    pub fn perceive(
        &mut self,
        world: &mut World,
        i: usize,
        frame: &mut SensorFrame,
        obs: &mut [f32; OBS_DIM],
    ) {
        world.sense(i, frame);
        self.tracker.update(frame);
        self.tracker.tracks(&mut self.tracks);
        self.route = world.usvs.get(i).map(|u| u.route).unwrap_or_default();
        observe(frame, &self.route, &self.tracks, obs);
    }

    /// Forgets the tracks (a USV no longer under way).
    pub fn clear(&mut self) {
        self.tracker.reset();
        self.tracks = [Track::default(); MAX_TRACKS];
        self.route = RouteFollower::default();
    }

    /// The tracker (its counters, its tracks in world coordinates).
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }
}
