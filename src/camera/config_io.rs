//! Camera config files: RON (our format, every field) and OpenCV's calibration YAML as written by
//! `cv::FileStorage` (`image_width`, `image_height`, `camera_matrix`, `distortion_coefficients`).
//!
//! OpenCV writes a `%YAML:1.0` directive (not valid YAML 1.x syntax) and `!!opencv-matrix` tags;
//! we drop the directive line and hand the rest to `yaml-rust2`, which keeps unknown tags out of
//! the way. OpenCV's YAML has no mounting pose; optional `mount_*` keys carry it (FileStorage
//! ignores keys it is not asked for), otherwise the SimTwo mount is used.

use crate::io::Invalid;
use std::fmt::Write as _;
use std::path::Path;

use yaml_rust2::{Yaml, YamlLoader};

use super::{CameraConfig, CameraMount};

/// A camera file that could not be used, with the file and place.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct CameraFileError {
    pub path: String,
    pub message: String,
}

fn err(path: &Path, message: impl Into<String>) -> CameraFileError {
    CameraFileError {
        path: path.display().to_string(),
        message: message.into(),
    }
}

/// Loads a camera from `.yaml`/`.yml` (OpenCV) or `.ron`.
pub fn load(path: &Path) -> Result<CameraConfig, CameraFileError> {
    let text = crate::io::files::read_to_string(path)
        .map_err(|e| err(path, format!("cannot read: {e}")))?;
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    let yaml = matches!(ext, "yaml" | "yml");
    let cam = match ext {
        "yaml" | "yml" => from_opencv_yaml(&text).map_err(|m| yaml_err(path, &text, &m.0))?,
        _ => ron::from_str::<CameraConfig>(&text).map_err(|e| CameraFileError {
            // `file:line:column: message`, as editors and tools expect.
            path: format!(
                "{}:{}:{}",
                path.display(),
                e.span.start.line,
                e.span.start.col
            ),
            message: e.code.to_string(),
        })?,
    };
    cam.validate().map_err(|m| {
        if yaml {
            // The check names the model's fields; point at the YAML key they come from.
            let key = if m.0.starts_with("resolution") {
                "image_width"
            } else if m.0.starts_with("mount") {
                "mount_height"
            } else if m.0.contains("distortion") {
                "distortion_coefficients"
            } else {
                "camera_matrix"
            };
            located(path, yaml_key_line(&text, key), m.0)
        } else {
            err(path, m.0)
        }
    })?;
    Ok(cam)
}

/// The 1-based (line, column) of the top-level YAML key `key` (a line reading `key:`).
fn yaml_key_line(text: &str, key: &str) -> Option<(usize, usize)> {
    text.lines().enumerate().find_map(|(i, line)| {
        let t = line.trim_start();
        let rest = t.strip_prefix(key)?;
        rest.trim_start()
            .starts_with(':')
            .then_some((i + 1, line.len() - t.len() + 1))
    })
}

/// A YAML value error located at the key its message names (the first `key` or `key.field` in
/// backquotes), as `file:line:column: message`; syntax errors come located already.
fn yaml_err(path: &Path, text: &str, message: &str) -> CameraFileError {
    let key = message
        .split('`')
        .nth(1)
        .map(|k| k.split('.').next().unwrap_or(k));
    located(
        path,
        key.and_then(|k| yaml_key_line(text, k)),
        message.to_string(),
    )
}

fn located(path: &Path, at: Option<(usize, usize)>, message: String) -> CameraFileError {
    match at {
        Some((l, c)) => CameraFileError {
            path: format!("{}:{l}:{c}", path.display()),
            message,
        },
        None => err(path, message),
    }
}

/// Writes RON or OpenCV YAML by extension, atomically.
pub fn save(cam: &CameraConfig, path: &Path) -> Result<(), CameraFileError> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    let text = match ext {
        "yaml" | "yml" => to_opencv_yaml(cam),
        _ => ron::ser::to_string_pretty(cam, ron::ser::PrettyConfig::default())
            .map_err(|e| err(path, e.to_string()))?,
    };
    crate::io::write_atomic(path, text.as_bytes())
        .map_err(|e| err(path, format!("cannot write: {e}")))
}

