//! The referee: watches the parts after every physics step and applies the rules. A part is
//! *placed* in a slot when it is released, at rest, upright and its footprint lies inside the
//! slot's (grown by the tolerance); each placement is judged once, when it happens. Correct
//! placements score (Red into machine A's input, Green into machine B's, Blue into the outgoing
//! warehouse), each part at most as often as its starting type allows and never twice as the
//! same type. A machine's input holding a part it can process hands it, after the processing
//! delay, to the output slot behind it as the next type, as a referee would move it by hand.
//!
//! Also keeps the run's clock: it starts at the first answer of the factory server that is not
//! `STOP` (the rules' Fig 6.1), or, when nobody asks, at the referee's go; the run ends when every
//! part has reached the end of its chain or the time limit passes.

use crate::math::det::DetMath;
use glam::{DVec2, DVec3};
use serde::Serialize;

use super::rules::{self, Rules};
use crate::level::{Level, PartKind, PartSlot, SlotKind};
use crate::physics::Physics;

/// One judged placement or machine step, for the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScoreEvent {
    pub tick: u64,
    /// Seconds since the run's clock started (negative before it).
    pub time: f64,
    pub part: usize,
    pub slot: String,
    pub kind: PartKind,
    pub points: u32,
    pub what: String,
}

/// What the referee knows of one part.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PartRecord {
    /// Its type at the start (sets how often it may score).
    pub initial: PartKind,
    pub kind: PartKind,
    pub scored: u32,
    /// The types it has scored as.
    scored_as: Vec<PartKind>,
    /// The slot of its latest judged placement, while it stays in it.
    #[serde(skip)]
    placed_in: Option<usize>,
}

#[derive(Debug, Clone, PartialEq)]
struct Job {
    part: usize,
    input: usize,
    output: usize,
    done_tick: u64,
}

/// How a run ended, as the referee sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Finish {
    /// Every part at the end of its chain (all Blue, in the outgoing warehouse).
    Complete,
    /// The time limit passed.
    TimeLimit,
}

/// The referee of one run.
#[derive(Debug, Clone, bevy::prelude::Resource)]
pub struct Referee {
    pub rules: Rules,
    slots: Vec<PartSlot>,
    slot_yaw: Vec<f64>,
    pub parts: Vec<PartRecord>,
    pub events: Vec<ScoreEvent>,
    jobs: Vec<Job>,
    pub score: u32,
    pub max_score: u32,
    tick_hz: u32,
    /// The tick from which the factory server answers.
    pub go_tick: u64,
    /// The tick the run's clock started.
    pub clock_start: Option<u64>,
    /// A start tick imposed from outside (a replay), used instead of the factory's.
    forced_start: Option<u64>,
    pub finish: Option<(Finish, u64)>,
    /// Each slot's part type now, as the factory server reports it.
    pub board: Vec<Option<PartKind>>,
    /// Whether the robot moved before the go.
    pub false_start: bool,
    /// Whether the robot's footprint was inside the start area at the start.
    pub started_inside: bool,
}

impl Referee {
    /// A referee for a run of `mix` (the parts' types in spawn order) on `level`.
    pub fn new(
        level: &Level,
        rules: Rules,
        mix: &[PartKind],
        tick_hz: u32,
        started_inside: bool,
        forced_start: Option<u64>,
    ) -> Self {
        let go_tick = (rules.start_delay * f64::from(tick_hz)).round() as u64;
        Self {
            slots: level.slots.clone(),
            slot_yaw: level.slots.iter().map(|s| level.slot_yaw(s)).collect(),
            parts: mix
                .iter()
                .map(|&k| PartRecord {
                    initial: k,
                    kind: k,
                    scored: 0,
                    scored_as: Vec::new(),
                    placed_in: None,
                })
                .collect(),
            events: Vec::new(),
            jobs: Vec::new(),
            score: 0,
            max_score: rules::max_score(mix),
            tick_hz,
            go_tick,
            clock_start: None,
            forced_start,
            finish: None,
            board: vec![None; level.slots.len()],
            false_start: false,
            started_inside,
            rules,
        }
    }

    pub fn slots(&self) -> &[PartSlot] {
        &self.slots
    }

    /// Whether the factory server has been told to answer (the referee's go).
    pub fn go(&self, tick: u64) -> bool {
        tick >= self.go_tick
    }

    /// Seconds of the run so far (0 before its clock starts).
    pub fn run_time(&self, tick: u64) -> f64 {
        let end = self.finish.map_or(tick, |(_, t)| t);
        self.clock_start.map_or(0.0, |s| {
            end.saturating_sub(s) as f64 / f64::from(self.tick_hz)
        })
    }

    /// Seconds left in the run.
    pub fn seconds_left(&self, tick: u64) -> f64 {
        (self.rules.time_limit - self.run_time(tick)).max(0.0)
    }

