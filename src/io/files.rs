//! Reading the project's input files on both targets. Natively these are the file system's
//! reads. The browser has no file system: there the files under `levels/` are compiled in
//! ([`EMBEDDED`], the same bytes: a native test compares them with the folder); a path is looked
//! up after resolving its `.` and `..` (the scenario's `level: "../robotatfactory4.ron"` from
//! `levels/scenarios/`). A file the user opens in the page ([`open`]) is kept beside them, in
//! the folder its kind's shipped files live in (a scenario under `levels/scenarios/`, a level
//! under `levels/`), so that its relative paths resolve as a shipped file's do; it shadows a
//! shipped file of the same name (an edited copy of `round1_analytic.ron`, say).

use std::path::{Component, Path};

/// The files under `levels/`, by their path from the repository's root.
pub const EMBEDDED: &[(&str, &str)] = &[
    (
        "levels/cameras/rpi_v2.ron",
        include_str!("../../levels/cameras/rpi_v2.ron"),
    ),
    (
        "levels/cameras/rpi_v2.yaml",
        include_str!("../../levels/cameras/rpi_v2.yaml"),
    ),
    (
        "levels/robotatfactory4.ron",
        include_str!("../../levels/robotatfactory4.ron"),
    ),
    (
        "levels/routes/straight_1m.ron",
        include_str!("../../levels/routes/straight_1m.ron"),
    ),
    (
        "levels/routes/tour.ron",
        include_str!("../../levels/routes/tour.ron"),
    ),
    (
        "levels/scenarios/round1_analytic.ron",
        include_str!("../../levels/scenarios/round1_analytic.ron"),
    ),
    (
        "levels/scenarios/round1_ml_ekf.ron",
        include_str!("../../levels/scenarios/round1_ml_ekf.ron"),
    ),
    (
        "levels/scenarios/round1_truth.ron",
        include_str!("../../levels/scenarios/round1_truth.ron"),
    ),
    (
        "levels/scenarios/round2_analytic.ron",
        include_str!("../../levels/scenarios/round2_analytic.ron"),
    ),
    (
        "levels/scenarios/round2_ml_ekf.ron",
        include_str!("../../levels/scenarios/round2_ml_ekf.ron"),
    ),
    (
        "levels/scenarios/round2_truth.ron",
        include_str!("../../levels/scenarios/round2_truth.ron"),
    ),
    (
        "levels/scenarios/round3_analytic.ron",
        include_str!("../../levels/scenarios/round3_analytic.ron"),
    ),
    (
        "levels/scenarios/round3_ml_ekf.ron",
        include_str!("../../levels/scenarios/round3_ml_ekf.ron"),
    ),
    (
        "levels/scenarios/round3_truth.ron",
        include_str!("../../levels/scenarios/round3_truth.ron"),
    ),
];

/// The text of the file at `path`.
pub fn read_to_string(path: &Path) -> std::io::Result<String> {
    #[cfg(not(target_arch = "wasm32"))]
    return std::fs::read_to_string(path);
    #[cfg(target_arch = "wasm32")]
    return web::read(path);
}

/// The bytes of the file at `path`.
pub fn read(path: &Path) -> std::io::Result<Vec<u8>> {
    #[cfg(not(target_arch = "wasm32"))]
    return std::fs::read(path);
    #[cfg(target_arch = "wasm32")]
    return web::read(path).map(String::into_bytes);
}

/// `path` with its `.` and `..` resolved by name alone (no file system), relative, `/`-separated.
pub fn normalise(path: &Path) -> String {
    let mut parts: Vec<String> = Vec::new();
    for c in path.components() {
        match c {
            Component::Normal(s) => parts.push(s.to_string_lossy().into_owned()),
            Component::ParentDir => {
                parts.pop();
            }
            Component::CurDir | Component::RootDir | Component::Prefix(_) => {}
        }
    }
    parts.join("/")
}

/// The embedded file at `path`, if there is one.
pub fn embedded(path: &Path) -> Option<&'static str> {
    let key = normalise(path);
    EMBEDDED.iter().find(|(p, _)| *p == key).map(|(_, t)| *t)
}

/// Files opened in the page, by their normalised path (read before the embedded ones).
static OPENED: std::sync::Mutex<Vec<(String, String)>> = std::sync::Mutex::new(Vec::new());

/// Keeps `text` as the file at `path` for the page's reads ([`lookup`]), replacing what was
/// opened there before; the path it is found at.
pub fn open(path: &Path, text: String) -> String {
    let key = normalise(path);
    let mut opened = OPENED
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    opened.retain(|(p, _)| *p != key);
    opened.push((key.clone(), text));
    key
}

/// The page's file at `path`: one opened there ([`open`]), else the embedded one.
pub fn lookup(path: &Path) -> Option<String> {
    let key = normalise(path);
    let opened = OPENED
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some((_, t)) = opened.iter().find(|(p, _)| *p == key) {
        return Some(t.clone());
    }
    embedded(path).map(str::to_owned)
}

#[cfg(target_arch = "wasm32")]
mod web {
    use std::path::Path;

    pub(super) fn read(path: &Path) -> std::io::Result<String> {
        super::lookup(path).ok_or_else(|| {
            std::io::Error::new(
                std::io::ErrorKind::NotFound,
                "not in the page (its files are those under levels/ and the one opened)",
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The compiled-in files are exactly the files under `levels/`, byte for byte.
    #[test]
    fn the_embedded_files_are_the_levels_folder() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let mut on_disk = Vec::new();
        let mut stack = vec![root.join("levels")];
        while let Some(dir) = stack.pop() {
            for e in std::fs::read_dir(&dir).unwrap().flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p);
                } else {
                    let rel = p.strip_prefix(root).unwrap();
                    on_disk.push(normalise(rel));
                }
            }
        }
        on_disk.sort();
        let listed: Vec<String> = EMBEDDED.iter().map(|(p, _)| p.to_string()).collect();
        assert_eq!(
            listed, on_disk,
            "src/io/files.rs must list every file under levels/"
        );
        for (p, text) in EMBEDDED {
            assert_eq!(*text, std::fs::read_to_string(root.join(p)).unwrap(), "{p}");
        }
    }

    #[test]
    fn paths_resolve_by_name() {
        assert_eq!(
            normalise(Path::new("levels/scenarios/../robotatfactory4.ron")),
            "levels/robotatfactory4.ron"
        );
        assert_eq!(
            normalise(Path::new("./levels/./a/../b.ron")),
            "levels/b.ron"
        );
        assert!(embedded(Path::new("levels/scenarios/../robotatfactory4.ron")).is_some());
        assert!(embedded(Path::new("levels/nothing.ron")).is_none());
    }

    /// A file opened in the page is found by its path, `..` and all, before a shipped file of
    /// the same name; opening it again replaces it.
    #[test]
    fn an_opened_file_shadows_the_shipped_one() {
        let shipped = Path::new("levels/scenarios/round2_truth.ron");
        assert_eq!(
            open(
                Path::new("levels/scenarios/./round2_truth.ron"),
                "mine".into()
            ),
            "levels/scenarios/round2_truth.ron"
        );
        assert_eq!(lookup(shipped).as_deref(), Some("mine"));
        open(shipped, "mine again".into());
        assert_eq!(
            lookup(Path::new("levels/cameras/../scenarios/round2_truth.ron")).as_deref(),
            Some("mine again")
        );
        assert_eq!(embedded(shipped).map(|t| t.len() > 10), Some(true));
        assert!(lookup(Path::new("levels/robotatfactory4.ron")).is_some());
        assert!(lookup(Path::new("levels/nothing.ron")).is_none());
    }
}