/// OpenCV FileStorage YAML for `cam` (readable by `cv::FileStorage` and by [`from_opencv_yaml`]).
pub fn to_opencv_yaml(cam: &CameraConfig) -> String {
    let mut s = String::from("%YAML:1.0\n---\n");
    let m = &cam.mount;
    let _ = writeln!(s, "camera_name: {}", cam.name);
    let _ = writeln!(
        s,
        "image_width: {}\nimage_height: {}",
        cam.width, cam.height
    );
    let _ = writeln!(
        s,
        "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ {:?}, 0., {:?}, 0., {:?}, {:?}, 0., 0., 1. ]",
        cam.fx, cam.cx, cam.fy, cam.cy
    );
    let d = cam.distortion;
    let _ = writeln!(
        s,
        "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ {:?}, {:?}, {:?}, {:?}, {:?} ]",
        d[0], d[1], d[2], d[3], d[4]
    );
    let _ = writeln!(
        s,
        "mount_forward: {:?}\nmount_left: {:?}\nmount_height: {:?}\nmount_pitch_down_deg: {:?}\nmount_yaw_deg: {:?}\nmount_roll_deg: {:?}",
        m.forward, m.left, m.height, m.pitch_down_deg, m.yaw_deg, m.roll_deg
    );
    s
}

