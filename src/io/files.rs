//! Reading the project's input files on both targets. Natively these are the file system's
//! reads. The browser has no file system: there the files under `levels/` are compiled in
//! ([`EMBEDDED`], the same bytes: a native test compares them with the folder); a path is looked
//! up after resolving its `.` and `..` (the scenario's `level: "../robotatfactory4.ron"` from
//! `levels/scenarios/`). Files opened from the page are not there yet (docs/window.md).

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

#[cfg(target_arch = "wasm32")]
mod web {
    use std::path::Path;

    pub(super) fn read(path: &Path) -> std::io::Result<String> {
        super::embedded(path).map(str::to_owned).ok_or_else(|| {
            std::io::Error::new(
                std::io::ErrorKind::NotFound,
                "not in the page (its files are those under levels/)",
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
}
