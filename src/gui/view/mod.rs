//! The 3D view: the orbit camera and the camera eye (the robot's camera rendered by the GPU), the
//! camera panel's images, the software renderer's fallback, and the field following the run
//! ([`field`]).

mod field;

use bevy::camera::Viewport;
use bevy::prelude::*;
use bevy_egui::input::EguiWantsInput;

use super::GuiSet;
use super::controls::{UiState, ViewMode};
use super::session::Session;
use super::{panels, scene, timeline};
use crate::field::Field;
use crate::physics::Physics;

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<OrbitCamera>()
        .add_systems(Startup, setup_view)
        .add_systems(Update, upload_frame.in_set(GuiSet::Update))
        .add_systems(
            Update,
            (
                field::respawn_field,
                field::sync_scene,
                mouse_orbit,
                place_camera,
                place_eye,
                field::draw_gizmos,
            )
                .chain()
                .in_set(GuiSet::View),
        )
        .add_systems(Update, software_renderer.in_set(GuiSet::Render));
}

/// The orbit camera's state.
#[derive(Resource)]
pub struct OrbitCamera {
    /// Point looked at, on the floor (world frame).
    pub target: glam::DVec2,
    pub distance: f64,
    /// Azimuth (rad, from −y towards +x) and elevation (rad).
    pub yaw: f64,
    pub pitch: f64,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        Self {
            target: glam::DVec2::ZERO,
            distance: 2.6,
            yaw: 0.0,
            pitch: 0.9,
        }
    }
}

#[derive(Component)]
pub struct MainCamera;

/// The robot's eye on the GPU: a camera with the robot camera's vertical field of view, drawn
/// into an image the camera panel shows beside the CPU frame (off unless asked for: on a
/// software renderer it costs a second 3D pass).
#[derive(Component)]
pub struct EyeCamera;

/// The image the [`EyeCamera`] draws into.
#[derive(Resource)]
pub struct EyeImage {
    pub handle: Handle<Image>,
    pub size: UVec2,
}

/// The robot camera's vertical field of view (rad): Bevy's projection is a centred pinhole, so
/// the GPU view has the real camera's fy and aspect but neither its principal point nor its
/// lens distortion (the CPU frame has both).
fn eye_fov(cam: &crate::camera::CameraConfig) -> f32 {
    (2.0 * (f64::from(cam.height) / 2.0 / cam.fy).atan()) as f32
}

/// The image the camera panel shows the CPU frame in.
#[derive(Resource)]
pub struct FrameImage {
    pub handle: Handle<Image>,
    /// The tick of the frame written into it.
    pub tick: Option<u64>,
}

/// Picks the frame the camera panel shows (the timeline's, the frozen one, or the latest) and
/// writes it into the [`FrameImage`] when it is another frame.
pub(super) fn upload_frame(
    ui: Res<UiState>,
    camera: Option<Res<crate::sim::CameraSensor>>,
    perception: Option<Res<crate::vision::perception::Perception>>,
    replayed: Res<timeline::Replayed>,
    mut panel: ResMut<panels::PanelState>,
    mut shown: ResMut<FrameImage>,
    mut images: ResMut<Assets<Image>>,
) {
    let _cpu = super::dev_tools::span();
    if ui.scrub.is_some() {
        panel.frame = replayed.frame.clone();
        panel.observations = replayed.observations.clone();
    } else if !ui.frozen {
        panel.frame = camera.and_then(|c| c.latest.clone());
        panel.observations = perception.and_then(|p| p.latest.clone());
    }
    let Some(f) = &panel.frame else { return };
    if shown.tick == Some(f.tick) {
        return;
    }
    let Some(mut image) = images.get_mut(&shown.handle) else {
        return;
    };
    let (w, h) = (f.frame.width, f.frame.height);
    let size = image.texture_descriptor.size;
    if (size.width, size.height) != (w, h) {
        image.resize(bevy::render::render_resource::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        });
    }
    if let Some(data) = &mut image.data {
        for (px, g) in data.chunks_exact_mut(4).zip(&f.frame.pixels) {
            px.copy_from_slice(&[*g, *g, *g, 255]);
        }
    }
    shown.tick = Some(f.tick);
}

