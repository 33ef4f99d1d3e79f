//! The robot bridge's messages (docs/formats.md, "The robot bridge"): JSON, one object a line,
//! each with a `type`. rafsim says `hello` (the robot, the camera, the control period, the
//! marker map), the program answers `hello` (its name, version and what it subscribes to); then
//! every control period rafsim sends `sense` (the clock, the encoders, the magnet's current
//! sense, the factory server's answer, and as they come the detector's markers or the camera
//! frame) and the simulation waits for the program's `command` (the wheels, the magnet, a
//! factory request, whether it is done).
//!
//! Parsing is plain and total: any line gives a message or an error that says what was wrong,
//! never a panic (tests/fuzz.rs throws mutants of both at it).

use serde::Serialize;
use serde_json::Value;

use crate::camera::CameraConfig;
use crate::level::LoadedLevel;
use crate::robot::{DriveCommand, RobotConfig};

/// The protocol's name and version, in rafsim's hello.
pub const PROTOCOL: &str = "rafsim-bridge";
pub const VERSION: u32 = 1;

/// The longest line a program may send (bytes, without the newline): a command is well under
/// a hundred.
pub const MAX_LINE: usize = 64 * 1024;

/// rafsim's hello: everything the real robot's program would know before it starts.
#[derive(Debug, Serialize)]
pub struct SimHello<'a> {
    #[serde(rename = "type")]
    pub kind: &'static str,
    pub protocol: &'static str,
    pub version: u32,
    /// The programs this bridge has started before this one: the match's attempt (0 for the
    /// first; in the window a restart counts too). A program runs one attempt.
    pub attempt: u32,
    /// The seconds between two `sense` messages (the real robot's control loop).
    pub control_period: f64,
    /// The simulation's ticks per second (a period is a whole number of ticks).
    pub tick_hz: u32,
    pub robot: RobotInfo<'a>,
    pub camera: CameraInfo<'a>,
    /// The ArUco dictionary the markers are printed from (OpenCV's name).
    pub dictionary: String,
    /// Every marker's centre (m) and rotation (R_world_marker, rows; the OpenCV marker frame:
    /// x right, y up, z out of the marker), by id.
    pub markers: Vec<MapMarker>,
}

#[derive(Debug, Serialize)]
pub struct RobotInfo<'a> {
    pub name: &'a str,
    /// Wheel radius and the distance between the wheels (m).
    pub wheel_radius: f64,
    pub wheel_base: f64,
    /// Encoder counts per wheel turn.
    pub encoder_counts_per_turn: u32,
    /// The motor model: wheel rim speeds (m/s) follow the command within these limits.
    pub max_wheel_speed: f64,
    pub max_wheel_accel: f64,
    /// The motor model in words (how a speed or a PWM duty becomes a wheel's motion).
    pub motor_model: &'static str,
}

#[derive(Debug, Serialize)]
pub struct CameraInfo<'a> {
    #[serde(flatten)]
    pub config: &'a CameraConfig,
    /// Frames a second (0: the run has no camera).
    pub rate_hz: u32,
}

#[derive(Debug, Serialize)]
pub struct MapMarker {
    pub id: u32,
    /// Side of the black square (m).
    pub size: f64,
    pub centre: [f64; 3],
    pub rotation: [[f64; 3]; 3],
}

impl<'a> SimHello<'a> {
    pub fn new(
        level: &'a LoadedLevel,
        robot: &'a RobotConfig,
        attempt: u32,
        control_period: f64,
        tick_hz: u32,
        camera_hz: u32,
    ) -> Self {
        let poses = crate::localization::flips::marker_world_poses(level);
        let sizes = level
            .level
            .floor_markers
            .iter()
            .map(|m| (m.id, m.size))
            .chain(level.level.wall_markers.iter().map(|m| (m.id, m.size)));
        let mut markers: Vec<MapMarker> = sizes
            .filter_map(|(id, size)| {
                let (c, r) = poses.get(&id)?;
                Some(MapMarker {
                    id,
                    size,
                    centre: c.to_array(),
                    rotation: [
                        r.row(0).to_array(),
                        r.row(1).to_array(),
                        r.row(2).to_array(),
                    ],
                })
            })
            .collect();
        markers.sort_by_key(|m| m.id);
        Self {
            kind: "hello",
            protocol: PROTOCOL,
            version: VERSION,
            attempt,
            control_period,
            tick_hz,
            robot: RobotInfo {
                name: &robot.name,
                wheel_radius: robot.wheel_radius,
                wheel_base: robot.track,
                encoder_counts_per_turn: robot.encoder_ppr,
                max_wheel_speed: robot.max_wheel_speed,
                max_wheel_accel: robot.max_wheel_accel,
                motor_model: "each wheel's rim speed moves toward its command (a speed in m/s, \
                              or a PWM duty d in -1..1 as d * max_wheel_speed) by at most \
                              max_wheel_accel; speeds beyond max_wheel_speed are clamped",
            },
            camera: CameraInfo {
                config: &level.camera,
                rate_hz: camera_hz,
            },
            dictionary: level.level.dictionary.clone(),
            markers,
        }
    }
}

