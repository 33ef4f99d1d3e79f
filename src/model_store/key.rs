//! The default model's key: a hash of everything the model depends on, so that a model is never
//! used with a level, camera, renderer, detector or recipe it was not made from. A changed input
//! makes another key, so the store trains a model for it instead of steering with a stale one
//! (the v7/v8 mix-up CI once caught: two builds whose frames differed shared a file name, as the
//! name was a version someone had to remember to bump).
//!
//! What is hashed ([`inputs`]):
//! - the recipe ([`super::Ml2Training`]) and [`TRAINING`]: the dataset's grid and headings, the
//!   regressor, θ's encoding, the split, and the training code's constants (`marker-ridge`'s
//!   penalty, prior, reweighting and fewest rows; the noise bins, their fewest rows and the MAD
//!   factor; the flip check's gates); `TRAINING` names the training code itself (bump it when
//!   `recipe::train_ml2` or a regressor changes what it makes from the same rows and constants);
//! - the level as parsed but its name, the robot and the camera (every marker, wall, divider and
//!   part: the renderer draws them all, the robot's footprint decides which poses the dataset
//!   holds);
//! - the renderer and the detector, by what they do, not by a version: [`PROBES`] poses spread
//!   over the recipe's own dataset rendered and read now, their observations (as the dataset
//!   stores them) after the flip check, hashed. A change to either that moves the corners of a
//!   marker these probes see changes the key, with no version to forget; one that changes only
//!   views no probe has (a far or grazing view elsewhere) is not seen: bump [`TRAINING`] for
//!   such a change.
//!
//! The model file records its key (`Header::inputs`); the store refuses a file whose key is not
//! the one it looks for ([`crate::ml::MlError::Inputs`]), and so does the page for its
//! `model.bin`.

use crate::level::LoadedLevel;
use crate::localization::flips::{Flips, resolve_images};
use crate::math::Pose2;
use crate::ml::dataset::{observe, poses};

use super::Ml2Training;

/// The training code's version: bump it when the same rows would train another model.
/// 1: `marker-ridge` with its noise by distance (issue 31).
pub const TRAINING: u32 = 1;

/// How many of the dataset's poses fingerprint the renderer and the detector.
pub const PROBES: usize = 12;

/// The text [`key`] hashes (the fingerprint's hash in it): what the model depends on.
pub fn inputs(level: &LoadedLevel, recipe: &Ml2Training) -> String {
    use crate::ml::marker_ridge as mr;
    let flips = Flips::new(level);
    let frames = fingerprint_with(level, recipe, &flips);
    // The level's name is only a label: renaming a level keeps its model.
    let mut unnamed = level.level.clone();
    unnamed.name.clear();
    format!(
        "training {TRAINING}; recipe {recipe:?}; theta {:?}; split seed {} held out {} %; \
         marker-ridge alpha {} sigma {} {} irls {} tukey {} min rows {}; noise bins {:?} \
         min rows {} mad {}; flips {} deg {} m; level {}; robot {}; camera {}; dictionary {}; \
         frames {:016x}",
        super::recipe::THETA,
        super::recipe::SPLIT_SEED,
        crate::ml::dataset::HELD_OUT_PERCENT,
        mr::ALPHA,
        mr::SIGMA0,
        mr::SIGMA1,
        mr::IRLS_STEPS,
        mr::TUKEY_C,
        mr::MIN_ROWS,
        crate::ml::model::NOISE_BIN_EDGES,
        crate::ml::model::NOISE_BIN_MIN_ROWS,
        crate::ml::model::MAD_TO_SIGMA,
        flips.max_tilt_deg,
        flips.max_height_error,
        json(&unnamed),
        json(&level.robot),
        json(&level.camera),
        level.dictionary.name,
        frames,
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
    fingerprint_with(level, recipe, &Flips::new(level))
}

/// [`PROBES`] poses spread evenly over the recipe's dataset.
fn probes(level: &LoadedLevel, recipe: &Ml2Training) -> Vec<Pose2> {
    let all = poses(level, &recipe.spec());
    let step = (all.len() / PROBES).max(1);
    all.iter().step_by(step).take(PROBES).copied().collect()
}

/// [`fingerprint`] with the level's flip check already made.
fn fingerprint_with(level: &LoadedLevel, recipe: &Ml2Training, flips: &Flips) -> u64 {
    let images: Vec<_> = observe(level, &probes(level, recipe))
        .into_iter()
        .flatten()
        .collect();
    let (checked, _) = resolve_images(flips, &images);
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
    /// (not a marker: it occludes), the camera, the robot, the recipe; the same inputs give the
    /// same key, and so does the same level renamed.
    #[test]
    fn every_input_changes_the_key_and_the_same_inputs_keep_it() {
        let level = official();
        let k = key(&level, &ML2_DEFAULT);
        assert_eq!(k, key(&official(), &ML2_DEFAULT));
        let mut renamed = official();
        renamed.level.name = "my field".into();
        assert_eq!(k, key(&renamed, &ML2_DEFAULT));
        let mut moved = official();
        moved.level.wall_markers[0].centre.0 += 0.001;
        let mut cam = official();
        cam.camera.fx += 1.0;
        let mut walls = official();
        walls.level.solids[0].max.2 += 0.01;
        let mut robot = official();
        robot.robot.body[0] += 0.01;
        let coarser = Ml2Training {
            headings: ML2_DEFAULT.headings + 1,
            ..ML2_DEFAULT
        };
        let keys = [
            key(&moved, &ML2_DEFAULT),
            key(&cam, &ML2_DEFAULT),
            key(&walls, &ML2_DEFAULT),
            key(&robot, &ML2_DEFAULT),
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
        let seen = observe(&level, &probes(&level, &ML2_DEFAULT))
            .into_iter()
            .flatten()
            .count();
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
