//! Benchmarks shared by `rafsim bench` and `cargo bench`: each prints its measurement beside a
//! baseline measured in the same run on the same inputs, and the ratio. Never a timed test.

use std::sync::Arc;
use std::time::Instant;

use crate::camera::render::{Frame, Rasteriser, ReferenceRenderer, RenderOptions, Renderer};
use crate::camera::scene::PartBox;
use crate::level::LoadedLevel;
use crate::math::Pose2;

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

/// The views a benchmark renders: robot poses, each with the parts where they stood.
#[derive(Debug, Clone)]
pub struct PoseSet {
    pub name: String,
    pub views: Vec<(Pose2, Vec<PartBox>)>,
}

impl PoseSet {
    /// `count` poses spread over the field where the robot stands clear of every solid, the
    /// parts at rest in the incoming warehouse.
    pub fn field(level: &LoadedLevel, count: usize) -> Self {
        let parts = crate::field::parts_at_rest(level);
        Self {
            name: "field poses".into(),
            views: super::parity::field_poses(level, count)
                .into_iter()
                .map(|p| (p, parts.clone()))
                .collect(),
        }
    }

    /// Every `every`-th frame the camera takes in the scenario's first attempt, driven as the
    /// scenario says (the autopilot on its localizer), until the attempt ends: close to walls,
    /// dividers and parts, the parts where the physics had them.
    pub fn match_frames(
        prep: &crate::competition::scenario::Prepared,
        every: usize,
        models: &crate::model_store::ModelStore,
        log: &dyn Fn(&str),
    ) -> Result<Self, crate::ml::MlError> {
        let mut views = Vec::new();
        each_match_frame(prep, every, models, log, |_, pose, parts| {
            views.push((pose, parts))
        })?;
        Ok(Self {
            name: format!("match frames ({}, every {every})", prep.scenario.name),
            views,
        })
    }
}

/// Calls `visit` with every `every`-th frame the camera takes in the scenario's first attempt
/// (as the sim rendered it), the robot's pose and the parts where the physics had them.
pub fn each_match_frame(
    prep: &crate::competition::scenario::Prepared,
    every: usize,
    models: &crate::model_store::ModelStore,
    log: &dyn Fn(&str),
    mut visit: impl FnMut(&Frame, Pose2, Vec<PartBox>),
) -> Result<(), crate::ml::MlError> {
    let specs = crate::competition::localizer_specs(prep, || {
        models.default_ml2(&prep.level, log).map(Arc::new)
    })?;
    let setup =
        crate::competition::attempt_setup(prep, &specs, 0, prep.scenario.rules.time_limit, None);
    let mut sim = crate::sim::Sim::new(&setup);
    let mut taken = 0usize;
    while !sim.finished() {
        if let Some(f) = sim.step() {
            if taken.is_multiple_of(every.max(1)) {
                visit(
                    &f.frame,
                    f.robot_pose,
                    crate::field::part_boxes(&sim.physics),
                );
            }
            taken += 1;
        }
    }
    Ok(())
}

/// A 64-bit FNV-1a digest of frames' bytes: two builds render the same frames when their
/// digests agree.
pub fn digest<'a>(frames: impl IntoIterator<Item = &'a Frame>) -> u64 {
    crate::io::fnv1a(frames.into_iter().flat_map(|f| {
        f.width
            .to_le_bytes()
            .into_iter()
            .chain(f.height.to_le_bytes())
            .chain(f.pixels.iter().copied())
    }))
}

