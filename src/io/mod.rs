//! Files: output that never leaves a half-written file (write beside the target, then rename), and
//! the located error of an input file that cannot be used (`file:line:column: message`).

pub mod files;
pub mod locate;

use std::io::Write;
use std::path::Path;

/// An output that could not be made: its path, what failed and the system's reason.
#[derive(Debug, thiserror::Error)]
#[error("{}: {what}{source}", path.display())]
pub struct WriteError {
    pub path: std::path::PathBuf,
    what: &'static str,
    pub source: std::io::Error,
}

impl WriteError {
    /// `path` (a folder to make, a file) failed with `source`.
    pub fn new(path: &Path, source: std::io::Error) -> Self {
        Self {
            path: path.into(),
            what: "",
            source,
        }
    }

    /// The file `path` could not be written: said as such.
    pub fn file(path: &Path, source: std::io::Error) -> Self {
        Self {
            path: path.into(),
            what: "cannot write: ",
            source,
        }
    }
}

/// FNV-1a, 64 bit, of `bytes`: a hash that is the same on every platform and release (std's is
/// not), for the checksums and content hashes written into files.
pub fn fnv1a(bytes: impl IntoIterator<Item = u8>) -> u64 {
    bytes.into_iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// A value that breaks a rule, said in words; whoever read it says where (file, line, column).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct Invalid(pub String);

impl From<String> for Invalid {
    fn from(message: String) -> Self {
        Self(message)
    }
}

impl From<&str> for Invalid {
    fn from(message: &str) -> Self {
        Self(message.to_string())
    }
}

/// One problem in a file, with its place (line and column are 1-based).
#[derive(Debug, Clone, PartialEq)]
pub struct Located {
    pub line: usize,
    pub col: usize,
    pub message: String,
}

/// A level, route or scenario file that cannot be used: every problem found, each with file:line:col.
#[derive(Debug, Clone, PartialEq)]
pub struct FileError {
    pub path: String,
    pub problems: Vec<Located>,
}

impl std::fmt::Display for FileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, p) in self.problems.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{}:{}:{}: {}", self.path, p.line, p.col, p.message)?;
        }
        Ok(())
    }
}

impl std::error::Error for FileError {}

impl FileError {
    pub fn invalid(path: &Path, line: usize, col: usize, message: impl Into<String>) -> Self {
        Self {
            path: path.display().to_string(),
            problems: vec![Located {
                line,
                col,
                message: message.into(),
            }],
        }
    }

    pub fn io(path: &Path, e: &std::io::Error) -> Self {
        Self::invalid(path, 1, 1, format!("cannot read: {e}"))
    }

    pub fn parse(path: &Path, e: &ron::error::SpannedError) -> Self {
        Self::invalid(
            path,
            e.span.start.line,
            e.span.start.col,
            e.code.to_string(),
        )
    }
}

/// Writes `bytes` to `path` atomically (a temporary file in the same folder, then a rename),
/// creating the folder if needed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    std::fs::create_dir_all(&dir)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// A fresh folder in the system's temporary folder, removed with all it holds when dropped: for
/// the tests (the crate's own and `tests/`) and benchmarks. Written here rather than taken from
/// `tempfile` because a dev-dependency changes the features of crates the build shares with it
/// (`tempfile` turned on `rustix`'s and `fastrand`'s default features), so `cargo test` after
/// `cargo build` compiled those again and every crate above them, `winit` and Bevy's included.
#[cfg(not(target_arch = "wasm32"))]
#[derive(Debug)]
pub struct TempDir {
    path: std::path::PathBuf,
}

#[cfg(not(target_arch = "wasm32"))]
impl TempDir {
    /// A new empty folder named after this process and a counter (a folder left by an earlier
    /// process of the same id is stepped over, never reused).
    pub fn new() -> std::io::Result<Self> {
        use std::sync::atomic::{AtomicU64, Ordering};
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let base = std::env::temp_dir();
        loop {
            let n = NEXT.fetch_add(1, Ordering::Relaxed);
            let path = base.join(format!("rafsim-{}-{n}", std::process::id()));
            match std::fs::create_dir(&path) {
                Ok(()) => return Ok(Self { path }),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(e),
            }
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(not(target_arch = "wasm32"))]
impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

#[cfg(test)]
mod temp_dir_tests {
    use super::TempDir;

    #[test]
    fn each_temp_dir_is_new_and_goes_with_what_it_holds() {
        let (a, b) = (TempDir::new().unwrap(), TempDir::new().unwrap());
        assert_ne!(a.path(), b.path());
        assert!(a.path().is_dir() && std::fs::read_dir(a.path()).unwrap().next().is_none());
        std::fs::create_dir_all(a.path().join("x/y")).unwrap();
        std::fs::write(a.path().join("x/y/z.txt"), b"z").unwrap();
        let gone = a.path().to_path_buf();
        drop(a);
        assert!(!gone.exists());
        assert!(b.path().is_dir());
    }
}
