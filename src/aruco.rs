//! ArUco dictionaries as data. DICT_5X5_100 ships as `assets/dictionaries/dict_5x5_100.txt`, the
//! bit patterns checked against OpenCV (one marker per line: id, then the 25 inner bits row by row
//! from the printed top-left, 1 = white cell). The printed marker adds a one-cell black border, so
//! a marker is 7 × 7 cells.
//!
//! # OpenCV's byte layout (`Dictionary::bytesList`)
//! OpenCV stores each marker as a 1 × (4 · nbytes) row of `CV_8UC4`: for each of the four rotations
//! (0°, then 90°, 180° and 270° counter-clockwise: its rotation 1 takes cell (r, c) from
//! (c, n − 1 − r), `getByteListFromBits`) the `markerSize²` bits, read row-major from the top-left, are packed
//! most-significant-bit first into bytes; the last, partial byte keeps its remaining bits in its
//! low bits (for 5 × 5: bytes of 8, 8, 8 and 1 bit). Marker 0 of DICT_5X5_* at rotation 0 is
//! therefore `[162, 217, 94, 0]`. [`Dictionary::opencv_bytes`] reproduces that layout.
//!
//! Here a code is a `u32` whose bit 24 is the top-left cell and bit 0 the bottom-right.

use std::sync::OnceLock;

/// An ArUco dictionary: marker side in bits, correction capacity, and one code per id.
#[derive(Debug, Clone)]
pub struct Dictionary {
    pub name: &'static str,
    /// Inner bits per side (5 for DICT_5X5_*).
    pub marker_size: usize,
    /// OpenCV's `maxCorrectionBits` for this dictionary.
    pub max_correction_bits: u32,
    /// Each id's code in its four rotations (0 to 3 quarter turns clockwise; the printed code
    /// first), made once: the look-up compares every candidate against all of them.
    turned: Vec<[u32; 4]>,
}

/// A decoded marker: its id, how many quarter turns clockwise the observed bits are from the
/// printed pattern, and how many bits had to be corrected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Identified {
    pub id: u32,
    pub rotation: u8,
    pub hamming: u32,
}

const DICT_5X5_100_TXT: &str = include_str!("../assets/dictionaries/dict_5x5_100.txt");

impl Dictionary {
    /// Looks a dictionary up by OpenCV's name (`DICT_5X5_50`, `DICT_5X5_100`).
    pub fn by_name(name: &str) -> Option<&'static Dictionary> {
        match name {
            "DICT_5X5_100" => Some(dict_5x5_100()),
            "DICT_5X5_50" => Some(dict_5x5_50()),
            _ => None,
        }
    }

    /// Names accepted by [`Dictionary::by_name`].
    pub const NAMES: &'static [&'static str] = &["DICT_5X5_50", "DICT_5X5_100"];

    pub fn len(&self) -> usize {
        self.turned.len()
    }

    pub fn is_empty(&self) -> bool {
        self.turned.is_empty()
    }

    /// The printed code of `id` (rotation 0), or `None` outside the dictionary.
    pub fn code(&self, id: u32) -> Option<u32> {
        self.turned.get(id as usize).map(|t| t[0])
    }

    /// Whether the printed cell at (`row`, `col`) of the inner grid is white.
    pub fn bit(&self, code: u32, row: usize, col: usize) -> bool {
        let n = self.marker_size;
        (code >> (n * n - 1 - (row * n + col))) & 1 == 1
    }

    /// The code of the pattern rotated a quarter turn clockwise, as a camera would see the
    /// printed marker turned by 90°.
    pub fn rotate_cw(&self, code: u32) -> u32 {
        let n = self.marker_size;
        let mut out = 0u32;
        for r in 0..n {
            for c in 0..n {
                // Cell (r, c) of the rotated image comes from (n-1-c, r) of the original.
                if self.bit(code, n - 1 - c, r) {
                    out |= 1 << (n * n - 1 - (r * n + c));
                }
            }
        }
        out
    }

    /// Finds the id whose pattern, in one of the four rotations, is within `max_bits` bits of
    /// `observed`. Ties go to the lower id and rotation, as OpenCV's linear search does.
    pub fn identify(&self, observed: u32, max_bits: u32) -> Option<Identified> {
        let mut best: Option<Identified> = None;
        for (id, turned) in self.turned.iter().enumerate() {
            for (rotation, &rotated) in (0..4u8).zip(turned) {
                let hamming = (rotated ^ observed).count_ones();
                if hamming <= max_bits && best.is_none_or(|b| hamming < b.hamming) {
                    best = Some(Identified {
                        id: id as u32,
                        rotation,
                        hamming,
                    });
                }
            }
        }
        best
    }

    /// OpenCV's `bytesList` row for `id` (see the module doc).
    pub fn opencv_bytes(&self, id: u32) -> Option<Vec<u8>> {
        let n2 = self.marker_size * self.marker_size;
        let mut code = self.code(id)?;
        let mut out = Vec::new();
        for _ in 0..4 {
            let mut byte = 0u8;
            let mut filled = 0;
            for i in 0..n2 {
                byte = (byte << 1) | ((code >> (n2 - 1 - i)) & 1) as u8;
                filled += 1;
                if filled == 8 {
                    out.push(byte);
                    byte = 0;
                    filled = 0;
                }
            }
            if filled > 0 {
                out.push(byte);
            }
            // OpenCV's next rotation is a quarter turn counter-clockwise: three clockwise.
            for _ in 0..3 {
                code = self.rotate_cw(code);
            }
        }
        Some(out)
    }
}