/// One pose set's timings.
#[derive(Debug, Clone)]
pub struct RenderSetReport {
    pub name: String,
    pub poses: usize,
    /// The ray caster ([`Renderer::ray_caster`]), adaptive 4 × 4 supersampling: what the
    /// simulator renders with a distorted camera.
    pub full: Stats,
    /// Baseline: the reference ray caster ([`ReferenceRenderer`]), the same frames.
    pub reference: Stats,
    /// Another baseline: the ray caster with one sample per pixel, no anti-aliasing.
    pub single: Stats,
    /// The ray caster on every rayon thread (the others are timed on one).
    pub threaded: Stats,
    pub threads: usize,
    /// Digest of the frames the ray caster made (see [`digest`]).
    pub digest: u64,
    /// Whether every frame equals the reference's, byte for byte.
    pub same_as_reference: bool,
    /// The analytic-coverage rasteriser ([`Rasteriser`]: what the simulator renders with a
    /// pinhole camera) on the same views, one thread, and how its frames differ from the ray
    /// caster's; `None` for a distorted camera.
    pub raster: Option<(Stats, FrameDiff)>,
    /// The rasteriser on every rayon thread (bands of rows), and whether its frames are the
    /// one-thread frames, byte for byte; with the digest of those.
    pub raster_threaded: Option<(Stats, bool, u64)>,
}

/// How two renderers' frames differ, pixel by pixel.
#[derive(Debug, Clone, Copy, Default)]
pub struct FrameDiff {
    pub pixels: u64,
    /// Pixels whose grey levels differ at all, and by more than 8.
    pub differ: u64,
    pub over_8: u64,
    pub sum_abs: u64,
    pub max_abs: u8,
    /// Frames the rasteriser left to the ray caster (boxes sunk into each other).
    pub refused: u64,
}

impl FrameDiff {
    pub fn add(&mut self, a: &Frame, b: &Frame) {
        for (&x, &y) in a.pixels.iter().zip(&b.pixels) {
            let d = x.abs_diff(y);
            self.pixels += 1;
            self.differ += u64::from(d > 0);
            self.over_8 += u64::from(d > 8);
            self.sum_abs += u64::from(d);
            self.max_abs = self.max_abs.max(d);
        }
    }

    pub fn mean_abs(&self) -> f64 {
        self.sum_abs as f64 / self.pixels.max(1) as f64
    }
}

#[derive(Debug, Clone)]
pub struct RenderReport {
    pub width: u32,
    pub height: u32,
    pub sets: Vec<RenderSetReport>,
}

/// Times the renderer over each pose set on one thread, beside the reference ray caster on the
/// same views, and then on every rayon thread.
pub fn render(level: &LoadedLevel, sets: &[PoseSet], repeats: usize) -> RenderReport {
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build();
    let mut report = match one {
        Ok(pool) => pool.install(|| render_timed(level, sets, repeats)),
        Err(_) => render_timed(level, sets, repeats),
    };
    let scene = crate::field::render_scene(level);
    let mut renderer = Renderer::ray_caster(&level.camera);
    let opts = RenderOptions::default();
    for (set, r) in sets.iter().zip(&mut report.sets) {
        let mut t = Vec::new();
        for (p, parts) in &set.views {
            for _ in 0..repeats.max(1) {
                let t0 = Instant::now();
                std::hint::black_box(renderer.render(&scene, parts, p, &opts));
                t.push(t0.elapsed().as_secs_f64() * 1e3);
            }
        }
        r.threaded = stats(t);
        r.threads = rayon::current_num_threads();
    }
    let mut raster = Rasteriser::new(&level.camera);
    for (set, r) in sets.iter().zip(&mut report.sets) {
        let (Some(raster), Some(&(_, _, one_digest))) =
            (raster.as_mut(), r.raster_threaded.as_ref())
        else {
            continue;
        };
        let (mut t, mut frames) = (Vec::new(), Vec::new());
        for (p, parts) in &set.views {
            for k in 0..repeats.max(1) {
                let t0 = Instant::now();
                let f = std::hint::black_box(raster.render(&scene, parts, p, &opts));
                t.push(t0.elapsed().as_secs_f64() * 1e3);
                if k == 0 {
                    frames.extend(f);
                }
            }
        }
        r.raster_threaded = Some((stats(t), digest(&frames) == one_digest, one_digest));
    }
    report
}