    fn time_of(&self, tick: u64) -> f64 {
        let start = self.clock_start.unwrap_or(self.go_tick);
        (tick as f64 - start as f64) / f64::from(self.tick_hz)
    }

    /// The factory server gave its first real answer at `tick`.
    pub fn answered(&mut self, tick: u64) {
        if self.clock_start.is_none() && self.forced_start.is_none() && self.go(tick) {
            self.clock_start = Some(tick);
        }
    }

    /// One tick after the physics step: the clock, placements, scoring, the machines, the board.
    pub fn update(&mut self, tick: u64, physics: &mut Physics, robot_moving: bool) {
        if let Some(s) = self.forced_start
            && tick >= s
        {
            self.clock_start.get_or_insert(s);
        }
        if robot_moving && !self.go(tick) {
            self.false_start = true;
        }
        if robot_moving && self.clock_start.is_none() && self.go(tick) {
            // Nobody asked the factory: the clock runs from the go.
            self.clock_start = Some(self.forced_start.unwrap_or(self.go_tick));
        }
        if self.finish.is_some() {
            return;
        }
        let held = physics.held();
        let poses = physics.part_poses();
        for (i, pose) in poses.iter().enumerate().take(self.parts.len()) {
            let inside = (held != Some(i))
                .then(|| self.footprint_slot(physics, i, &pose.centre, &pose.rotation))
                .flatten();
            let (speed, spin) = physics.part_speed(i);
            let at_rest = speed < self.rules.rest_speed && spin < 0.05;
            let upright = pose.rotation.z_axis.z >= self.rules.max_tilt_deg.to_radians().det_cos();
            let placed = inside.filter(|_| at_rest && upright);
            let rec = &mut self.parts[i];
            if rec.placed_in.is_some() && inside != rec.placed_in {
                rec.placed_in = None; // taken out (or knocked out) of its slot
            }
            if let Some(s) = placed
                && rec.placed_in != Some(s)
            {
                rec.placed_in = Some(s);
                self.judge(tick, i, s);
            }
        }
        self.run_machines(tick, physics);
        self.board = self.occupancy(physics);
        let complete = self.parts.iter().all(|p| {
            p.kind == PartKind::Blue
                && p.placed_in
                    .is_some_and(|s| self.slots[s].kind == SlotKind::Outgoing)
        });
        if complete && !self.parts.is_empty() {
            self.finish = Some((Finish::Complete, tick));
        } else if self.clock_start.is_some() && self.seconds_left(tick) <= 0.0 {
            self.finish = Some((Finish::TimeLimit, tick));
        }
    }

