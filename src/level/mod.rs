//! Levels: the field as data (floor, markers, solids, part slots, parts, start area, robot and
//! camera), read from RON with validation and located errors (`file:line:column: message`).
//!
//! Every field fact lives in level files (`levels/robotatfactory4.ron`), never in code. Owns the
//! file format and its checks; the renderer, physics and referee read a loaded [`Level`].

mod load;

pub use crate::io::{FileError as LevelError, Located};
pub use crate::math::PoseDeg as StartPose;
pub use load::{LoadedLevel, load, load_str};

use crate::math::det::DetMath;
use serde::{Deserialize, Serialize};

use crate::camera::CameraConfig;
use crate::robot::RobotConfig;

/// A level file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Level {
    pub name: String,
    /// The ArUco dictionary's OpenCV name, e.g. `DICT_5X5_100`.
    pub dictionary: String,
    pub floor: Floor,
    pub floor_markers: Vec<FloorMarker>,
    pub wall_markers: Vec<WallMarker>,
    pub solids: Vec<Solid>,
    pub slots: Vec<PartSlot>,
    pub part: PartSpec,
    #[serde(default)]
    pub parts: Vec<PartSpawn>,
    pub start_area: Area,
    pub start_pose: StartPose,
    #[serde(default)]
    pub robot: ConfigRef<RobotConfig>,
    #[serde(default)]
    pub camera: ConfigRef<CameraConfig>,
}

/// The printed floor: a white sheet centred on the origin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Floor {
    /// Sheet size (x, y) in m.
    pub size: (f64, f64),
    /// Reflectance of the white print (0..1).
    #[serde(default = "default_floor_albedo")]
    pub albedo: f64,
    /// Reflectance of the hall floor around the sheet.
    #[serde(default = "default_surround_albedo")]
    pub surround_albedo: f64,
    /// The black frame printed on the sheet: outer size (x, y) and line width, in m.
    #[serde(default)]
    pub frame: Option<FloorFrame>,
    /// Line width of the printed outlines around part slots (m); 0 draws none.
    #[serde(default)]
    pub slot_outline_width: f64,
}

fn default_floor_albedo() -> f64 {
    0.92
}
fn default_surround_albedo() -> f64 {
    0.45
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FloorFrame {
    pub size: (f64, f64),
    pub line_width: f64,
}

/// A marker printed on the floor, marker frame = world frame (its printed top faces +y).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FloorMarker {
    pub id: u32,
    /// Centre (x, y) in m.
    pub centre: (f64, f64),
    /// Side of the black square (m).
    pub size: f64,
    /// In-plane rotation (deg, CCW); the official field has 0 everywhere.
    #[serde(default)]
    pub rot_deg: f64,
}

/// A marker on a vertical face.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallMarker {
    pub id: u32,
    /// Centre (x, y, z) in m.
    pub centre: (f64, f64, f64),
    /// (RotX, RotY, RotZ) in degrees, the rules' fixed-frame convention: first about Z, then Y,
    /// then X, i.e. R = Rx · Ry · Rz applied to the OpenCV marker frame (x right, y up, z out).
    pub rot_deg: (f64, f64, f64),
    pub size: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SolidKind {
    Wall,
    Divider,
    Obstacle,
}

/// An axis-aligned box that does not move: warehouse and machine walls, dividers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Solid {
    pub name: String,
    pub kind: SolidKind,
    /// Corners (x, y, z) in m.
    pub min: (f64, f64, f64),
    pub max: (f64, f64, f64),
    #[serde(default = "default_solid_albedo")]
    pub albedo: f64,
}

fn default_solid_albedo() -> f64 {
    0.85
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SlotKind {
    Incoming,
    Outgoing,
    MachineAInput,
    MachineAOutput,
    MachineBInput,
    MachineBOutput,
}

/// A place where a part stands: a warehouse or machine cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartSlot {
    pub name: String,
    pub kind: SlotKind,
    /// Centre (x, y) in m.
    pub centre: (f64, f64),
    /// Footprint (x, y) in m.
    pub footprint: (f64, f64),
}

