//! The detector and marker pose: parity set scores, robustness, the CLI, the ECS plugin.
#![allow(clippy::disallowed_methods)]

mod common;

use std::sync::OnceLock;

use image::GrayImage;
use rafsim::lab::parity::{self, ParityFrame, Score};
use rafsim::level::LoadedLevel;
use rafsim::vision::{Backend, MarkerSizes, Vision};

fn level() -> &'static LoadedLevel {
    static L: OnceLock<LoadedLevel> = OnceLock::new();
    L.get_or_init(common::official)
}

/// The parity set: 6 conditions x 90 = 540 frames.
fn set() -> &'static [ParityFrame] {
    static S: OnceLock<Vec<ParityFrame>> = OnceLock::new();
    S.get_or_init(|| parity::frames(level(), 90))
}

fn rust_score() -> &'static Score {
    static S: OnceLock<Score> = OnceLock::new();
    S.get_or_init(|| parity::score(level(), set(), Backend::Rust).unwrap())
}

#[test]
fn parity_set_is_big_and_varied() {
    let set = set();
    assert!(set.len() >= 500);
    let fully: usize = set
        .iter()
        .map(|f| f.truth.markers.iter().filter(|m| m.fully_visible).count())
        .sum();
    let partly: usize = set
        .iter()
        .map(|f| f.truth.markers.iter().filter(|m| !m.fully_visible).count())
        .sum();
    assert!(
        fully > 2000 && partly > 500,
        "{fully} fully, {partly} partly visible"
    );
    let wall = set
        .iter()
        .flat_map(|f| &f.truth.markers)
        .filter(|m| m.kind == "wall")
        .count();
    assert!(wall > 500, "{wall} wall-marker views");
}

#[test]
fn rust_detector_never_reports_a_wrong_id_and_finds_most_markers() {
    let s = rust_score();
    assert!(s.wrong.is_empty(), "wrong ids (frame, id): {:?}", s.wrong);
    assert!((s.precision() - 1.0).abs() < 1e-12);
    // Measured 63 % (OpenCV 4.6 defaults: 60 %); far, grazing and tiny markers make up the rest.
    assert!(s.recall() > 0.60, "recall {}", s.recall());
    assert!(s.corner_rms() < 0.9, "corner RMS {} px", s.corner_rms());
    assert!(
        s.median_tvec_mm() < 8.0,
        "median tvec error {} mm",
        s.median_tvec_mm()
    );
    assert!(
        s.median_rot_deg() < 1.0,
        "median rotation error {} deg",
        s.median_rot_deg()
    );
}

#[cfg(feature = "opencv")]
#[test]
fn rust_detector_matches_or_beats_opencv_on_the_parity_set() {
    let r = rust_score();
    let o = parity::score(level(), set(), Backend::Opencv).unwrap();
    assert!(
        r.recall() >= o.recall() - 0.01,
        "recall: Rust {} vs OpenCV {}",
        r.recall(),
        o.recall()
    );
    assert!(r.wrong.is_empty(), "{:?}", r.wrong);
    assert!(
        r.corner_rms() <= o.corner_rms() + 0.1,
        "corner RMS: Rust {} vs OpenCV {}",
        r.corner_rms(),
        o.corner_rms()
    );
    let (a, b, n) = parity::common_corner_rms(r, &o);
    assert!(n > 1000, "{n} common markers");
    assert!(a <= b + 0.1, "on common markers: Rust {a} vs OpenCV {b}");
}

