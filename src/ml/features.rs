//! The paper's features. Approach 1: one row per marker of the level in a fixed id order
//! (tvec x, y, z, rvec x, y, z, detected flag; zeros when absent), flattened (49 × 7 = 343 for the
//! official field). Approach 2: one detected marker (id, rvec x, y, z, tvec x, y, z).

use serde::{Deserialize, Serialize};

/// A seen marker as datasets store it and the localizers read it: its id and its pose in the
/// camera frame (OpenCV rvec, tvec); the rest of a [`crate::vision::Observation`] is left out.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MarkerPose {
    pub id: u32,
    pub rvec: [f64; 3],
    pub tvec: [f64; 3],
}

impl From<&crate::vision::Observation> for MarkerPose {
    fn from(o: &crate::vision::Observation) -> Self {
        Self {
            id: o.id,
            rvec: o.rvec,
            tvec: o.tvec,
        }
    }
}

/// The marker ids of a level in the fixed order of approach 1's matrix (ascending).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Layout {
    pub ids: Vec<u32>,
}

pub const ROW: usize = 7;
pub const APPROACH2_LEN: usize = 7;

impl Layout {
    pub fn from_level(level: &crate::level::Level) -> Self {
        let mut ids: Vec<u32> = level.floor_markers.iter().map(|m| m.id).collect();
        ids.extend(level.wall_markers.iter().map(|m| m.id));
        ids.sort_unstable();
        Self { ids }
    }

    pub fn approach1_len(&self) -> usize {
        self.ids.len() * ROW
    }

    /// Approach 1's flattened matrix for one image. Markers not in the layout are ignored.
    pub fn approach1(&self, obs: &[MarkerPose]) -> Vec<f64> {
        let mut v = vec![0.0; self.approach1_len()];
        for o in obs {
            if let Ok(row) = self.ids.binary_search(&o.id) {
                let r = &mut v[row * ROW..(row + 1) * ROW];
                r[..3].copy_from_slice(&o.tvec);
                r[3..6].copy_from_slice(&o.rvec);
                r[6] = 1.0;
            }
        }
        v
    }
}

/// Approach 2's features of one marker: id, rvec, tvec.
pub fn approach2(o: &MarkerPose) -> [f64; APPROACH2_LEN] {
    [
        f64::from(o.id),
        o.rvec[0],
        o.rvec[1],
        o.rvec[2],
        o.tvec[0],
        o.tvec[1],
        o.tvec[2],
    ]
}
