//! Benchmarks shared by `rafsim bench` and `cargo bench`: each prints its measurement beside a
//! baseline measured in the same run on the same inputs, and the ratio. Never a timed test.

use std::time::Instant;

use crate::camera::render::{RenderOptions, Renderer};
use crate::level::LoadedLevel;

/// Median and 90th percentile of a sample (ms).
#[derive(Debug, Clone, Copy)]
pub struct Stats {
    pub median: f64,
    pub p90: f64,
}

fn stats(mut v: Vec<f64>) -> Stats {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    Stats {
        median: at(0.5),
        p90: at(0.9),
    }
}

#[derive(Debug, Clone)]
pub struct RenderReport {
    pub poses: usize,
    pub width: u32,
    pub height: u32,
    /// What the simulator renders: adaptive 4 × 4 supersampling.
    pub full: Stats,
    /// Baseline: one sample per pixel, no anti-aliasing.
    pub single: Stats,
}

/// Times the renderer over `count` poses across the field, on the calling thread.
pub fn render(level: &LoadedLevel, count: usize, repeats: usize) -> RenderReport {
    let scene = crate::field::render_scene(level);
    let parts = crate::field::parts_at_rest(level);
    let mut renderer = Renderer::new(&level.camera);
    let poses = super::parity::field_poses(level, count);
    let full_opts = RenderOptions::default();
    let single_opts = RenderOptions {
        antialias: false,
        ..RenderOptions::default()
    };
    let mut full = Vec::new();
    let mut single = Vec::new();
    // Warm-up: caches and page faults out of the way.
    if let Some(p) = poses.first() {
        renderer.render(&scene, &parts, p, &full_opts);
    }
    for p in &poses {
        // Interleaved, so both see the same machine state.
        for _ in 0..repeats.max(1) {
            let t = Instant::now();
            std::hint::black_box(renderer.render(&scene, &parts, p, &full_opts));
            full.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            std::hint::black_box(renderer.render(&scene, &parts, p, &single_opts));
            single.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    RenderReport {
        poses: poses.len(),
        width: level.camera.width,
        height: level.camera.height,
        full: stats(full),
        single: stats(single),
    }
}

impl std::fmt::Display for RenderReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "render {}x{} over {} poses across the field, one core",
            self.width, self.height, self.poses
        )?;
        writeln!(f, "  {:<38} {:>9} {:>9}", "", "median ms", "p90 ms")?;
        writeln!(
            f,
            "  {:<38} {:>9.3} {:>9.3}",
            "baseline: 1 sample/pixel, no AA", self.single.median, self.single.p90
        )?;
        writeln!(
            f,
            "  {:<38} {:>9.3} {:>9.3}",
            "rafsim: adaptive 4x4 AA (the sim's)", self.full.median, self.full.p90
        )?;
        writeln!(
            f,
            "  ratio full / baseline          {:.2}x",
            self.full.median / self.single.median
        )?;
        write!(
            f,
            "  ratio full / 1 ms target       {:.2}x",
            self.full.median / 1.0
        )
    }
}

/// The parity set scored for each available backend, as a markdown table (and the raw scores).
pub fn vision_report(
    level: &LoadedLevel,
    per_condition: usize,
) -> Result<String, crate::vision::VisionError> {
    use super::parity::{common_corner_rms, conditions, frames, score};
    use crate::vision::Backend;
    let set = frames(level, per_condition);
    #[cfg_attr(not(feature = "opencv"), allow(unused_mut))]
    let mut backends = vec![Backend::Rust];
    #[cfg(feature = "opencv")]
    {
        // One core for both: OpenCV would otherwise spread detectMarkers over every core.
        crate::vision::opencv_backend::single_thread()?;
        backends.push(Backend::Opencv);
    }
    let mut out = format!(
        "parity set: {} frames ({} conditions x {per_condition}), {} fully visible markers\n\n",
        set.len(),
        conditions().len(),
        set.iter()
            .map(|f| f.truth.markers.iter().filter(|m| m.fully_visible).count())
            .sum::<usize>()
    );
    out += "| backend | recall | precision | wrong ids | corner RMS px | median tvec err mm | median rot err deg | detect+pose ms/frame |\n|---|---|---|---|---|---|---|---|\n";
    let mut scores = Vec::new();
    for b in backends {
        let s = score(level, &set, b)?;
        out += &format!(
            "| {b:?} | {:.2} % | {:.2} % | {} | {:.3} | {:.2} | {:.3} | {:.3} |\n",
            100.0 * s.recall(),
            100.0 * s.precision(),
            s.wrong.len(),
            s.corner_rms(),
            s.median_tvec_mm(),
            s.median_rot_deg(),
            1000.0 * s.seconds / set.len() as f64
        );
        if std::env::var_os("RAFSIM_DEBUG_WRONG").is_some() {
            for &(fi, id) in &s.wrong {
                eprintln!("{b:?} wrong: frame {fi} ({:?}) id {id}", set[fi].pose);
            }
        }
        scores.push(s);
    }
    if scores.len() == 2 {
        let (a, b, n) = common_corner_rms(&scores[0], &scores[1]);
        out += &format!(
            "\nOn the {n} markers both found: corner RMS Rust {a:.3} px, OpenCV {b:.3} px. Time ratio Rust / OpenCV: {:.2}x\n",
            scores[0].seconds / scores[1].seconds
        );
    }
    out += "\nPer condition (recall):\n\n| condition | frames | markers |";
    let names: Vec<String> = if scores.len() == 2 {
        vec!["Rust".into(), "OpenCV".into()]
    } else {
        vec!["Rust".into()]
    };
    for n in &names {
        out += &format!(" {n} |");
    }
    out += "\n|---|---|---|";
    for _ in &names {
        out += "---|";
    }
    out += "\n";
    for (ci, c) in conditions().iter().enumerate() {
        let frames_in: Vec<usize> = set
            .iter()
            .enumerate()
            .filter(|(_, f)| f.condition == ci)
            .map(|(i, _)| i)
            .collect();
        let truth: usize = frames_in
            .iter()
            .map(|&i| {
                set[i]
                    .truth
                    .markers
                    .iter()
                    .filter(|m| m.fully_visible)
                    .count()
            })
            .sum();
        out += &format!("| {} | {} | {} |", c.name, frames_in.len(), truth);
        for s in &scores {
            let found = s
                .matches
                .iter()
                .filter(|m| frames_in.contains(&m.frame))
                .filter(|m| {
                    set[m.frame]
                        .truth
                        .markers
                        .iter()
                        .any(|t| t.id == m.id && t.fully_visible)
                })
                .count();
            out += &format!(" {:.1} % |", 100.0 * found as f64 / truth.max(1) as f64);
        }
        out += "\n";
    }
    Ok(out)
}