/// The frames' edges are good enough for sub-pixel corners (issue 26's check of the rasteriser's
/// frames): on markers at least 20 px across on their shortest side, OpenCV's
/// `CORNER_REFINE_SUBPIX` puts the corners within half a pixel of the truth (median; 0.445 px
/// on 180 of these frames), clearly better than its default contour corners (0.83 px), and
/// ours are no worse than either.
#[cfg(feature = "opencv")]
#[test]
fn large_markers_get_sub_pixel_corners_from_opencv_and_from_ours() {
    let contour = parity::score(level(), set(), Backend::Opencv).unwrap();
    let subpix = parity::score(level(), set(), Backend::OpencvSubpix).unwrap();
    let ours = rust_score();
    assert!(subpix.large_markers > 600, "{}", subpix.large_markers);
    let (c, s, r) = (
        contour.large_median_corner(),
        subpix.large_median_corner(),
        ours.large_median_corner(),
    );
    assert!(s <= 0.5, "OpenCV SUBPIX: median {s} px");
    assert!(
        s < c - 0.1,
        "OpenCV SUBPIX {s} px vs its contour corners {c} px"
    );
    assert!(r <= s, "ours {r} px vs OpenCV SUBPIX {s} px");
    assert!(ours.large_recall() >= subpix.large_recall());
}

#[cfg(feature = "opencv")]
#[test]
fn ippe_pose_agrees_with_opencv_solvepnp_ippe_square() {
    use glam::{DMat3, DVec2, DVec3};
    let mut checked = 0;
    for f in set().iter().step_by(7) {
        let cam = &f.camera;
        for m in f.truth.markers.iter().filter(|m| m.fully_visible) {
            // Perturbed, f32-rounded corners (what OpenCV receives).
            let c: [DVec2; 4] = std::array::from_fn(|i| {
                let p = m.corners[i].unwrap();
                let jitter = [0.3, -0.2, 0.1, -0.35][i];
                DVec2::new((p[0] + jitter) as f32 as f64, (p[1] - jitter) as f32 as f64)
            });
            let ours = rafsim::vision::pose::solve_square(cam, &c, m.size).unwrap();
            let theirs = rafsim::vision::opencv_backend::solve_square(cam, &c, m.size)
                .unwrap()
                .unwrap();
            let rot = |v: [f64; 3]| rafsim::math::matrix_from_rodrigues(DVec3::from(v));
            let angle = |a: DMat3, b: DMat3| {
                let m = a.transpose() * b;
                ((m.x_axis.x + m.y_axis.y + m.z_axis.z - 1.0) / 2.0)
                    .clamp(-1.0, 1.0)
                    .acos()
            };
            assert!(
                angle(rot(ours.best.rvec), rot(theirs.best.rvec)) < 1e-4,
                "marker {}: {:?} vs {:?}",
                m.id,
                ours.best,
                theirs.best
            );
            assert!((DVec3::from(ours.best.tvec) - DVec3::from(theirs.best.tvec)).length() < 1e-5);
            assert!(
                angle(rot(ours.alternative.rvec), rot(theirs.alternative.rvec)) < 1e-3
                    || ours.ambiguous
            );
            checked += 1;
        }
    }
    assert!(checked > 200, "{checked}");
}

