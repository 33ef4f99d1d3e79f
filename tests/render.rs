//! The CPU renderer against the ground truth it reports.
#![allow(clippy::disallowed_methods)]

mod common;

use glam::{DVec2, DVec3};
use rafsim::camera::CameraConfig;
use rafsim::camera::render::{Frame, ReferenceRenderer, RenderOptions, Renderer};
use rafsim::camera::scene::PartBox;
use rafsim::camera::truth::{FrameTruth, truth};
use rafsim::math::Pose2;

fn pixel(f: &Frame, p: DVec2) -> Option<u8> {
    let (x, y) = (p.x.round(), p.y.round());
    (x >= 0.0 && y >= 0.0 && x < f.width as f64 && y < f.height as f64)
        .then(|| f.get(x as u32, y as u32))
}

fn seg_dist(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
    (p - (a + ab * t)).length()
}

/// Checks every fully visible marker: half a cell inside each edge (in the marker plane, projected
/// through the lens with the true rvec/tvec) is the black border, half a cell outside is the
/// white quiet zone. Samples that land within 1.6 px of any projected edge of the marker square or
/// of the border's inner square are skipped: nearest-pixel rounding (up to 0.71 px) plus the
/// anti-aliased edge pixel (up to 0.71 px) would blur them.
/// Returns (markers checked, samples checked, failures).
fn check_borders(frame: &Frame, t: &FrameTruth, cam: &CameraConfig) -> (usize, usize, Vec<String>) {
    let (mut markers, mut samples) = (0, 0);
    let mut failures = Vec::new();
    for m in t.markers.iter().filter(|m| m.fully_visible) {
        let r = rafsim::math::matrix_from_rodrigues(DVec3::from(m.rvec));
        let tv = DVec3::from(m.tvec);
        let project = |p: DVec3| cam.project(r * p + tv);
        let obj = rafsim::camera::truth::marker_object_points(m.size);
        let cell = m.size / 7.0;
        // The outer square and the border's inner square (2.5 cells from the centre), projected.
        let square = |scale: f64| -> Option<Vec<DVec2>> {
            obj.iter().map(|&p| project(p * scale)).collect()
        };
        let (Some(outer), Some(inner)) = (square(1.0), square(5.0 / 7.0)) else {
            continue;
        };
        let clear = |p: DVec2| {
            (0..4).all(|j| {
                seg_dist(p, outer[j], outer[(j + 1) % 4]) >= 1.6
                    && seg_dist(p, inner[j], inner[(j + 1) % 4]) >= 1.6
            })
        };
        let mut checked_here = 0;
        for i in 0..4 {
            let (a, b) = (obj[i], obj[(i + 1) % 4]);
            let inward = -(a + b).normalize(); // edge midpoints point away from the centre
            for k in 1..8 {
                let e = a.lerp(b, k as f64 / 8.0);
                let (Some(pin), Some(pout)) = (
                    project(e + inward * 0.5 * cell),
                    project(e - inward * 0.5 * cell),
                ) else {
                    continue;
                };
                if !clear(pin) || !clear(pout) {
                    continue;
                }
                checked_here += 1;
                if let Some(v) = pixel(frame, pin)
                    && v > 90
                {
                    failures.push(format!("marker {} edge {i}: inside {v} at {pin:?}", m.id));
                }
                if let Some(v) = pixel(frame, pout)
                    && v < 140
                {
                    failures.push(format!("marker {} edge {i}: outside {v} at {pout:?}", m.id));
                }
            }
        }
        samples += checked_here;
        markers += usize::from(checked_here > 0);
    }
    (markers, samples, failures)
}

#[test]
fn true_corners_fall_on_the_rendered_black_border_across_the_field() {
    let level = common::official();
    let scene = rafsim::field::render_scene(&level);
    let parts = rafsim::field::parts_at_rest(&level);
    for cam in [CameraConfig::simtwo(), CameraConfig::rpi_v2()] {
        let mut renderer = Renderer::new(&cam);
        let poses = rafsim::lab::parity::field_poses(&level, 110);
        assert!(poses.len() >= 100);
        let (mut markers, mut samples, mut frames_with_markers) = (0, 0, 0);
        for pose in &poses {
            let frame = renderer.render(&scene, &parts, pose, &RenderOptions::default());
            let t = truth(&scene, &parts, &cam, pose);
            let (n, k, failures) = check_borders(&frame, &t, &cam);
            assert!(
                failures.is_empty(),
                "{} at {pose:?}:\n{}",
                cam.name,
                failures.join("\n")
            );
            markers += n;
            samples += k;
            frames_with_markers += usize::from(n > 0);
        }
        // The check must have had something to check.
        assert!(
            markers >= 150 && samples >= 3000 && frames_with_markers >= 60,
            "{}: {markers} markers, {samples} samples in {frames_with_markers} frames",
            cam.name
        );
    }
}

