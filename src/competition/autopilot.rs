//! The autopilot: plays a round the way a team's robot would, seeing the world only through the
//! estimate of the localizer it is given, the factory server and its magnet's current sense.
//!
//! It waits for the server's first real answer, reads the slots' colours, and then repeats: pick
//! the next job (a processed part waiting in a machine's output first, so machines are never
//! blocked, then the warehouse's parts, longest chain first: Red, Green, Blue; ties to the nearest),
//! plan a path to the slot's docking point on the level's map (solids and the parts the server
//! reports, inflated by the robot's radius, [`super::planner`]), follow it (pure pursuit), turn
//! square to the slot, creep in with the magnet on until it holds the part (or back out and try
//! again when it does not), carry it to a free destination the same way, creep in until the part
//! stands on the slot, release and back out. When it is sure of nothing (no estimate, or a
//! position σ above a few centimetres) it stops and turns on the spot until markers fix it;
//! between, it slows down as σ grows.

use crate::math::det;
use crate::math::det::DetMath;
use std::sync::Arc;

use glam::DVec2;

use super::factory::Request;
use super::planner::{Grid, Rect};
use crate::control::{ControlInput, Controller, MakeController};
use crate::level::{LoadedLevel, PartKind, SlotKind};
use crate::localization::LocalizerId;
use crate::math::{Pose2, wrap_angle};
use crate::robot::DriveCommand;

/// How the autopilot drives, and which localizer it believes.
#[derive(Debug, Clone, PartialEq)]
pub struct AutopilotSetup {
    /// The localizer whose estimate it steers on.
    pub localizer: LocalizerId,
    /// Cruise speed (m/s) on free paths.
    pub cruise: f64,
    /// Speed (m/s) in the last centimetres of a dock.
    pub dock_speed: f64,
    /// Top turn rate (rad/s).
    pub max_turn: f64,
}

impl Default for AutopilotSetup {
    fn default() -> Self {
        Self {
            localizer: LocalizerId::AnalyticEkf,
            cruise: 0.6,
            dock_speed: 0.12,
            max_turn: 5.0,
        }
    }
}

impl MakeController for AutopilotSetup {
    fn make(&self, level: &Arc<LoadedLevel>) -> Box<dyn Controller> {
        Box::new(Autopilot::new(self.clone(), level.clone()))
    }

    /// The truth scenarios' autopilot steers on the truth.
    fn sees_truth(&self) -> bool {
        self.localizer == LocalizerId::Truth
    }
}

/// Gap left between the docking point and the slot, turned square (m).
const APPROACH: f64 = 0.12;
/// Grid cell (m).
const CELL: f64 = 0.01;
/// Tries at a grab before the part is given up.
const GRAB_TRIES: u32 = 3;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Leg {
    Pick,
    Drop,
}

#[derive(Debug, Clone, PartialEq)]
enum Phase {
    /// Asking the server until it answers.
    WaitGo,
    /// Choosing the next job.
    Decide,
    /// Waiting for a machine, then deciding again.
    Wait { until: u64 },
    /// Following a path to a docking point, then turning square; `best` is the least distance
    /// left so far and `since` when it was reached (stuck for two seconds: back off, replan).
    Travel {
        path: Vec<DVec2>,
        heading: f64,
        best: f64,
        since: u64,
    },
    /// Backing off from whatever stopped it, then planning again.
    Unstick { until: u64 },
    /// Creeping into the slot; `best` is the least distance left so far, `since` the tick it
    /// was reached (no progress for a while: the robot pushes against something).
    Dock { start: DVec2, best: f64, since: u64 },
    /// Backing out to the docking point.
    Backout,
    /// Nothing left to do.
    Done,
}

/// A job: a part from one slot to another.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Job {
    from: usize,
    to: usize,
}

/// The autopilot controller.
pub struct Autopilot {
    setup: AutopilotSetup,
    level: Arc<LoadedLevel>,
    phase: Phase,
    job: Option<Job>,
    leg: Leg,
    tries: u32,
    /// Slots the server last reported, in level order.
    board: Vec<Option<PartKind>>,
    /// Slots given up on (a part that could not be grabbed).
    skipped: Vec<usize>,
    magnet: bool,
    /// The slot of the latest dock, which a back-out leaves.
    last_slot: Option<usize>,
    /// The tick being decided.
    now: u64,
    /// What it did, in order (for the report and for debugging).
    pub log: Vec<String>,
}

