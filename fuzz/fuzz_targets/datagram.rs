#![no_main]
use std::sync::OnceLock;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    use rafsim::game::factory::{Request, answer};
    static REFEREE: OnceLock<rafsim::game::referee::Referee> = OnceLock::new();
    let referee = REFEREE.get_or_init(|| {
        let mix = rafsim::game::rules::round_mix(3).expect("round 3");
        rafsim::game::referee::Referee::new(
            &rafsim_fuzz::official().level,
            Default::default(),
            &mix,
            100,
            true,
            None,
        )
    });
    if let Some(r) = Request::parse(data) {
        let (text, _) = answer(referee, 1000, r);
        assert!(!text.is_empty() && text.is_ascii());
    }
});