/// `rafsim bench match`: the scenario's first attempt, driven as the scenario says, with every
/// localizer (truth, odometry, analytic EKF, ML approach 2, ML approach 2 fused) on, for `secs`
/// simulated seconds; beside it the same run with the camera off (baseline); phase by phase.
pub fn match_speed(
    prep: &crate::contest::scenario::Prepared,
    secs: f64,
    log: &dyn Fn(&str),
) -> Result<String, crate::ml::MlError> {
    use crate::contest::{attempt_setup, localizer_specs};
    let mut all = prep.clone();
    all.scenario.compare = crate::contest::scenario::LOCALIZERS
        .iter()
        .map(|s| s.to_string())
        .collect();
    let specs = localizer_specs(&all, log)?;
    let mut out = String::new();
    let threads = rayon::current_num_threads();
    out += &format!(
        "match {} ({}), {secs} s simulated, {threads} rayon threads\n",
        prep.scenario.name,
        prep.path.display()
    );
    out += "                                              wall s   sim s / wall s\n";
    let mut rows = Vec::new();
    for camera in [false, true] {
        let mut setup = attempt_setup(&all, &specs, 0, secs, None);
        if !camera {
            setup.config.camera_hz = 0;
            setup.vision = None;
            // The autopilot cannot drive on a localizer that gets no frames.
            setup.localizers = vec![crate::localization::LocalizerSpec::Truth];
            setup.controller = crate::control::ControllerSetup::Custom(std::sync::Arc::new(
                crate::game::autopilot::AutopilotSetup {
                    localizer: "truth".into(),
                    ..Default::default()
                },
            ));
        }
        let ticks = (secs * f64::from(setup.config.tick_hz)).round() as u64;
        let mut sim = crate::sim::Sim::new(&setup);
        sim.profile = Some(Default::default());
        let t0 = Instant::now();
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
    Ok(out)
}

/// Resident memory of this process (MiB), where the OS says (Linux).
fn rss_mib() -> Option<f64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: f64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096.0 / (1024.0 * 1024.0))
}

/// `rafsim bench soak`: the same match `runs` times in one app, restarted by a new setup each
/// time (the window's restart path), resident memory after each; every report must be the same.
pub fn soak(
    prep: &crate::contest::scenario::Prepared,
    runs: u32,
    log: &dyn Fn(&str),
) -> Result<String, crate::ml::MlError> {
    use crate::contest::{Options, attempt_setup, localizer_specs, run};
    let specs = localizer_specs(prep, log)?;
    let first = attempt_setup(prep, &specs, 0, prep.scenario.rules.time_limit, None);
    let mut app = crate::headless_app(first);
    let mut out = format!(
        "soak: {} ({} s per run), {runs} runs in one app\n  run   wall s   RSS MiB   report\n",
        prep.scenario.name, prep.scenario.rules.time_limit
    );
    let mut first_json: Option<String> = None;
    let mut rss = Vec::new();
    for k in 0..runs {
        let t = Instant::now();
        let o = run(
            &mut app,
            prep,
            &specs,
            &Options {
                speed: None,
                progress: &|_, _, _| {},
                trajectories: false,
                replay: None,
                log,
            },
        );
        let json = o.report.to_json();
        let same = first_json.get_or_insert_with(|| json.clone()) == &json;
        let m = rss_mib();
        rss.extend(m);
        out += &format!(
            "  {:>3} {:>8.2} {:>9} {}\n",
            k + 1,
            t.elapsed().as_secs_f64(),
            m.map_or("n/a".into(), |m| format!("{m:.1}")),
            if same { "same" } else { "DIFFERENT" }
        );
    }
    if let (Some(a), Some(b)) = (rss.get(1), rss.last()) {
        out += &format!("  RSS from run 2 to run {runs}: {:+.1} MiB\n", b - a);
    }
    Ok(out)
}
