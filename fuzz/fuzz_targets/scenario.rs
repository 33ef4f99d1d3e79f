#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let text = rafsim_fuzz::with_level(data);
    let Ok(prep) = rafsim_fuzz::with_file("scenario.ron", &text, |p| {
        rafsim::contest::scenario::load(p, &Default::default())
    }) else {
        return;
    };
    // An accepted scenario makes a run that starts.
    let setup = rafsim::contest::attempt_setup(&prep, &[], 0, 1.0, None);
    rafsim::Sim::new(&setup).step();
});