fn number(y: &Yaml) -> Option<f64> {
    match y {
        Yaml::Real(s) => s.parse().ok(),
        Yaml::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn matrix(doc: &Yaml, key: &str, min_len: usize) -> Result<Vec<f64>, Invalid> {
    let node = &doc[key];
    if node.is_badvalue() {
        return Err(format!("missing `{key}`").into());
    }
    let data = node["data"]
        .as_vec()
        .ok_or_else(|| format!("`{key}` has no `data` list"))?;
    let values: Option<Vec<f64>> = data.iter().map(number).collect();
    let values = values.ok_or_else(|| format!("`{key}.data` must hold numbers"))?;
    if values.len() < min_len {
        return Err(format!(
            "`{key}.data` has {} values, expected at least {min_len}",
            values.len()
        )
        .into());
    }
    Ok(values)
}

/// Parses OpenCV's calibration YAML.
pub fn from_opencv_yaml(text: &str) -> Result<CameraConfig, Invalid> {
    let body: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("%YAML"))
        .collect::<Vec<_>>()
        .join("\n");
    let docs = YamlLoader::load_from_str(&body).map_err(|e| {
        format!(
            "{}:{}: {}",
            e.marker().line(),
            e.marker().col() + 1,
            e.info()
        )
    })?;
    let doc = docs.first().ok_or("empty YAML file")?;
    let int = |key: &str| -> Result<u32, Invalid> {
        doc[key]
            .as_i64()
            .and_then(|v| u32::try_from(v).ok())
            .ok_or_else(|| format!("missing or invalid `{key}`").into())
    };
    let k = matrix(doc, "camera_matrix", 9)?;
    let d = matrix(doc, "distortion_coefficients", 4)?;
    if ![4, 5, 8, 12, 14].contains(&d.len()) {
        return Err(format!(
            "`distortion_coefficients` has {} values; OpenCV calibrations have 4, 5, 8, 12 or 14",
            d.len()
        )
        .into());
    }
    if d.iter().skip(5).any(|&v| v != 0.0) {
        return Err(format!(
            "`distortion_coefficients` has {} values with non-zero terms past k3: the rational, \
             thin-prism and tilt terms are not modelled (only k1, k2, p1, p2, k3)",
            d.len()
        )
        .into());
    }
    const MOUNT: [&str; 6] = [
        "mount_forward",
        "mount_left",
        "mount_height",
        "mount_pitch_down_deg",
        "mount_yaw_deg",
        "mount_roll_deg",
    ];
    if let Some(map) = doc.as_hash() {
        for key in map.keys().filter_map(Yaml::as_str) {
            if key.starts_with("mount_") && !MOUNT.contains(&key) {
                return Err(format!("unknown key `{key}` (known: {})", MOUNT.join(", ")).into());
            }
        }
    }
    let defaults = CameraConfig::simtwo().mount;
    // A mount key left out takes the SimTwo mount's value; one given must be a number.
    let opt = |key: &str, default: f64| -> Result<f64, Invalid> {
        let node = &doc[key];
        if node.is_badvalue() {
            return Ok(default);
        }
        number(node).ok_or_else(|| format!("`{key}` must be a number").into())
    };
    Ok(CameraConfig {
        name: doc["camera_name"]
            .as_str()
            .unwrap_or("opencv_calibration")
            .to_string(),
        width: int("image_width")?,
        height: int("image_height")?,
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
        distortion: [d[0], d[1], d[2], d[3], d.get(4).copied().unwrap_or(0.0)],
        mount: CameraMount {
            forward: opt("mount_forward", defaults.forward)?,
            left: opt("mount_left", defaults.left)?,
            height: opt("mount_height", defaults.height)?,
            pitch_down_deg: opt("mount_pitch_down_deg", defaults.pitch_down_deg)?,
            yaw_deg: opt("mount_yaw_deg", defaults.yaw_deg)?,
            roll_deg: opt("mount_roll_deg", defaults.roll_deg)?,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opencv_yaml_round_trip() {
        let cam = CameraConfig::rpi_v2();
        let back = from_opencv_yaml(&to_opencv_yaml(&cam)).unwrap();
        assert_eq!(back, cam);
    }

    #[test]
    fn reads_yaml_as_opencv_writes_it() {
        let text = "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 5.0e+02, 0., 3.2e+02, 0., 5.1e+02, 2.4e+02, 0., 0.,\n       1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ 1.0e-01, -2.5e-01, 1.e-03, 0., 0. ]\n";
        let cam = from_opencv_yaml(text).unwrap();
        assert_eq!((cam.width, cam.height), (640, 480));
        assert_eq!(
            (cam.fx, cam.fy, cam.cx, cam.cy),
            (500.0, 510.0, 320.0, 240.0)
        );
        assert_eq!(cam.distortion, [0.1, -0.25, 0.001, 0.0, 0.0]);
    }

    #[test]
    fn unknown_or_unreadable_mount_keys_and_unmodelled_distortion_are_refused() {
        let base = "image_width: 640\nimage_height: 480\ncamera_matrix:\n  data: [500, 0, 320, 0, 500, 240, 0, 0, 1]\ndistortion_coefficients:\n  data: [0.1, -0.2, 0, 0, 0.01]\n";
        assert!(from_opencv_yaml(base).is_ok());
        let e = from_opencv_yaml(&format!("{base}mount_hieght: 0.2\n")).unwrap_err();
        assert!(e.0.contains("unknown key `mount_hieght`"), "{e}");
        let e = from_opencv_yaml(&format!("{base}mount_yaw_deg: left\n")).unwrap_err();
        assert!(e.0.contains("`mount_yaw_deg` must be a number"), "{e}");
        let ok = from_opencv_yaml(&format!("{base}mount_height: 0.2\n")).unwrap();
        assert_eq!(ok.mount.height, 0.2);
        let eight = base.replace("0.01]", "0.01, 0.3, 0, 0]");
        let e = from_opencv_yaml(&eight).unwrap_err();
        assert!(e.0.contains("not modelled"), "{e}");
        let zeros = base.replace("0.01]", "0.01, 0, 0, 0]");
        assert_eq!(from_opencv_yaml(&zeros).unwrap().distortion[4], 0.01);
        let six = base.replace("0.01]", "0.01, 0]");
        assert!(
            from_opencv_yaml(&six)
                .unwrap_err()
                .0
                .contains("4, 5, 8, 12 or 14")
        );
    }

    #[test]
    fn missing_matrix_is_named() {
        let e = from_opencv_yaml("image_width: 640\nimage_height: 480\n").unwrap_err();
        assert!(e.0.contains("camera_matrix"), "{e}");
    }
}