/// What a program may subscribe to in its hello.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Subscriptions {
    /// The built-in detector's markers of each new frame (id, corners, rvec, tvec).
    pub markers: bool,
    /// Each new camera frame, 8-bit grey, base64.
    pub frames: bool,
}

/// The program's hello.
#[derive(Debug, Clone, PartialEq)]
pub struct ProgramHello {
    pub name: String,
    pub version: String,
    pub subscribe: Subscriptions,
}

/// The program's answer to a `sense`.
#[derive(Debug, Clone, PartialEq)]
pub struct Command {
    /// Wheel rim speeds (m/s), or with `pwm` the motors' duty cycles (-1 to 1); `None` where the
    /// program sent something that is not a number (`NaN`, `Infinity`, `null`): that wheel
    /// stops, and the clamp is counted.
    pub left: Option<f64>,
    pub right: Option<f64>,
    /// `pwm_left`/`pwm_right` were sent: through the motor model, a duty d drives its wheel
    /// toward d × the top speed, within the motors' acceleration.
    pub pwm: bool,
    pub magnet: bool,
    /// A factory-server request (`IWP`, `OWP`, `MAP`, `MBP`, `PING`, `CTL…`), answered in the
    /// next `sense`.
    pub factory: Option<String>,
    /// The program has nothing left to do: the run ends once the robot is at rest.
    pub done: bool,
}

/// A line that is not the message expected, said for the report.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BadLine(pub String);

impl std::fmt::Display for BadLine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The line as a JSON object of `type` `kind`. Python's `json.dumps` writes `NaN` and
/// `Infinity` for floats that are not numbers, which JSON has no word for: they are read as
/// `null`.
fn object(line: &str, kind: &str) -> Result<serde_json::Map<String, Value>, BadLine> {
    let shown: String = line.chars().take(80).collect();
    let value: Value = serde_json::from_str(line)
        .or_else(|e| {
            let lenient = non_numbers_as_null(line);
            if lenient == line {
                Err(e)
            } else {
                serde_json::from_str(&lenient).map_err(|_| e)
            }
        })
        .map_err(|e| BadLine(format!("not JSON ({e}): `{shown}`")))?;
    let Value::Object(map) = value else {
        return Err(BadLine(format!("not a JSON object: `{shown}`")));
    };
    match map.get("type").and_then(Value::as_str) {
        Some(t) if t == kind => Ok(map),
        Some(t) => Err(BadLine(format!("a `{t}` message where a `{kind}` was due"))),
        None => Err(BadLine(format!(
            "no \"type\" (a `{kind}` was due): `{shown}`"
        ))),
    }
}

/// `NaN`, `Infinity` and `-Infinity` outside strings replaced by `null`.
fn non_numbers_as_null(line: &str) -> String {
    let mut out = String::with_capacity(line.len());
    let (mut in_string, mut escaped) = (false, false);
    let mut rest = line;
    while let Some(c) = rest.chars().next() {
        if in_string {
            out.push(c);
            rest = &rest[c.len_utf8()..];
            match (escaped, c) {
                (true, _) => escaped = false,
                (false, '\\') => escaped = true,
                (false, '"') => in_string = false,
                _ => {}
            }
            continue;
        }
        if c == '"' {
            in_string = true;
        }
        if let Some(word) = ["-Infinity", "Infinity", "NaN"]
            .into_iter()
            .find(|w| rest.starts_with(w))
        {
            out.push_str("null");
            rest = &rest[word.len()..];
            continue;
        }
        out.push(c);
        rest = &rest[c.len_utf8()..];
    }
    out
}

fn unknown_fields(
    map: &serde_json::Map<String, Value>,
    known: &[&str],
    kind: &str,
) -> Result<(), BadLine> {
    match map.keys().find(|k| !known.contains(&k.as_str())) {
        Some(k) => Err(BadLine(format!(
            "`{kind}` has no field \"{k}\" (it has: {})",
            known.join(", ")
        ))),
        None => Ok(()),
    }
}

