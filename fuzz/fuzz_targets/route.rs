#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = rafsim_fuzz::with_file("route.ron", data, |p| {
        rafsim::robot::route::Route::load(p).map(|_| ())
    });
});
