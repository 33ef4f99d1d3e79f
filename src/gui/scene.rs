//! The 3D field, built from the level file and kept in step with the run: the floor print (a
//! texture sampled from the same scene the CPU camera renders, so its markers and slot outlines
//! are the level's and the dictionary's, never a bitmap in the repository), the walls, dividers
//! and machines with their wall markers, the parts in their type's colour, and the robot (body,
//! wheels, magnet, camera) with its view frustum.
//!
//! The simulation's world is z-up (x right, y towards the incoming warehouse); Bevy's is y-up.
//! [`to_bevy`] and [`rot_to_bevy`] are the only conversion: meshes are built in the z-up
//! convention and placed with `R · m`, R the world → Bevy rotation.

use bevy::asset::RenderAssetUsages;
use bevy::image::ImageSampler;
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
use glam::{DMat3, DVec2, DVec3};

use crate::camera::CameraConfig;
use crate::camera::scene::{Scene, marker_albedo};
use crate::field::Field;
use crate::level::{Level, LoadedLevel, PartKind, SolidKind};
use crate::math::Pose2;

/// A world point (z-up, f64) in Bevy's frame (y-up).
pub fn to_bevy(p: DVec3) -> Vec3 {
    Vec3::new(p.x as f32, p.z as f32, -p.y as f32)
}

/// World → Bevy: x → x, y → −z, z → y.
fn world_to_bevy() -> DMat3 {
    DMat3::from_cols(DVec3::X, DVec3::NEG_Z, DVec3::Y)
}

/// The Bevy rotation of a body whose axes (columns of `m`) are given in the world frame and
/// whose mesh is built z-up.
pub fn rot_to_bevy(m: DMat3) -> Quat {
    Quat::from_mat3(&(world_to_bevy() * m).as_mat3())
}

/// The Bevy rotation of a camera looking along the OpenCV camera frame `r_wc` (x right, y down,
/// z forward, columns in the world): Bevy cameras look along their −z with +y up.
pub fn camera_rot_to_bevy(r_wc: DMat3) -> Quat {
    let m = DMat3::from_cols(r_wc.x_axis, -r_wc.y_axis, -r_wc.z_axis);
    Quat::from_mat3(&(world_to_bevy() * m).as_mat3())
}

/// The floor print as RGBA texels, `texel` metres each, row 0 at the floor's +y edge: the
/// render scene's albedo at each texel's centre (markers, slot outlines, the frame), in grey.
pub fn floor_texture(scene: &Scene, texel: f64) -> (u32, u32, Vec<u8>) {
    let w = ((2.0 * f64::from(scene.floor_half.x)) / texel)
        .ceil()
        .max(1.0) as u32;
    let h = ((2.0 * f64::from(scene.floor_half.y)) / texel)
        .ceil()
        .max(1.0) as u32;
    let mut px = Vec::with_capacity((w * h * 4) as usize);
    for r in 0..h {
        let y = f64::from(scene.floor_half.y) - (f64::from(r) + 0.5) * texel;
        for c in 0..w {
            let x = -f64::from(scene.floor_half.x) + (f64::from(c) + 0.5) * texel;
            let a = scene.floor_albedo_at(x as f32, y as f32);
            let g = (a.clamp(0.0, 1.0) * 255.0).round() as u8;
            px.extend_from_slice(&[g, g, g, 255]);
        }
    }
    (w, h, px)
}

/// A marker's face as RGBA texels: 7 × 7 cells, `per_cell` texels each, row 0 at its top.
pub fn marker_texture(cells: u64, per_cell: u32) -> (u32, Vec<u8>) {
    let n = 7 * per_cell;
    let mut px = Vec::with_capacity((n * n * 4) as usize);
    for r in 0..n {
        let v = 3.5 - (f64::from(r) + 0.5) / f64::from(per_cell);
        for c in 0..n {
            let u = (f64::from(c) + 0.5) / f64::from(per_cell) - 3.5;
            let a = marker_albedo(u as f32, v as f32, cells).unwrap_or(1.0);
            let g = (a.clamp(0.0, 1.0) * 255.0).round() as u8;
            px.extend_from_slice(&[g, g, g, 255]);
        }
    }
    (n, px)
}

/// A part type's colour (sRGB).
pub fn part_colour(kind: PartKind) -> [f32; 3] {
    match kind {
        PartKind::Red => [0.85, 0.15, 0.12],
        PartKind::Green => [0.15, 0.7, 0.2],
        PartKind::Blue => [0.15, 0.3, 0.9],
    }
}