#[test]
fn a_marker_behind_a_wall_is_absent_from_frame_and_truth() {
    let level = common::official();
    // East of machine A, looking west at its output face: floor marker 11 lies behind the wall.
    let pose = Pose2::new(-0.15, 0.0, std::f64::consts::PI);
    let cam = &level.camera;
    let scene = rafsim::field::render_scene(&level);
    let t = truth(&scene, &[], cam, &pose);
    let ids: Vec<u32> = t.markers.iter().map(|m| m.id).collect();
    assert!(ids.contains(&57), "the output-face marker is seen: {ids:?}");
    assert!(!ids.contains(&11), "floor marker 11 is hidden: {ids:?}");
    assert!(
        !ids.contains(&56),
        "the input-face marker faces away: {ids:?}"
    );

    // Without the machines, 11 is in view, and its pixels are ink where the wall now is.
    let mut open = level.clone();
    open.level
        .solids
        .retain(|s| !s.name.starts_with("machine A"));
    let open_scene = rafsim::field::render_scene(&open);
    let open_truth = truth(&open_scene, &[], cam, &pose);
    let m11 = open_truth
        .markers
        .iter()
        .find(|m| m.id == 11)
        .expect("11 visible without the wall");
    let mut r = Renderer::new(cam);
    let with_wall = r.render(&scene, &[], &pose, &RenderOptions::default());
    let without = r.render(&open_scene, &[], &pose, &RenderOptions::default());
    // Marker 11's border cells (the corners' neighbourhood, one cell inside) are ink without
    // the wall and wall-grey with it.
    let c: Vec<DVec2> = m11
        .corners
        .iter()
        .map(|c| DVec2::from(c.unwrap()))
        .collect();
    let centroid = (c[0] + c[1] + c[2] + c[3]) / 4.0;
    for corner in &c {
        let p = corner.lerp(centroid, 0.1);
        let (a, b) = (pixel(&without, p).unwrap(), pixel(&with_wall, p).unwrap());
        assert!(a < 60, "ink without the wall: {a}");
        assert!(b > 120, "wall in front: {b}");
    }
}

#[test]
fn same_inputs_give_identical_bytes_and_noise_is_seeded() {
    let level = common::official();
    let scene = rafsim::field::render_scene(&level);
    let pose = Pose2::new(-0.461, 0.24, 2.05f64.to_radians());
    let opts = RenderOptions {
        gain: 0.7,
        blur_sigma: 0.8,
        noise_sigma: 4.0,
        noise_seed: 11,
        antialias: true,
    };
    let a = Renderer::new(&level.camera).render(&scene, &[], &pose, &opts);
    let b = Renderer::new(&level.camera).render(&scene, &[], &pose, &opts);
    assert_eq!(a, b);
    let c = Renderer::new(&level.camera).render(
        &scene,
        &[],
        &pose,
        &RenderOptions {
            noise_seed: 12,
            ..opts.clone()
        },
    );
    assert_ne!(a, c);
    let clean = Renderer::new(&level.camera).render(&scene, &[], &pose, &RenderOptions::default());
    let mean =
        |f: &Frame| f.pixels.iter().map(|&p| f64::from(p)).sum::<f64>() / f.pixels.len() as f64;
    assert!(mean(&a) < mean(&clean) * 0.8, "gain 0.7 darkens the frame");
}