fn string(map: &serde_json::Map<String, Value>, key: &str, kind: &str) -> Result<String, BadLine> {
    match map.get(key) {
        None | Some(Value::Null) => Ok(String::new()),
        Some(Value::String(s)) => Ok(s.chars().take(200).collect()),
        Some(v) => Err(BadLine(format!(
            "`{kind}`'s \"{key}\" is {v}, not a string"
        ))),
    }
}

fn boolean(map: &serde_json::Map<String, Value>, key: &str, kind: &str) -> Result<bool, BadLine> {
    match map.get(key) {
        None | Some(Value::Null) => Ok(false),
        Some(Value::Bool(b)) => Ok(*b),
        Some(v) => Err(BadLine(format!(
            "`{kind}`'s \"{key}\" is {v}, not true or false"
        ))),
    }
}

/// The program's hello.
pub fn parse_hello(line: &str) -> Result<ProgramHello, BadLine> {
    let map = object(line, "hello")?;
    unknown_fields(&map, &["type", "name", "version", "subscribe"], "hello")?;
    let mut subscribe = Subscriptions::default();
    match map.get("subscribe") {
        None | Some(Value::Null) => {}
        Some(Value::Array(items)) => {
            for item in items {
                match item.as_str() {
                    Some("markers") => subscribe.markers = true,
                    Some("frames") => subscribe.frames = true,
                    _ => {
                        return Err(BadLine(format!(
                            "`hello` subscribes to {item}: there are \"markers\" and \"frames\""
                        )));
                    }
                }
            }
        }
        Some(v) => {
            return Err(BadLine(format!(
                "`hello`'s \"subscribe\" is {v}, not a list such as [\"markers\"]"
            )));
        }
    }
    Ok(ProgramHello {
        name: string(&map, "name", "hello")?,
        version: string(&map, "version", "hello")?,
        subscribe,
    })
}

/// The program's command.
pub fn parse_command(line: &str) -> Result<Command, BadLine> {
    let map = object(line, "command")?;
    unknown_fields(
        &map,
        &[
            "type",
            "left",
            "right",
            "pwm_left",
            "pwm_right",
            "magnet",
            "factory",
            "done",
        ],
        "command",
    )?;
    let pwm = map.contains_key("pwm_left") || map.contains_key("pwm_right");
    if pwm && (map.contains_key("left") || map.contains_key("right")) {
        return Err(BadLine(
            "`command` has wheel speeds and PWM duties: one or the other".into(),
        ));
    }
    let what = if pwm {
        "PWM duty (-1 to 1)"
    } else {
        "wheel speed (m/s)"
    };
    let wheel = |key: &str| -> Result<Option<f64>, BadLine> {
        let key = if pwm {
            format!("pwm_{key}")
        } else {
            key.into()
        };
        match map.get(&key) {
            Some(Value::Number(n)) => Ok(n.as_f64()),
            Some(Value::Null) => Ok(None),
            None => Err(BadLine(format!("`command` has no \"{key}\" {what}"))),
            Some(v) => Err(BadLine(format!(
                "`command`'s \"{key}\" is {v}, not a {what}"
            ))),
        }
    };
    let factory = match map.get("factory") {
        None | Some(Value::Null) => None,
        Some(Value::String(s)) if s.len() <= 64 => Some(s.clone()),
        Some(v) => {
            return Err(BadLine(format!(
                "`command`'s \"factory\" is {v}, not a request such as \"IWP\""
            )));
        }
    };
    Ok(Command {
        left: wheel("left")?,
        right: wheel("right")?,
        pwm,
        magnet: boolean(&map, "magnet", "command")?,
        factory,
        done: boolean(&map, "done", "command")?,
    })
}