fn render_timed(level: &LoadedLevel, sets: &[PoseSet], repeats: usize) -> RenderReport {
    let scene = crate::field::render_scene(level);
    let mut renderer = Renderer::ray_caster(&level.camera);
    let mut reference = ReferenceRenderer::new(&level.camera);
    let mut raster = Rasteriser::new(&level.camera);
    let full_opts = RenderOptions::default();
    let single_opts = RenderOptions {
        antialias: false,
        ..RenderOptions::default()
    };
    let mut out = Vec::new();
    for set in sets {
        let (mut full, mut single, mut refr) = (Vec::new(), Vec::new(), Vec::new());
        let (mut rast, mut diff) = (Vec::new(), FrameDiff::default());
        let mut frames = Vec::with_capacity(set.views.len());
        let mut raster_frames = Vec::new();
        let mut same = true;
        // Warm-up: caches and page faults out of the way.
        if let Some((p, parts)) = set.views.first() {
            renderer.render(&scene, parts, p, &full_opts);
            reference.render(&scene, parts, p, &full_opts);
        }
        for (p, parts) in &set.views {
            // Interleaved, so all three see the same machine state.
            for k in 0..repeats.max(1) {
                let t = Instant::now();
                let f = std::hint::black_box(renderer.render(&scene, parts, p, &full_opts));
                full.push(t.elapsed().as_secs_f64() * 1e3);
                let t = Instant::now();
                let r = std::hint::black_box(reference.render(&scene, parts, p, &full_opts));
                refr.push(t.elapsed().as_secs_f64() * 1e3);
                let t = Instant::now();
                std::hint::black_box(renderer.render(&scene, parts, p, &single_opts));
                single.push(t.elapsed().as_secs_f64() * 1e3);
                if let Some(raster) = raster.as_mut() {
                    let t = Instant::now();
                    let g = std::hint::black_box(raster.render(&scene, parts, p, &full_opts));
                    rast.push(t.elapsed().as_secs_f64() * 1e3);
                    if k == 0 {
                        match g {
                            Some(g) => {
                                diff.add(&f, &g);
                                raster_frames.push(g);
                            }
                            None => diff.refused += 1,
                        }
                    }
                }
                if k == 0 {
                    same &= f == r;
                    frames.push(f);
                }
            }
        }
        out.push(RenderSetReport {
            name: set.name.clone(),
            poses: set.views.len(),
            full: stats(full),
            reference: stats(refr),
            single: stats(single),
            digest: digest(&frames),
            same_as_reference: same,
            raster: raster.is_some().then(|| (stats(rast), diff)),
            raster_threaded: raster.is_some().then(|| {
                let nan = Stats {
                    median: f64::NAN,
                    p90: f64::NAN,
                };
                (nan, true, digest(&raster_frames))
            }),
            threaded: Stats {
                median: f64::NAN,
                p90: f64::NAN,
            },
            threads: 1,
        });
    }
    RenderReport {
        width: level.camera.width,
        height: level.camera.height,
        sets: out,
    }
}