/// Corners of the camera's image on rays `reach` metres long from the camera centre, or where
/// they meet the floor if that is nearer: the frustum drawn in the 3D view (world frame).
pub fn frustum(camera: &CameraConfig, robot: &Pose2, reach: f64) -> (DVec3, [DVec3; 4]) {
    let (r, c) = camera.world_pose(robot);
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    let corners = [
        DVec2::new(0.0, 0.0),
        DVec2::new(w, 0.0),
        DVec2::new(w, h),
        DVec2::new(0.0, h),
    ]
    .map(|px| {
        let n = camera.undistort_pixel(px);
        let d = (r * DVec3::new(n.x, n.y, 1.0)).normalize();
        let to_floor = if d.z < 0.0 { c.z / -d.z } else { f64::INFINITY };
        c + d * reach.min(to_floor)
    });
    (c, corners)
}

/// The 3D view's entities that follow the run.
#[derive(Component)]
pub struct PartMesh(pub usize);

#[derive(Component)]
pub struct RobotRoot;

/// Everything spawned for one level (despawned when the level changes).
#[derive(Component)]
pub struct FieldEntity;

/// Materials of the three part types.
#[derive(Resource)]
pub struct PartMaterials(pub [Handle<StandardMaterial>; 3]);

fn kind_index(kind: PartKind) -> usize {
    match kind {
        PartKind::Red => 0,
        PartKind::Green => 1,
        PartKind::Blue => 2,
    }
}

pub fn material_of(m: &PartMaterials, kind: PartKind) -> Handle<StandardMaterial> {
    m.0[kind_index(kind)].clone()
}

fn image_of(w: u32, h: u32, px: Vec<u8>) -> Image {
    let mut img = Image::new(
        Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        TextureDimension::D2,
        px,
        TextureFormat::Rgba8UnormSrgb,
        RenderAssetUsages::default(),
    );
    img.sampler = ImageSampler::nearest();
    img
}

/// A quad in the z = 0 plane from (−hx, −hy) to (hx, hy), normal +z, uv (0, 0) at (−hx, +hy).
fn quad(hx: f32, hy: f32) -> Mesh {
    Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    )
    .with_inserted_attribute(
        Mesh::ATTRIBUTE_POSITION,
        vec![
            [-hx, -hy, 0.0],
            [hx, -hy, 0.0],
            [hx, hy, 0.0],
            [-hx, hy, 0.0],
        ],
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, vec![[0.0, 0.0, 1.0]; 4])
    .with_inserted_attribute(
        Mesh::ATTRIBUTE_UV_0,
        vec![[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]],
    )
    .with_inserted_indices(Indices::U32(vec![0, 1, 2, 0, 2, 3]))
}

fn grey(a: f64) -> Color {
    let g = a.clamp(0.0, 1.0) as f32;
    Color::srgb(g, g, g)
}

/// Spawns the level's static field and the robot and part entities (moved by [`sync`]).
pub fn spawn_field(
    commands: &mut Commands,
    meshes: &mut Assets<Mesh>,
    materials: &mut Assets<StandardMaterial>,
    images: &mut Assets<Image>,
    field: &Field,
    parts: &[PartKind],
) {
    spawn_floor(commands, meshes, materials, images, &field.scene);
    spawn_solids(commands, meshes, materials, &field.level.level);
    spawn_wall_markers(commands, meshes, materials, images, &field.scene);
    spawn_parts(commands, meshes, materials, &field.level.level, parts);
    spawn_robot(commands, meshes, materials, &field.level);
}

/// The floor print, 2.5 mm a texel, on a darker surround.
fn spawn_floor(
    commands: &mut Commands,
    meshes: &mut Assets<Mesh>,
    materials: &mut Assets<StandardMaterial>,
    images: &mut Assets<Image>,
    scene: &Scene,
) {
    let (w, h, px) = floor_texture(scene, 0.0025);
    let floor_img = images.add(image_of(w, h, px));
    let hx = w as f32 * 0.0025 / 2.0;
    let hy = h as f32 * 0.0025 / 2.0;
    commands.spawn((
        FieldEntity,
        Mesh3d(meshes.add(quad(hx, hy))),
        MeshMaterial3d(materials.add(StandardMaterial {
            base_color_texture: Some(floor_img),
            perceptual_roughness: 0.9,
            ..default()
        })),
        Transform::from_rotation(rot_to_bevy(DMat3::IDENTITY)),
    ));
    let surround = 2.0 * (hx.max(hy) + 1.0);
    commands.spawn((
        FieldEntity,
        Mesh3d(meshes.add(quad(surround, surround))),
        MeshMaterial3d(materials.add(StandardMaterial {
            base_color: grey(f64::from(scene.surround_albedo) * 0.6),
            perceptual_roughness: 1.0,
            ..default()
        })),
        Transform::from_translation(Vec3::new(0.0, -0.001, 0.0))
            .with_rotation(rot_to_bevy(DMat3::IDENTITY)),
    ));
}

