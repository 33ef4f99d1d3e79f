#![no_main]
use std::sync::OnceLock;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    static VISION: OnceLock<rafsim::vision::Vision> = OnceLock::new();
    let level = rafsim_fuzz::official();
    let vision = VISION.get_or_init(|| {
        rafsim::vision::Vision::new(
            rafsim::vision::Backend::Rust,
            level.dictionary,
            rafsim::field::marker_sizes(&level.level),
        )
    });
    let Ok(img) = rafsim_fuzz::with_file("frame.png", data, |p| rafsim::vision::load_gray(p))
    else {
        return;
    };
    let cam = rafsim::camera::CameraConfig {
        width: img.width(),
        height: img.height(),
        ..level.camera.clone()
    };
    let _ = vision.observe(&img, &cam);
});