/// Where the robot's camera is, as a Bevy transform.
fn eye_transform(cam: &crate::camera::CameraConfig, robot: &crate::math::Pose2) -> Transform {
    let (r, c) = cam.world_pose(robot);
    Transform::from_translation(scene::to_bevy(c)).with_rotation(scene::camera_rot_to_bevy(r))
}

fn setup_view(
    mut commands: Commands,
    mut egui: ResMut<bevy_egui::EguiGlobalSettings>,
    mut textures: ResMut<bevy_egui::EguiUserTextures>,
    mut images: ResMut<Assets<Image>>,
    session: Res<Session>,
) {
    commands.spawn((
        MainCamera,
        Camera3d::default(),
        Transform::from_xyz(0.0, 2.0, 2.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    let cam = &session.prep.level.camera;
    let size = eye_size(cam);
    let image = Image::new_target_texture(
        size.x,
        size.y,
        bevy::render::render_resource::TextureFormat::Bgra8UnormSrgb,
        None,
    );
    let handle = images.add(image);
    textures.add_image(bevy_egui::EguiTextureHandle::Strong(handle.clone()));
    commands.spawn((
        EyeCamera,
        Camera3d::default(),
        Camera {
            order: -1,
            is_active: false,
            clear_color: ClearColorConfig::Custom(Color::srgb(0.16, 0.17, 0.2)),
            ..default()
        },
        bevy::camera::RenderTarget::Image(handle.clone().into()),
        Projection::Perspective(PerspectiveProjection {
            fov: eye_fov(cam),
            aspect_ratio: size.x as f32 / size.y as f32,
            ..default()
        }),
        Transform::default(),
    ));
    commands.insert_resource(EyeImage { handle, size });
    // The CPU frame the detector reads, as an image of our own that each new frame is written
    // into: an egui-managed texture set anew every frame is a new image asset each time, never
    // on the GPU by the time it is drawn while frames keep coming.
    let frame = images.add(Image::new_fill(
        bevy::render::render_resource::Extent3d {
            width: cam.width.max(1),
            height: cam.height.max(1),
            depth_or_array_layers: 1,
        },
        bevy::render::render_resource::TextureDimension::D2,
        &[0, 0, 0, 255],
        bevy::render::render_resource::TextureFormat::Rgba8UnormSrgb,
        bevy::asset::RenderAssetUsages::default(),
    ));
    textures.add_image(bevy_egui::EguiTextureHandle::Strong(frame.clone()));
    commands.insert_resource(FrameImage {
        handle: frame,
        tick: None,
    });
    // The panels get a camera of their own, over the whole window: the 3D camera's viewport is
    // then the rect the panels leave (bevy_egui's side_panel example).
    egui.auto_create_primary_context = false;
    commands.spawn((
        bevy_egui::PrimaryEguiContext,
        Camera2d,
        bevy::camera::visibility::RenderLayers::none(),
        Camera {
            order: 1,
            output_mode: bevy::camera::CameraOutputMode::Write {
                blend_state: Some(bevy::render::render_resource::BlendState::ALPHA_BLENDING),
                clear_color: ClearColorConfig::None,
            },
            clear_color: ClearColorConfig::Custom(Color::NONE),
            ..default()
        },
    ));
    commands.spawn((
        DirectionalLight {
            illuminance: 9000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::from_xyz(1.5, 4.0, 2.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.insert_resource(GlobalAmbientLight {
        brightness: 600.0,
        ..default()
    });
    commands.insert_resource(ClearColor(Color::srgb(0.16, 0.17, 0.2)));
}

/// On a software renderer (lavapipe, SwiftShader) shadows and MSAA cost more than the rest of
/// the frame: switch them off once the adapter is known.
#[allow(clippy::type_complexity)]
fn software_renderer(
    info: Option<Res<bevy::render::renderer::RenderAdapterInfo>>,
    mut done: Local<bool>,
    mut cams: Query<Entity, Or<(With<MainCamera>, With<EyeCamera>)>>,
    mut lights: Query<&mut DirectionalLight>,
    mut commands: Commands,
) {
    if *done {
        return;
    }
    let Some(info) = info else { return };
    *done = true;
    if format!("{:?}", info.device_type) != "Cpu" {
        return;
    }
    info!("software renderer ({}): shadows and MSAA off", info.name);
    for e in &mut cams {
        commands.entity(e).insert(bevy::render::view::Msaa::Off);
    }
    for mut l in &mut lights {
        l.shadow_maps_enabled = false;
    }
}

/// The mouse orbits (left drag), pans (right or middle drag) and zooms (wheel) over the 3D
/// view.
#[allow(clippy::too_many_arguments)]
fn mouse_orbit(
    buttons: Res<ButtonInput<MouseButton>>,
    motion: Res<bevy::input::mouse::AccumulatedMouseMotion>,
    scroll: Res<bevy::input::mouse::AccumulatedMouseScroll>,
    egui: Option<Res<EguiWantsInput>>,
    ui: Res<UiState>,
    mut orbit: ResMut<OrbitCamera>,
    window: Query<&Window, With<bevy::window::PrimaryWindow>>,
    camera: Query<&Camera, With<MainCamera>>,
    mut dragging: Local<bool>,
) {
    let _cpu = super::dev_tools::span();
    // Only over the 3D view (the rect the panels leave): the wheel over a panel scrolls it, and
    // a drag that began in the view goes on over a panel.
    let inside = match (window.single(), camera.single()) {
        (Ok(w), Ok(c)) => w.physical_cursor_position().is_some_and(|p| {
            c.viewport.as_ref().is_none_or(|v| {
                let (min, size) = (v.physical_position.as_vec2(), v.physical_size.as_vec2());
                p.cmpge(min).all() && p.cmplt(min + size).all()
            })
        }),
        _ => false,
    };
    let any = [MouseButton::Left, MouseButton::Right, MouseButton::Middle];
    if buttons.any_just_pressed(any) {
        *dragging = inside && !egui.as_ref().is_some_and(|e| e.wants_any_pointer_input());
    } else if !buttons.any_pressed(any) {
        *dragging = false;
    }
    if ui.view != ViewMode::Orbit {
        return;
    }
    let d = motion.delta.as_dvec2();
    if !*dragging {
        // The wheel alone.
    } else if buttons.pressed(MouseButton::Left) {
        orbit.yaw -= d.x * 0.005;
        orbit.pitch = (orbit.pitch + d.y * 0.005).clamp(0.05, 1.55);
    } else if buttons.pressed(MouseButton::Right) || buttons.pressed(MouseButton::Middle) {
        let k = orbit.distance * 0.0015;
        let (s, c) = orbit.yaw.sin_cos();
        let right = glam::DVec2::new(c, s);
        let forward = glam::DVec2::new(-s, c);
        orbit.target += -right * d.x * k + forward * d.y * k;
    }
    if scroll.delta.y != 0.0 && inside {
        orbit.distance =
            (orbit.distance * (1.0 - 0.1 * f64::from(scroll.delta.y))).clamp(0.2, 12.0);
    }
}

/// The main camera for the view mode.
fn place_camera(
    ui: Res<UiState>,
    orbit: Res<OrbitCamera>,
    physics: Option<Res<Physics>>,
    field: Option<Res<Field>>,
    mut cam: Query<(&mut Transform, &mut Projection, &Camera), With<MainCamera>>,
) {
    let _cpu = super::dev_tools::span();
    let Ok((mut t, mut proj, camera)) = cam.single_mut() else {
        return;
    };
    let aspect = camera.viewport.as_ref().map_or(16.0 / 9.0, |v| {
        v.physical_size.x as f64 / v.physical_size.y.max(1) as f64
    });
    let robot = physics.map(|p| p.robot_pose()).unwrap_or_default();
    let fov = std::f32::consts::FRAC_PI_4;
    let (eye, target, up) = match ui.view {
        ViewMode::Orbit => {
            let (s, c) = orbit.yaw.sin_cos();
            let (sp, cp) = orbit.pitch.sin_cos();
            let target = orbit.target.extend(0.0);
            let eye = target + orbit.distance * glam::DVec3::new(s * cp, -c * cp, sp);
            (eye, target, glam::DVec3::Z)
        }
        ViewMode::TopDown => {
            let (w, h) = field.map_or((2.0, 2.0), |f| f.level.level.floor.size);
            // The whole floor in the viewport, whichever of its sides binds.
            let half = (fov as f64 / 2.0).tan();
            let d = 1.08 * (h / 2.0 / half).max(w / 2.0 / (half * aspect));
            let eye = glam::DVec3::new(0.0, 0.0, d);
            (eye, glam::DVec3::ZERO, glam::DVec3::Y)
        }
        ViewMode::Follow => {
            let (s, c) = robot.theta.sin_cos();
            let at = glam::DVec3::new(robot.x, robot.y, 0.0);
            let eye = at + glam::DVec3::new(-0.7 * c, -0.7 * s, 0.55);
            (
                eye,
                at + glam::DVec3::new(0.3 * c, 0.3 * s, 0.0),
                glam::DVec3::Z,
            )
        }
        ViewMode::Eye => {
            let Some(field) = field else { return };
            let cam = &field.level.camera;
            *t = eye_transform(cam, &robot);
            if let Projection::Perspective(p) = &mut *proj {
                p.fov = eye_fov(cam);
            }
            return;
        }
    };
    *t = Transform::from_translation(scene::to_bevy(eye))
        .looking_at(scene::to_bevy(target), scene::to_bevy(up));
    if let Projection::Perspective(p) = &mut *proj
        && p.fov != fov
    {
        p.fov = fov;
    }
}

/// The GPU eye follows the robot (where the timeline has it) while the panel shows it; its
/// image takes the run's camera's aspect (the settings may change the camera).
#[allow(clippy::too_many_arguments)]
fn place_eye(
    panel: Res<panels::PanelState>,
    mut image: ResMut<EyeImage>,
    mut images: ResMut<Assets<Image>>,
    ui: Res<UiState>,
    history: Res<crate::telemetry::history::History>,
    physics: Option<Res<Physics>>,
    field: Option<Res<Field>>,
    mut eye: Query<(&mut Camera, &mut Transform, &mut Projection), With<EyeCamera>>,
) {
    let _cpu = super::dev_tools::span();
    let Ok((mut camera, mut t, mut proj)) = eye.single_mut() else {
        return;
    };
    let on = panel.gpu_eye && physics.is_some();
    if camera.is_active != on {
        camera.is_active = on;
    }
    let (Some(physics), Some(field), true) = (physics, field, on) else {
        return;
    };
    let robot = panels::truth_shown(ui.scrub, &history, &physics);
    let cam = &field.level.camera;
    *t = eye_transform(cam, &robot);
    let size = eye_size(cam);
    if image.size != size
        && let Some(mut img) = images.get_mut(&image.handle)
    {
        img.resize(bevy::render::render_resource::Extent3d {
            width: size.x,
            height: size.y,
            depth_or_array_layers: 1,
        });
        image.size = size;
    }
    if let Projection::Perspective(p) = &mut *proj {
        let (fov, aspect) = (eye_fov(cam), size.x as f32 / size.y as f32);
        if p.fov != fov || p.aspect_ratio != aspect {
            p.fov = fov;
            p.aspect_ratio = aspect;
        }
    }
}

/// The GPU eye's image: at most 640 px wide, the camera's aspect.
fn eye_size(cam: &crate::camera::CameraConfig) -> UVec2 {
    let k = (640.0 / f64::from(cam.width)).min(1.0);
    UVec2::new(
        ((f64::from(cam.width) * k) as u32).max(1),
        ((f64::from(cam.height) * k) as u32).max(1),
    )
}

/// Sets the 3D camera's viewport to the rect the panels leave (logical points).
pub fn set_viewport(camera: &mut Camera, rect: bevy_egui::egui::Rect, scale: f32, window: UVec2) {
    let pos = UVec2::new(
        (rect.min.x * scale).max(0.0) as u32,
        (rect.min.y * scale).max(0.0) as u32,
    );
    let size = UVec2::new(
        (rect.width() * scale).max(1.0) as u32,
        (rect.height() * scale).max(1.0) as u32,
    );
    let size = size.min(window.saturating_sub(pos)).max(UVec2::ONE);
    camera.viewport = Some(Viewport {
        physical_position: pos,
        physical_size: size,
        ..default()
    });
}
