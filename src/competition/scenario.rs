//! Scenario files (`levels/scenarios/*.ron`): a match as data — the level, the round and its
//! parts, the seed, which localizer drives the autopilot and which run beside it, odometry and
//! camera noise, the camera, the rules, how many attempts in the slot, and what must hold.
//! Parsed with `deny_unknown_fields`; every value checked, each problem located at its field
//! (`file:line:column`), like levels.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::camera::CameraConfig;
use crate::competition::rules::{self, Rules};
use crate::io::FileError;
use crate::io::locate::field_and_elements;
use crate::level::{LoadedLevel, PartKind};
use crate::localization::LocalizerId;
use crate::robot::OdometryNoise;

/// The localizers a scenario may name (ML approach 1 has no default model), in the order
/// reports list them.
pub const LOCALIZERS: [LocalizerId; 5] = [
    LocalizerId::Truth,
    LocalizerId::Odometry,
    LocalizerId::AnalyticEkf,
    LocalizerId::Ml2,
    LocalizerId::Ml2Ekf,
];

/// `name` if a scenario may name it, else the message that says which it may.
pub fn scenario_localizer(name: &str) -> Result<LocalizerId, String> {
    match name.parse::<LocalizerId>() {
        Ok(l) if LOCALIZERS.contains(&l) => Ok(l),
        _ => Err(format!(
            "unknown localizer `{name}` (known: {})",
            LOCALIZERS.map(LocalizerId::name).join(", ")
        )),
    }
}

/// A scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    /// The level file, relative to the scenario file.
    pub level: String,
    /// 1, 2 or 3.
    #[serde(default = "default_round")]
    pub round: u8,
    /// The parts' types (at most one per incoming slot); the round's usual mix when absent.
    #[serde(default)]
    pub parts: Option<Vec<PartKind>>,
    #[serde(default)]
    pub seed: u64,
    /// The localizer whose estimate the autopilot steers on.
    pub driver: String,
    /// Localizers run beside it and reported (the driver is always among them).
    #[serde(default)]
    pub compare: Vec<String>,
    /// The robot's odometry noise, instead of its preset's.
    #[serde(default)]
    pub odometry: Option<OdometryNoise>,
    /// A camera preset name or a camera file (RON or OpenCV YAML, relative to the scenario),
    /// instead of the level's camera.
    #[serde(default)]
    pub camera: Option<String>,
    /// Camera frames per second.
    #[serde(default = "default_camera_hz")]
    pub camera_hz: u32,
    #[serde(default)]
    pub camera_noise: CameraNoise,
    #[serde(default)]
    pub rules: Rules,
    /// Attempts in the slot (the best counts).
    #[serde(default = "default_attempts")]
    pub attempts: u32,
    #[serde(default)]
    pub autopilot: Tuning,
    /// The control period (s) of a program driving over the robot bridge (`--bridge`): a
    /// `sense` and a command each period. The real robot's 40 ms when absent;
    /// `--control-period` overrides it.
    #[serde(default)]
    pub control_period: Option<f64>,
    #[serde(default)]
    pub expect: Expect,
}

fn default_round() -> u8 {
    1
}
fn default_camera_hz() -> u32 {
    30
}
fn default_attempts() -> u32 {
    1
}

/// The camera's picture quality (see `RenderOptions`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraNoise {
    pub gain: f32,
    pub blur_sigma: f32,
    /// Gaussian pixel noise (grey levels), seeded from the run's seed.
    pub noise_sigma: f32,
}

impl Default for CameraNoise {
    fn default() -> Self {
        Self {
            gain: 1.0,
            blur_sigma: 0.0,
            noise_sigma: 0.0,
        }
    }
}

/// How the autopilot drives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Tuning {
    /// Cruise speed (m/s).
    pub cruise: f64,
    /// Docking speed (m/s).
    pub dock_speed: f64,
}

impl Default for Tuning {
    fn default() -> Self {
        let d = crate::competition::autopilot::AutopilotSetup::default();
        Self {
            cruise: d.cruise,
            dock_speed: d.dock_speed,
        }
    }
}

/// What must hold for the scenario to pass (of the best attempt).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Expect {
    pub min_score: Option<u32>,
    /// Seconds, penalties included.
    pub max_run_time: Option<f64>,
    /// Per localizer: the largest mean position error (m) over the attempt.
    pub max_mean_position_error: BTreeMap<String, f64>,
}

/// Changes from the command line.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Overrides {
    pub seed: Option<u64>,
    pub round: Option<u8>,
    pub localizer: Option<String>,
    pub time_limit: Option<f64>,
    /// A camera preset instead of the scenario's camera (the window's settings).
    #[serde(default)]
    pub camera: Option<String>,
    /// Gaussian pixel noise (grey levels) instead of the scenario's.
    #[serde(default)]
    pub noise_sigma: Option<f32>,
    /// The robot's odometry noise instead of the scenario's.
    #[serde(default)]
    pub odometry: Option<OdometryNoise>,
    /// The detector (the pure-Rust one unless given; OpenCV's where built).
    #[serde(default)]
    pub detector: Option<crate::vision::Backend>,
}

