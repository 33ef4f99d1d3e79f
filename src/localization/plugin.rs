//! `LocalizationPlugin`: runs any set of [`Localizer`]s side by side, each tick, on the same
//! odometry and observations, in `SimSet::Localization` (after perception, before telemetry).

use std::sync::Mutex;

use bevy::app::{App, FixedUpdate, Plugin};
use bevy::prelude::*;

use super::{Localizer, PoseEstimate, TickInput};
use crate::SimSet;
use crate::ml::features::MarkerObs;
use crate::sim::{OdometryState, PhysicsState};
use crate::vision::plugin::ObservationsReady;

/// The localizers of a run.
#[derive(Resource)]
pub struct Localizers(pub Vec<Box<dyn Localizer>>);

/// Each localizer's latest estimate, by name, in the order they were added.
#[derive(Resource, Default, Debug, Clone)]
pub struct Estimates(pub Vec<(String, Option<PoseEstimate>)>);

pub struct LocalizationPlugin {
    localizers: Mutex<Option<Vec<Box<dyn Localizer>>>>,
}

impl LocalizationPlugin {
    pub fn new(localizers: Vec<Box<dyn Localizer>>) -> Self {
        Self {
            localizers: Mutex::new(Some(localizers)),
        }
    }
}

impl Plugin for LocalizationPlugin {
    fn build(&self, app: &mut App) {
        let list = self
            .localizers
            .lock()
            .ok()
            .and_then(|mut l| l.take())
            .unwrap_or_default();
        app.insert_resource(Localizers(list))
            .init_resource::<Estimates>()
            .add_message::<ObservationsReady>()
            .add_systems(FixedUpdate, localize_system.in_set(SimSet::Localization));
    }
}

fn localize_system(
    mut locs: ResMut<Localizers>,
    mut est: ResMut<Estimates>,
    odo: Res<OdometryState>,
    physics: Res<PhysicsState>,
    mut frames: MessageReader<ObservationsReady>,
) {
    let markers: Option<Vec<MarkerObs>> = frames
        .read()
        .last()
        .map(|f| f.0.observations.iter().map(MarkerObs::from).collect());
    let input = TickInput {
        odometry: odo.0.last_increment,
        markers: markers.as_deref(),
        truth: physics.0.robot_pose(),
    };
    est.0.clear();
    for l in &mut locs.0 {
        l.update(&input);
        est.0.push((l.name().to_string(), l.estimate()));
    }
}
