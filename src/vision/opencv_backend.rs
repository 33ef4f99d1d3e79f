//! OpenCV 4.6 as a second backend (feature `opencv`): `aruco::detectMarkers` with default
//! parameters, and `solvePnP(SOLVEPNP_IPPE_SQUARE)` for the pose, the paper's exact pipeline.
//! It is the yardstick for the pure-Rust detector; native only.

use glam::{DMat3, DVec2, DVec3};
use image::GrayImage;
use opencv::core::{Mat, Point2f, Point3f, Vector};
use opencv::prelude::*;
use opencv::{aruco, calib3d};

use super::pose::{MarkerPose, PoseSolution, reprojection_error};
use super::{Corners, VisionError};
use crate::aruco::Dictionary;
use crate::camera::CameraConfig;
use crate::camera::truth::marker_object_points;
use crate::math::matrix_from_rodrigues;

/// Makes OpenCV run on the calling thread only (for one-core benchmarks).
pub fn single_thread() -> Result<(), VisionError> {
    opencv::core::set_num_threads(1).map_err(cv)
}

fn cv(e: opencv::Error) -> VisionError {
    VisionError::OpenCv(e.to_string())
}

fn predefined(dict: &Dictionary) -> Result<i32, VisionError> {
    match dict.name {
        "DICT_5X5_50" => Ok(aruco::PREDEFINED_DICTIONARY_NAME::DICT_5X5_50 as i32),
        "DICT_5X5_100" => Ok(aruco::PREDEFINED_DICTIONARY_NAME::DICT_5X5_100 as i32),
        other => Err(VisionError::OpenCv(format!(
            "no OpenCV dictionary for {other}"
        ))),
    }
}

/// OpenCV's own byte table of `dict` (`getPredefinedDictionary(…).bytesList`): per marker, its
/// bits packed in each of the four rotations, as [`Dictionary::opencv_bytes`] packs ours.
pub fn predefined_bytes(dict: &Dictionary) -> Result<Vec<u8>, VisionError> {
    let dictionary = aruco::Dictionary::get(predefined(dict)?).map_err(cv)?;
    let table = dictionary.bytes_list();
    if !table.is_continuous() {
        return Err(VisionError::OpenCv("bytesList is not continuous".into()));
    }
    Ok(table.data_bytes().map_err(cv)?.to_vec())
}

/// `aruco::detectMarkers` with OpenCV's default parameters, or with `subpix` its
/// `CORNER_REFINE_SUBPIX` corner refinement (window, iterations and accuracy default).
pub fn detect(
    img: &GrayImage,
    dict: &Dictionary,
    subpix: bool,
) -> Result<Vec<Corners>, VisionError> {
    let mat = Mat::new_rows_cols_with_data(img.height() as i32, img.width() as i32, img.as_raw())
        .map_err(cv)?;
    let dictionary = aruco::Dictionary::get(predefined(dict)?).map_err(cv)?;
    let mut params = aruco::DetectorParameters::create().map_err(cv)?;
    if subpix {
        params.set_corner_refinement_method(aruco::CORNER_REFINE_SUBPIX);
    }
    let mut corners: Vector<Vector<Point2f>> = Vector::new();
    let mut ids: Vector<i32> = Vector::new();
    let mut rejected: Vector<Vector<Point2f>> = Vector::new();
    aruco::detect_markers(
        &mat,
        &dictionary,
        &mut corners,
        &mut ids,
        &params,
        &mut rejected,
    )
    .map_err(cv)?;
    let mut out = Vec::new();
    for (id, c) in ids.iter().zip(corners.iter()) {
        let p: Vec<DVec2> = c
            .iter()
            .map(|q| DVec2::new(f64::from(q.x), f64::from(q.y)))
            .collect();
        if p.len() == 4 && id >= 0 {
            out.push(Corners {
                id: id as u32,
                corners: [p[0], p[1], p[2], p[3]],
            });
        }
    }
    out.sort_by_key(|c| c.id);
    Ok(out)
}

/// `solvePnPGeneric(SOLVEPNP_IPPE_SQUARE)`: both solutions, the better first (what `solvePnP`
/// returns). Reprojection errors are recomputed in pixels with our projection.
pub fn solve_square(
    cam: &CameraConfig,
    corners: &[DVec2; 4],
    size: f64,
) -> Result<Option<MarkerPose>, VisionError> {
    let obj = marker_object_points(size);
    let object: Vector<Point3f> = obj
        .iter()
        .map(|p| Point3f::new(p.x as f32, p.y as f32, p.z as f32))
        .collect();
    let image: Vector<Point2f> = corners
        .iter()
        .map(|p| Point2f::new(p.x as f32, p.y as f32))
        .collect();
    let k = Mat::from_slice_2d(&[
        [cam.fx, 0.0, cam.cx],
        [0.0, cam.fy, cam.cy],
        [0.0, 0.0, 1.0],
    ])
    .map_err(cv)?;
    let dist = Mat::from_slice(&cam.distortion).map_err(cv)?;
    let mut rvecs: Vector<Mat> = Vector::new();
    let mut tvecs: Vector<Mat> = Vector::new();
    let mut errs = Mat::default();
    let n = calib3d::solve_pnp_generic(
        &object,
        &image,
        &k,
        &dist,
        &mut rvecs,
        &mut tvecs,
        false,
        calib3d::SolvePnPMethod::SOLVEPNP_IPPE_SQUARE,
        &Mat::default(),
        &Mat::default(),
        &mut errs,
    )
    .map_err(cv)?;
    let mut sols = Vec::new();
    for i in 0..n.max(0) as usize {
        let r = rvecs.get(i).map_err(cv)?;
        let t = tvecs.get(i).map_err(cv)?;
        let v = |m: &Mat, j: i32| m.at::<f64>(j).copied().map_err(cv);
        let rvec = [v(&r, 0)?, v(&r, 1)?, v(&r, 2)?];
        let tvec = [v(&t, 0)?, v(&t, 1)?, v(&t, 2)?];
        let rm: DMat3 = matrix_from_rodrigues(DVec3::from(rvec));
        sols.push(PoseSolution {
            rvec,
            tvec,
            reprojection_error: reprojection_error(cam, &rm, DVec3::from(tvec), &obj, corners),
        });
    }
    Ok(match sols.len() {
        0 => None,
        1 => Some(MarkerPose {
            best: sols[0],
            alternative: sols[0],
            ambiguous: false,
        }),
        _ => Some(MarkerPose {
            ambiguous: sols[1].reprojection_error < 2.0 * sols[0].reprojection_error + 0.2,
            best: sols[0],
            alternative: sols[1],
        }),
    })
}