/// Seeded xorshift for test images.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// Blank, noise, blurred noise (blobs), stripes, checkerboards and random rectangles.
fn distractor(kind: u64, rng: &mut Rng, w: u32, h: u32) -> GrayImage {
    match kind {
        0 => GrayImage::from_pixel(w, h, image::Luma([rng.below(256) as u8])),
        1 => GrayImage::from_fn(w, h, |_, _| image::Luma([rng.below(256) as u8])),
        2 => {
            let cell = 2 + rng.below(12) as u32;
            let vals: Vec<u8> = (0..(w / cell + 2) * (h / cell + 2))
                .map(|_| rng.below(256) as u8)
                .collect();
            GrayImage::from_fn(w, h, |x, y| {
                image::Luma([vals[((y / cell) * (w / cell + 2) + x / cell) as usize]])
            })
        }
        3 => {
            let (period, angle) = (4.0 + rng.below(40) as f64, rng.below(360) as f64 * 0.01745);
            GrayImage::from_fn(w, h, |x, y| {
                let t = (f64::from(x) * angle.cos() + f64::from(y) * angle.sin()) / period;
                image::Luma([if t.rem_euclid(1.0) < 0.5 { 20 } else { 230 }])
            })
        }
        4 => {
            let (cell, angle) = (5.0 + rng.below(40) as f64, rng.below(90) as f64 * 0.01745);
            GrayImage::from_fn(w, h, |x, y| {
                let (u, v) = (
                    f64::from(x) * angle.cos() + f64::from(y) * angle.sin(),
                    -f64::from(x) * angle.sin() + f64::from(y) * angle.cos(),
                );
                let parity = ((u / cell).floor() + (v / cell).floor()) as i64 & 1;
                image::Luma([if parity == 0 { 15 } else { 240 }])
            })
        }
        _ => {
            let mut img = GrayImage::from_pixel(w, h, image::Luma([rng.below(256) as u8]));
            for _ in 0..(5 + rng.below(60)) {
                let (x0, y0) = (
                    rng.below(u64::from(w)) as u32,
                    rng.below(u64::from(h)) as u32,
                );
                let (rw, rh) = (2 + rng.below(80) as u32, 2 + rng.below(80) as u32);
                let v = if rng.below(2) == 0 {
                    rng.below(40)
                } else {
                    200 + rng.below(56)
                } as u8;
                for y in y0..(y0 + rh).min(h) {
                    for x in x0..(x0 + rw).min(w) {
                        img.put_pixel(x, y, image::Luma([v]));
                    }
                }
            }
            img
        }
    }
}

#[test]
fn ten_thousand_noise_texture_and_blank_frames_give_no_detections() {
    let vision = Vision::new(
        Backend::Rust,
        rafsim::aruco::dict_5x5_100(),
        MarkerSizes::uniform(0.06),
    );
    let mut rng = Rng(0x5eed_cafe);
    let mut found = Vec::new();
    for i in 0..10_000u64 {
        let img = distractor(i % 6, &mut rng, 160, 120);
        let d = vision.detect_corners(&img).unwrap();
        if !d.is_empty() {
            found.push((i, d.iter().map(|c| c.id).collect::<Vec<_>>()));
        }
    }
    assert!(
        found.is_empty(),
        "detections in distractor frames: {found:?}"
    );
}

#[test]
fn markers_sliding_off_the_image_edge_are_never_misread() {
    // One spot, the camera turning through 360° in 2° steps: markers enter and leave the frame.
    let l = level();
    let scene = rafsim::field::render_scene(l);
    let vision = Vision::new(
        Backend::Rust,
        l.dictionary,
        rafsim::field::marker_sizes(&l.level),
    );
    let mut r = rafsim::camera::render::Renderer::new(&l.camera);
    let mut partial_views = 0;
    for k in 0..180 {
        let pose = rafsim::math::Pose2::new(0.1, 0.3, f64::from(k * 2).to_radians());
        let img = rafsim::vision::frame_image(&r.render(&scene, &[], &pose, &Default::default()));
        let t = rafsim::camera::truth::truth(&scene, &[], &l.camera, &pose);
        partial_views += t.markers.iter().filter(|m| !m.fully_visible).count();
        for d in vision.detect_corners(&img).unwrap() {
            assert!(
                t.markers.iter().any(|m| m.id == d.id),
                "heading {}: id {} is not in view",
                k * 2,
                d.id
            );
        }
    }
    assert!(partial_views > 100, "{partial_views}");
}