/// Where a robot stands to serve a slot: the point its axle reaches when its front touches a
/// part standing in it, the heading square to it, and the opening direction.
#[derive(Debug, Clone, Copy)]
struct Dock {
    contact: DVec2,
    heading: f64,
    opening: DVec2,
}

impl Autopilot {
    /// Steer on another localizer from the next tick on (the plan stays).
    pub fn set_localizer(&mut self, id: LocalizerId) {
        self.setup.localizer = id;
    }

    pub fn new(setup: AutopilotSetup, level: Arc<LoadedLevel>) -> Self {
        let n = level.level.slots.len();
        Self {
            setup,
            level,
            phase: Phase::WaitGo,
            job: None,
            leg: Leg::Pick,
            tries: 0,
            board: vec![None; n],
            skipped: Vec::new(),
            magnet: false,
            last_slot: None,
            now: 0,
            log: Vec::new(),
        }
    }

    fn dock(&self, slot: usize) -> Dock {
        let lv = &self.level.level;
        let s = &lv.slots[slot];
        let (ox, oy) = lv.slot_opening(s);
        let opening = DVec2::new(ox, oy);
        let depth = lv.part.size.1;
        let contact = DVec2::new(s.centre.0, s.centre.1)
            + opening * (depth / 2.0 + self.level.robot.front() + 0.001);
        Dock {
            contact,
            heading: det::to_angle(-opening),
            opening,
        }
    }

    fn read_board(&mut self, input: &ControlInput) -> bool {
        let Some(desk) = input.factory else {
            return false;
        };
        let lv = &self.level.level;
        for (request, word) in Request::SLOTS {
            let Some(answer) = desk.ask(word) else {
                return false;
            };
            if answer == "STOP" {
                return false;
            }
            let kinds = request.slot_kinds();
            let slots = (0..lv.slots.len()).filter(|&i| kinds.contains(&lv.slots[i].kind));
            for (i, ch) in slots.zip(answer.chars()) {
                self.board[i] = super::rules::kind_of_letter(ch);
            }
        }
        true
    }

    /// The next job from the board, or `None`.
    fn choose(&self, here: DVec2) -> Option<Job> {
        let lv = &self.level.level;
        let kind_of = |i: usize| lv.slots[i].kind;
        let free = |k: SlotKind| -> Vec<usize> {
            (0..lv.slots.len())
                .filter(|&i| kind_of(i) == k && self.board[i].is_none())
                .collect()
        };
        let dist = |i: usize| {
            let c = lv.slots[i].centre;
            (DVec2::new(c.0, c.1) - here).length()
        };
        let nearest_from = |cands: Vec<usize>, from: usize| -> Option<usize> {
            let (x, y) = lv.slots[from].centre;
            cands.into_iter().min_by(|&a, &b| {
                let d = |i: usize| lv.slots[i].distance_to(x, y);
                d(a).total_cmp(&d(b))
            })
        };
        let destination = |kind: PartKind, from: usize| -> Option<usize> {
            match kind {
                PartKind::Blue => nearest_from(free(SlotKind::Outgoing), from),
                PartKind::Green => nearest_from(free(SlotKind::MachineBInput), from),
                PartKind::Red => nearest_from(free(SlotKind::MachineAInput), from),
            }
        };
        let mut best: Option<(u32, f64, Job)> = None;
        for i in 0..lv.slots.len() {
            let Some(kind) = self.board[i] else { continue };
            if self.skipped.contains(&i) {
                continue;
            }
            let priority = match (kind_of(i), kind) {
                (SlotKind::MachineAOutput | SlotKind::MachineBOutput, _) => 0,
                (SlotKind::Incoming, PartKind::Red) => 1,
                (SlotKind::Incoming, PartKind::Green) => 2,
                (SlotKind::Incoming, PartKind::Blue) => 3,
                _ => continue, // parts in machine inputs or the outgoing warehouse stay
            };
            let Some(to) = destination(kind, i) else {
                continue;
            };
            let d = dist(i);
            if best.is_none_or(|(p, bd, _)| (priority, d) < (p, bd)) {
                best = Some((priority, d, Job { from: i, to }));
            }
        }
        best.map(|(_, _, j)| j)
    }