/// The parts' shared shape and mass.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartSpec {
    /// Width, depth, height (m): width along the slot's long side.
    pub size: (f64, f64, f64),
    pub mass: f64,
    #[serde(default = "default_part_friction")]
    pub friction: f64,
}

fn default_part_friction() -> f64 {
    0.3
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PartKind {
    /// Final part: goes to the outgoing warehouse.
    Blue,
    /// Intermediate part: machine B turns it blue.
    Green,
    /// Raw part: machine A turns it green.
    Red,
}

/// A part standing in a slot at the start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartSpawn {
    pub slot: String,
    pub kind: PartKind,
}

/// An axis-aligned rectangle on the floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Area {
    pub min: (f64, f64),
    pub max: (f64, f64),
}

impl Area {
    pub fn contains(&self, x: f64, y: f64) -> bool {
        (self.min.0..=self.max.0).contains(&x) && (self.min.1..=self.max.1).contains(&y)
    }
}

/// A robot or camera config: the default, a named preset, a file (relative to the level), or
/// written inline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub enum ConfigRef<T> {
    #[default]
    Default,
    Preset(String),
    File(String),
    Inline(T),
}

impl Level {
    /// The unit direction (x, y) from a slot into the aisle a robot serves it from: away from the
    /// nearest wall, along the axis it faces. Slots with no wall open towards −y.
    pub fn slot_opening(&self, slot: &PartSlot) -> (f64, f64) {
        let (cx, cy) = slot.centre;
        let nearest = self
            .solids
            .iter()
            .filter(|s| s.kind == SolidKind::Wall)
            .map(|s| {
                let px = cx.clamp(s.min.0, s.max.0);
                let py = cy.clamp(s.min.1, s.max.1);
                (cx - px, cy - py)
            })
            .min_by(|a, b| a.0.det_hypot(a.1).total_cmp(&b.0.det_hypot(b.1)));
        match nearest {
            Some((dx, dy)) if dx.abs() > dy.abs() => (dx.signum(), 0.0),
            Some((_, dy)) if dy != 0.0 => (0.0, dy.signum()),
            _ => (0.0, -1.0),
        }
    }

    /// The yaw that turns a part's plate (its local −y face) towards the slot's opening.
    pub fn slot_yaw(&self, slot: &PartSlot) -> f64 {
        let (ox, oy) = self.slot_opening(slot);
        oy.det_atan2(ox) + std::f64::consts::FRAC_PI_2
    }

    /// The slot called `name`.
    pub fn slot(&self, name: &str) -> Option<&PartSlot> {
        self.slots.iter().find(|s| s.name == name)
    }
}

impl PartSlot {
    /// Distance (m) from the slot's centre to the floor point (x, y).
    pub fn distance_to(&self, x: f64, y: f64) -> f64 {
        (self.centre.0 - x).det_hypot(self.centre.1 - y)
    }

    /// Whether the floor point lies in the slot's footprint grown by `margin` on every side.
    pub fn contains(&self, x: f64, y: f64, margin: f64) -> bool {
        (x - self.centre.0).abs() <= self.footprint.0 / 2.0 + margin
            && (y - self.centre.1).abs() <= self.footprint.1 / 2.0 + margin
    }
}

impl Solid {
    /// Whether the point lies strictly inside the box (shrunk by `margin`).
    pub fn contains(&self, p: (f64, f64, f64), margin: f64) -> bool {
        p.0 > self.min.0 + margin
            && p.0 < self.max.0 - margin
            && p.1 > self.min.1 + margin
            && p.1 < self.max.1 - margin
            && p.2 > self.min.2 + margin
            && p.2 < self.max.2 - margin
    }

    /// Whether the footprint overlaps the floor rectangle [min, max] (open overlap).
    pub fn overlaps_footprint(&self, min: (f64, f64), max: (f64, f64)) -> bool {
        self.min.2 <= 1e-6
            && min.0 < self.max.0
            && max.0 > self.min.0
            && min.1 < self.max.1
            && max.1 > self.min.1
    }
}
