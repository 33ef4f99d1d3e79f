//! How fast a match runs, phase by phase (`rafsim bench match`, and the page's
//! `?bench=match`): the same code and the same table on both targets, so that the browser's
//! cost per simulated second is measured beside the native one.

use crate::competition::scenario::{LOCALIZERS, Prepared};
use crate::competition::{attempt_setup, autopilot::AutopilotSetup};
use crate::control::ControllerSetup;
use crate::localization::{LocalizerId, LocalizerSpec};

/// The scenario as `bench match` runs it: every localizer on, the driver as the file says.
pub fn every_localizer(prep: &Prepared) -> Prepared {
    let mut all = prep.clone();
    all.localizers = LOCALIZERS.to_vec();
    all
}

/// The scenario's first attempt, driven as the scenario says, with the localizers of `specs`
/// (made for `all`'s, [`every_localizer`] in `bench match`) on, for `secs` simulated seconds;
/// beside it the same run with the camera off (baseline); where the time goes, phase by phase,
/// in ms per simulated second.
pub fn match_speed(all: &Prepared, specs: &[LocalizerSpec], secs: f64) -> String {
    let prep = all;
    let mut out = String::new();
    #[cfg(not(target_arch = "wasm32"))]
    let threads = format!("{} rayon threads", rayon::current_num_threads());
    #[cfg(target_arch = "wasm32")]
    let threads = "one thread (wasm32)".to_string();
    out += &format!(
        "match {} ({}), {secs} s simulated, {threads}\n",
        prep.scenario.name,
        prep.path.display()
    );
    out += "                                              wall s   sim s / wall s\n";
    let mut rows = Vec::new();
    for camera in [false, true] {
        let mut setup = attempt_setup(all, specs, 0, secs, None);
        if !camera {
            setup.config.camera_hz = 0;
            setup.vision = None;
            // The autopilot cannot drive on a localizer that gets no frames.
            setup.localizers = vec![LocalizerSpec::Truth];
            setup.controller = ControllerSetup::Custom(std::sync::Arc::new(AutopilotSetup {
                localizer: LocalizerId::Truth,
                ..Default::default()
            }));
        }
        let ticks = (secs * f64::from(setup.config.tick_hz)).round() as u64;
        let mut sim = crate::sim::Sim::new(&setup);
        sim.profile = Some(Default::default());
        let t0 = bevy::platform::time::Instant::now();
        for _ in 0..ticks {
            sim.step();
        }
        let wall = t0.elapsed().as_secs_f64();
        let label = if camera {
            format!(
                "rafsim: camera {} Hz, detector, {} localizers",
                setup.config.camera_hz,
                specs.len()
            )
        } else {
            "baseline: camera off, ground truth".to_string()
        };
        out += &format!("  {label:<44} {wall:>7.2} {:>11.1}x\n", secs / wall);
        let frames = sim.camera_frames();
        rows.push((wall, sim.profile.unwrap_or_default(), frames));
    }
    let (base, full) = (&rows[0], &rows[1]);
    out += &format!(
        "  ratio sim speed full / baseline   {:.3}x\n",
        base.0 / full.0
    );
    out += &format!(
        "  ratio sim speed full / 30x target {:.3}x\n",
        secs / full.0 / 30.0
    );
    out += &format!(
        "where the time goes with the camera on ({} frames), ms per simulated second:\n",
        full.2
    );
    for (name, t) in full.1.phases() {
        out += &format!(
            "  {name:<18} {:>8.1} ms  {:>5.1} %\n",
            1000.0 * t / secs,
            100.0 * t / full.1.total().max(1e-12)
        );
    }
    if full.2 > 0 {
        out += &format!(
            "  per frame: render {:.2} ms, detect + pose {:.2} ms\n",
            1000.0 * full.1.sensors / full.2 as f64,
            1000.0 * full.1.perception / full.2 as f64
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use crate::competition::scenario::{LOCALIZERS, Overrides, load};

    /// `bench match` runs every localizer, whatever the scenario compares (it had run only the
    /// scenario's own three once the localizers were parsed into `Prepared`).
    #[test]
    fn bench_match_runs_every_localizer() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let prep = load(
            &root.join("levels/scenarios/round3_analytic.ron"),
            &Overrides::default(),
        )
        .unwrap();
        assert!(prep.localizers.len() < LOCALIZERS.len(), "the case is moot");
        let all = super::every_localizer(&prep);
        assert_eq!(all.localizers, LOCALIZERS.to_vec());
        assert_eq!(all.driver, prep.driver);
    }

    /// Every phase is timed: a short run's table has each phase's line and a per-frame line
    /// (the page prints the same table).
    #[test]
    fn the_table_times_every_phase() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let prep = load(
            &root.join("levels/scenarios/round1_analytic.ron"),
            &Overrides::default(),
        )
        .unwrap();
        let mut all = super::every_localizer(&prep);
        all.localizers.retain(|l| !l.needs_model());
        let specs = crate::competition::localizer_specs(&all, || {
            Err(crate::ml::MlError::NoModel("not in this test".into()))
        })
        .unwrap();
        let table = super::match_speed(&all, &specs, 0.5);
        for (name, _) in crate::sim::PhaseTimes::default().phases() {
            assert!(table.contains(name), "{name} missing:\n{table}");
        }
        assert!(table.contains("per frame: render"), "{table}");
    }
}
