//! Perception in a run: each new camera frame becomes [`FrameObservations`] for the localizers.
//! [`Perception`] holds the run's detector and the latest frame's observations; the simulation's
//! perception phase calls [`Perception::observe`] and publishes [`FrameObserved`].

use std::sync::Arc;

use bevy::prelude::{Message, Resource};

use super::{Observation, Vision, frame_image};
use crate::camera::CameraConfig;
use crate::camera::render::Frame;

/// The markers seen in one camera frame.
#[derive(Debug, Clone)]
pub struct FrameObservations {
    pub tick: u64,
    pub time: f64,
    pub observations: Vec<Observation>,
}

/// Published for every processed camera frame.
#[derive(Debug, Clone, Message)]
pub struct FrameObserved(pub Arc<FrameObservations>);

/// The run's detector (none: no perception) and the latest frame's observations.
#[derive(Resource)]
pub struct Perception {
    vision: Option<Vision>,
    pub latest: Option<Arc<FrameObservations>>,
    /// Frames the backend failed on (the error is logged once per frame).
    pub failures: u64,
}

impl Perception {
    pub fn new(vision: Option<Vision>) -> Self {
        Self {
            vision,
            latest: None,
            failures: 0,
        }
    }

    /// The run's detector, if it has one.
    pub fn vision(&self) -> Option<&Vision> {
        self.vision.as_ref()
    }

    /// The markers in `frame`, taken at `tick` (`time` s), when the run has a detector and it
    /// succeeds.
    pub fn observe(
        &mut self,
        frame: &Frame,
        tick: u64,
        time: f64,
        camera: &CameraConfig,
    ) -> Option<Arc<FrameObservations>> {
        let vision = self.vision.as_ref()?;
        match vision.observe(&frame_image(frame), camera) {
            Ok(observations) => {
                let o = Arc::new(FrameObservations {
                    tick,
                    time,
                    observations,
                });
                self.latest = Some(o.clone());
                Some(o)
            }
            Err(e) => {
                self.failures += 1;
                bevy::log::error!("vision at tick {tick}: {e}");
                None
            }
        }
    }
}