impl std::fmt::Display for RenderReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "render {}x{}, one thread (but the row that says threads)",
            self.width, self.height
        )?;
        for s in &self.sets {
            writeln!(f, "{} ({} views)", s.name, s.poses)?;
            writeln!(f, "  {:<44} {:>9} {:>9}", "", "median ms", "p90 ms")?;
            for (label, st) in [
                ("baseline: reference ray caster, 4x4 AA", &s.reference),
                ("rafsim: 1 sample/pixel, no AA", &s.single),
                ("rafsim: ray caster, adaptive 4x4 AA", &s.full),
            ] {
                writeln!(f, "  {label:<44} {:>9.3} {:>9.3}", st.median, st.p90)?;
            }
            let label = format!("rafsim: the ray caster on {} threads", s.threads);
            writeln!(
                f,
                "  {label:<44} {:>9.3} {:>9.3}",
                s.threaded.median, s.threaded.p90
            )?;
            writeln!(
                f,
                "  ratio ray caster / reference   {:.3}x   frames {} the reference's (digest {:016x})",
                s.full.median / s.reference.median,
                if s.same_as_reference {
                    "identical to"
                } else {
                    "DIFFER from"
                },
                s.digest
            )?;
            if let Some((st, d)) = &s.raster {
                writeln!(
                    f,
                    "  {:<44} {:>9.3} {:>9.3}",
                    "rafsim: analytic coverage (the sim's)", st.median, st.p90
                )?;
                writeln!(
                    f,
                    "  ratio analytic / ray caster  {:.3}x   against the ray caster's frames: mean |diff| {:.4} grey levels, max {}, {:.3} % of pixels differ ({:.4} % by more than 8); {} views left to the ray caster",
                    st.median / s.full.median,
                    d.mean_abs(),
                    d.max_abs,
                    100.0 * d.differ as f64 / d.pixels.max(1) as f64,
                    100.0 * d.over_8 as f64 / d.pixels.max(1) as f64,
                    d.refused,
                )?;
            }
            if let Some((st, same, dg)) = &s.raster_threaded {
                let label = format!("rafsim: analytic coverage on {} threads", s.threads);
                writeln!(f, "  {label:<44} {:>9.3} {:>9.3}", st.median, st.p90)?;
                writeln!(
                    f,
                    "  frames {} the one-thread frames (digest {dg:016x})",
                    if *same { "identical to" } else { "DIFFER from" },
                )?;
            }
        }
        Ok(())
    }
}

/// The frames a match takes (every `every`-th of the scenario's first attempt, as the sim
/// rendered them) with their truth, for `bench vision`.
pub fn match_parity_frames(
    prep: &crate::competition::scenario::Prepared,
    every: usize,
    models: &crate::model_store::ModelStore,
    log: &dyn Fn(&str),
) -> Result<Vec<super::parity::ParityFrame>, crate::ml::MlError> {
    let level = &prep.level;
    let scene = crate::field::render_scene(level);
    let mut out = Vec::new();
    each_match_frame(prep, every, models, log, |frame, pose, parts| {
        out.push(super::parity::ParityFrame {
            condition: None,
            camera: level.camera.clone(),
            pose,
            image: crate::vision::frame_image(frame),
            truth: crate::camera::truth::truth(&scene, &parts, &level.camera, &pose),
        })
    })?;
    Ok(out)
}

/// `rafsim bench vision`: every backend built in on the parity set of `level` and, when
/// given, on the frames a match took (`matches`: their level, the frames, what they are).
pub fn vision_report(
    level: &LoadedLevel,
    per_condition: usize,
    matches: Option<(&LoadedLevel, &[super::parity::ParityFrame], &str)>,
) -> Result<String, crate::vision::VisionError> {
    use super::parity::{conditions, frames};
    use crate::vision::Backend;
    let set = frames(level, per_condition);
    #[cfg_attr(not(feature = "opencv"), allow(unused_mut))]
    let mut backends = vec![Backend::Rust];
    #[cfg(feature = "opencv")]
    {
        // One core for both: OpenCV would otherwise spread detectMarkers over every core.
        crate::vision::opencv_backend::single_thread()?;
        backends.extend([Backend::Opencv, Backend::OpencvSubpix]);
    }
    let mut out = format!(
        "parity set: {} frames ({} conditions x {per_condition}), {} fully visible markers\n\n",
        set.len(),
        conditions().len(),
        fully_visible(&set)
    );
    let (table, scores) = score_table(level, &set, &backends)?;
    out += &table;
    out += "\nPer condition (recall):\n\n| condition | frames | markers |";
    let names: Vec<&str> = backends.iter().map(|b| b.label()).collect();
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
            .filter(|(_, f)| f.condition == Some(ci))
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
    if let Some((level, frames, what)) = matches {
        out += &format!(
            "\n{what}: {} frames, {} fully visible markers\n\n",
            frames.len(),
            fully_visible(frames)
        );
        out += &score_table(level, frames, &backends)?.0;
    }
    Ok(out)
}