fn parse(text: &str, name: &'static str, take: usize) -> Dictionary {
    // The text is compiled in and covered by tests; a malformed line is a build defect.
    let mut codes = Vec::new();
    for line in text.lines() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut parts = line.split_whitespace();
        let id: usize = parts
            .next()
            .and_then(|s| s.parse().ok())
            .unwrap_or(usize::MAX);
        let bits = parts.next().unwrap_or("");
        assert!(
            id == codes.len() && bits.len() == 25,
            "bad dictionary line: {line}"
        );
        let code = bits
            .bytes()
            .fold(0u32, |acc, b| (acc << 1) | u32::from(b == b'1'));
        codes.push(code);
    }
    codes.truncate(take);
    let mut d = Dictionary {
        name,
        marker_size: 5,
        max_correction_bits: 3,
        turned: Vec::new(),
    };
    d.turned = codes
        .iter()
        .map(|&code| {
            let mut t = [code; 4];
            for r in 1..4 {
                t[r] = d.rotate_cw(t[r - 1]);
            }
            t
        })
        .collect();
    d
}

/// FNV-1a (64-bit, [`crate::io::fnv1a`]) of OpenCV 4.6's byte table of DICT_5X5_100
/// (`bytesList`, 100 markers × 4 rotations × 4 bytes): what [`Dictionary::opencv_bytes`] must
/// give over ids 0..100.
pub const OPENCV_5X5_100_FNV: &str = "4b16e88c912d8688";

/// OpenCV's DICT_5X5_100.
pub fn dict_5x5_100() -> &'static Dictionary {
    static D: OnceLock<Dictionary> = OnceLock::new();
    D.get_or_init(|| parse(DICT_5X5_100_TXT, "DICT_5X5_100", 100))
}

/// OpenCV's DICT_5X5_50: the first 50 markers of DICT_5X5_100.
pub fn dict_5x5_50() -> &'static Dictionary {
    static D: OnceLock<Dictionary> = OnceLock::new();
    D.get_or_init(|| parse(DICT_5X5_100_TXT, "DICT_5X5_50", 50))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_id_round_trips_in_all_four_rotations() {
        let d = dict_5x5_100();
        assert_eq!(d.len(), 100);
        for id in 0..100 {
            let mut code = d.code(id).unwrap();
            for rotation in 0..4u8 {
                let found = d.identify(code, 0).expect("exact code must decode");
                assert_eq!((found.id, found.rotation, found.hamming), (id, rotation, 0));
                code = d.rotate_cw(code);
            }
            assert_eq!(
                code,
                d.code(id).unwrap(),
                "four quarter turns are the identity"
            );
        }
    }

    #[test]
    fn corrects_up_to_capacity_without_confusing_ids() {
        let d = dict_5x5_100();
        for id in 0..100 {
            let code = d.code(id).unwrap();
            // Flip 1, 2 and 3 cells: still the same id (capacity 3).
            for mask in [1u32 << 24, (1 << 24) | (1 << 12), (1 << 24) | (1 << 12) | 1] {
                let found = d.identify(code ^ mask, d.max_correction_bits).unwrap();
                assert_eq!(found.id, id, "id {id} with mask {mask:#x}");
                assert_eq!(found.hamming, mask.count_ones());
            }
        }
    }

    /// Issue 28: the whole table against OpenCV's, not only our own round trips (a wrong code
    /// would be drawn and read consistently by us). The constant is the FNV-1a of OpenCV 4.6's
    /// `getPredefinedDictionary(DICT_5X5_100).bytesList`; `tests/vision.rs` (feature `opencv`)
    /// checks it against OpenCV's table itself, and that table against ours byte for byte.
    #[test]
    fn the_whole_table_has_opencvs_checksum() {
        let d = dict_5x5_100();
        let bytes: Vec<u8> = (0..100)
            .flat_map(|id| d.opencv_bytes(id).unwrap())
            .collect();
        assert_eq!(bytes.len(), 1600);
        assert_eq!(
            format!("{:016x}", crate::io::fnv1a(bytes.iter().copied())),
            OPENCV_5X5_100_FNV
        );
    }

    #[test]
    fn opencv_byte_layout_of_marker_0() {
        let bytes = dict_5x5_100().opencv_bytes(0).unwrap();
        assert_eq!(bytes.len(), 16);
        assert_eq!(&bytes[..4], &[162, 217, 94, 0]);
    }

    #[test]
    fn dict_5x5_50_is_a_prefix() {
        assert_eq!(dict_5x5_50().len(), 50);
        assert_eq!(dict_5x5_50().code(49), dict_5x5_100().code(49));
        assert!(dict_5x5_50().code(50).is_none());
    }
}