    /// Whether a machine still holds a part in an input (a job will appear in its output).
    fn machines_busy(&self) -> bool {
        let slots = &self.level.level.slots;
        slots
            .iter()
            .zip(&self.board)
            .any(|(s, k)| k.is_some_and(|k| super::rules::processed(k, s.kind).is_some()))
    }

    fn grid(&self, carrying: bool) -> Grid {
        let lv = &self.level.level;
        let r = &self.level.robot;
        let (hl, hw) = (r.body[0] / 2.0, r.body[1] / 2.0);
        let body = (hl + r.body_offset.abs()).det_hypot(hw);
        let radius = if carrying {
            let front = r.front() + lv.part.size.1;
            body.max(front.det_hypot(lv.part.size.0 / 2.0))
        } else {
            body
        } + 0.01;
        // Parts the server reports, where they stand.
        let parts: Vec<Rect> = (0..lv.slots.len())
            .filter(|&i| self.board[i].is_some() && Some(i) != self.job.map(|j| j.from))
            .map(|i| {
                let s = &lv.slots[i];
                let c = DVec2::new(s.centre.0, s.centre.1);
                let h = DVec2::new(s.footprint.0, s.footprint.1) / 2.0;
                (c - h, c + h)
            })
            .collect();
        // 1 cm cells on the official field; coarser on a large one, so a plan stays bounded
        // (at most about 400 cells a side).
        let side = lv.floor.size.0.max(lv.floor.size.1);
        Grid::new(lv, radius, CELL.max(side / 400.0), &parts)
    }

    fn target_slot(&self) -> Option<usize> {
        self.job.map(|j| match self.leg {
            Leg::Pick => j.from,
            Leg::Drop => j.to,
        })
    }

    /// Plans the way to the current leg's docking point.
    fn travel_to_leg(&mut self, here: DVec2) {
        let Some(slot) = self.target_slot() else {
            self.phase = Phase::Decide;
            return;
        };
        let dock = self.dock(slot);
        let goal = dock.contact + dock.opening * APPROACH;
        let grid = self.grid(self.leg == Leg::Drop);
        match grid.plan(here, goal) {
            Some(path) => {
                self.phase = Phase::Travel {
                    path,
                    heading: dock.heading,
                    best: f64::INFINITY,
                    since: self.now,
                }
            }
            None => {
                self.log.push(format!(
                    "no path to {}: giving the job up",
                    self.level.level.slots[slot].name
                ));
                if let Some(j) = self.job.take() {
                    self.skipped.push(j.from);
                }
                self.phase = Phase::Decide;
            }
        }
    }

    /// Lost: turn on the spot towards the nearest marker far enough ahead for the camera to see
    /// (by the estimate, which is still roughly right), then hold still for the frames to fix
    /// it; keep turning if none does.
    fn look_for_markers(&self, pose: &crate::math::Pose2, input: &ControlInput) -> DriveCommand {
        let lv = &self.level.level;
        let here = DVec2::new(pose.x, pose.y);
        let floor = lv
            .floor_markers
            .iter()
            .map(|m| DVec2::new(m.centre.0, m.centre.1));
        let wall = lv
            .wall_markers
            .iter()
            .map(|m| DVec2::new(m.centre.0, m.centre.1));
        let target = floor
            .chain(wall)
            .filter(|m| (*m - here).length() > 0.25)
            .min_by(|a, b| (*a - here).length().total_cmp(&(*b - here).length()));
        let Some(t) = target else {
            return DriveCommand::from_twist(0.0, 1.0, input.robot.track);
        };
        let err = wrap_angle(det::to_angle(t - here) - pose.theta);
        if err.abs() < 0.15 {
            // Facing it: a slow sweep so the next frames see it from a few angles.
            return DriveCommand::from_twist(0.0, 0.3, input.robot.track);
        }
        self.turn_command(err, input)
    }

