//! The 3D field following the run: rebuilt when the level changes, the parts and the robot
//! moved to where the physics has them, and the gizmos (frustum, localizers' arrows).

use bevy::prelude::*;

use std::sync::Arc;

use super::super::{panels, scene, timeline};
use super::OrbitCamera;
use crate::competition::referee::Referee;
use crate::field::Field;
use crate::gui::controls::UiState;
use crate::gui::controls::ViewMode;
use crate::physics::Physics;

/// Rebuilds the 3D field when the run's level changes.
#[allow(clippy::too_many_arguments)]
pub(super) fn respawn_field(
    mut commands: Commands,
    field: Option<Res<Field>>,
    referee: Option<Res<Referee>>,
    existing: Query<Entity, With<scene::FieldEntity>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut images: ResMut<Assets<Image>>,
    mut shown: Local<Option<Arc<crate::level::LoadedLevel>>>,
    mut orbit: ResMut<OrbitCamera>,
) {
    let _cpu = crate::gui::dev_tools::span();
    let Some(field) = field else { return };
    if shown.as_ref().is_some_and(|l| Arc::ptr_eq(l, &field.level)) {
        return;
    }
    for e in &existing {
        commands.entity(e).despawn();
    }
    let parts: Vec<_> = referee
        .map(|r| r.parts.iter().map(|p| p.kind).collect())
        .unwrap_or_default();
    scene::spawn_field(
        &mut commands,
        &mut meshes,
        &mut materials,
        &mut images,
        &field,
        &parts,
    );
    let (w, h) = field.level.level.floor.size;
    orbit.distance = 1.3 * w.max(h);
    *shown = Some(field.level.clone());
}

/// Moves the robot and the parts to where the physics has them (or had them, at the tick the
/// timeline shows); parts take their type's colour.
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
pub(super) fn sync_scene(
    physics: Option<Res<Physics>>,
    ui: Res<UiState>,
    history: Res<crate::telemetry::history::History>,
    replayed: Res<timeline::Replayed>,
    referee: Option<Res<Referee>>,
    mats: Option<Res<scene::PartMaterials>>,
    mut robot: Query<&mut Transform, (With<scene::RobotRoot>, Without<scene::PartMesh>)>,
    mut parts: Query<(
        &scene::PartMesh,
        &mut Transform,
        &mut MeshMaterial3d<StandardMaterial>,
    )>,
) {
    let _cpu = crate::gui::dev_tools::span();
    let Some(physics) = physics else { return };
    let then = ui.scrub.and_then(|t| history.at(t));
    if let Ok(mut t) = robot.single_mut() {
        *t = scene::robot_transform(&panels::truth_shown(ui.scrub, &history, &physics));
    }
    let poses: Vec<(glam::DVec3, glam::DMat3)> = match then {
        Some(_) => replayed
            .parts
            .iter()
            .map(|p| (p.centre, p.rotation))
            .collect(),
        None => physics
            .part_poses()
            .iter()
            .map(|p| (p.centre, p.rotation))
            .collect(),
    };
    for (p, mut t, mut m) in &mut parts {
        if let Some((centre, rotation)) = poses.get(p.0) {
            *t = Transform::from_translation(scene::to_bevy(*centre))
                .with_rotation(scene::rot_to_bevy(*rotation));
        }
        if let (Some(r), Some(mats)) = (&referee, &mats)
            && let Some(rec) = r.parts.get(p.0)
        {
            let want = scene::material_of(mats, rec.kind);
            if m.0 != want {
                m.0 = want;
            }
        }
    }
}

/// The camera's frustum, each localizer's estimate on the floor.
#[allow(clippy::too_many_arguments)]
pub(super) fn draw_gizmos(
    mut gizmos: Gizmos,
    physics: Option<Res<Physics>>,
    field: Option<Res<Field>>,
    estimates: Option<Res<crate::localization::Estimates>>,
    log: Option<Res<crate::telemetry::EstimateLog>>,
    history: Res<crate::telemetry::history::History>,
    panel: Res<panels::PanelState>,
    ui: Res<UiState>,
) {
    let _cpu = crate::gui::dev_tools::span();
    let (Some(physics), Some(field)) = (physics, field) else {
        return;
    };
    let robot = panels::truth_shown(ui.scrub, &history, &physics);
    let shown = panels::estimates_shown(ui.scrub, log.as_deref(), estimates.as_deref());
    if ui.view != ViewMode::Eye {
        let (c, corners) = scene::frustum(&field.level.camera, &robot, 0.45);
        let colour = Color::srgb(1.0, 0.9, 0.2);
        for k in 0..4 {
            gizmos.line(scene::to_bevy(c), scene::to_bevy(corners[k]), colour);
            gizmos.line(
                scene::to_bevy(corners[k]),
                scene::to_bevy(corners[(k + 1) % 4]),
                colour,
            );
        }
    }
    {
        for (i, &(name, estimate)) in shown.iter().enumerate() {
            let Some(p) = estimate else { continue };
            if !panel.shown(name) {
                continue;
            }
            let [r, g, b] = panels::colour_of(i, name);
            let colour = Color::srgb(r, g, b);
            let at = glam::DVec3::new(p.pose.x, p.pose.y, 0.004);
            let tip = at + 0.12 * glam::DVec3::new(p.pose.theta.cos(), p.pose.theta.sin(), 0.0);
            gizmos.arrow(scene::to_bevy(at), scene::to_bevy(tip), colour);
        }
    }
}