/// A scenario ready to run: overrides applied, its level (with the scenario's camera and
/// odometry) loaded.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub scenario: Scenario,
    pub path: PathBuf,
    /// The scenario file's text (a record keeps it).
    pub text: String,
    pub overrides: Overrides,
    pub level: Arc<LoadedLevel>,
    /// The parts' types, in the order the referee lays them out before the draw.
    pub mix: Vec<PartKind>,
    /// The localizer the autopilot steers on (the scenario's `driver`, checked).
    pub driver: LocalizerId,
    /// Every localizer of the run, the driver and those compared, each once, in the order of
    /// [`LOCALIZERS`] (so the report's order does not depend on how the file lists them).
    pub localizers: Vec<LocalizerId>,
}

impl Prepared {
    /// The autopilot this scenario asks for: steering on its driver, with its tuning.
    pub fn autopilot_setup(&self) -> crate::competition::autopilot::AutopilotSetup {
        crate::competition::autopilot::AutopilotSetup {
            localizer: self.driver,
            cruise: self.scenario.autopilot.cruise,
            dock_speed: self.scenario.autopilot.dock_speed,
            ..Default::default()
        }
    }
}

impl Scenario {
    /// Every localizer of the run ([`Prepared::localizers`]), or the first unknown name's field
    /// and message.
    fn localizers(&self) -> Result<Vec<LocalizerId>, (&'static str, String)> {
        let mut out = std::iter::once(("driver", &self.driver))
            .chain(self.compare.iter().map(|n| ("compare", n)))
            .map(|(field, n)| scenario_localizer(n).map_err(|e| (field, e)))
            .collect::<Result<Vec<_>, _>>()?;
        out.sort();
        out.dedup();
        Ok(out)
    }

    /// The first problem with the values, with the field it is in.
    fn check(&self) -> Result<(), (&'static str, String)> {
        if rules::round_mix(self.round).is_none() {
            return Err((
                "round",
                format!("round must be 1, 2 or 3, got {}", self.round),
            ));
        }
        if let Some(parts) = &self.parts
            && (parts.is_empty() || parts.len() > 4)
        {
            return Err((
                "parts",
                format!("parts: 1 to 4 (one per incoming slot), got {}", parts.len()),
            ));
        }
        let localizers = self.localizers()?;
        if let Some(o) = &self.odometry {
            let probe = crate::robot::RobotConfig {
                odometry: o.clone(),
                ..Default::default()
            };
            if !(o.left_scale.is_finite()
                && o.right_scale.is_finite()
                && (0.5..=1.5).contains(&o.left_scale)
                && (0.5..=1.5).contains(&o.right_scale))
            {
                return Err(("odometry", "wheel scales must be in [0.5, 1.5]".into()));
            }
            probe.validate().map_err(|e| ("odometry", e.0))?;
        }
        if let Some(p) = self.control_period
            && !(p.is_finite() && p > 0.0 && p <= 1.0)
        {
            return Err((
                "control_period",
                format!("control_period must be seconds in (0, 1], got {p}"),
            ));
        }
        if self.camera_hz > 120 {
            return Err(("camera_hz", "camera_hz must be at most 120".into()));
        }
        if self.camera_hz == 0 && localizers.iter().any(|l| l.uses_camera()) {
            return Err((
                "camera_hz",
                "the camera localizers need camera_hz above 0".into(),
            ));
        }
        let n = &self.camera_noise;
        for (v, hi, what) in [
            (n.gain, 4.0, "gain"),
            (n.blur_sigma, 5.0, "blur_sigma"),
            (n.noise_sigma, 50.0, "noise_sigma"),
        ] {
            if !(v.is_finite() && v >= 0.0 && v <= hi) {
                return Err((
                    "camera_noise",
                    format!("{what} must be in [0, {hi}], got {v}"),
                ));
            }
        }
        self.rules.validate().map_err(|e| ("rules", e.0))?;
        if !(1..=20).contains(&self.attempts) {
            return Err(("attempts", "attempts must be 1 to 20".into()));
        }
        let t = &self.autopilot;
        if !(t.cruise.is_finite() && t.cruise > 0.0 && t.cruise <= 2.0) {
            return Err(("autopilot", "cruise must be in (0, 2] m/s".into()));
        }
        if !(t.dock_speed.is_finite() && t.dock_speed > 0.0 && t.dock_speed <= t.cruise) {
            return Err(("autopilot", "dock_speed must be in (0, cruise]".into()));
        }
        if let Some(t) = self.expect.max_run_time
            && !(t.is_finite() && t > 0.0)
        {
            return Err(("expect", "max_run_time must be positive".into()));
        }
        for (name, e) in &self.expect.max_mean_position_error {
            if !localizers.iter().any(|l| l.name() == name) {
                return Err((
                    "expect",
                    format!("max_mean_position_error names `{name}`, which does not run"),
                ));
            }
            if !(e.is_finite() && *e > 0.0) {
                return Err((
                    "expect",
                    format!("max_mean_position_error of {name} must be positive"),
                ));
            }
        }
        Ok(())
    }
}

