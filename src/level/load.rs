//! Reading a level: RON parse (syntax and unknown-field errors come located from `ron`), then the
//! semantic checks, each located at the element it is about.

use crate::io::Invalid;
use crate::math::det::DetMath;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::DVec3;

use super::{ConfigRef, Level};
use crate::aruco::Dictionary;
use crate::camera::CameraConfig;
use crate::io::locate::{Pos, field_and_elements};
use crate::io::{FileError as LevelError, Located};
use crate::math::rotation_fixed_zyx;
use crate::robot::RobotConfig;

/// A validated level with its robot and camera resolved.
#[derive(Debug, Clone)]
pub struct LoadedLevel {
    pub level: Level,
    pub robot: RobotConfig,
    pub camera: CameraConfig,
    pub dictionary: &'static Dictionary,
    pub path: PathBuf,
}

impl LoadedLevel {
    /// Whether the robot's body rectangle at `pose` lies wholly inside `area`.
    pub fn robot_in_area(&self, pose: &crate::math::Pose2, area: &super::Area) -> bool {
        let r = &self.robot;
        let (hl, hw) = (r.body[0] / 2.0, r.body[1] / 2.0);
        [(hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw)]
            .map(|(x, y)| pose.transform_point(glam::DVec2::new(x + r.body_offset, y)))
            .iter()
            .all(|c| area.contains(c.x, c.y))
    }

    /// A stable hash of the marker set (ids, poses, sizes), for models trained on this field.
    pub fn marker_set_hash(&self) -> u64 {
        let mut text = String::new();
        let mut floor: Vec<_> = self.level.floor_markers.iter().collect();
        floor.sort_by_key(|m| m.id);
        for m in floor {
            text += &format!(
                "f{}:{:.4},{:.4},{:.4},{:.3};",
                m.id, m.centre.0, m.centre.1, m.size, m.rot_deg
            );
        }
        let mut wall: Vec<_> = self.level.wall_markers.iter().collect();
        wall.sort_by_key(|m| m.id);
        for m in wall {
            text += &format!(
                "w{}:{:.4},{:.4},{:.4},{:.3},{:.3},{:.3},{:.4};",
                m.id,
                m.centre.0,
                m.centre.1,
                m.centre.2,
                m.rot_deg.0,
                m.rot_deg.1,
                m.rot_deg.2,
                m.size
            );
        }
        crate::io::fnv1a(text.bytes())
    }
}

/// Loads and validates a level file.
pub fn load(path: &Path) -> Result<LoadedLevel, LevelError> {
    let text = crate::io::files::read_to_string(path).map_err(|e| LevelError::io(path, &e))?;
    load_str(&text, path)
}

/// Parses and validates level text; `path` names it in errors and anchors relative references.
pub fn load_str(text: &str, path: &Path) -> Result<LoadedLevel, LevelError> {
    let level: Level = ron::from_str(text).map_err(|e| LevelError::parse(path, &e))?;
    let mut v = Validator {
        text,
        problems: Vec::new(),
    };
    let dictionary = v.check(&level);
    let base = path.parent().unwrap_or(Path::new("."));
    let robot = v.resolve("robot", &level.robot, base, RobotConfig::preset, |p| {
        let t = crate::io::files::read_to_string(p)
            .map_err(|e| Invalid(format!("cannot read {}: {e}", p.display())))?;
        ron::from_str::<RobotConfig>(&t).map_err(|e| {
            Invalid(format!(
                "{}:{}:{}: {}",
                p.display(),
                e.span.start.line,
                e.span.start.col,
                e.code
            ))
        })
    });
    let robot = robot.and_then(|r| v.validated("robot", r, RobotConfig::validate));
    let camera = v.resolve("camera", &level.camera, base, CameraConfig::preset, |p| {
        crate::camera::config_io::load(p).map_err(|e| Invalid(e.to_string()))
    });
    let camera = camera.and_then(|c| v.validated("camera", c, CameraConfig::validate));
    if v.problems.is_empty()
        && let (Some(dictionary), Some(robot), Some(camera)) = (dictionary, robot, camera)
    {
        return Ok(LoadedLevel {
            level,
            robot,
            camera,
            dictionary,
            path: path.to_path_buf(),
        });
    }
    v.problems.sort_by_key(|p| (p.line, p.col));
    Err(LevelError {
        path: path.display().to_string(),
        problems: v.problems,
    })
}

