//! A run's history: what the localizers were given at every tick and what the camera saw at every
//! frame, kept so that a run can be looked at again and asked "what if".
//!
//! - **Again**: any frame can be rendered once more from its [`FrameRecord`] (the true pose, the
//!   parts' boxes and the frame's index, which seeds its pixel noise): the renderer is
//!   deterministic, so the picture is the one the detector read. The window's timeline shows it
//!   with the detections recorded for it.
//! - **What if**: [`Rerun`] feeds the recorded inputs to another [`Roster`] (other EKF noise and
//!   gate, another model), a few thousand ticks at a time so that a window stays responsive
//!   without a thread (the browser build has none). Given the run's own localizers it gives the
//!   run's own estimates, bit for bit (a test): the localizers see nothing but these inputs.
//!
//! The history is kept only where it is asked for (a [`History`] resource, recorded in
//! `SimSet::Telemetry` by `sim::plugin`); a headless match keeps none. Memory: about 60 bytes a
//! tick and 1–2 KB a frame (a three-minute attempt at 100 Hz and 30 frames/s: about 10 MB,
//! reckoned from the records' sizes).

use std::sync::Arc;

use bevy::prelude::Resource;

use super::EstimateLog;
use crate::camera::scene::PartBox;
use crate::localization::{Estimates, Motion, Roster, TickInput};
use crate::math::Pose2;
use crate::ml::features::MarkerPose;
use crate::vision::perception::FrameObservations;

/// One tick's inputs of the localizers, and the truth (for the reference only).
#[derive(Debug, Clone, PartialEq)]
pub struct InputRecord {
    pub tick: u64,
    pub time: f64,
    pub truth: Pose2,
    pub odometry: Motion,
    /// The frame taken this tick (an index into [`History::frames`]), if any.
    pub frame: Option<u32>,
}

/// One camera frame: enough to render it again, and what the detector found in it.
#[derive(Debug, Clone)]
pub struct FrameRecord {
    pub tick: u64,
    pub time: f64,
    /// The true pose it was taken from.
    pub robot_pose: Pose2,
    /// The frame's index in its run (it seeds the frame's pixel noise).
    pub index: u64,
    /// The parts where they stood.
    pub parts: Vec<PartBox>,
    /// The detections (absent when the run has no detector).
    pub observations: Option<Arc<FrameObservations>>,
    /// The same as markers the localizers were given.
    pub markers: Option<Arc<[MarkerPose]>>,
}

/// A run's history, one record per tick from its first (cleared when a new run starts).
#[derive(Debug, Clone, Default, Resource)]
pub struct History {
    pub ticks: Vec<InputRecord>,
    pub frames: Vec<FrameRecord>,
    /// How many runs began before this one in the same history (what was computed from an
    /// earlier run can tell it is stale).
    pub generation: u64,
}

impl History {
    /// Records tick `tick`; a `tick` not after the last one recorded starts a new run's history.
    pub fn record(&mut self, input: InputRecord, frame: Option<FrameRecord>) {
        if self
            .ticks
            .last()
            .is_some_and(|last| input.tick <= last.tick)
        {
            self.ticks.clear();
            self.frames.clear();
            self.generation += 1;
        }
        let mut input = input;
        input.frame = frame.map(|f| {
            self.frames.push(f);
            (self.frames.len() - 1) as u32
        });
        self.ticks.push(input);
    }

    /// The last tick recorded.
    pub fn last_tick(&self) -> Option<u64> {
        self.ticks.last().map(|t| t.tick)
    }

    /// The record of tick `tick`.
    pub fn at(&self, tick: u64) -> Option<&InputRecord> {
        let i = self.ticks.binary_search_by_key(&tick, |t| t.tick).ok()?;
        self.ticks.get(i)
    }

    /// The last frame taken at or before `tick`.
    pub fn frame_at(&self, tick: u64) -> Option<&FrameRecord> {
        let n = self.frames.partition_point(|f| f.tick <= tick);
        n.checked_sub(1).map(|i| &self.frames[i])
    }

    /// The markers the localizers were given at tick `i` (an index into `ticks`).
    fn markers(&self, i: usize) -> Option<&[MarkerPose]> {
        let f = self.ticks[i].frame?;
        self.frames[f as usize].markers.as_deref()
    }
}

/// The localizers run again over a [`History`], in steps.
pub struct Rerun {
    roster: Roster,
    next: usize,
    estimates: Estimates,
    /// The estimates so far, one record per tick of the history.
    pub log: EstimateLog,
}

impl Rerun {
    /// Runs `roster` (built for the run's start pose) over a history from its first tick.
    pub fn new(roster: Roster) -> Self {
        Self {
            roster,
            next: 0,
            estimates: Estimates::default(),
            log: EstimateLog::default(),
        }
    }

    /// Runs at most `max_ticks` more ticks of `history`; true when it has run them all.
    pub fn step(&mut self, history: &History, max_ticks: usize) -> bool {
        let end = (self.next + max_ticks).min(history.ticks.len());
        for i in self.next..end {
            let t = &history.ticks[i];
            let input = TickInput {
                odometry: t.odometry,
                markers: history.markers(i),
            };
            self.roster.update(&input, t.truth, &mut self.estimates);
            if !self.estimates.0.is_empty() {
                self.log.push(t.tick, t.time, &self.estimates);
            }
        }
        self.next = end;
        self.done(history)
    }

    /// Whether every tick of `history` has been run.
    pub fn done(&self, history: &History) -> bool {
        self.next >= history.ticks.len()
    }

    /// The fraction of `history` run so far.
    pub fn progress(&self, history: &History) -> f32 {
        if history.ticks.is_empty() {
            1.0
        } else {
            self.next as f32 / history.ticks.len() as f32
        }
    }
}

/// Each localizer's mean position error (m) against the truth over the ticks of `log` that
/// `history` holds (`None` for one that never gave an estimate), in `log.names`' order.
pub fn mean_errors(log: &EstimateLog, history: &History) -> Vec<Option<f64>> {
    let mut sums = vec![(0.0, 0usize); log.names.len()];
    for r in &log.records {
        let Some(t) = history.at(r.tick) else {
            continue;
        };
        for (s, e) in sums.iter_mut().zip(&r.estimates) {
            if let Some(e) = e {
                s.0 += crate::localization::pose_error(&e.pose, &t.truth).position;
                s.1 += 1;
            }
        }
    }
    sums.into_iter()
        .map(|(s, n)| (n > 0).then(|| s / n as f64))
        .collect()
}
