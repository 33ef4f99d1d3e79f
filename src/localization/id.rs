//! [`LocalizerId`]: which localizer, the key of a run's estimates, logs, reports, plots and
//! scenario files. Written as its name (`"analytic-ekf"`) wherever it is stored, so every file
//! and report reads as before; an unknown name is an error that lists the known ones.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// One kind of localizer (the truth among them: it is a column of every log and report).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum LocalizerId {
    /// The true pose (the reference, not an estimator).
    Truth,
    /// Dead reckoning from the start pose.
    Odometry,
    /// The analytic EKF on the level's marker map.
    AnalyticEkf,
    /// ML approach 1: one estimate per frame from every marker seen.
    Ml1,
    /// ML approach 2: the mean of the per-marker estimates.
    Ml2,
    /// ML approach 2 as the EKF's measurement.
    Ml2Ekf,
}

impl LocalizerId {
    /// Every localizer, in the order reports and rosters list them.
    pub const ALL: [Self; 6] = [
        Self::Truth,
        Self::Odometry,
        Self::AnalyticEkf,
        Self::Ml1,
        Self::Ml2,
        Self::Ml2Ekf,
    ];

    /// Its name in files, reports and logs.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Truth => "truth",
            Self::Odometry => "odometry",
            Self::AnalyticEkf => "analytic-ekf",
            Self::Ml1 => "ml1",
            Self::Ml2 => "ml2",
            Self::Ml2Ekf => "ml2-ekf",
        }
    }

    /// Whether it needs an ML model.
    pub const fn needs_model(self) -> bool {
        matches!(self, Self::Ml1 | Self::Ml2 | Self::Ml2Ekf)
    }

    /// Whether it reads the camera (the truth and odometry do not).
    pub const fn uses_camera(self) -> bool {
        !matches!(self, Self::Truth | Self::Odometry)
    }
}

impl fmt::Display for LocalizerId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.name())
    }
}

/// An unknown localizer's name; says which ones there are.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownLocalizer(pub String);

impl fmt::Display for UnknownLocalizer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let known: Vec<&str> = LocalizerId::ALL.iter().map(|l| l.name()).collect();
        write!(
            f,
            "unknown localizer `{}` (known: {})",
            self.0,
            known.join(", ")
        )
    }
}

impl std::error::Error for UnknownLocalizer {}

impl FromStr for LocalizerId {
    type Err = UnknownLocalizer;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|l| l.name() == s)
            .ok_or_else(|| UnknownLocalizer(s.to_string()))
    }
}

impl Serialize for LocalizerId {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for LocalizerId {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_reads_back_and_an_unknown_one_lists_the_known() {
        for l in LocalizerId::ALL {
            assert_eq!(l.name().parse::<LocalizerId>(), Ok(l));
            assert_eq!(serde_json::to_string(&l).unwrap(), format!("\"{l}\""));
            assert_eq!(
                ron::from_str::<LocalizerId>(&format!("\"{l}\"")).unwrap(),
                l
            );
        }
        // Widths and alignment apply, as to the name's own string (the match summary's table).
        assert_eq!(format!("[{:<14}]", LocalizerId::Ml2Ekf), "[ml2-ekf       ]");
        assert_eq!(format!("[{:>8}]", LocalizerId::Ml2), "[     ml2]");
        let e = "lidar".parse::<LocalizerId>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown localizer `lidar` (known: truth, odometry, analytic-ekf, ml1, ml2, ml2-ekf)"
        );
        assert!(ron::from_str::<LocalizerId>("\"Truth\"").is_err());
    }
}