    /// The slot whose grown footprint holds part `i`'s whole footprint, if any.
    fn footprint_slot(
        &self,
        physics: &Physics,
        i: usize,
        centre: &DVec3,
        rotation: &glam::DMat3,
    ) -> Option<usize> {
        let half = physics.parts.get(i)?.half;
        let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(sx, sy)| {
            let c = *centre + *rotation * DVec3::new(sx * half.x, sy * half.y, 0.0);
            DVec2::new(c.x, c.y)
        });
        let tol = self.rules.placement_tolerance;
        self.slots
            .iter()
            .position(|s| corners.iter().all(|c| s.contains(c.x, c.y, tol)))
    }

    fn judge(&mut self, tick: u64, i: usize, s: usize) {
        let slot = &self.slots[s];
        let rec = &mut self.parts[i];
        let kind = rec.kind;
        let (points, what) = if rules::correct_place(kind, slot.kind) {
            if rec.scored_as.contains(&kind) {
                (0, format!("placed again as {kind:?}: scores only once"))
            } else if rec.scored >= rules::placements_allowed(rec.initial) {
                (0, format!("{:?} part has scored its limit", rec.initial))
            } else {
                rec.scored += 1;
                rec.scored_as.push(kind);
                (1, "correctly placed".to_string())
            }
        } else {
            match slot.kind {
                // Back in the warehouse, or in a machine's output (where the referee puts
                // processed parts): nothing to judge.
                SlotKind::Incoming | SlotKind::MachineAOutput | SlotKind::MachineBOutput => return,
                _ => (0, format!("wrong place for a {kind:?} part")),
            }
        };
        self.score += points;
        let name = slot.name.clone();
        if let Some((_, out_kind)) = rules::processed(kind, slot.kind) {
            let out = self.output_behind(s, out_kind);
            if let Some(output) = out {
                let delay = (self.rules.processing_delay * f64::from(self.tick_hz)).round() as u64;
                self.jobs.push(Job {
                    part: i,
                    input: s,
                    output,
                    done_tick: tick + delay,
                });
            }
        }
        let time = self.time_of(tick);
        self.events.push(ScoreEvent {
            tick,
            time,
            part: i,
            slot: name,
            kind,
            points,
            what,
        });
    }

    /// The output slot of the same machine nearest to input slot `s`.
    fn output_behind(&self, s: usize, kind: SlotKind) -> Option<usize> {
        let (x, y) = self.slots[s].centre;
        (0..self.slots.len())
            .filter(|&o| self.slots[o].kind == kind)
            .min_by(|&a, &b| {
                let d = |i: usize| self.slots[i].distance_to(x, y);
                d(a).total_cmp(&d(b))
            })
    }

    fn run_machines(&mut self, tick: u64, physics: &mut Physics) {
        let mut k = 0;
        while k < self.jobs.len() {
            let job = self.jobs[k].clone();
            if self.parts[job.part].placed_in != Some(job.input) {
                self.jobs.remove(k); // taken out before the machine was done
                continue;
            }
            let free = self
                .occupant(job.output, &physics.part_poses(), physics.held())
                .is_none();
            if tick >= job.done_tick && free {
                let input_kind = self.slots[job.input].kind;
                let kind = self.parts[job.part].kind;
                if let Some((new, _)) = rules::processed(kind, input_kind) {
                    let out = &self.slots[job.output];
                    physics.place_part(
                        job.part,
                        out.centre.0,
                        out.centre.1,
                        self.slot_yaw[job.output],
                        new,
                    );
                    self.parts[job.part].kind = new;
                    self.parts[job.part].placed_in = None;
                    let time = self.time_of(tick);
                    self.events.push(ScoreEvent {
                        tick,
                        time,
                        part: job.part,
                        slot: out.name.clone(),
                        kind: new,
                        points: 0,
                        what: format!("processed: {kind:?} into {new:?}"),
                    });
                }
                self.jobs.remove(k);
                continue;
            }
            k += 1;
        }
    }

    /// Each slot's part, as the factory server sees it: a part not held whose centre lies in
    /// the slot's grown footprint.
    pub fn occupancy(&self, physics: &Physics) -> Vec<Option<PartKind>> {
        let (poses, held) = (physics.part_poses(), physics.held());
        (0..self.slots.len())
            .map(|s| self.occupant(s, &poses, held))
            .collect()
    }

    /// The type of the part (not `held`) standing in slot `s`, given every part's pose.
    fn occupant(
        &self,
        s: usize,
        poses: &[crate::physics::PartPose],
        held: Option<usize>,
    ) -> Option<PartKind> {
        let slot = &self.slots[s];
        poses
            .iter()
            .enumerate()
            .filter(|(i, _)| held != Some(*i))
            .find(|(_, p)| {
                slot.contains(p.centre.x, p.centre.y, self.rules.placement_tolerance)
                    && p.centre.z < 0.2
            })
            .and_then(|(i, _)| self.parts.get(i).map(|r| r.kind))
    }

    /// The first slot whose footprint, grown by the placement tolerance, holds the floor point.
    pub fn slot_at(&self, x: f64, y: f64) -> Option<&PartSlot> {
        self.slots
            .iter()
            .find(|s| s.contains(x, y, self.rules.placement_tolerance))
    }

    /// The four letters of the slots of `kinds` in level order (the rules' slot order).
    pub fn letters(&self, kinds: &[SlotKind]) -> String {
        self.slots
            .iter()
            .zip(&self.board)
            .filter(|(s, _)| kinds.contains(&s.kind))
            .map(|(_, k)| rules::letter(*k))
            .collect()
    }

    /// Time penalties at the end of the run, with what each is for.
    pub fn penalties(&self, physics: &Physics) -> Vec<(String, f64)> {
        let p = &self.rules.penalties;
        let mut out = Vec::new();
        if !self.started_inside && p.start_outside_area > 0.0 {
            out.push(("start outside the start area".into(), p.start_outside_area));
        }
        let poses = physics.part_poses();
        for (i, pose) in poses.iter().enumerate() {
            if pose.rotation.z_axis.z < std::f64::consts::FRAC_1_SQRT_2 && p.part_knocked_over > 0.0
            {
                out.push((format!("part {i} knocked over"), p.part_knocked_over));
            }
            let in_slot = self.slot_at(pose.centre.x, pose.centre.y).is_some();
            if !in_slot && physics.held() != Some(i) && p.part_outside_slots > 0.0 {
                out.push((format!("part {i} outside every slot"), p.part_outside_slots));
            }
        }
        out
    }

    /// Parts in the outgoing warehouse now (the first tie-break).
    pub fn parts_in_outgoing(&self) -> usize {
        self.slots
            .iter()
            .zip(&self.board)
            .filter(|(s, k)| s.kind == SlotKind::Outgoing && k.is_some())
            .count()
    }
}
