//! Vision: the pure-Rust ArUco detector, marker pose (IPPE), and what the localizers receive:
//! [`Observation`]s, one per marker seen. The `opencv` feature adds OpenCV 4.6 as a second backend,
//! the yardstick for ours. The dictionaries are data in [`crate::aruco`].
//!
//! Owns pixels → markers → poses. Knows nothing of the ECS (see `plugin` for that) or of levels:
//! it is given a dictionary, marker sizes ([`crate::field::marker_sizes`]) and a camera.

pub mod contours;
pub mod detect;
pub mod geometry;
#[cfg(feature = "opencv")]
pub mod opencv_backend;
pub mod perception;
pub mod pose;

use std::collections::HashMap;

use glam::DVec2;
use image::GrayImage;
use serde::{Deserialize, Serialize};

use crate::aruco::Dictionary;
use crate::camera::CameraConfig;
use crate::camera::render::Frame;
use detect::{DetectorParams, detect};

/// One marker seen in one frame, with its pose in the camera frame (OpenCV conventions).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Observation {
    pub id: u32,
    /// Printed top-left, top-right, bottom-right, bottom-left (px, OpenCV convention).
    pub corners: [[f64; 2]; 4],
    pub rvec: [f64; 3],
    pub tvec: [f64; 3],
    /// RMS reprojection error of the chosen pose (px).
    pub reprojection_error: f64,
    /// Whether the two planar pose solutions explain the corners about equally well.
    pub ambiguous: bool,
    /// The other IPPE solution.
    pub alternative: pose::PoseSolution,
}

/// Which detector runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
pub enum Backend {
    /// The pure-Rust detector (every platform).
    #[default]
    Rust,
    /// OpenCV 4.6's `aruco::detectMarkers` with default parameters and
    /// `solvePnP(SOLVEPNP_IPPE_SQUARE)` (feature `opencv`).
    Opencv,
    /// [`Backend::Opencv`] with `cornerRefinementMethod = CORNER_REFINE_SUBPIX` (OpenCV's
    /// default is no refinement: its corners are the contour's pixels), the other parameters
    /// default (feature `opencv`).
    OpencvSubpix,
}

impl Backend {
    /// Whether this is one of OpenCV's (built with the `opencv` feature only).
    pub fn is_opencv(self) -> bool {
        matches!(self, Backend::Opencv | Backend::OpencvSubpix)
    }

    /// Its name in tables and the window.
    pub fn label(self) -> &'static str {
        match self {
            Backend::Rust => "Rust",
            Backend::Opencv => "OpenCV",
            Backend::OpencvSubpix => "OpenCV SUBPIX",
        }
    }
}

/// Marker sides by id, and the side used for ids not listed.
#[derive(Debug, Clone, Default)]
pub struct MarkerSizes {
    pub by_id: HashMap<u32, f64>,
    pub default: Option<f64>,
}

impl MarkerSizes {
    /// Sides by id (a later pair for the same id wins).
    pub fn from_sizes(sizes: impl IntoIterator<Item = (u32, f64)>) -> Self {
        Self {
            by_id: sizes.into_iter().collect(),
            default: None,
        }
    }

    pub fn uniform(size: f64) -> Self {
        Self {
            by_id: HashMap::new(),
            default: Some(size),
        }
    }

    pub fn get(&self, id: u32) -> Option<f64> {
        self.by_id.get(&id).copied().or(self.default)
    }
}

/// A vision failure: a backend that is not built, or an image that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    #[error("backend `opencv` is not built in: rebuild with `--features opencv`")]
    BackendMissing,
    #[error("OpenCV: {0}")]
    OpenCv(String),
}

/// An image file that cannot be used, and why.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct ImageFileError {
    pub path: String,
    pub message: String,
}

impl ImageFileError {
    fn new(path: &std::path::Path, message: String) -> Self {
        Self {
            path: path.display().to_string(),
            message,
        }
    }
}

/// The most pixels an image given to the detector may have: 50 megapixels (a 16-megapixel phone
/// photo, an 8K frame at 33). The detector needs about 6 bytes a pixel besides the image.
pub const MAX_IMAGE_PIXELS: u64 = 50_000_000;

