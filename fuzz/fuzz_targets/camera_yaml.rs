#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = rafsim_fuzz::with_file("camera.yaml", data, |p| {
        rafsim::camera::config_io::load(p).map(|_| ())
    });
});
