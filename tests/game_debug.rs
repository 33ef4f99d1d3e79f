use rafsim::control::ControllerSetup;
use rafsim::game::GameSetup;
use rafsim::game::autopilot::AutopilotSetup;
use rafsim::localization::LocalizerSpec;
use rafsim::sim::{RunSetup, Sim, SimConfig};
use std::sync::Arc;

#[test]
#[ignore]
fn debug_round() {
    let level =
        Arc::new(rafsim::level::load(std::path::Path::new("levels/robotatfactory4.ron")).unwrap());
    let round: u8 = std::env::var("ROUND")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let loc = std::env::var("LOC").unwrap_or("truth".into());
    let mut setup = RunSetup::new(level.clone())
        .with_config(SimConfig {
            camera_hz: if loc == "truth" { 0 } else { 30 },
            seed: 1,
            ..SimConfig::default()
        })
        .with_game(GameSetup::round(round).unwrap());
    setup.controller = ControllerSetup::Custom(Arc::new(AutopilotSetup {
        localizer: loc.clone(),
        ..AutopilotSetup::default()
    }));
    if loc == "truth" {
        setup.localizers = vec![LocalizerSpec::Truth];
    } else {
        setup = setup.with_localizers(
            rafsim::vision::Backend::Rust,
            vec![LocalizerSpec::Truth, LocalizerSpec::AnalyticEkf],
        );
    }
    setup.max_ticks = Some(30000);
    let mut sim = Sim::new(&setup);
    while !sim.finished() {
        sim.step();
        if sim.clock.tick % 100 == 0 && sim.clock.tick > 700 && sim.clock.tick < 1300 {
            for (i, pp) in sim.physics.part_poses().iter().enumerate() {
                eprintln!(
                    "part {i} {:?} z {:?} can {}",
                    pp.centre,
                    pp.rotation.z_axis,
                    sim.physics.can_grab(i, &sim.robot.config)
                );
            }
            eprintln!("cmd {:?} {}", sim.robot.command, sim.driver.0.status());
        }
        if sim.clock.tick % 20 == 0 && sim.clock.tick > 700 && sim.clock.tick < 1300 {
            let p = sim.physics.robot_pose();
            let e = sim.estimates.get(&loc).map(|e| e.pose);
            eprintln!(
                "t {:.1} robot ({:.3},{:.3},{:.1}) est {:?} holding {} score {}",
                sim.clock.time(),
                p.x,
                p.y,
                p.theta.to_degrees(),
                e.map(|e| (e.x, e.y)),
                sim.robot.holding,
                sim.referee.as_ref().unwrap().score
            );
        }
    }
    for l in sim.driver.0.journal() {
        eprintln!("{l}");
    }
    let r = sim.referee.as_ref().unwrap();
    for e in &r.events {
        eprintln!("{e:?}");
    }
    eprintln!(
        "end {:?} score {} time {:.2}",
        sim.status.ended,
        r.score,
        r.run_time(sim.clock.tick)
    );
}