impl Command {
    /// The wheel command within the motors' range (`max` m/s; a duty, within -1 to 1, times
    /// `max`): beyond it a value is clamped, one that is not a number stops its wheel; and how
    /// many of the two were.
    pub fn drive(&self, max: f64) -> (DriveCommand, u64) {
        let mut clamped = 0;
        let (limit, scale) = if self.pwm { (1.0, max) } else { (max, 1.0) };
        let mut wheel = |v: Option<f64>| match v {
            Some(v) if v.is_finite() && v.abs() <= limit => v * scale,
            Some(v) if v.is_finite() => {
                clamped += 1;
                v.clamp(-limit, limit) * scale
            }
            _ => {
                clamped += 1;
                0.0
            }
        };
        let cmd = DriveCommand {
            left: wheel(self.left),
            right: wheel(self.right),
            magnet: self.magnet,
        };
        (cmd, clamped)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_command_reads_its_wheels_magnet_request_and_done() {
        let c = parse_command(
            r#"{"type":"command","left":0.1,"right":-0.2,"magnet":true,"factory":"IWP"}"#,
        )
        .unwrap();
        assert_eq!((c.left, c.right, c.magnet), (Some(0.1), Some(-0.2), true));
        assert_eq!(c.factory.as_deref(), Some("IWP"));
        assert!(!c.done);
        let c = parse_command(r#"{"type":"command","left":0,"right":0,"done":true}"#).unwrap();
        assert!(c.done && !c.magnet);
    }

    #[test]
    fn bad_commands_say_what_is_wrong() {
        let e = |l: &str| parse_command(l).unwrap_err().0;
        assert!(e("garbage").starts_with("not JSON"), "{}", e("garbage"));
        assert!(e("[1,2]").contains("not a JSON object"));
        assert!(e(r#"{"left":1,"right":1}"#).contains("no \"type\""));
        assert!(e(r#"{"type":"hello"}"#).contains("a `hello` message where a `command`"));
        assert!(e(r#"{"type":"command","left":1}"#).contains("no \"right\""));
        assert!(e(r#"{"type":"command","left":"fast","right":1}"#).contains("\"left\" is"));
        assert!(e(r#"{"type":"command","lefft":1,"right":1}"#).contains("no field \"lefft\""));
        assert!(e(r#"{"type":"command","left":1,"right":1,"magnet":1}"#).contains("true or false"));
    }

    /// Python's json.dumps writes NaN and Infinity: read as "not a number", the wheel stops and
    /// the clamp is counted; a speed beyond the motors' is clamped and counted.
    #[test]
    fn non_numbers_stop_their_wheel_and_absurd_speeds_are_clamped() {
        let c = parse_command(r#"{"type":"command","left":NaN,"right":-Infinity}"#).unwrap();
        assert_eq!((c.left, c.right), (None, None));
        let (d, n) = c.drive(0.5);
        assert_eq!((d.left, d.right, n), (0.0, 0.0, 2));
        let c = parse_command(r#"{"type":"command","left":1e300,"right":-0.3}"#).unwrap();
        let (d, n) = c.drive(0.5);
        assert_eq!((d.left, d.right, n), (0.5, -0.3, 1));
        // Inside a string, NaN is text.
        let c = parse_command(r#"{"type":"command","left":1,"right":1,"factory":"NaN"}"#);
        assert_eq!(c.unwrap().factory.as_deref(), Some("NaN"));
        assert_eq!(
            non_numbers_as_null(r#"{"a":"x\"NaN","b":NaN}"#),
            r#"{"a":"x\"NaN","b":null}"#
        );
    }

    /// PWM duties go through the motor model: a duty times the top speed, within -1 to 1.
    #[test]
    fn pwm_duties_drive_through_the_motor_model() {
        let c = parse_command(r#"{"type":"command","pwm_left":0.5,"pwm_right":-2}"#).unwrap();
        assert!(c.pwm);
        let (d, n) = c.drive(0.8);
        assert_eq!((d.left, d.right, n), (0.4, -0.8, 1));
        let e = parse_command(r#"{"type":"command","pwm_left":0.5,"right":1}"#).unwrap_err();
        assert!(e.0.contains("one or the other"), "{e}");
        let e = parse_command(r#"{"type":"command","pwm_left":0.5}"#).unwrap_err();
        assert!(e.0.contains("no \"pwm_right\" PWM duty"), "{e}");
    }

    #[test]
    fn a_hello_reads_its_subscriptions() {
        let h = parse_hello(
            r#"{"type":"hello","name":"team","version":"1.2","subscribe":["markers","frames"]}"#,
        )
        .unwrap();
        assert_eq!((h.name.as_str(), h.version.as_str()), ("team", "1.2"));
        assert!(h.subscribe.markers && h.subscribe.frames);
        let h = parse_hello(r#"{"type":"hello"}"#).unwrap();
        assert_eq!(h.subscribe, Subscriptions::default());
        let e = parse_hello(r#"{"type":"hello","subscribe":["lidar"]}"#).unwrap_err();
        assert!(e.0.contains("\"lidar\""), "{e}");
        assert!(parse_hello(r#"{"type":"hello","subscribe":"markers"}"#).is_err());
        let e = parse_hello(r#"{"type":"hello","nmae":"x"}"#).unwrap_err();
        assert!(e.0.contains("no field \"nmae\""), "{e}");
    }
}
