//! `VisionPlugin`: each new camera frame becomes timestamped [`Observations`] for the localizers,
//! in `SimSet::Perception` (after the sensors, before telemetry). A thin shell over [`Vision`].

use std::sync::Arc;

use bevy::app::{App, FixedUpdate, Plugin};
use bevy::prelude::*;

use super::{Backend, MarkerSizes, Observation, Vision, frame_image};
use crate::SimSet;
use crate::sim::{FrameCaptured, World};

/// The markers seen in one camera frame.
#[derive(Debug, Clone)]
pub struct FrameObservations {
    pub tick: u64,
    pub time: f64,
    pub observations: Vec<Observation>,
}

/// The latest frame's observations (also published as a message).
#[derive(Debug, Clone, Default, Resource)]
pub struct Observations {
    pub latest: Option<Arc<FrameObservations>>,
    /// Frames the backend failed on (the error is logged once per frame).
    pub failures: u64,
}

/// Published for every processed camera frame.
#[derive(Debug, Clone, Message)]
pub struct ObservationsReady(pub Arc<FrameObservations>);

#[derive(Resource)]
struct VisionState(Vision);

/// Adds the detector to a `SimPlugin` app.
pub struct VisionPlugin {
    pub backend: Backend,
}

impl Plugin for VisionPlugin {
    fn build(&self, app: &mut App) {
        let world = app.world().resource::<World>().clone();
        let level = &world.level;
        let vision = Vision::new(
            self.backend,
            level.dictionary,
            MarkerSizes::from_level(&level.level),
        );
        app.insert_resource(VisionState(vision))
            .init_resource::<Observations>()
            .add_message::<ObservationsReady>()
            .add_systems(FixedUpdate, observe_system.in_set(SimSet::Perception));
    }
}

fn observe_system(
    state: Res<VisionState>,
    world: Res<World>,
    mut frames: MessageReader<FrameCaptured>,
    mut obs: ResMut<Observations>,
    mut out: MessageWriter<ObservationsReady>,
) {
    for FrameCaptured(f) in frames.read() {
        match state.0.observe(&frame_image(&f.frame), &world.level.camera) {
            Ok(observations) => {
                let o = Arc::new(FrameObservations {
                    tick: f.tick,
                    time: f.time,
                    observations,
                });
                obs.latest = Some(o.clone());
                out.write(ObservationsReady(o));
            }
            Err(e) => {
                obs.failures += 1;
                bevy::log::error!("vision at tick {}: {e}", f.tick);
            }
        }
    }
}