fn fully_visible(set: &[super::parity::ParityFrame]) -> usize {
    set.iter()
        .map(|f| f.truth.markers.iter().filter(|m| m.fully_visible).count())
        .sum()
}

/// Timed passes over a set in `bench vision`, beside the scoring pass; the fastest is reported.
const TIMED_PASSES: usize = 3;

/// One row per backend on `set` (recall, precision, wrong ids, corner RMS, pose errors, time
/// per frame) and, with two backends, their corner RMS on the markers both found and their
/// time ratio; and the scores.
fn score_table(
    level: &LoadedLevel,
    set: &[super::parity::ParityFrame],
    backends: &[crate::vision::Backend],
) -> Result<(String, Vec<super::parity::Score>), crate::vision::VisionError> {
    use super::parity::{common_corner_rms, fastest_pass, score};
    let mut out = String::from(
        "| backend | recall | precision | wrong ids | corner RMS px | median tvec err mm | median rot err deg | detect+pose ms/frame (fastest pass) | digest |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut scores = Vec::new();
    for &b in backends {
        let mut s = score(level, set, b)?;
        s.seconds = s.seconds.min(fastest_pass(level, set, b, TIMED_PASSES)?);
        out += &format!(
            "| {b:?} | {:.2} % | {:.2} % | {} | {:.3} | {:.2} | {:.3} | {:.3} | {:016x} |\n",
            100.0 * s.recall(),
            100.0 * s.precision(),
            s.wrong.len(),
            s.corner_rms(),
            s.median_tvec_mm(),
            s.median_rot_deg(),
            1000.0 * s.seconds / set.len().max(1) as f64,
            s.digest
        );
        if std::env::var_os("RAFSIM_DEBUG_WRONG").is_some() {
            for &(fi, id) in &s.wrong {
                eprintln!("{b:?} wrong: frame {fi} ({:?}) id {id}", set[fi].pose);
            }
        }
        scores.push(s);
    }
    out += "\n";
    for (b, s) in backends.iter().zip(&scores) {
        out += &format!(
            "Markers at least {} px across ({} fully visible): {b:?} found {:.2} %, median corner RMS {:.3} px\n",
            super::parity::LARGE_PX,
            s.large_markers,
            100.0 * s.large_recall(),
            s.large_median_corner(),
        );
    }
    if scores.len() >= 2 {
        let (a, b, n) = common_corner_rms(&scores[0], &scores[1]);
        out += &format!(
            "\nOn the {n} markers both found: corner RMS Rust {a:.3} px, OpenCV {b:.3} px. Time ratio Rust / OpenCV: {:.2}x\n",
            scores[0].seconds / scores[1].seconds
        );
    }
    Ok((out, scores))
}

/// `rafsim bench match`: [`crate::competition::speed::match_speed`] with the default ML model
/// from the store.
pub fn match_speed(
    prep: &crate::competition::scenario::Prepared,
    secs: f64,
    models: &crate::model_store::ModelStore,
    log: &dyn Fn(&str),
) -> Result<String, crate::ml::MlError> {
    use crate::competition::speed;
    let all = speed::every_localizer(prep);
    let specs = crate::competition::localizer_specs(&all, || {
        models.default_ml2(&all.level, log).map(Arc::new)
    })?;
    Ok(speed::match_speed(&all, &specs, secs))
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
    prep: &crate::competition::scenario::Prepared,
    runs: u32,
    models: &crate::model_store::ModelStore,
    log: &dyn Fn(&str),
) -> Result<String, crate::ml::MlError> {
    use crate::competition::{Options, attempt_setup, localizer_specs, play_in};
    let specs = localizer_specs(prep, || models.default_ml2(&prep.level, log).map(Arc::new))?;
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
        let o = play_in(&mut app, prep, &specs, &Options::default());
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

/// `rafsim bench bridge`: the scenario's first attempt, `secs` simulated, driven by the same
/// command each period from an in-process controller and from a program over `--bridge stdio`
/// (this executable's `bench bridge-peer`, which answers at once), alternated `rounds` times,
/// the best of each; camera off (the bridge alone), then camera on with every frame sent.
pub fn bridge_speed(
    prep: &crate::competition::scenario::Prepared,
    secs: f64,
    rounds: u32,
) -> Result<String, String> {
    use crate::bridge::{BridgeOptions, BridgeSetup, LinkSpec, SameCommand};
    use crate::control::ControllerSetup;
    let exe = std::env::current_exe().map_err(|e| format!("this executable: {e}"))?;
    let mut all = prep.clone();
    all.localizers = vec![crate::localization::LocalizerId::Truth];
    let specs = [crate::localization::LocalizerSpec::Truth];
    let mut out = format!(
        "bridge: {} ({}), {secs} s simulated a run, best of {rounds}\n",
        prep.scenario.name,
        prep.path.display()
    );
    out += "                                   wall s   periods   ms per period\n";
    for frames in [false, true] {
        let run = |controller: ControllerSetup| -> Result<(f64, u64, u64), String> {
            let mut setup = crate::competition::attempt_setup(&all, &specs, 0, secs, None);
            if !frames {
                setup.config.camera_hz = 0;
                setup.vision = None;
            }
            setup.controller = controller;
            let ticks = (secs * f64::from(setup.config.tick_hz)).round() as u64;
            let mut sim = crate::sim::Sim::new(&setup);
            let t0 = Instant::now();
            for _ in 0..ticks {
                sim.step();
                if let Some(f) = sim.driver.controller.failure() {
                    return Err(format!("the bridge failed: {f}"));
                }
            }
            let wall = t0.elapsed().as_secs_f64();
            let periods = sim.driver.controller.program().map_or(ticks, |p| p.periods);
            Ok((wall, periods, sim.camera_frames()))
        };
        let mut args = vec![
            exe.display().to_string(),
            "bench".into(),
            "bridge-peer".into(),
        ];
        if frames {
            args.push("--frames".into());
        }
        let options = BridgeOptions::new(LinkSpec::Stdio(args));
        let (mut inproc, mut bridged) = ((f64::MAX, 0, 0), (f64::MAX, 0, 0));
        for _ in 0..rounds {
            let a = run(ControllerSetup::Custom(Arc::new(SameCommand)))?;
            let b = run(ControllerSetup::Custom(Arc::new(BridgeSetup::new(
                options.clone(),
            ))))?;
            if a.0 < inproc.0 {
                inproc = a;
            }
            if b.0 < bridged.0 {
                bridged = b;
            }
        }
        let what = if frames {
            format!("camera {} Hz, every frame sent", prep.scenario.camera_hz)
        } else {
            "camera off".into()
        };
        let periods = bridged.1.max(1) as f64;
        out += &format!(
            "  {what}:\n    in-process controller      {:>8.3}\n    bridge (stdio, rafsim peer) {:>7.3} {:>9}\n    bridge overhead per period {:>23.3}  (target {} ms){}\n",
            inproc.0,
            bridged.0,
            bridged.1,
            1000.0 * (bridged.0 - inproc.0) / periods,
            if frames { "1" } else { "0.2" },
            if frames {
                format!(", {} frames", bridged.2)
            } else {
                String::new()
            }
        );
    }
    // What base64 adds over a raw block: the encoding, and a third more bytes down the pipe.
    let frame = vec![128u8; 640 * 480];
    let t = Instant::now();
    let mut len = 0;
    for _ in 0..200 {
        use base64::Engine;
        len += base64::engine::general_purpose::STANDARD
            .encode(&frame)
            .len();
    }
    out += &format!(
        "  base64 of a 640 x 480 frame: {:.3} ms to encode, {} bytes for {} (a raw block's)\n",
        1000.0 * t.elapsed().as_secs_f64() / 200.0,
        len / 200,
        frame.len()
    );
    Ok(out)
}
