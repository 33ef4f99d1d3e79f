//! Where the application finds the models its localizers take: [`ModelStore`], a folder of model
//! files that makes the default one at first use (the cache folder from the environment, a
//! progress bar, the dataset rendered, the file written). The localizers themselves only take a
//! [`Model`] ([`crate::localization`] reads no environment and writes no file); the CLI, the
//! window and the tests each hold a store and hand its models on.
//!
//! The default model's recipe (what it is trained on, and why) is [`recipe`]; the store keys its
//! file by what the model was made from ([`key`]).

pub mod key;
pub mod recipe;

use std::ffi::OsString;
use std::path::{Path, PathBuf};

use crate::level::LoadedLevel;
use crate::ml::MlError;
use crate::ml::model::Model;
pub use recipe::{ML2_DEFAULT, Ml2Training, train_ml2};

/// The default model's file name for `level`: its kind and [`key::key`], the hash of everything
/// it depends on (the level, the camera, the renderer and the detector by what they make, the
/// recipe), so a model is never used with inputs it was not made from.
pub fn default_file_name(level: &LoadedLevel) -> String {
    default_file_name_for(&key::key(level, &ML2_DEFAULT))
}

/// The default model's file name for the key `key` ([`key::key`]).
pub fn default_file_name_for(key: &str) -> String {
    let kind = clap::ValueEnum::to_possible_value(&ML2_DEFAULT.kind).map_or_else(
        || format!("{:?}", ML2_DEFAULT.kind),
        |v| v.get_name().to_string(),
    );
    format!("ml2-{kind}-{key}.model")
}

/// A folder of model files: the default ML model is read from it, or trained and saved there at
/// first use.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelStore {
    dir: PathBuf,
}

impl ModelStore {
    /// The user's cache: `$RAFSIM_CACHE`, else `$XDG_CACHE_HOME/rafsim`, else `~/.cache/rafsim`.
    pub fn user() -> Self {
        Self::user_from(&|k| std::env::var_os(k))
    }

    /// [`Self::user`] with the environment read through `var`.
    pub fn user_from(var: &dyn Fn(&str) -> Option<OsString>) -> Self {
        let dir = if let Some(d) = var("RAFSIM_CACHE") {
            PathBuf::from(d)
        } else if let Some(d) = var("XDG_CACHE_HOME") {
            PathBuf::from(d).join("rafsim")
        } else {
            var("HOME").map_or_else(
                || PathBuf::from(".rafsim-cache"),
                |h| PathBuf::from(h).join(".cache/rafsim"),
            )
        };
        Self { dir }
    }

    /// The store in `dir` (tests keep their own, away from the user's).
    pub fn at(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The default ML approach 2 model for `level` ([`recipe`]), training it first if this store
    /// has none yet (a progress bar on the terminal; `log` tells the user what happens).
    pub fn default_ml2(&self, level: &LoadedLevel, log: &dyn Fn(&str)) -> Result<Model, MlError> {
        let key = key::key(level, &ML2_DEFAULT);
        let path = self.dir.join(default_file_name_for(&key));
        let read = |path: &Path| {
            let m = Model::load(path, Some(level.marker_set_hash()))?;
            m.check_inputs(&key).map_err(|e| e.in_file(path))?;
            Ok::<_, MlError>(m)
        };
        match read(&path) {
            Ok(m) => return Ok(m),
            Err(MlError::Io {
                kind: std::io::ErrorKind::NotFound,
                ..
            }) => log(&format!(
                "training the default ML model (first use; cached as {})",
                path.display()
            )),
            // Another format, other inputs, a damaged file: train it again.
            Err(e) if e.mended_by_making_again() => {
                log(&format!("{e}: training the default ML model again"))
            }
            Err(e) => return Err(e),
        }
        let bar = indicatif::ProgressBar::new(1000);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "default ML model: dataset A [{bar:40}] {percent} %, {eta} left",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        let started = bevy::platform::time::Instant::now();
        let trained = train_ml2(level, &ML2_DEFAULT, &|f| {
            bar.set_position((f * 1000.0) as u64);
        });
        bar.finish_and_clear();
        let (mut m, rows, train) = trained?;
        m.header.inputs = Some(key.clone());
        let sigma = m.header.residual_sigma.unwrap_or_default();
        // The noise near (docking) and far, beside the RMS that a few far views rule.
        let noise = |d: f64| {
            m.noise_at(d).map_or(String::new(), |s| {
                format!(", {:.1} mm at {d} m", 1e3 * s[0].max(s[1]))
            })
        };
        log(&format!(
            "default ML model: held-out RMS error {:.1} mm, {:.1} mm, {:.1} deg; noise by \
             distance{}{}",
            sigma[0] * 1e3,
            sigma[1] * 1e3,
            sigma[2].to_degrees(),
            noise(0.3),
            noise(1.0)
        ));
        std::fs::create_dir_all(&self.dir).map_err(|e| MlError::io(&self.dir, &e, &e))?;
        m.save(&path)?;
        log(&format!(
            "default ML model: trained on {train} of {rows} rows in {:.1} s ({:.1} s with its dataset)",
            m.header.train_seconds,
            started.elapsed().as_secs_f64()
        ));
        read(&path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_users_cache_is_rafsim_cache_then_xdg_then_home() {
        let env = |vars: &'static [(&'static str, &'static str)]| {
            move |k: &str| {
                vars.iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| OsString::from(v))
            }
        };
        let all = env(&[
            ("RAFSIM_CACHE", "/r"),
            ("XDG_CACHE_HOME", "/x"),
            ("HOME", "/h"),
        ]);
        assert_eq!(ModelStore::user_from(&all).dir(), Path::new("/r"));
        let xdg = env(&[("XDG_CACHE_HOME", "/x"), ("HOME", "/h")]);
        assert_eq!(ModelStore::user_from(&xdg).dir(), Path::new("/x/rafsim"));
        let home = env(&[("HOME", "/h")]);
        assert_eq!(
            ModelStore::user_from(&home).dir(),
            Path::new("/h/.cache/rafsim")
        );
        let none = env(&[]);
        assert_eq!(
            ModelStore::user_from(&none).dir(),
            Path::new(".rafsim-cache")
        );
    }

    /// A cached model the store cannot read for a reason training does not mend (here a folder
    /// in its place) is said, not trained over: the store would train for minutes and then fail
    /// to write it.
    #[test]
    fn an_unreadable_cache_entry_is_said_not_trained_over() {
        let level = crate::level::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/levels/robotatfactory4.ron"
        )))
        .unwrap();
        let dir = crate::io::TempDir::new().unwrap();
        let store = ModelStore::at(dir.path());
        let entry = dir.path().join(default_file_name(&level));
        std::fs::create_dir_all(&entry).unwrap();
        let said = std::cell::RefCell::new(Vec::new());
        let e = store
            .default_ml2(&level, &|m| said.borrow_mut().push(m.to_string()))
            .unwrap_err();
        assert!(
            matches!(&e, MlError::Io { path, .. } if path == &entry.display().to_string()),
            "{e:?}"
        );
        assert!(e.to_string().contains(": cannot read: "), "{e}");
        assert!(said.borrow().is_empty(), "{:?}", said.borrow());
    }
}
