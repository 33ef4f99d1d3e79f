#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let text = rafsim_fuzz::with_level(data);
    let _ = rafsim_fuzz::with_file("run.replay", &text, |p| {
        rafsim::contest::read_record(p)
            .and_then(|rec| rafsim::contest::prepare_replay(&rec).map(|_| ()))
    });
});