/// The solids: walls grey by their albedo, dividers and obstacles in their own colours.
fn spawn_solids(
    commands: &mut Commands,
    meshes: &mut Assets<Mesh>,
    materials: &mut Assets<StandardMaterial>,
    level: &Level,
) {
    for s in &level.solids {
        let min = DVec3::new(s.min.0, s.min.1, s.min.2);
        let max = DVec3::new(s.max.0, s.max.1, s.max.2);
        let size = (max - min).as_vec3();
        let colour = match s.kind {
            SolidKind::Wall => grey(s.albedo * 0.9),
            SolidKind::Divider => Color::srgb(0.55, 0.5, 0.42),
            SolidKind::Obstacle => Color::srgb(0.45, 0.45, 0.55),
        };
        commands.spawn((
            FieldEntity,
            Mesh3d(meshes.add(Cuboid::new(size.x, size.y, size.z))),
            MeshMaterial3d(materials.add(StandardMaterial {
                base_color: colour,
                perceptual_roughness: 0.8,
                ..default()
            })),
            Transform::from_translation(to_bevy((min + max) / 2.0))
                .with_rotation(rot_to_bevy(DMat3::IDENTITY)),
        ));
    }
}

/// Wall markers: a quad just off their face, textured from the dictionary.
fn spawn_wall_markers(
    commands: &mut Commands,
    meshes: &mut Assets<Mesh>,
    materials: &mut Assets<StandardMaterial>,
    images: &mut Assets<Image>,
    scene: &Scene,
) {
    for m in scene.markers.iter().filter(|m| m.on_box.is_some()) {
        let (n, px) = marker_texture(m.cells, 8);
        let img = images.add(image_of(n, n, px));
        let half = (m.size / 2.0) as f32;
        commands.spawn((
            FieldEntity,
            Mesh3d(meshes.add(quad(half, half))),
            MeshMaterial3d(materials.add(StandardMaterial {
                base_color_texture: Some(img),
                unlit: true,
                ..default()
            })),
            Transform::from_translation(to_bevy(m.centre + m.rotation.z_axis * 0.0008))
                .with_rotation(rot_to_bevy(m.rotation)),
        ));
    }
}

/// The parts (placed by [`sync`]) and their materials, one a kind.
fn spawn_parts(
    commands: &mut Commands,
    meshes: &mut Assets<Mesh>,
    materials: &mut Assets<StandardMaterial>,
    level: &Level,
    parts: &[PartKind],
) {
    let mats = PartMaterials([PartKind::Red, PartKind::Green, PartKind::Blue].map(|k| {
        let [r, g, b] = part_colour(k);
        materials.add(StandardMaterial {
            base_color: Color::srgb(r, g, b),
            perceptual_roughness: 0.5,
            ..default()
        })
    }));
    let (px, py, pz) = level.part.size;
    let part_mesh = meshes.add(Cuboid::new(px as f32, py as f32, pz as f32));
    for (i, kind) in parts.iter().enumerate() {
        commands.spawn((
            FieldEntity,
            PartMesh(i),
            Mesh3d(part_mesh.clone()),
            MeshMaterial3d(material_of(&mats, *kind)),
            Transform::default(),
        ));
    }
    commands.insert_resource(mats);
}

