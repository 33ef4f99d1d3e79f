//! The rules of a round as data: which parts, what counts as placed, how long machines take, the
//! time limit and the penalties. Rule text: `shared/field-spec.md` §4–§6; where the rules are
//! silent, the choice and its reason is written beside the default, and collected in
//! `docs/rules.md`.

use serde::{Deserialize, Serialize};

use crate::io::Invalid;
use crate::level::{PartKind, SlotKind};

/// The referee's settings for a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Rules {
    /// How far (m) a placed part's footprint may reach past its slot's footprint on every side.
    /// The print's outlines are 59 × 89 mm around a 60 × 90 mm part, so no part could ever be
    /// inside them; the 20 mm default is the slack the dividers leave (130 mm clear width for a
    /// 90 mm part: ±20 mm), i.e. a part counts whenever it stands squarely between its dividers.
    pub placement_tolerance: f64,
    /// Largest tilt (deg) of a placed part: a part leaning on a divider is not placed.
    pub max_tilt_deg: f64,
    /// Speed (m/s) below which a released part is at rest.
    pub rest_speed: f64,
    /// Seconds a machine takes to process a part. The rules leave it to be announced before the
    /// competition (§4); 5 s is ours.
    pub processing_delay: f64,
    /// Seconds of a run from its clock start; the slot is 10 minutes (§6).
    pub time_limit: f64,
    /// Seconds after the start of the simulation at which the referee lets the run begin; the
    /// factory server answers `STOP` until then.
    pub start_delay: f64,
    /// Seconds from the start of one attempt to the start of the next in a slot, at least
    /// (rounds 2 and 3: consecutive attempts start at least one minute apart, §6): an attempt
    /// takes this much of the slot's time or its run time, whichever is longer.
    pub attempt_gap: f64,
    pub penalties: Penalties,
}

impl Default for Rules {
    fn default() -> Self {
        Self {
            placement_tolerance: 0.02,
            max_tilt_deg: 5.0,
            rest_speed: 0.005,
            processing_delay: 5.0,
            time_limit: 600.0,
            start_delay: 0.5,
            attempt_gap: 60.0,
            penalties: Penalties::default(),
        }
    }
}

/// Time penalties (s) added to a run's time. The rules name "additional time penalization" but
/// give no values in any version (§6): every default is 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Penalties {
    /// The robot's footprint not wholly inside the start area at the start.
    pub start_outside_area: f64,
    /// Per part that ends the run knocked over (tilted more than 45°).
    pub part_knocked_over: f64,
    /// Per part that ends the run outside every slot.
    pub part_outside_slots: f64,
}

impl Rules {
    pub fn validate(&self) -> Result<(), Invalid> {
        let checks = [
            ("placement_tolerance", self.placement_tolerance, 0.0, 0.1),
            ("max_tilt_deg", self.max_tilt_deg, 0.0, 45.0),
            ("rest_speed", self.rest_speed, 0.0, 1.0),
            ("processing_delay", self.processing_delay, 0.0, 600.0),
            ("time_limit", self.time_limit, 1e-3, 3600.0),
            ("start_delay", self.start_delay, 0.0, 60.0),
            ("attempt_gap", self.attempt_gap, 0.0, 600.0),
            (
                "penalties.start_outside_area",
                self.penalties.start_outside_area,
                0.0,
                3600.0,
            ),
            (
                "penalties.part_knocked_over",
                self.penalties.part_knocked_over,
                0.0,
                3600.0,
            ),
            (
                "penalties.part_outside_slots",
                self.penalties.part_outside_slots,
                0.0,
                3600.0,
            ),
        ];
        for (name, v, lo, hi) in checks {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(format!("{name} must be in [{lo}, {hi}], got {v}").into());
            }
        }
        Ok(())
    }
}

/// The part mix of a round (§6): round 1 four Blue; round 2 two Blue and two Green; round 3 one
/// Blue, two Green and one Red (the mixes 5dpo report as usual; the rules only say "some").
pub fn round_mix(round: u8) -> Option<Vec<PartKind>> {
    use PartKind::*;
    match round {
        1 => Some(vec![Blue, Blue, Blue, Blue]),
        2 => Some(vec![Blue, Blue, Green, Green]),
        3 => Some(vec![Blue, Green, Green, Red]),
        _ => None,
    }
}