/// Loads an image as 8-bit grey, refusing what cannot be used: unreadable files, images under
/// 16 px a side, and images over [`MAX_IMAGE_PIXELS`] (checked from the header, before anything is
/// decoded: a small file can claim a huge image).
pub fn load_gray(path: &std::path::Path) -> Result<GrayImage, ImageFileError> {
    let decoder = image::ImageReader::open(path)
        .map_err(|e| ImageFileError::new(path, format!("cannot read: {e}")))?
        .with_guessed_format()
        .map_err(|e| ImageFileError::new(path, format!("cannot read: {e}")))?
        .into_decoder()
        .map_err(|e| ImageFileError::new(path, format!("not a readable image: {e}")))?;
    let (w, h) = image::ImageDecoder::dimensions(&decoder);
    if u64::from(w) * u64::from(h) > MAX_IMAGE_PIXELS {
        return Err(ImageFileError::new(
            path,
            format!(
                "image is {w}x{h} ({:.0} megapixels), more than the detector takes ({} \
                 megapixels): scale it down",
                (u64::from(w) * u64::from(h)) as f64 / 1e6,
                MAX_IMAGE_PIXELS / 1_000_000
            ),
        ));
    }
    let img = image::DynamicImage::from_decoder(decoder)
        .map_err(|e| ImageFileError::new(path, format!("not a readable image: {e}")))?;
    if img.width() < 16 || img.height() < 16 {
        return Err(ImageFileError::new(
            path,
            format!(
                "image is {}x{}, too small to hold a marker",
                img.width(),
                img.height()
            ),
        ));
    }
    // Grey, colour, with or without alpha, 8 or 16 bit or float: all converted to 8-bit grey.
    match img {
        image::DynamicImage::ImageLuma8(g) => Ok(g),
        other => Ok(other.to_luma8()),
    }
}

/// Detector + pose, configured once.
#[derive(Debug, Clone)]
pub struct Vision {
    pub backend: Backend,
    pub dictionary: &'static Dictionary,
    pub params: DetectorParams,
    pub sizes: MarkerSizes,
}

/// Corners of one detection (before pose).
#[derive(Debug, Clone, PartialEq)]
pub struct Corners {
    pub id: u32,
    pub corners: [DVec2; 4],
}

impl Vision {
    pub fn new(backend: Backend, dictionary: &'static Dictionary, sizes: MarkerSizes) -> Self {
        Self {
            backend,
            dictionary,
            params: DetectorParams::default(),
            sizes,
        }
    }

    /// Detected ids and corners.
    pub fn detect_corners(&self, img: &GrayImage) -> Result<Vec<Corners>, VisionError> {
        match self.backend {
            Backend::Rust => Ok(detect(img, self.dictionary, &self.params)
                .into_iter()
                .map(|d| Corners {
                    id: d.id,
                    corners: d.corners,
                })
                .collect()),
            #[cfg(feature = "opencv")]
            Backend::Opencv => opencv_backend::detect(img, self.dictionary, false),
            #[cfg(feature = "opencv")]
            Backend::OpencvSubpix => opencv_backend::detect(img, self.dictionary, true),
            #[cfg(not(feature = "opencv"))]
            Backend::Opencv | Backend::OpencvSubpix => Err(VisionError::BackendMissing),
        }
    }

    /// The candidates the pure-Rust detector found and could not read as a marker (with either
    /// backend: OpenCV's own rejected list is not exposed), corners clockwise.
    pub fn rejected(&self, img: &GrayImage) -> Vec<[DVec2; 4]> {
        detect::detect_with_rejected(img, self.dictionary, &self.params).1
    }

    /// Detections with poses. Markers of unknown size get no pose and are left out.
    pub fn observe(
        &self,
        img: &GrayImage,
        cam: &CameraConfig,
    ) -> Result<Vec<Observation>, VisionError> {
        let mut out = Vec::new();
        for c in self.detect_corners(img)? {
            let Some(size) = self.sizes.get(c.id) else {
                continue;
            };
            let pose = match self.backend {
                #[cfg(feature = "opencv")]
                Backend::Opencv | Backend::OpencvSubpix => {
                    opencv_backend::solve_square(cam, &c.corners, size)?
                }
                _ => pose::solve_square(cam, &c.corners, size),
            };
            if let Some(p) = pose {
                out.push(Observation {
                    id: c.id,
                    corners: c.corners.map(|q| [q.x, q.y]),
                    rvec: p.best.rvec,
                    tvec: p.best.tvec,
                    reprojection_error: p.best.reprojection_error,
                    ambiguous: p.ambiguous,
                    alternative: p.alternative,
                });
            }
        }
        Ok(out)
    }
}

/// A rendered frame as an `image` buffer.
pub fn frame_image(f: &Frame) -> GrayImage {
    // Frame guarantees pixels.len() == width * height.
    GrayImage::from_raw(f.width, f.height, f.pixels.clone())
        .unwrap_or_else(|| GrayImage::new(f.width, f.height))
}