    fn turn_command(&self, err: f64, input: &ControlInput) -> DriveCommand {
        let omega =
            (8.0 * err + 0.4 * err.signum()).clamp(-self.setup.max_turn, self.setup.max_turn);
        DriveCommand::from_twist(0.0, omega, input.robot.track)
    }

    fn step(&mut self, input: &ControlInput) -> DriveCommand {
        let track = input.robot.track;
        self.now = input.tick;
        if self.phase == Phase::WaitGo {
            // The robot "should not move until it receives the parts colors information".
            if self.read_board(input) {
                self.log
                    .push(format!("tick {}: the factory answers", input.tick));
                self.phase = Phase::Decide;
            }
            return DriveCommand::STOP;
        }
        let est = match self.setup.localizer {
            LocalizerId::Truth => input.truth,
            l => input.estimates.get(l),
        };
        let Some(est) = est else {
            // No estimate yet: turn on the spot until markers give one.
            return DriveCommand::from_twist(0.0, 1.0, track);
        };
        let pose = est.pose;
        let here = DVec2::new(pose.x, pose.y);
        let sigma = est.covariance[0][0]
            .max(est.covariance[1][1])
            .max(0.0)
            .sqrt();
        let lost = sigma > 0.08 || !sigma.is_finite();
        let confidence = (0.02 / sigma.max(1e-9)).clamp(0.3, 1.0);
        match self.phase.clone() {
            Phase::WaitGo => DriveCommand::STOP,
            Phase::Decide => self.decide(input, here),
            Phase::Wait { until } => {
                if input.tick >= until {
                    self.phase = Phase::Decide;
                }
                DriveCommand::STOP
            }
            Phase::Travel {
                path,
                heading,
                best,
                since,
            } => {
                if lost {
                    return self.look_for_markers(&pose, input);
                }
                self.travel(input, &pose, confidence, (&path, heading, best, since))
            }
            Phase::Dock { start, best, since } => self.docking(input, &pose, start, best, since),
            Phase::Backout => self.backout(input, &pose),
            Phase::Unstick { until } => {
                if input.tick >= until {
                    self.phase = Phase::Decide;
                    return DriveCommand::STOP;
                }
                DriveCommand::from_twist(-0.15, 0.0, track)
            }
            Phase::Done => DriveCommand::STOP,
        }
    }

    /// Choosing the next job from the board (or waiting for a machine, or done).
    fn decide(&mut self, input: &ControlInput, here: DVec2) -> DriveCommand {
        self.read_board(input);
        if self.job.is_some() {
            // A grab to retry or a part to carry on.
            self.travel_to_leg(here);
            return DriveCommand::STOP;
        }
        match self.choose(here) {
            Some(job) => {
                let lv = &self.level.level;
                self.log.push(format!(
                    "tick {}: {} -> {}",
                    input.tick, lv.slots[job.from].name, lv.slots[job.to].name
                ));
                self.job = Some(job);
                self.leg = Leg::Pick;
                self.tries = 0;
                self.travel_to_leg(here);
            }
            None if self.machines_busy() => {
                self.phase = Phase::Wait {
                    until: input.tick + 10,
                };
            }
            None => {
                self.log.push(format!("tick {}: done", input.tick));
                self.phase = Phase::Done;
            }
        }
        DriveCommand::STOP
    }