#[test]
fn cli_render_writes_png_and_truth_and_refuses_bad_poses() {
    let dir = common::tmp();
    let png = dir.path().join("frame.png");
    let json = dir.path().join("truth.json");
    let out = common::run(&[
        "render",
        "--level",
        "levels/robotatfactory4.ron",
        "--pose",
        "-0.5,0.25,90",
        "--out",
        common::p(&png),
        "--truth",
        common::p(&json),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let img = image::open(&png).unwrap();
    assert_eq!((img.width(), img.height()), (640, 480));
    assert!(matches!(img, image::DynamicImage::ImageLuma8(_)));
    let t: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(t["camera"]["fx"], 227.0);
    let ids: Vec<u64> = t["markers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["id"].as_u64().unwrap())
        .collect();
    for id in [50, 51, 52, 53] {
        assert!(ids.contains(&id), "{ids:?}");
    }
    let m = &t["markers"][0];
    for key in ["id", "corners", "fully_visible", "size", "rvec", "tvec"] {
        assert!(!m[key].is_null(), "{key} in {m}");
    }

    let bad = dir.path().join("bad.png");
    let out = common::run(&[
        "render",
        "--level",
        "levels/robotatfactory4.ron",
        "--pose",
        "1,2",
        "--out",
        common::p(&bad),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--pose"));
    assert!(!bad.exists(), "nothing written on bad input");
}

#[test]
fn truth_pose_matches_the_marker_geometry() {
    // Robot on marker 13 looking +x: marker 14 is 0.227 m ahead of the axle, camera 0.05 ahead.
    let level = common::official();
    let scene = rafsim::field::render_scene(&level);
    let t = truth(&scene, &[], &level.camera, &Pose2::new(0.0, 0.0, 0.0));
    let m14 = t.markers.iter().find(|m| m.id == 14).unwrap();
    let tv = glam::DVec3::from(m14.tvec);
    // Distance from the camera centre to the marker centre.
    let expected = ((0.227f64 - 0.05).powi(2) + 0.117f64.powi(2)).sqrt();
    assert!((tv.length() - expected).abs() < 1e-9);
    assert!(tv.x.abs() < 1e-9, "straight ahead: {tv}");
    // The floor marker's normal (marker z) points up = -y in a camera looking 30° down, tilted.
    let r = rafsim::math::matrix_from_rodrigues(glam::DVec3::from(m14.rvec));
    let up_in_cam = r.z_axis;
    assert!(
        (up_in_cam.y + 30f64.to_radians().cos()).abs() < 1e-9,
        "{up_in_cam}"
    );
}

/// Views a match takes: the robot in front of every slot, facing it, near and far, a part
/// before the camera as the magnet holds it, tilted and fallen parts; and poses across the
/// field at every heading. Seeded.
fn match_like_views(level: &rafsim::level::LoadedLevel) -> Vec<(Pose2, Vec<PartBox>)> {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(26);
    let rest = rafsim::field::parts_at_rest(level);
    let (fw, fh) = level.level.floor.size;
    let mut views = Vec::new();
    for s in &level.level.slots {
        let (cx, cy) = s.centre;
        // Towards the slot from the field's centre side.
        let away = DVec2::new(-cx, -cy).normalize_or_zero();
        for dist in [0.09, 0.14, 0.22, 0.4] {
            let p = DVec2::new(cx, cy) + away * dist;
            let heading = (-away).to_angle() + rng.random_range(-0.3..0.3);
            let mut parts = rest.clone();
            // One part in front of the camera, turned a little, as the magnet holds it.
            if let Some(first) = parts.first_mut() {
                let fwd = DVec2::from_angle(heading);
                let c = p + fwd * 0.07;
                first.centre = DVec3::new(c.x, c.y, first.half.z + 0.01);
                first.rotation =
                    glam::DMat3::from_rotation_z(heading + rng.random_range(-0.2..0.2));
            }
            // Another fallen over.
            if let Some(second) = parts.get_mut(1) {
                second.rotation = glam::DMat3::from_rotation_x(1.2) * second.rotation;
            }
            views.push((Pose2::new(p.x, p.y, heading), parts));
        }
    }
    for _ in 0..40 {
        let x = rng.random_range(-fw / 2.0 + 0.1..fw / 2.0 - 0.1);
        let y = rng.random_range(-fh / 2.0 + 0.1..fh / 2.0 - 0.1);
        let heading = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        views.push((Pose2::new(x, y, heading), rest.clone()));
    }
    views
}

/// The renderer fills tiles and blocks it proves to have one value and leaves the rest to a ray
/// per pixel (`camera::render::blocks`); every frame must still be the reference ray caster's,
/// byte for byte, with both cameras and with gain, blur and noise.
#[test]
fn renderer_gives_the_reference_ray_casters_bytes() {
    let level = common::official();
    let scene = rafsim::field::render_scene(&level);
    let views = match_like_views(&level);
    let rpi = rafsim::camera::config_io::load(&common::root().join("levels/cameras/rpi_v2.ron"))
        .expect("rpi camera");
    let opts = [
        RenderOptions::default(),
        RenderOptions {
            gain: 0.7,
            blur_sigma: 0.8,
            noise_sigma: 3.0,
            noise_seed: 5,
            antialias: true,
        },
        RenderOptions {
            antialias: false,
            ..RenderOptions::default()
        },
    ];
    let mut differ = Vec::new();
    for (ci, cam) in [&level.camera, &rpi].into_iter().enumerate() {
        let mut fast = Renderer::ray_caster(cam);
        let mut reference = ReferenceRenderer::new(cam);
        for (i, (pose, parts)) in views.iter().enumerate() {
            // Every view with the first options, every fourth with the others.
            for (k, o) in opts.iter().enumerate() {
                if k > 0 && i % 4 != k {
                    continue;
                }
                let a = fast.render(&scene, parts, pose, o);
                let b = reference.render(&scene, parts, pose, o);
                if a != b {
                    let n = a
                        .pixels
                        .iter()
                        .zip(&b.pixels)
                        .filter(|(x, y)| x != y)
                        .count();
                    differ.push(format!(
                        "camera {ci} view {i} {pose:?} options {k}: {n} pixels"
                    ));
                }
            }
        }
    }
    assert!(views.len() > 100);
    assert!(
        differ.is_empty(),
        "frames differ from the reference:\n{}",
        differ.join("\n")
    );
}

/// The analytic-coverage rasteriser against the ray caster on the views a match takes, with the
/// SimTwo pinhole and the distorted Raspberry Pi lens (its edges cut into pieces that follow the
/// bend): the same true corners on the black border (`check_borders`), and where the ray
/// caster's frame is flat (a pixel and its eight neighbours alike: no edge within a pixel) the
/// same grey level to within one, but for the rare thin print the ray caster's first pass steps
/// over. A wrong depth order or face shows as whole regions of another grey there. Views it
/// cannot order (boxes sunk into each other) it refuses, for the ray caster to draw.
#[test]
fn the_rasteriser_draws_what_the_ray_caster_does() {
    let level = common::official();
    let scene = rafsim::field::render_scene(&level);
    let rpi = CameraConfig::rpi_v2();
    // The Raspberry Pi's 62° sees fewer markers than SimTwo's 110°.
    for (cam, min_markers) in [(&level.camera, 100), (&rpi, 50)] {
        rasteriser_matches_ray_caster(&level, &scene, cam, min_markers);
    }
}

fn rasteriser_matches_ray_caster(
    level: &rafsim::level::LoadedLevel,
    scene: &rafsim::camera::scene::Scene,
    cam: &CameraConfig,
    min_markers: usize,
) {
    let mut raster =
        rafsim::camera::render::Rasteriser::new(cam).expect("a lens that does not fold");
    let mut rays = Renderer::ray_caster(cam);
    let opts = RenderOptions::default();
    let (mut flat, mut off, mut markers) = (0u64, 0u64, 0);
    // Views with a part sunk into a wall or another part (these views put a part where the
    // magnet holds it, whatever is there, and tip one over into its neighbours) may be left to
    // the ray caster; views with the parts at rest may not.
    let rest = rafsim::field::parts_at_rest(level);
    let (mut drawn, mut refused) = (0, 0);
    let mut failures = Vec::new();
    for (pose, parts) in match_like_views(level) {
        let a = rays.render(scene, &parts, &pose, &opts);
        let Some(b) = raster.render(scene, &parts, &pose, &opts) else {
            assert!(parts != rest, "refused with the parts at rest: {pose:?}");
            refused += 1;
            continue;
        };
        drawn += 1;
        let t = truth(scene, &parts, cam, &pose);
        let (n, _, f) = check_borders(&b, &t, cam);
        markers += n;
        failures.extend(f.into_iter().map(|f| format!("{pose:?}: {f}")));
        let (w, h) = (a.width as i64, a.height as i64);
        for y in 1..h - 1 {
            for x in 1..w - 1 {
                let v = a.pixels[(y * w + x) as usize];
                let alike = (-1..=1)
                    .all(|dy| (-1..=1).all(|dx| a.pixels[((y + dy) * w + x + dx) as usize] == v));
                if alike {
                    flat += 1;
                    off += u64::from(v.abs_diff(b.pixels[(y * w + x) as usize]) > 1);
                }
            }
        }
    }
    let name = &cam.name;
    assert!(failures.is_empty(), "{name}: {}", failures.join("\n"));
    eprintln!(
        "{name}: {markers} markers, {drawn} drawn, {refused} refused, {off} of {flat} flat pixels off"
    );
    assert!(markers >= min_markers, "{name}: {markers} markers checked");
    assert!(
        drawn >= 60,
        "{name}: {drawn} views drawn, {refused} left to the ray caster"
    );
    assert!(
        (off as f64) < 2e-4 * flat as f64,
        "{name}: {off} of {flat} flat pixels differ by more than one grey level"
    );
}
