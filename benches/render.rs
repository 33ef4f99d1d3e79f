//! `cargo bench --bench render`: render time per 640x480 frame, median over poses across the
//! official field and over every 10th frame of round 3's match under the analytic EKF, beside
//! the reference ray caster measured in the same run (the same as `rafsim bench render`).

use rafsim::lab::bench::PoseSet;

fn main() {
    let path = std::path::Path::new("levels/scenarios/round3_analytic.ron");
    let prep = match rafsim::competition::scenario::load(path, &Default::default()) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let mut sets = vec![PoseSet::field(&prep.level, 120)];
    let models = rafsim::model_store::ModelStore::user();
    match PoseSet::match_frames(&prep, 10, &models, &|s| eprintln!("{s}")) {
        Ok(s) => sets.push(s),
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
    println!("{}", rafsim::lab::bench::render(&prep.level, &sets, 3));
}