    /// Following the path to a docking point, then turning square to the slot; backing off when
    /// no progress is made for two seconds. `leg`: the path, the heading at its end, the best
    /// distance left so far and the tick it was reached.
    fn travel(
        &mut self,
        input: &ControlInput,
        pose: &Pose2,
        confidence: f64,
        (path, heading, best, since): (&[DVec2], f64, f64, u64),
    ) -> DriveCommand {
        let track = input.robot.track;
        let here = DVec2::new(pose.x, pose.y);
        let goal = *path.last().unwrap_or(&here);
        let to_goal = goal - here;
        let remaining = path_remaining(path, here) + to_goal.length().min(0.01);
        if remaining < best - 0.005 {
            self.phase = Phase::Travel {
                path: path.to_vec(),
                heading,
                best: remaining,
                since: input.tick,
            };
        } else if input.tick > since + 200 && to_goal.length() >= 0.01 {
            self.log
                .push(format!("tick {}: stuck, backing off", input.tick));
            self.phase = Phase::Unstick {
                until: input.tick + 60,
            };
            return DriveCommand::STOP;
        }
        if to_goal.length() < 0.01 {
            let err = wrap_angle(heading - pose.theta);
            if err.abs() < 0.03 && input.wheels.left.abs() + input.wheels.right.abs() < 0.1 {
                self.phase = Phase::Dock {
                    start: here,
                    best: f64::INFINITY,
                    since: input.tick,
                };
                return DriveCommand::STOP;
            }
            return self.turn_command(err, input);
        }
        if to_goal.length() < 0.06 {
            // The last centimetres: straight at the point, turning on the spot first.
            let alpha = wrap_angle(det::to_angle(to_goal) - pose.theta);
            if alpha.abs() > 0.35 {
                return self.turn_command(alpha, input);
            }
            let v = (1.5 * to_goal.length() + 0.03) * alpha.det_cos();
            return DriveCommand::from_twist(v, 4.0 * alpha, track);
        }
        let target = pursuit_point(path, here, 0.12);
        let d = target - here;
        let alpha = wrap_angle(det::to_angle(d) - pose.theta);
        if alpha.abs() > 0.7 {
            return self.turn_command(alpha, input);
        }
        // Brake to stop at the goal: v² = 2 a s with a gentle a.
        let v = (self.setup.cruise * confidence).min((2.0 * 0.8 * remaining).sqrt() + 0.02)
            * alpha.det_cos();
        let l = d.length().max(0.02);
        let omega = (2.0 * v * alpha.det_sin() / l + 2.0 * alpha)
            .clamp(-self.setup.max_turn, self.setup.max_turn);
        DriveCommand::from_twist(v, omega, track)
    }

    /// Straight in to the slot, square, working the magnet: grab (or miss and retry) or release.
    fn docking(
        &mut self,
        input: &ControlInput,
        pose: &Pose2,
        start: DVec2,
        best: f64,
        since: u64,
    ) -> DriveCommand {
        let track = input.robot.track;
        let here = DVec2::new(pose.x, pose.y);
        let Some(slot) = self.target_slot() else {
            self.phase = Phase::Decide;
            return DriveCommand::STOP;
        };
        let dock = self.dock(slot);
        let forward = -dock.opening;
        // Along: how far the axle still is from the contact point; across: off the line.
        let rel = here - dock.contact;
        let along = -rel.dot(forward);
        let across = rel.perp_dot(forward);
        let heading_err = wrap_angle(dock.heading - pose.theta);
        let travelled = (here - start).dot(forward);
        let omega = (4.0 * heading_err + 20.0 * across).clamp(-1.5, 1.5);
        if along < best - 0.001 {
            self.phase = Phase::Dock {
                start,
                best: along,
                since: input.tick,
            };
        }
        // Half a second without a millimetre of progress: blocked.
        let stalled = input.tick > since + 50 && along >= best - 0.001;
        match self.leg {
            Leg::Pick => {
                self.magnet = true;
                if input.holding {
                    self.log.push(format!("tick {}: holding", input.tick));
                    self.leg = Leg::Drop;
                    self.phase = Phase::Backout;
                    return DriveCommand::STOP;
                }
                if travelled > APPROACH + 0.03 || stalled {
                    self.tries += 1;
                    self.magnet = false;
                    self.log.push(format!(
                        "tick {}: missed the grab (try {})",
                        input.tick, self.tries
                    ));
                    if self.tries >= GRAB_TRIES
                        && let Some(j) = self.job.take()
                    {
                        self.skipped.push(j.from);
                    }
                    self.phase = Phase::Backout;
                    return DriveCommand::STOP;
                }
                let v = (self.setup.dock_speed + 2.0 * along.max(0.0)).min(self.setup.cruise * 0.5);
                DriveCommand::from_twist(v, omega, track)
            }
            Leg::Drop => {
                if !input.holding {
                    // Lost the part on the way: choose again from what the server says.
                    self.log
                        .push(format!("tick {}: dropped the part", input.tick));
                    self.job = None;
                    self.magnet = false;
                    self.phase = Phase::Backout;
                    return DriveCommand::STOP;
                }
                if along <= 0.003 || stalled || travelled > APPROACH + 0.02 {
                    self.magnet = false;
                    self.log.push(format!(
                        "tick {}: released at {}",
                        input.tick, self.level.level.slots[slot].name
                    ));
                    self.job = None;
                    self.phase = Phase::Backout;
                    return DriveCommand::STOP;
                }
                let v = (self.setup.dock_speed * 0.5 + 2.0 * along).min(self.setup.cruise * 0.5);
                DriveCommand::from_twist(v, omega, track)
            }
        }
    }

