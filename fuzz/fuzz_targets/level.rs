#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = rafsim_fuzz::with_file("level.ron", data, |p| rafsim::level::load(p).map(|_| ()));
});
