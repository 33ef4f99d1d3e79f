//! The rapier3d world: the floor, the level's solids, the parts and the robot body, stepped with
//! `enhanced-determinism` (bit-identical across runs and platforms).
//!
//! bevy_rapier3d cannot be built with `enhanced-determinism` next to bevy 0.19 (it forces glam's
//! scalar math on bevy's own glam), so rapier lives here in a plain struct of our own, held by the
//! ECS as a resource. rapier speaks glam 0.33 (f32); everything else speaks glam 0.32 (f64):
//! conversions happen only in this module.
//!
//! The robot is a dynamic box kept upright on the floor plane (z translation and x/y rotation
//! locked) whose velocity is set each tick from the wheel speeds; the contact solver stops it at
//! walls and lets it push parts, which are free dynamic boxes with friction on the floor.

use glam::{DMat3, DQuat, DVec3};
use rapier3d::prelude::*;

use crate::level::{LoadedLevel, PartKind};
use crate::math::Pose2;

/// One part in the world.
#[derive(Debug, Clone)]
pub struct Part {
    pub kind: PartKind,
    pub handle: RigidBodyHandle,
    pub half: DVec3,
}

/// The pose of a part right now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartPose {
    pub centre: DVec3,
    pub rotation: DMat3,
}

/// The physics world of a level.
#[derive(bevy::prelude::Resource)]
pub struct Physics {
    pub world: PhysicsWorld,
    pub robot: RigidBodyHandle,
    pub parts: Vec<Part>,
}

fn v3(v: DVec3) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

fn quat_to_mat(q: Rotation) -> DMat3 {
    DMat3::from_quat(DQuat::from_xyzw(q.x as f64, q.y as f64, q.z as f64, q.w as f64).normalize())
}

impl Physics {
    /// Builds the world for `level` with the robot at `start`, stepping `dt` seconds per tick.
    pub fn new(level: &LoadedLevel, start: Pose2, dt: f64) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -9.81);
        world.integration_parameters.dt = dt as f32;

        // Floor: a thick slab under z = 0, larger than the hall.
        world.insert(
            RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -0.05)),
            ColliderBuilder::cuboid(5.0, 5.0, 0.05).friction(0.5),
        );
        for s in &level.level.solids {
            let min = DVec3::new(s.min.0, s.min.1, s.min.2);
            let max = DVec3::new(s.max.0, s.max.1, s.max.2);
            let h = (max - min) / 2.0;
            world.insert(
                RigidBodyBuilder::fixed().translation(v3((min + max) / 2.0)),
                ColliderBuilder::cuboid(h.x as f32, h.y as f32, h.z as f32).friction(0.2),
            );
        }

        let spec = &level.level.part;
        let half = DVec3::new(spec.size.0, spec.size.1, spec.size.2) / 2.0;
        let volume = spec.size.0 * spec.size.1 * spec.size.2;
        let mut parts = Vec::new();
        for p in &level.level.parts {
            let Some(slot) = level.level.slots.iter().find(|s| s.name == p.slot) else {
                continue; // validation guarantees the slot exists
            };
            // The part's width runs along the slot's long side.
            let yaw = if slot.footprint.0 >= slot.footprint.1 {
                0.0
            } else {
                std::f32::consts::FRAC_PI_2
            };
            let handle = world.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .translation(Vector::new(
                        slot.centre.0 as f32,
                        slot.centre.1 as f32,
                        half.z as f32,
                    ))
                    .rotation(Vector::new(0.0, 0.0, yaw))
                    .linear_damping(0.5)
                    .angular_damping(0.5),
            );
            let collider = ColliderBuilder::cuboid(half.x as f32, half.y as f32, half.z as f32)
                .density((spec.mass / volume) as f32)
                .friction(spec.friction as f32);
            world
                .colliders
                .insert_with_parent(collider, handle, &mut world.bodies);
            parts.push(Part {
                kind: p.kind,
                handle,
                half,
            });
        }

        let r = &level.robot;
        let body_volume = r.body[0] * r.body[1] * r.body[2];
        let robot = world.bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(start.x as f32, start.y as f32, 0.0))
                .rotation(Vector::new(0.0, 0.0, start.theta as f32))
                .locked_axes(
                    LockedAxes::TRANSLATION_LOCKED_Z
                        | LockedAxes::ROTATION_LOCKED_X
                        | LockedAxes::ROTATION_LOCKED_Y,
                )
                .gravity_scale(0.0),
        );
        let collider = ColliderBuilder::cuboid(
            (r.body[0] / 2.0) as f32,
            (r.body[1] / 2.0) as f32,
            (r.body[2] / 2.0) as f32,
        )
        .translation(Vector::new(
            r.body_offset as f32,
            0.0,
            (r.body_clearance + r.body[2] / 2.0) as f32,
        ))
        .density((r.mass / body_volume) as f32)
        .friction(0.3);
        world
            .colliders
            .insert_with_parent(collider, robot, &mut world.bodies);
        Self {
            world,
            robot,
            parts,
        }
    }

    /// Sets the robot body's velocity from a body twist (forward m/s, CCW rad/s).
    pub fn drive_robot(&mut self, v: f64, omega: f64) {
        if let Some(b) = self.world.bodies.get_mut(self.robot) {
            let theta = crate::math::yaw_of(&quat_to_mat(*b.rotation()));
            b.set_linvel(
                Vector::new((v * theta.cos()) as f32, (v * theta.sin()) as f32, 0.0),
                true,
            );
            b.set_angvel(Vector::new(0.0, 0.0, omega as f32), true);
        }
    }

    pub fn step(&mut self) {
        self.world.step();
    }

    /// The robot's true pose.
    pub fn robot_pose(&self) -> Pose2 {
        let Some(b) = self.world.bodies.get(self.robot) else {
            return Pose2::default();
        };
        let t = b.translation();
        Pose2::new(
            t.x as f64,
            t.y as f64,
            crate::math::yaw_of(&quat_to_mat(*b.rotation())),
        )
    }

    /// Every part's pose now, in spawn order.
    pub fn part_poses(&self) -> Vec<PartPose> {
        self.parts
            .iter()
            .filter_map(|p| self.world.bodies.get(p.handle))
            .map(|b| {
                let t = b.translation();
                PartPose {
                    centre: DVec3::new(t.x as f64, t.y as f64, t.z as f64),
                    rotation: quat_to_mat(*b.rotation()),
                }
            })
            .collect()
    }
}