/// Reads, checks and prepares a scenario file.
pub fn load(path: &Path, overrides: &Overrides) -> Result<Prepared, FileError> {
    let text = crate::io::files::read_to_string(path).map_err(|e| FileError::io(path, &e))?;
    prepare(&text, path, overrides)
}

/// [`load`] on text already read (`path` names it and anchors the level's path).
pub fn prepare(text: &str, path: &Path, overrides: &Overrides) -> Result<Prepared, FileError> {
    let mut s: Scenario = ron::from_str(text).map_err(|e| FileError::parse(path, &e))?;
    let at = |field: &str| field_and_elements(text, field).map_or((1, 1), |(p, _)| p);
    s.check()
        .map_err(|(field, m)| FileError::invalid(path, at(field).0, at(field).1, m))?;
    apply_overrides(&mut s, overrides)?;
    s.check().map_err(|(_, m)| command_line(m))?;
    let localizers = s.localizers().map_err(|(_, m)| command_line(m))?;
    let driver = scenario_localizer(&s.driver).map_err(command_line)?;
    let level = scenario_level(&s, text, path)?;
    let mix = s
        .parts
        .clone()
        .or_else(|| rules::round_mix(s.round))
        .unwrap_or_default();
    Ok(Prepared {
        scenario: s,
        path: path.to_path_buf(),
        text: text.to_string(),
        overrides: overrides.clone(),
        level: Arc::new(level),
        mix,
        driver,
        localizers,
    })
}

/// A problem with the command line's overrides, as `FileError` says it.
fn command_line(message: String) -> FileError {
    FileError {
        path: "command line".into(),
        problems: vec![crate::io::Located {
            line: 1,
            col: 1,
            message,
        }],
    }
}

/// The command line's overrides applied to `s`, each checked as the command line's.
fn apply_overrides(s: &mut Scenario, overrides: &Overrides) -> Result<(), FileError> {
    if let Some(seed) = overrides.seed {
        s.seed = seed;
    }
    if let Some(r) = overrides.round {
        if rules::round_mix(r).is_none() {
            return Err(command_line(format!("--round must be 1, 2 or 3, got {r}")));
        }
        if r != s.round {
            s.parts = None; // the round's own mix
        }
        s.round = r;
    }
    if let Some(l) = &overrides.localizer {
        if scenario_localizer(l).is_err() {
            return Err(command_line(format!(
                "--localizer: unknown `{l}` (known: {})",
                LOCALIZERS.map(LocalizerId::name).join(", ")
            )));
        }
        // The scenario's own driver keeps running beside the new one.
        let old = std::mem::replace(&mut s.driver, l.clone());
        if !s.compare.contains(&old) {
            s.compare.push(old);
        }
    }
    if let Some(t) = overrides.time_limit {
        if !(t.is_finite() && t > 0.0 && t <= 3600.0) {
            return Err(command_line(format!(
                "--time-limit must be in (0, 3600] s, got {t}"
            )));
        }
        s.rules.time_limit = t;
    }
    if let Some(cam) = &overrides.camera {
        if CameraConfig::preset(cam).is_none() {
            return Err(command_line(format!(
                "camera: unknown preset `{cam}` (known: {})",
                CameraConfig::PRESETS.join(", ")
            )));
        }
        s.camera = Some(cam.clone());
    }
    if let Some(sigma) = overrides.noise_sigma {
        s.camera_noise.noise_sigma = sigma;
    }
    if let Some(o) = &overrides.odometry {
        s.odometry = Some(o.clone());
    }
    if overrides.detector.is_some_and(|d| d.is_opencv()) && !cfg!(feature = "opencv") {
        return Err(command_line(
            "detector: OpenCV is not built in (build with --features opencv)".into(),
        ));
    }
    Ok(())
}

/// The level the scenario plays on (its path relative to the scenario's folder), with the
/// scenario's camera and odometry; a problem in it is said at the scenario's field that led there.
fn scenario_level(s: &Scenario, text: &str, path: &Path) -> Result<LoadedLevel, FileError> {
    let at = |field: &str| field_and_elements(text, field).map_or((1, 1), |(p, _)| p);
    let base = path.parent().unwrap_or(Path::new("."));
    let level_path = base.join(&s.level);
    let mut level = crate::level::load(&level_path).map_err(|mut e| {
        // Say which scenario field led there.
        let (l, c) = at("level");
        e.problems.insert(
            0,
            crate::io::Located {
                line: l,
                col: c,
                message: format!("in the level {}:", level_path.display()),
            },
        );
        e.path = path.display().to_string();
        e
    })?;
    if let Some(cam) = &s.camera {
        level.camera = match CameraConfig::preset(cam) {
            Some(c) => c,
            None => crate::camera::config_io::load(&base.join(cam)).map_err(|e| {
                let (l, c) = at("camera");
                FileError::invalid(path, l, c, format!("camera: {e}"))
            })?,
        };
        level.camera.validate().map_err(|e| {
            let (l, c) = at("camera");
            FileError::invalid(path, l, c, format!("camera: {e}"))
        })?;
    }
    if let Some(o) = &s.odometry {
        level.robot.odometry = o.clone();
    }
    Ok(level)
}
