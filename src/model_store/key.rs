//! The default model's key: a hash of everything the model depends on, so that a model is never
//! used with a level, camera, renderer, detector or recipe it was not made from. A changed input
//! makes another key, so the store trains a model for it instead of steering with a stale one
//! (the v7/v8 mix-up CI once caught: two builds whose frames differed shared a file name, as the
//! name was a version someone had to remember to bump).
//!
//! What is hashed ([`inputs`]):
//! - the recipe ([`super::Ml2Training`]) and [`TRAINING`]: the dataset's grid and headings, the
//!   regressor, and the training code's constants (`marker-ridge`'s penalty, prior and
//!   reweighting, the noise bins); `TRAINING` names the training code itself (bump it when
//!   `recipe::train_ml2` or a regressor changes what it makes from the same rows);
//! - the level as parsed, the robot and the camera (every marker, wall, divider and part: the
//!   renderer draws them all, the robot's footprint decides which poses the dataset holds);
//! - the renderer and the detector, by what they do, not by a version: [`PROBES`] poses of the
//!   recipe's own dataset rendered and read now, their observations (as the dataset stores them)
//!   after the flip check, hashed. A change to either that moves a marker's corners changes the
//!   key, with no version to forget.
//!
//! The model file records its key (`Header::inputs`); the store refuses a file whose key is not
//! the one it looks for ([`crate::ml::MlError::Inputs`]), and so does the page for its
//! `model.bin`.

use crate::level::LoadedLevel;
use crate::localization::flips::{Flips, resolve_images};
use crate::ml::dataset::{Kind, Spec, observe, poses};

use super::Ml2Training;

/// The training code's version: bump it when the same rows would train another model.
/// 1: `marker-ridge` with its noise by distance (issue 31).
pub const TRAINING: u32 = 1;

/// How many of the dataset's poses fingerprint the renderer and the detector.
pub const PROBES: usize = 12;

/// The text [`key`] hashes (the fingerprint's hash in it): what the model depends on.
pub fn inputs(level: &LoadedLevel, recipe: &Ml2Training) -> String {
    format!(
        "training {TRAINING}; recipe {recipe:?}; marker-ridge alpha {} sigma {} {} irls {}; \
         noise bins {:?}; level {}; robot {}; camera {}; dictionary {}; frames {:016x}",
        crate::ml::marker_ridge::ALPHA,
        crate::ml::marker_ridge::SIGMA0,
        crate::ml::marker_ridge::SIGMA1,
        crate::ml::marker_ridge::IRLS_STEPS,
        crate::ml::model::NOISE_BIN_EDGES,
        json(&level.level),
        json(&level.robot),
        json(&level.camera),
        level.dictionary.name,
        fingerprint(level, recipe),
    )
}

/// The model's key: FNV-1a (64 bit) of [`inputs`], as 16 hex digits.
pub fn key(level: &LoadedLevel, recipe: &Ml2Training) -> String {
    format!("{:016x}", crate::io::fnv1a(inputs(level, recipe).bytes()))
}

/// The renderer's and the detector's fingerprint: [`PROBES`] poses spread over the recipe's
/// dataset, rendered and read on this thread (a few milliseconds each), their flip-checked
/// observations hashed.
pub fn fingerprint(level: &LoadedLevel, recipe: &Ml2Training) -> u64 {
    let mut spec = Spec::new(Kind::A);
    spec.grid = recipe.grid;
    spec.headings = recipe.headings;
    let all = poses(level, &spec);
    let step = (all.len() / PROBES).max(1);
    let probes: Vec<_> = all.iter().step_by(step).take(PROBES).copied().collect();
    let images: Vec<_> = observe(level, &probes).into_iter().flatten().collect();
    let (checked, _) = resolve_images(&Flips::new(level), &images);
    let mut text = String::new();
    for im in &checked {
        text += &format!("{} {:?}:", im.index, im.pose);
        for m in &im.markers {
            text += &format!(" {} {:?} {:?}", m.id, m.rvec, m.tvec);
        }
        text += "\n";
    }
    crate::io::fnv1a(text.bytes())
}

/// A value as JSON (serde_json's, fields in their declared order).
fn json<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_else(|e| format!("unserialisable: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model_store::ML2_DEFAULT;

    fn official() -> LoadedLevel {
        crate::level::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/levels/robotatfactory4.ron"
        )))
        .unwrap()
    }

    /// Each input the model depends on changes the key: a marker moved by a millimetre, a wall
    /// (not a marker: it occludes), the camera, the recipe; the same inputs give the same key.
    #[test]
    fn every_input_changes_the_key_and_the_same_inputs_keep_it() {
        let level = official();
        let k = key(&level, &ML2_DEFAULT);
        assert_eq!(k, key(&official(), &ML2_DEFAULT));
        let mut moved = official();
        moved.level.wall_markers[0].centre.0 += 0.001;
        let mut cam = official();
        cam.camera.fx += 1.0;
        let mut walls = official();
        walls.level.solids[0].max.2 += 0.01;
        let coarser = Ml2Training {
            headings: ML2_DEFAULT.headings + 1,
            ..ML2_DEFAULT
        };
        let keys = [
            key(&moved, &ML2_DEFAULT),
            key(&cam, &ML2_DEFAULT),
            key(&walls, &ML2_DEFAULT),
            key(&level, &coarser),
        ];
        for (i, other) in keys.iter().enumerate() {
            assert_ne!(other, &k, "input {i} did not change the key");
        }
    }

    /// The fingerprint sees the frames: the probes show markers (else it would hash nothing),
    /// and frames drawn otherwise (here the floor's print a little greyer, which moves the
    /// detector's sub-pixel corners) give another. (A camera whose principal point moves by a
    /// whole pixel does not: the frame shifts by that pixel and the pose, solved with the same
    /// point, is the same to the stored digits; the level's camera is hashed beside it.)
    #[test]
    fn the_fingerprint_reads_markers_from_rendered_frames() {
        let level = official();
        let mut spec = Spec::new(Kind::A);
        spec.grid = ML2_DEFAULT.grid;
        spec.headings = ML2_DEFAULT.headings;
        let all = poses(&level, &spec);
        let probes: Vec<_> = all
            .iter()
            .step_by(all.len() / PROBES)
            .take(PROBES)
            .copied()
            .collect();
        let seen = observe(&level, &probes).into_iter().flatten().count();
        assert!(
            seen >= PROBES / 2,
            "{seen} of {PROBES} probes show a marker"
        );
        let mut greyer = official();
        greyer.level.floor.albedo -= 0.05;
        assert_ne!(
            fingerprint(&level, &ML2_DEFAULT),
            fingerprint(&greyer, &ML2_DEFAULT)
        );
    }
}