#[test]
fn vision_plugin_publishes_observations_for_each_frame() {
    use rafsim::vision::perception::Perception;
    let mut setup = rafsim::RunSetup::new(common::official_arc());
    setup.vision = Some(Backend::Rust);
    let mut app = rafsim::headless_app(setup);
    for _ in 0..10 {
        app.update();
    }
    let obs = app.world().resource::<Perception>();
    let latest = obs.latest.as_ref().expect("a frame was processed");
    let frame_tick = app
        .world()
        .resource::<rafsim::sim::CameraSensor>()
        .latest
        .as_ref()
        .unwrap()
        .tick;
    assert_eq!(latest.tick, frame_tick);
    // From the start pose (on marker 21, facing the incoming warehouse) markers are in view.
    let ids: Vec<u32> = latest.observations.iter().map(|o| o.id).collect();
    assert!(ids.len() >= 3, "{ids:?}");
    assert!(
        latest
            .observations
            .iter()
            .all(|o| o.tvec[2] > 0.0 && o.reprojection_error < 2.0)
    );
}

#[test]
fn cli_detect_prints_json_and_refuses_bad_images() {
    let dir = common::tmp();
    let png = dir.path().join("f.png");
    let out = common::run(&[
        "render",
        "--level",
        "levels/robotatfactory4.ron",
        "--pose=-0.5,0.25,90",
        "--out",
        common::p(&png),
    ]);
    assert!(out.status.success());
    let out = common::run(&[
        "detect",
        common::p(&png),
        "--level",
        "levels/robotatfactory4.ron",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let ids: Vec<u64> = v["markers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["id"].as_u64().unwrap())
        .collect();
    assert_eq!(ids, vec![50, 51, 52, 53]);
    for key in ["corners", "rvec", "tvec", "reprojection_error", "ambiguous"] {
        assert!(!v["markers"][0][key].is_null(), "{key}");
    }

    // Colour and 16-bit images are converted: same markers.
    let grey = image::open(&png).unwrap().to_luma8();
    let rgb = dir.path().join("rgb.png");
    image::DynamicImage::ImageLuma8(grey.clone())
        .to_rgb8()
        .save(&rgb)
        .unwrap();
    let deep = dir.path().join("deep.png");
    image::DynamicImage::ImageLuma8(grey)
        .to_luma16()
        .save(&deep)
        .unwrap();
    for p in [&rgb, &deep] {
        let out = common::run(&[
            "detect",
            common::p(p),
            "--level",
            "levels/robotatfactory4.ron",
            "--json",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["markers"].as_array().unwrap().len(), 4);
    }

    // A corrupt file, a missing file and a size that does not match the camera: exit 2.
    let corrupt = dir.path().join("corrupt.png");
    let bytes = std::fs::read(&png).unwrap();
    std::fs::write(&corrupt, &bytes[..bytes.len() / 3]).unwrap();
    let small = dir.path().join("small.png");
    image::GrayImage::new(320, 240).save(&small).unwrap();
    for (file, says) in [
        (&corrupt, "corrupt.png"),
        (&dir.path().join("none.png"), "none.png"),
        (&small, "320x240"),
    ] {
        let out = common::run(&[
            "detect",
            common::p(file),
            "--level",
            "levels/robotatfactory4.ron",
        ]);
        assert_eq!(out.status.code(), Some(2), "{}", file.display());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{err}");
    }
}

/// Issue #13: a small file that claims a huge image (a 20000 × 20000 PNG is 439 KB) is refused
/// from its header, before 400 MB are decoded and 2 GB allocated by the detector.
#[test]
fn an_image_claiming_too_many_pixels_is_refused_before_decoding() {
    fn crc32(bytes: &[u8]) -> u32 {
        let mut c = !0u32;
        for &b in bytes {
            c ^= u32::from(b);
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }
    let chunk = |kind: &[u8], data: &[u8]| {
        let mut c = (data.len() as u32).to_be_bytes().to_vec();
        let body = [kind, data].concat();
        c.extend(&body);
        c.extend(crc32(&body).to_be_bytes());
        c
    };
    // An 8-bit grey PNG header claiming w × h, with one empty data chunk.
    let png = |w: u32, h: u32| {
        let mut ihdr = w.to_be_bytes().to_vec();
        ihdr.extend(h.to_be_bytes());
        ihdr.extend([8, 0, 0, 0, 0]); // 8-bit grey, no interlace
        [
            &b"\x89PNG\r\n\x1a\n"[..],
            &chunk(b"IHDR", &ihdr),
            &chunk(b"IDAT", &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01]),
            &chunk(b"IEND", &[]),
        ]
        .concat()
    };
    let dir = common::tmp();
    let path = dir.path().join("bomb.png");
    std::fs::write(&path, png(20000, 20000)).unwrap();
    let e = rafsim::vision::load_gray(&path).unwrap_err().to_string();
    assert!(
        e.contains("bomb.png") && e.contains("20000x20000 (400 megapixels)") && e.contains("50"),
        "{e}"
    );
    // The header is what it claims: the same bytes with a 64 × 64 image get past it.
    std::fs::write(&path, png(64, 64)).unwrap();
    let e = rafsim::vision::load_gray(&path).unwrap_err().to_string();
    assert!(!e.contains("megapixels"), "{e}");
}

#[test]
fn rejected_candidates_are_the_quads_that_are_no_marker_and_change_no_detection() {
    use rafsim::vision::detect::{DetectorParams, detect, detect_with_rejected};
    let dict = level().dictionary;
    let params = DetectorParams::default();
    for f in set().iter().step_by(37) {
        let (found, _) = detect_with_rejected(&f.image, dict, &params);
        assert_eq!(found, detect(&f.image, dict, &params));
    }
    // A plain black square on white: a quadrilateral with a border and no code.
    let mut img = GrayImage::from_pixel(320, 240, image::Luma([235]));
    for y in 80..160 {
        for x in 120..200 {
            img.put_pixel(x, y, image::Luma([20]));
        }
    }
    let (found, rejected) = detect_with_rejected(&img, dict, &params);
    assert!(found.is_empty());
    assert_eq!(rejected.len(), 1, "{rejected:?}");
    for c in rejected[0] {
        let near = |v: f64, a: f64, b: f64| (v - a).abs() < 3.0 || (v - b).abs() < 3.0;
        assert!(near(c.x, 120.0, 200.0) && near(c.y, 80.0, 160.0), "{c:?}");
    }
}

/// Issue 28: our DICT_5X5_100 is OpenCV's, byte for byte (OpenCV's own table, not detections of
/// markers we drew), and the checksum the default tests hold is that table's.
#[cfg(feature = "opencv")]
#[test]
fn the_dictionary_is_opencvs_byte_for_byte() {
    let d = rafsim::aruco::dict_5x5_100();
    let theirs = rafsim::vision::opencv_backend::predefined_bytes(d).unwrap();
    assert_eq!(theirs.len(), 1600);
    for id in 0..100u32 {
        let at = id as usize * 16;
        assert_eq!(
            d.opencv_bytes(id).unwrap(),
            theirs[at..at + 16],
            "marker {id}"
        );
    }
    assert_eq!(
        format!("{:016x}", rafsim::io::fnv1a(theirs.iter().copied())),
        rafsim::aruco::OPENCV_5X5_100_FNV
    );
}

/// Built with OpenCV, a scenario may ask for its detector (tests/game.rs checks that a build
/// without it refuses, saying how to get it); the match's vision then is OpenCV's.
#[cfg(feature = "opencv")]
#[test]
fn a_build_with_opencv_accepts_its_detector_in_a_scenario() {
    use rafsim::competition::scenario::{self, Overrides};
    let path = common::root().join("levels/scenarios/round1_analytic.ron");
    let opencv = Overrides {
        detector: Some(Backend::Opencv),
        ..Overrides::default()
    };
    let prep = scenario::load(&path, &opencv).expect("OpenCV accepted where it is built in");
    let specs = rafsim::competition::localizer_specs(&prep, || panic!("no model needed"))
        .expect("no model needed");
    let setup = rafsim::competition::attempt_setup(&prep, &specs, 0, 60.0, None);
    assert_eq!(setup.vision, Some(Backend::Opencv));
}