/// The robot: body, wheels, magnet plate, camera; children of a root at the axle centre.
fn spawn_robot(
    commands: &mut Commands,
    meshes: &mut Assets<Mesh>,
    materials: &mut Assets<StandardMaterial>,
    level: &LoadedLevel,
) {
    let r = &level.robot;
    let [bl, bw, bh] = r.body;
    let body = commands
        .spawn((
            Mesh3d(meshes.add(Cuboid::new(bl as f32, bw as f32, bh as f32))),
            MeshMaterial3d(materials.add(StandardMaterial {
                base_color: Color::srgb(0.95, 0.75, 0.1),
                perceptual_roughness: 0.6,
                ..default()
            })),
            Transform::from_translation(
                DVec3::new(r.body_offset, 0.0, r.body_clearance + bh / 2.0).as_vec3(),
            ),
        ))
        .id();
    let wheel_mesh = meshes.add(Cylinder::new(r.wheel_radius as f32, 0.02));
    let black = materials.add(StandardMaterial {
        base_color: Color::srgb(0.08, 0.08, 0.08),
        ..default()
    });
    let wheels: Vec<Entity> = [1.0, -1.0]
        .iter()
        .map(|side| {
            commands
                .spawn((
                    Mesh3d(wheel_mesh.clone()),
                    MeshMaterial3d(black.clone()),
                    // Cylinders are y-axis meshes: their axis along the robot's y already.
                    Transform::from_translation(
                        DVec3::new(0.0, side * r.track / 2.0, r.wheel_radius).as_vec3(),
                    ),
                ))
                .id()
        })
        .collect();
    let front = r.body_offset + bl / 2.0;
    let magnet = commands
        .spawn((
            Mesh3d(meshes.add(Cuboid::new(0.006, 0.04, 0.03))),
            MeshMaterial3d(materials.add(StandardMaterial {
                base_color: Color::srgb(0.6, 0.6, 0.65),
                metallic: 0.8,
                ..default()
            })),
            Transform::from_translation(
                DVec3::new(front + 0.003, 0.0, r.body_clearance + 0.03).as_vec3(),
            ),
        ))
        .id();
    let cam = &level.camera.mount;
    let camera = commands
        .spawn((
            Mesh3d(meshes.add(Cuboid::new(0.02, 0.03, 0.02))),
            MeshMaterial3d(black),
            Transform::from_translation(DVec3::new(cam.forward, cam.left, cam.height).as_vec3()),
        ))
        .id();
    commands
        .spawn((
            FieldEntity,
            RobotRoot,
            Transform::default(),
            Visibility::default(),
        ))
        .add_children(&[body, wheels[0], wheels[1], magnet, camera]);
}

/// The robot root's transform for a pose (the z-up children ride on it).
pub fn robot_transform(p: &Pose2) -> Transform {
    Transform::from_translation(to_bevy(DVec3::new(p.x, p.y, 0.0)))
        .with_rotation(rot_to_bevy(DMat3::from_rotation_z(p.theta)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_conversion_keeps_up_up_and_handedness() {
        assert_eq!(to_bevy(DVec3::Z), Vec3::Y);
        assert_eq!(to_bevy(DVec3::Y), Vec3::NEG_Z);
        let q = rot_to_bevy(DMat3::IDENTITY);
        assert!((q * Vec3::Z - Vec3::Y).length() < 1e-6);
        // A camera looking straight down the world's +x, upright: Bevy forward is −z local.
        let r = DMat3::from_cols(DVec3::NEG_Y, DVec3::NEG_Z, DVec3::X);
        let q = camera_rot_to_bevy(r);
        assert!((q * Vec3::NEG_Z - Vec3::X).length() < 1e-6);
        assert!((q * Vec3::Y - Vec3::Y).length() < 1e-6);
    }

    #[test]
    fn the_floor_texture_holds_the_levels_markers() {
        let level = crate::level::load(std::path::Path::new("levels/robotatfactory4.ron"))
            .expect("the official level loads");
        let field = Field::new(std::sync::Arc::new(level));
        let (w, h, px) = floor_texture(&field.scene, 0.005);
        assert_eq!(px.len(), (w * h * 4) as usize);
        let dark = px.chunks(4).filter(|p| p[0] < 80).count();
        let light = px.chunks(4).filter(|p| p[0] > 170).count();
        // Markers and outlines print black on the light floor: some of each, mostly floor.
        assert!(dark > (w * h / 100) as usize, "{dark} dark texels");
        assert!(light > (w * h / 2) as usize, "{light} light texels");
        // The centre marker (id 13 at the origin) is there: its black border at the centre.
        let m = field
            .scene
            .markers
            .iter()
            .find(|m| m.on_box.is_none() && m.centre.truncate().length() < 1e-9)
            .expect("a marker at the origin");
        let edge = m.size / 2.0 - m.size / 14.0; // inside the border cell
        let c = ((field.scene.floor_half.x as f64 - edge) / 0.005) as u32;
        let r = ((field.scene.floor_half.y as f64) / 0.005) as u32;
        assert!(px[((r * w + c) * 4) as usize] < 80, "border at ({c}, {r})");
    }

    #[test]
    fn the_frustum_opens_forward_and_down() {
        let cam = CameraConfig::simtwo();
        let (c, corners) = frustum(&cam, &Pose2::default(), 0.5);
        assert!((c.z - cam.mount.height).abs() < 1e-12);
        for k in corners {
            assert!(k.x > c.x, "forward");
        }
        // The image's bottom edge (corners 2, 3) looks further down than its top, and stops at
        // the floor.
        assert!(corners[2].z < corners[1].z);
        assert!(corners.iter().all(|k| k.z >= -1e-12));
        let (_, far) = frustum(&cam, &Pose2::default(), 5.0);
        assert!(far[2].z.abs() < 1e-9, "the bottom edge meets the floor");
    }
}