    /// Backing out of the slot just served to its docking point.
    fn backout(&mut self, input: &ControlInput, pose: &Pose2) -> DriveCommand {
        let track = input.robot.track;
        let here = DVec2::new(pose.x, pose.y);
        // Back to the docking point of the slot just served (or the job's next leg's
        // slot when the grab missed: then its own docking point).
        let slot = self.last_slot.unwrap_or(0);
        let dock = self.dock(slot);
        let rel = here - dock.contact;
        let out = rel.dot(dock.opening);
        if out >= APPROACH * 0.8 {
            self.phase = Phase::Decide;
            return DriveCommand::STOP;
        }
        let heading_err = wrap_angle(dock.heading - pose.theta);
        DriveCommand::from_twist(-0.25, 3.0 * heading_err, track)
    }
}

/// The point `lookahead` ahead along `path` of the path point nearest to `p`.
fn pursuit_point(path: &[DVec2], p: DVec2, lookahead: f64) -> DVec2 {
    let (seg, t) = nearest_on_path(path, p);
    let mut left = lookahead;
    let mut at = path[seg].lerp(path[(seg + 1).min(path.len() - 1)], t);
    for k in seg..path.len().saturating_sub(1) {
        let end = path[k + 1];
        let d = (end - at).length();
        if d >= left {
            return at + (end - at) * (left / d.max(1e-12));
        }
        left -= d;
        at = end;
    }
    *path.last().unwrap_or(&p)
}

fn nearest_on_path(path: &[DVec2], p: DVec2) -> (usize, f64) {
    let mut best = (0, 0.0, f64::INFINITY);
    for k in 0..path.len().saturating_sub(1) {
        let (a, b) = (path[k], path[k + 1]);
        let ab = b - a;
        let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
        let d = (a + ab * t - p).length_squared();
        if d < best.2 {
            best = (k, t, d);
        }
    }
    (best.0, best.1)
}

fn path_remaining(path: &[DVec2], p: DVec2) -> f64 {
    let (seg, t) = nearest_on_path(path, p);
    if path.len() < 2 {
        return 0.0;
    }
    let at = path[seg].lerp(path[seg + 1], t);
    let mut total = (path[seg + 1] - at).length();
    for k in seg + 1..path.len() - 1 {
        total += (path[k + 1] - path[k]).length();
    }
    total
}

impl Controller for Autopilot {
    fn command(&mut self, input: &ControlInput) -> DriveCommand {
        if let Some(s) = self.target_slot()
            && matches!(self.phase, Phase::Dock { .. })
        {
            self.last_slot = Some(s);
        }
        let c = self.step(input);
        c.with_magnet(self.magnet)
    }

    fn finished(&self) -> bool {
        self.phase == Phase::Done
    }

    fn status(&self) -> String {
        let phase = match &self.phase {
            Phase::WaitGo => "waiting for the factory",
            Phase::Decide => "deciding",
            Phase::Wait { .. } => "waiting for a machine",
            Phase::Travel { .. } => "travelling",
            Phase::Unstick { .. } => "backing off",
            Phase::Dock { .. } => "docking",
            Phase::Backout => "backing out",
            Phase::Done => "done",
        };
        match (self.job, self.leg) {
            (Some(j), leg) => format!(
                "{phase} ({} {} -> {})",
                if leg == Leg::Pick { "pick" } else { "drop" },
                self.level.level.slots[j.from].name,
                self.level.level.slots[j.to].name
            ),
            (None, _) => phase.to_string(),
        }
    }

    fn journal(&self) -> &[String] {
        &self.log
    }
}