/// Largest floor side (m): a hall, not a city. Bounds every grid over the floor.
pub const MAX_FLOOR: f64 = 20.0;
/// Most markers of each kind, and solids, a level may have (the official field: 33, 16, 26).
pub const MAX_ITEMS: usize = 2000;
/// Most slots and parts (the official field: 16 and 4).
pub const MAX_SLOTS: usize = 256;

struct Validator<'a> {
    text: &'a str,
    problems: Vec<Located>,
}

impl Validator<'_> {
    fn at(&mut self, pos: Pos, message: String) {
        self.problems.push(Located {
            line: pos.0,
            col: pos.1,
            message,
        });
    }

    /// Where `field` is, and where its i-th element is (falls back to the field, then 1:1).
    fn places(&self, field: &str) -> (Pos, Vec<Pos>) {
        field_and_elements(self.text, field).unwrap_or(((1, 1), Vec::new()))
    }

    fn resolve<T: Clone>(
        &mut self,
        field: &str,
        r: &ConfigRef<T>,
        base: &Path,
        preset: impl Fn(&str) -> Option<T>,
        from_file: impl Fn(&Path) -> Result<T, Invalid>,
    ) -> Option<T> {
        let at = self.places(field).0;
        match r {
            ConfigRef::Default => preset(default_preset(field)),
            ConfigRef::Inline(t) => Some(t.clone()),
            ConfigRef::Preset(name) => {
                let found = preset(name);
                if found.is_none() {
                    let known = if field == "robot" {
                        RobotConfig::PRESETS
                    } else {
                        CameraConfig::PRESETS
                    };
                    self.at(
                        at,
                        format!(
                            "unknown {field} preset `{name}` (known: {})",
                            known.join(", ")
                        ),
                    );
                }
                found
            }
            ConfigRef::File(rel) => match from_file(&base.join(rel)) {
                Ok(t) => Some(t),
                Err(e) => {
                    self.at(at, format!("{field} file: {e}"));
                    None
                }
            },
        }
    }

    fn validated<T>(
        &mut self,
        field: &str,
        t: T,
        check: impl Fn(&T) -> Result<(), Invalid>,
    ) -> Option<T> {
        match check(&t) {
            Ok(()) => Some(t),
            Err(e) => {
                let at = self.places(field).0;
                self.at(at, e.0);
                None
            }
        }
    }

    /// Every rule group in turn; each records its problems where they are. The dictionary the
    /// level names, if it is known.
    fn check(&mut self, level: &Level) -> Option<&'static Dictionary> {
        let dict = self.check_dictionary(level);
        self.check_sizes(level);
        // Solids first: markers and slots are checked against them.
        self.check_solids(level);
        self.check_markers(level, dict);
        self.check_slots_and_parts(level);
        self.check_start(level);
        dict
    }

    /// The dictionary is one we know.
    fn check_dictionary(&mut self, level: &Level) -> Option<&'static Dictionary> {
        let dict = Dictionary::by_name(&level.dictionary);
        if dict.is_none() {
            let at = self.places("dictionary").0;
            self.at(
                at,
                format!(
                    "unknown dictionary `{}` (known: {})",
                    level.dictionary,
                    Dictionary::NAMES.join(", ")
                ),
            );
        }
        dict
    }

    /// The floor's size and albedos, and how many of each list a level may hold.
    fn check_sizes(&mut self, level: &Level) {
        let (fw, fh) = level.floor.size;
        let floor_at = self.places("floor").0;
        if !(fw > 0.0 && fh > 0.0 && fw.is_finite() && fh.is_finite()) {
            self.at(
                floor_at,
                format!("floor size must be positive, got ({fw}, {fh})"),
            );
        } else if fw > MAX_FLOOR || fh > MAX_FLOOR {
            // Bounded work: the renderer's floor grid, the planner's and the datasets' grids
            // all grow with the floor.
            self.at(
                floor_at,
                format!("floor size must be at most {MAX_FLOOR} m a side, got ({fw}, {fh})"),
            );
        }
        for (field, n, max) in [
            ("floor_markers", level.floor_markers.len(), MAX_ITEMS),
            ("wall_markers", level.wall_markers.len(), MAX_ITEMS),
            ("solids", level.solids.len(), MAX_ITEMS),
            ("slots", level.slots.len(), MAX_SLOTS),
            ("parts", level.parts.len(), MAX_SLOTS),
        ] {
            if n > max {
                let at = self.places(field).0;
                self.at(at, format!("{field}: at most {max}, got {n}"));
            }
        }
        for (name, a) in [
            ("albedo", level.floor.albedo),
            ("surround_albedo", level.floor.surround_albedo),
        ] {
            if !(0.0..=1.0).contains(&a) {
                self.at(floor_at, format!("floor {name} must be in [0, 1], got {a}"));
            }
        }
    }

    /// Each solid a box above the floor, and no two overlapping.
    fn check_solids(&mut self, level: &Level) {
        let (solids_at, solid_pos) = self.places("solids");
        for (i, s) in level.solids.iter().enumerate() {
            let at = solid_pos.get(i).copied().unwrap_or(solids_at);
            let ok = s.min.0 < s.max.0 && s.min.1 < s.max.1 && s.min.2 < s.max.2;
            let finite = [s.min.0, s.min.1, s.min.2, s.max.0, s.max.1, s.max.2]
                .iter()
                .all(|v| v.is_finite());
            if !ok || !finite {
                self.at(
                    at,
                    format!("solid `{}`: min must be below max on every axis", s.name),
                );
            } else if s.min.2 < 0.0 {
                self.at(
                    at,
                    format!(
                        "solid `{}` reaches below the floor (min z = {})",
                        s.name, s.min.2
                    ),
                );
            }
            if !(0.0..=1.0).contains(&s.albedo) {
                self.at(at, format!("solid `{}`: albedo must be in [0, 1]", s.name));
            }
        }
        // Solids may touch, not overlap: two boxes in one another are a typo the physics would
        // push apart (or, repeated, a broad phase of quadratic size). Quadratic here, so only
        // within the count's limit (refused above otherwise).
        if level.solids.len() <= MAX_ITEMS {
            const SLACK: f64 = 1e-3;
            for (i, a) in level.solids.iter().enumerate() {
                for b in &level.solids[..i] {
                    let depth = [
                        a.max.0.min(b.max.0) - a.min.0.max(b.min.0),
                        a.max.1.min(b.max.1) - a.min.1.max(b.min.1),
                        a.max.2.min(b.max.2) - a.min.2.max(b.min.2),
                    ];
                    if depth.iter().all(|d| *d > SLACK) {
                        let at = solid_pos.get(i).copied().unwrap_or(solids_at);
                        self.at(
                            at,
                            format!(
                                "solid `{}` overlaps solid `{}` ({:.0} x {:.0} x {:.0} mm): \
                                 solids may touch, not overlap",
                                a.name,
                                b.name,
                                depth[0] * 1e3,
                                depth[1] * 1e3,
                                depth[2] * 1e3
                            ),
                        );
                        break;
                    }
                }
            }
        }
    }

    /// Markers: ids unique and inside the dictionary, placed on the floor or on a face.
    fn check_markers(&mut self, level: &Level, dict: Option<&'static Dictionary>) {
        let (fw, fh) = level.floor.size;
        let (hw, hh) = (fw / 2.0, fh / 2.0);
        let mut seen: HashMap<u32, Pos> = HashMap::new();
        let mut check_id = |v: &mut Self, id: u32, size: f64, at: Pos| {
            if let Some(d) = dict
                && id as usize >= d.len()
            {
                v.at(
                    at,
                    format!(
                        "marker id {id} is outside {} (ids 0..={})",
                        d.name,
                        d.len() - 1
                    ),
                );
            }
            if let Some(first) = seen.get(&id) {
                v.at(
                    at,
                    format!("marker id {id} is used twice (first at line {})", first.0),
                );
            } else {
                seen.insert(id, at);
            }
            if !(size > 0.0 && size < 1.0) {
                v.at(
                    at,
                    format!("marker {id}: size must be in (0, 1) m, got {size}"),
                );
            }
        };
        let (fm_at, fm_pos) = self.places("floor_markers");
        for (i, m) in level.floor_markers.iter().enumerate() {
            let at = fm_pos.get(i).copied().unwrap_or(fm_at);
            check_id(self, m.id, m.size, at);
            let (x, y) = m.centre;
            // The rotated square's extent along x and y.
            let r = m.rot_deg.to_radians();
            let half = m.size / 2.0 * (r.det_cos().abs() + r.det_sin().abs());
            if !(x.is_finite() && y.is_finite())
                || x - half < -hw
                || x + half > hw
                || y - half < -hh
                || y + half > hh
            {
                self.at(
                    at,
                    format!(
                        "floor marker {} at ({x}, {y}) is off the {fw} × {fh} m floor",
                        m.id
                    ),
                );
            }
            if let Some(s) = level
                .solids
                .iter()
                .find(|s| s.overlaps_footprint((x - half, y - half), (x + half, y + half)))
            {
                self.at(
                    at,
                    format!("floor marker {} lies under solid `{}`", m.id, s.name),
                );
            }
        }
        let (wm_at, wm_pos) = self.places("wall_markers");
        for (i, m) in level.wall_markers.iter().enumerate() {
            let at = wm_pos.get(i).copied().unwrap_or(wm_at);
            check_id(self, m.id, m.size, at);
            let (rx, ry, rz) = m.rot_deg;
            let rot = rotation_fixed_zyx(rx.to_radians(), ry.to_radians(), rz.to_radians());
            let c = DVec3::new(m.centre.0, m.centre.1, m.centre.2);
            let front = c + rot.z_axis * 0.001;
            let back = c - rot.z_axis * 0.001;
            let tup = |p: DVec3| (p.x, p.y, p.z);
            if let Some(s) = level.solids.iter().find(|s| s.contains(tup(front), 0.0)) {
                self.at(
                    at,
                    format!(
                        "wall marker {} is inside solid `{}` (its face is covered)",
                        m.id, s.name
                    ),
                );
            } else if !level.solids.iter().any(|s| s.contains(tup(back), -1e-6)) {
                self.at(
                    at,
                    format!("wall marker {} is not on the face of any solid", m.id),
                );
            }
            let lowest = c.z - m.size / 2.0 * (rot.x_axis.z.abs() + rot.y_axis.z.abs());
            if lowest < 0.0 || c.x.abs() > hw || c.y.abs() > hh {
                self.at(
                    at,
                    format!("wall marker {} is off the field or below the floor", m.id),
                );
            }
        }
    }

    /// Slots named once, on the floor, clear of solids; the part's size; parts in known slots,
    /// one a slot.
    fn check_slots_and_parts(&mut self, level: &Level) {
        let (fw, fh) = level.floor.size;
        let (hw, hh) = (fw / 2.0, fh / 2.0);
        let (sl_at, sl_pos) = self.places("slots");
        let mut slot_names: HashMap<&str, Pos> = HashMap::new();
        for (i, s) in level.slots.iter().enumerate() {
            let at = sl_pos.get(i).copied().unwrap_or(sl_at);
            if let Some(first) = slot_names.insert(s.name.as_str(), at) {
                self.at(
                    at,
                    format!(
                        "slot name `{}` is used twice (first at line {})",
                        s.name, first.0
                    ),
                );
            }
            let (x, y) = s.centre;
            let (w, d) = (s.footprint.0 / 2.0, s.footprint.1 / 2.0);
            if !(w > 0.0 && d > 0.0) || x - w < -hw || x + w > hw || y - d < -hh || y + d > hh {
                self.at(
                    at,
                    format!(
                        "slot `{}` must have a positive footprint on the floor",
                        s.name
                    ),
                );
            }
            if let Some(solid) = level.solids.iter().find(|b| {
                b.overlaps_footprint((x - w + 1e-4, y - d + 1e-4), (x + w - 1e-4, y + d - 1e-4))
            }) {
                self.at(
                    at,
                    format!("slot `{}` overlaps solid `{}`", s.name, solid.name),
                );
            }
        }
        let p = &level.part;
        if !(p.size.0 > 0.0
            && p.size.1 > 0.0
            && p.size.2 > 0.0
            && p.mass > 0.0
            && p.friction >= 0.0)
        {
            let at = self.places("part").0;
            self.at(
                at,
                "part size and mass must be positive, friction not negative".into(),
            );
        }
        let (pa_at, pa_pos) = self.places("parts");
        let mut used: HashMap<&str, usize> = HashMap::new();
        for (i, part) in level.parts.iter().enumerate() {
            let at = pa_pos.get(i).copied().unwrap_or(pa_at);
            if !slot_names.contains_key(part.slot.as_str()) {
                self.at(at, format!("part in unknown slot `{}`", part.slot));
            } else if used.insert(part.slot.as_str(), i).is_some() {
                self.at(at, format!("two parts in slot `{}`", part.slot));
            }
        }
    }

    /// The start area and the start pose inside it.
    fn check_start(&mut self, level: &Level) {
        let a = &level.start_area;
        if !(a.min.0 < a.max.0 && a.min.1 < a.max.1) {
            let at = self.places("start_area").0;
            self.at(at, "start_area: min must be below max".into());
        }
        let sp = level.start_pose;
        if !a.contains(sp.x, sp.y) || !sp.theta_deg.is_finite() {
            let at = self.places("start_pose").0;
            self.at(
                at,
                format!("start_pose ({}, {}) is outside the start area", sp.x, sp.y),
            );
        }
    }
}