/// How many times a part that starts as `kind` can be correctly placed over its life (§6: Blue
/// once, Green twice, Red three times).
pub fn placements_allowed(kind: PartKind) -> u32 {
    match kind {
        PartKind::Blue => 1,
        PartKind::Green => 2,
        PartKind::Red => 3,
    }
}

/// The best score of a mix: every part carried to the end of its chain.
pub fn max_score(mix: &[PartKind]) -> u32 {
    mix.iter().map(|&k| placements_allowed(k)).sum()
}

/// Whether a part of `kind` is correctly placed in a slot of `slot`: Red into machine A's
/// input, Green into machine B's input (the rules' §8.3 table; in round 2 too), Blue into the
/// outgoing warehouse.
pub fn correct_place(kind: PartKind, slot: SlotKind) -> bool {
    matches!(
        (kind, slot),
        (PartKind::Red, SlotKind::MachineAInput)
            | (PartKind::Green, SlotKind::MachineBInput)
            | (PartKind::Blue, SlotKind::Outgoing)
    )
}

/// What a machine input makes of a part: machine A turns Red into Green, machine B Green into
/// Blue; anything else is not processed.
pub fn processed(kind: PartKind, slot: SlotKind) -> Option<(PartKind, SlotKind)> {
    match (kind, slot) {
        (PartKind::Red, SlotKind::MachineAInput) => {
            Some((PartKind::Green, SlotKind::MachineAOutput))
        }
        (PartKind::Green, SlotKind::MachineBInput) => {
            Some((PartKind::Blue, SlotKind::MachineBOutput))
        }
        _ => None,
    }
}

/// The factory server's letter for a part type.
pub fn letter(kind: Option<PartKind>) -> char {
    match kind {
        Some(PartKind::Blue) => 'B',
        Some(PartKind::Green) => 'G',
        Some(PartKind::Red) => 'R',
        None => 'X',
    }
}

/// The part type of a factory server letter (`X`, or anything else, for none).
pub fn kind_of_letter(letter: char) -> Option<PartKind> {
    match letter {
        'B' => Some(PartKind::Blue),
        'G' => Some(PartKind::Green),
        'R' => Some(PartKind::Red),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maxima_are_the_rules() {
        for (round, max) in [(1, 4), (2, 6), (3, 8)] {
            assert_eq!(max_score(&round_mix(round).unwrap()), max);
        }
        assert!(round_mix(4).is_none());
    }

    #[test]
    fn only_the_chain_is_correct() {
        assert!(correct_place(PartKind::Red, SlotKind::MachineAInput));
        assert!(!correct_place(PartKind::Red, SlotKind::MachineBInput));
        assert!(!correct_place(PartKind::Green, SlotKind::MachineAInput));
        assert!(!correct_place(PartKind::Blue, SlotKind::MachineBInput));
        assert!(!correct_place(PartKind::Blue, SlotKind::Incoming));
        assert!(processed(PartKind::Blue, SlotKind::MachineBInput).is_none());
        assert_eq!(
            processed(PartKind::Red, SlotKind::MachineAInput),
            Some((PartKind::Green, SlotKind::MachineAOutput))
        );
    }

    #[test]
    fn letters_round_trip() {
        for k in [
            None,
            Some(PartKind::Blue),
            Some(PartKind::Green),
            Some(PartKind::Red),
        ] {
            assert_eq!(kind_of_letter(letter(k)), k);
        }
    }

    #[test]
    fn defaults_validate() {
        Rules::default().validate().unwrap();
        let bad = Rules {
            time_limit: f64::NAN,
            ..Rules::default()
        };
        assert!(bad.validate().is_err());
        // Finite values outside their range are refused too, naming the field and its range.
        for (rules, says) in [
            (
                Rules {
                    placement_tolerance: 0.2,
                    ..Rules::default()
                },
                "placement_tolerance must be in [0, 0.1], got 0.2",
            ),
            (
                Rules {
                    time_limit: 0.0,
                    ..Rules::default()
                },
                "time_limit must be in [0.001, 3600], got 0",
            ),
            (
                Rules {
                    penalties: Penalties {
                        part_outside_slots: -1.0,
                        ..Penalties::default()
                    },
                    ..Rules::default()
                },
                "penalties.part_outside_slots must be in [0, 3600], got -1",
            ),
        ] {
            let e = rules.validate().expect_err(says).to_string();
            assert!(e.contains(says), "{e}");
        }
    }
}
