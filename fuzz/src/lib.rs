//! What each `cargo fuzz` target does with its input: the same loaders the CLI calls, each given
//! the bytes as a file (the loaders read paths, as the CLI does), and what an accepted input is
//! then used for (a PNG detected, a model asked for a prediction, a scenario's run stepped).
//! Every call must return, never panic; refusing is fine. The seeded mutation suite in
//! `tests/fuzz.rs` checks the same properties on stable.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The repository root (the official level, its scenarios).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `data` written to a file called `name` in a folder of this process, then `f` on its path.
pub fn with_file<T>(name: &str, data: &[u8], f: impl FnOnce(&Path) -> T) -> T {
    let dir = std::env::temp_dir().join(format!("rafsim-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary folder");
    let path = dir.join(name);
    std::fs::write(&path, data).expect("a temporary file");
    f(&path)
}

/// The official level, loaded once.
pub fn official() -> &'static rafsim::level::LoadedLevel {
    static L: OnceLock<rafsim::level::LoadedLevel> = OnceLock::new();
    L.get_or_init(|| {
        rafsim::level::load(&root().join("levels/robotatfactory4.ron")).expect("the official level")
    })
}

/// Scenario and record inputs name the level as `LEVEL`: replaced by the official level's path,
/// so the corpus does not depend on where the repository is.
pub fn with_level(data: &[u8]) -> Vec<u8> {
    let level = root().join("levels/robotatfactory4.ron");
    String::from_utf8_lossy(data)
        .replace("LEVEL", &level.display().to_string())
        .into_bytes()
}
