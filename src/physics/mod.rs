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
//!
//! The electromagnet ([`Physics::magnet_grab`]) holds a part rigidly by moving the part's
//! collider onto the robot body (the part's own body sleeps, disabled, meanwhile): the carried
//! part is then one more shape of the robot, so it hits walls, dividers and other parts as the
//! robot does. Releasing puts the collider back on the part's body where it is now, with the
//! robot's velocity, and gravity takes over (a part dropped half on a divider tips).

use crate::math::det::DetMath;
use glam::{DMat3, DQuat, DVec3};
use rapier3d::prelude::*;

use crate::level::{LoadedLevel, PartKind, PartSpawn};
use crate::math::Pose2;
use crate::robot::RobotConfig;

/// One part in the world. Its steel plate is on its local −y face (the 90 mm wide face).
#[derive(Debug, Clone)]
pub struct Part {
    pub kind: PartKind,
    pub handle: RigidBodyHandle,
    pub collider: ColliderHandle,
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
    /// The part the magnet holds (index into `parts`).
    held: Option<usize>,
}

fn v3(v: DVec3) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

fn quat_to_mat(q: Rotation) -> DMat3 {
    DMat3::from_quat(DQuat::from_xyzw(q.x as f64, q.y as f64, q.z as f64, q.w as f64).normalize())
}

impl Physics {
    /// Builds the world for `level` with the robot at `start`, stepping `dt` seconds per tick,
    /// with the level's own parts.
    pub fn new(level: &LoadedLevel, start: Pose2, dt: f64) -> Self {
        Self::with_parts(level, start, dt, &level.level.parts)
    }