fn default_preset(field: &str) -> &'static str {
    if field == "robot" {
        "simtwo_agv"
    } else {
        "simtwo"
    }
}

impl LoadedLevel {
    /// Whether the robot standing at `pose` is on the floor and clear of every solid (its body
    /// rectangle against the solids' footprints).
    pub fn robot_fits(&self, pose: &crate::math::Pose2) -> bool {
        let r = &self.robot;
        let (hl, hw) = (r.body[0] / 2.0, r.body[1] / 2.0);
        let corners = [(hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw)]
            .map(|(x, y)| pose.transform_point(glam::DVec2::new(x + r.body_offset, y)));
        let (fw, fh) = (self.level.floor.size.0 / 2.0, self.level.floor.size.1 / 2.0);
        if corners.iter().any(|c| c.x.abs() > fw || c.y.abs() > fh) {
            return false;
        }
        // Separating axis test between the robot rectangle and each solid's footprint.
        let axes = [
            glam::DVec2::X,
            glam::DVec2::Y,
            glam::DVec2::new(pose.theta.det_cos(), pose.theta.det_sin()),
            glam::DVec2::new(-pose.theta.det_sin(), pose.theta.det_cos()),
        ];
        let top = r.body_clearance + r.body[2];
        !self.level.solids.iter().any(|s| {
            if s.min.2 >= top || s.max.2 <= r.body_clearance {
                return false;
            }
            let box_pts = [
                glam::DVec2::new(s.min.0, s.min.1),
                glam::DVec2::new(s.max.0, s.min.1),
                glam::DVec2::new(s.max.0, s.max.1),
                glam::DVec2::new(s.min.0, s.max.1),
            ];
            axes.iter().all(|a| {
                let (mut lo1, mut hi1, mut lo2, mut hi2) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
                for c in &corners {
                    lo1 = lo1.min(c.dot(*a));
                    hi1 = hi1.max(c.dot(*a));
                }
                for c in &box_pts {
                    lo2 = lo2.min(c.dot(*a));
                    hi2 = hi2.max(c.dot(*a));
                }
                hi1 > lo2 && hi2 > lo1
            })
        })
    }
}
