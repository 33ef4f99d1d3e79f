//! Vision: ArUco dictionaries (data), and later the detector and marker pose.

pub mod dictionary;