    /// [`Physics::new`] with other parts than the level's (a round's mix).
    pub fn with_parts(level: &LoadedLevel, start: Pose2, dt: f64, spawns: &[PartSpawn]) -> Self {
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
        for p in spawns {
            let Some(slot) = level.level.slot(&p.slot) else {
                continue; // validation guarantees the slot exists
            };
            // The plate faces the slot's open side, where a robot comes from.
            let yaw = level.level.slot_yaw(slot) as f32;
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
            let collider = world
                .colliders
                .insert_with_parent(collider, handle, &mut world.bodies);
            parts.push(Part {
                kind: p.kind,
                handle,
                collider,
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
            held: None,
        }
    }

    /// Sets the robot body's velocity from a body twist (forward m/s, CCW rad/s).
    pub fn drive_robot(&mut self, v: f64, omega: f64) {
        if let Some(b) = self.world.bodies.get_mut(self.robot) {
            let theta = crate::math::yaw_of(&quat_to_mat(*b.rotation()));
            // rapier's linear velocity is the centre of mass's; the wheels move the axle (the
            // body's origin). They differ by ω × r once a carried part shifts the centre of
            // mass forward.
            let r = b.center_of_mass() - b.translation();
            let (rx, ry) = (r.x as f64, r.y as f64);
            b.set_linvel(
                Vector::new(
                    (v * theta.det_cos() - omega * ry) as f32,
                    (v * theta.det_sin() + omega * rx) as f32,
                    0.0,
                ),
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
        (0..self.parts.len())
            .filter_map(|i| self.part_pose(i))
            .collect()
    }

    /// Part `i`'s pose now (held or not).
    pub fn part_pose(&self, i: usize) -> Option<PartPose> {
        let p = self.parts.get(i)?;
        let pose = if self.held == Some(i) {
            // Carried: the collider rides on the robot body.
            let rb = self.world.bodies.get(self.robot)?;
            let c = self.world.colliders.get(p.collider)?;
            *rb.position() * *c.position_wrt_parent()?
        } else {
            *self.world.bodies.get(p.handle)?.position()
        };
        let t = pose.translation;
        Some(PartPose {
            centre: DVec3::new(t.x as f64, t.y as f64, t.z as f64),
            rotation: quat_to_mat(pose.rotation),
        })
    }

    /// How fast part `i` moves: linear (m/s) and angular (rad/s) speed; a held part moves with
    /// the robot.
    pub fn part_speed(&self, i: usize) -> (f64, f64) {
        let handle = if self.held == Some(i) {
            self.robot
        } else {
            match self.parts.get(i) {
                Some(p) => p.handle,
                None => return (0.0, 0.0),
            }
        };
        self.world.bodies.get(handle).map_or((0.0, 0.0), |b| {
            (b.linvel().length() as f64, b.angvel().length() as f64)
        })
    }

    /// The part the magnet holds, if any.
    pub fn held(&self) -> Option<usize> {
        self.held
    }

    /// Whether the magnet, switched on now, would catch part `i`: its plate within reach of the
    /// robot's front face, square on within the magnet's angle and offset.
    pub fn can_grab(&self, i: usize, robot: &RobotConfig) -> bool {
        let (Some(part), Some(pose)) = (self.parts.get(i), self.part_pose(i)) else {
            return false;
        };
        let r = self.robot_pose();
        let heading = glam::DVec2::new(r.theta.det_cos(), r.theta.det_sin());
        let normal3 = pose.rotation * DVec3::NEG_Y; // the plate's outward normal
        if normal3.z.abs() > 0.2 {
            return false; // the part lies on its side
        }
        let normal = normal3.truncate().normalize_or_zero();
        let m = robot.magnet.clone();
        if (-normal).dot(heading) < m.max_angle_deg.to_radians().det_cos() {
            return false;
        }
        let plate = pose.centre.truncate() + normal * part.half.y;
        let magnet = glam::DVec2::new(r.x, r.y) + heading * robot.front();
        let d = plate - magnet;
        let gap = d.dot(heading);
        let side = d.perp_dot(heading).abs();
        // Contacts let bodies overlap by a millimetre or two: a small negative gap is touching.
        (-0.01..=m.reach).contains(&gap) && side <= m.max_offset
    }

    /// Magnet on: grabs the first part it can catch, unless it holds one. Returns whether it
    /// holds a part afterwards.
    pub fn magnet_grab(&mut self, robot: &RobotConfig) -> bool {
        if self.held.is_some() {
            return true;
        }
        let Some(i) = (0..self.parts.len()).find(|&i| self.can_grab(i, robot)) else {
            return false;
        };
        let (Some(rb), Some(pb)) = (
            self.world.bodies.get(self.robot),
            self.world.bodies.get(self.parts[i].handle),
        ) else {
            return false;
        };
        let mut rel = rb.position().inverse() * *pb.position();
        rel.translation.z += robot.magnet.lift as f32;
        let (handle, collider) = (self.parts[i].handle, self.parts[i].collider);
        self.world
            .colliders
            .set_parent(collider, Some(self.robot), &mut self.world.bodies);
        if let Some(c) = self.world.colliders.get_mut(collider) {
            c.set_position_wrt_parent(rel);
        }
        if let Some(b) = self.world.bodies.get_mut(handle) {
            b.set_enabled(false);
        }
        self.held = Some(i);
        true
    }

    /// Magnet off: the held part stays where it is, free, moving as the robot moved.
    pub fn magnet_release(&mut self) {
        let Some(i) = self.held.take() else {
            return;
        };
        let (handle, collider) = (self.parts[i].handle, self.parts[i].collider);
        let Some(rb) = self.world.bodies.get(self.robot) else {
            return;
        };
        let robot_pose = *rb.position();
        let linvel = rb.linvel();
        let Some(rel) = self
            .world
            .colliders
            .get(collider)
            .and_then(|c| c.position_wrt_parent().copied())
        else {
            return;
        };
        let world_pose = robot_pose * rel;
        if let Some(b) = self.world.bodies.get_mut(handle) {
            b.set_enabled(true);
            b.set_position(world_pose, true);
            b.set_linvel(linvel, true);
            b.set_angvel(Vector::ZERO, true);
        }
        self.world
            .colliders
            .set_parent(collider, Some(handle), &mut self.world.bodies);
        if let Some(c) = self.world.colliders.get_mut(collider) {
            c.set_position_wrt_parent(Pose::IDENTITY);
        }
    }

    /// Moves part `i` (not held) to stand at rest at `(x, y)` turned `yaw`, as `kind`: what a
    /// referee does when a machine has processed a part.
    pub fn place_part(&mut self, i: usize, x: f64, y: f64, yaw: f64, kind: PartKind) {
        if self.held == Some(i) {
            return;
        }
        let Some(p) = self.parts.get_mut(i) else {
            return;
        };
        p.kind = kind;
        let z = p.half.z as f32;
        if let Some(b) = self.world.bodies.get_mut(p.handle) {
            b.set_position(
                Pose::from_parts(
                    Vector::new(x as f32, y as f32, z),
                    Rotation::from_rotation_z(yaw as f32),
                ),
                true,
            );
            b.set_linvel(Vector::ZERO, true);
            b.set_angvel(Vector::ZERO, true);
        }
    }
}
