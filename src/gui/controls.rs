//! What the keyboard means, as plain data: the keys that drive (through the robot's own wheel
//! speed limits; the acceleration limits are the wheels' own, applied in the drive phase) and
//! the keys that act on the window. No `App` needed: tests press keys on a [`UiState`].

use bevy::input::keyboard::KeyCode;

use crate::robot::{DriveCommand, RobotConfig};

/// The simulation speeds `+` and `-` step through (× real time).
pub const SPEEDS: &[f64] = &[0.25, 0.5, 1.0, 2.0, 4.0, 8.0];

/// How the 3D view looks at the field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ViewMode {
    /// The mouse orbits, pans and zooms around a point on the floor.
    #[default]
    Orbit,
    /// Straight down on the whole field.
    TopDown,
    /// Behind and above the robot.
    Follow,
    /// The robot's camera, with its intrinsics (the GPU's view beside the CPU frame).
    Eye,
}

impl ViewMode {
    pub const ALL: [ViewMode; 4] = [
        ViewMode::Orbit,
        ViewMode::TopDown,
        ViewMode::Follow,
        ViewMode::Eye,
    ];

    /// Its name on the command line (`--view`).
    pub fn key(self) -> &'static str {
        match self {
            ViewMode::Orbit => "orbit",
            ViewMode::TopDown => "top-down",
            ViewMode::Follow => "follow",
            ViewMode::Eye => "eye",
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            ViewMode::Orbit => "orbit",
            ViewMode::TopDown => "top-down",
            ViewMode::Follow => "follow",
            ViewMode::Eye => "robot's eye",
        }
    }

    fn next(self) -> Self {
        let i = Self::ALL.iter().position(|v| *v == self).unwrap_or(0);
        Self::ALL[(i + 1) % Self::ALL.len()]
    }
}

/// Something a key press does (driving keys are held, not pressed: [`drive_command`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    ToggleMagnet,
    TogglePause,
    /// One tick, paused.
    Step,
    Faster,
    Slower,
    Restart,
    Round(u8),
    ToggleAutopilot,
    /// The next localizer for the autopilot to steer on.
    NextLocalizer,
    /// Freeze the camera panel on the current frame (again: live).
    Freeze,
    Help,
    /// The next view mode.
    NextView,
    /// The timeline one camera frame back (the run pauses) or forward.
    ScrubBack,
    ScrubForward,
    /// The timeline back to now (the run goes on if the timeline paused it).
    Live,
}

/// The key → action table; also what the help overlay lists.
pub const KEYS: &[(KeyCode, Action, &str)] = &[
    (KeyCode::Space, Action::ToggleMagnet, "Space: magnet on/off"),
    (KeyCode::KeyP, Action::TogglePause, "P: pause"),
    (KeyCode::KeyN, Action::Step, "N: one tick (paused)"),
    (KeyCode::Equal, Action::Faster, "+: faster"),
    (KeyCode::NumpadAdd, Action::Faster, ""),
    (KeyCode::Minus, Action::Slower, "-: slower"),
    (KeyCode::NumpadSubtract, Action::Slower, ""),
    (KeyCode::KeyR, Action::Restart, "R: restart the run"),
    (
        KeyCode::Digit1,
        Action::Round(1),
        "1-3: play round 1, 2 or 3",
    ),
    (KeyCode::Digit2, Action::Round(2), ""),
    (KeyCode::Digit3, Action::Round(3), ""),
    // A turns left (WASD), so the autopilot is on G ("go"), not on A as first asked.
    (
        KeyCode::KeyG,
        Action::ToggleAutopilot,
        "G: autopilot on/off",
    ),
    (
        KeyCode::Tab,
        Action::NextLocalizer,
        "Tab: the localizer the autopilot steers on",
    ),
    (KeyCode::KeyF, Action::Freeze, "F: freeze the camera frame"),
    (KeyCode::KeyH, Action::Help, "H: this help"),
    (
        KeyCode::KeyV,
        Action::NextView,
        "V: view (orbit, top-down, follow, robot's eye)",
    ),
    (
        KeyCode::Comma,
        Action::ScrubBack,
        ", and .: the timeline one frame back or forward",
    ),
    (KeyCode::Period, Action::ScrubForward, ""),
    (KeyCode::KeyL, Action::Live, "L: the timeline back to now"),
];

/// What a key press does, if anything.
pub fn action_for(key: KeyCode) -> Option<Action> {
    KEYS.iter().find(|(k, _, _)| *k == key).map(|(_, a, _)| *a)
}

/// The driving keys held now (WASD or the arrows).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DriveKeys {
    pub forward: bool,
    pub back: bool,
    pub left: bool,
    pub right: bool,
    /// Shift: half speed, for docking.
    pub slow: bool,
}

impl DriveKeys {
    /// The driving keys among `pressed`.
    pub fn from_pressed(pressed: impl Fn(KeyCode) -> bool) -> Self {
        Self {
            forward: pressed(KeyCode::KeyW) || pressed(KeyCode::ArrowUp),
            back: pressed(KeyCode::KeyS) || pressed(KeyCode::ArrowDown),
            left: pressed(KeyCode::KeyA) || pressed(KeyCode::ArrowLeft),
            right: pressed(KeyCode::KeyD) || pressed(KeyCode::ArrowRight),
            slow: pressed(KeyCode::ShiftLeft) || pressed(KeyCode::ShiftRight),
        }
    }
}

/// What the keyboard does this frame: the actions of the keys just pressed and the driving
/// keys held; neither while a text field has the keyboard (`typing`: egui's
/// `text_edit_focused`, not its `wants_keyboard_input`, which a clicked button keeps too).
pub fn read_keys(
    typing: bool,
    just_pressed: impl IntoIterator<Item = KeyCode>,
    pressed: impl Fn(KeyCode) -> bool,
) -> (Vec<Action>, DriveKeys) {
    if typing {
        return (Vec::new(), DriveKeys::default());
    }
    let actions = just_pressed.into_iter().filter_map(action_for).collect();
    (actions, DriveKeys::from_pressed(pressed))
}

/// Forward speed as a share of the robot's top wheel speed, with W or the up arrow.
const CRUISE: f64 = 0.6;
/// Turn rate (rad/s) with the left or right keys.
const TURN: f64 = 3.0;

/// The wheel command of the held keys: W/S (up/down) forward and back, the left/right keys turn
/// (on the spot, or in an arc while driving), Shift halves both; each wheel within the robot's
/// top speed. The wheels' acceleration limit is applied by the drive phase, as for every
/// controller.
pub fn drive_command(keys: DriveKeys, robot: &RobotConfig, magnet: bool) -> DriveCommand {
    let axis = |plus: bool, minus: bool| f64::from(i8::from(plus) - i8::from(minus));
    let scale = if keys.slow { 0.5 } else { 1.0 };
    let v = axis(keys.forward, keys.back) * CRUISE * robot.max_wheel_speed * scale;
    let omega = axis(keys.left, keys.right) * TURN * scale;
    let mut c = DriveCommand::from_twist(v, omega, robot.track);
    let top = c.left.abs().max(c.right.abs());
    if top > robot.max_wheel_speed {
        let k = robot.max_wheel_speed / top;
        c.left *= k;
        c.right *= k;
    }
    c.with_magnet(magnet)
}

/// The window's own state: what the keys and buttons have set.
#[derive(Debug, Clone, PartialEq, bevy::prelude::Resource)]
pub struct UiState {
    pub magnet: bool,
    pub paused: bool,
    /// Ticks to run while paused (N).
    pub steps: u64,
    /// Index into [`SPEEDS`].
    pub speed: usize,
    pub view: ViewMode,
    /// The camera panel shows the frame of this tick instead of the latest.
    pub frozen: bool,
    pub help: bool,
    pub autopilot: bool,
    /// Index into the localizers the autopilot can steer on.
    pub localizer: usize,
    /// Asked for, not yet done: a restart, a round.
    pub restart: bool,
    pub round: Option<u8>,
    /// The timeline shows this tick instead of now (the run is paused meanwhile).
    pub scrub: Option<u64>,
    /// Frames to move the timeline by (`,` and `.`), not yet done.
    pub nudge: i64,
    /// Whether going live again resumes the run (it ran when the timeline paused it).
    pub resume: bool,
    /// A text field has the keyboard: keys neither drive nor act (set by the panels each frame).
    pub typing: bool,
}

impl Default for UiState {
    fn default() -> Self {
        Self {
            magnet: false,
            paused: false,
            steps: 0,
            speed: 2,
            view: ViewMode::Orbit,
            frozen: false,
            help: false,
            autopilot: false,
            localizer: 0,
            restart: false,
            round: None,
            scrub: None,
            nudge: 0,
            resume: false,
            typing: false,
        }
    }
}

impl UiState {
    pub fn speed(&self) -> f64 {
        SPEEDS[self.speed.min(SPEEDS.len() - 1)]
    }

    /// Applies one action; `localizers` is how many the autopilot can steer on.
    pub fn apply(&mut self, action: Action, localizers: usize) {
        match action {
            Action::ToggleMagnet => self.magnet = !self.magnet,
            Action::TogglePause => {
                if self.scrub.is_some() {
                    self.scrub = None;
                    self.resume = false;
                }
                self.paused = !self.paused;
                self.steps = 0;
            }
            Action::Step => {
                self.live();
                self.paused = true;
                self.steps += 1;
            }
            Action::Faster => self.speed = (self.speed + 1).min(SPEEDS.len() - 1),
            Action::Slower => self.speed = self.speed.saturating_sub(1),
            Action::Restart => {
                self.restart = true;
                self.live();
            }
            Action::Round(n) => {
                self.round = Some(n);
                self.restart = true;
                self.live();
            }
            Action::ToggleAutopilot => self.autopilot = !self.autopilot,
            Action::NextLocalizer => {
                if localizers > 0 {
                    self.localizer = (self.localizer + 1) % localizers;
                }
            }
            Action::Freeze => self.frozen = !self.frozen,
            Action::Help => self.help = !self.help,
            Action::NextView => self.view = self.view.next(),
            Action::ScrubBack => self.nudge -= 1,
            Action::ScrubForward => self.nudge += 1,
            Action::Live => self.live(),
        }
    }

    /// Shows tick `tick` of the run on the timeline, pausing the run.
    pub fn scrub_to(&mut self, tick: u64) {
        if self.scrub.is_none() {
            self.resume = !self.paused;
            self.paused = true;
            self.steps = 0;
        }
        self.scrub = Some(tick);
    }

    /// Moves the timeline by the frames asked for (`,` and `.`): `frame_ticks` ticks a frame,
    /// within ticks 1 to `now`.
    pub fn apply_nudge(&mut self, now: u64, frame_ticks: u64) {
        let n = std::mem::take(&mut self.nudge);
        if n == 0 || now == 0 {
            return;
        }
        let from = self.scrub.unwrap_or(now) as i64;
        let to = (from + n * frame_ticks.max(1) as i64).clamp(1, now as i64) as u64;
        self.scrub_to(to);
    }

    /// The timeline back to now; the run goes on if the timeline paused it.
    pub fn live(&mut self) {
        if self.scrub.take().is_some() && std::mem::take(&mut self.resume) {
            self.paused = false;
        }
    }

    /// How many ticks may run now: none when paused (but the steps asked for), else any.
    pub fn tick_budget(&self) -> Option<u64> {
        self.paused.then_some(self.steps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(f: bool, b: bool, l: bool, r: bool) -> DriveKeys {
        DriveKeys {
            forward: f,
            back: b,
            left: l,
            right: r,
            slow: false,
        }
    }

    #[test]
    fn forward_drives_both_wheels_alike_within_the_top_speed() {
        let robot = RobotConfig::default();
        let c = drive_command(keys(true, false, false, false), &robot, false);
        assert_eq!(c.left, c.right);
        assert!(c.left > 0.0 && c.left <= robot.max_wheel_speed);
        let back = drive_command(keys(false, true, false, false), &robot, false);
        assert_eq!(back.left, -c.left);
        assert_eq!(
            drive_command(DriveKeys::default(), &robot, false),
            DriveCommand::STOP
        );
    }

    #[test]
    fn left_turns_counter_clockwise_and_no_wheel_exceeds_the_limit() {
        let robot = RobotConfig::default();
        let c = drive_command(keys(false, false, true, false), &robot, true);
        assert!(c.right > 0.0 && c.left < 0.0, "{c:?}");
        assert!(c.magnet);
        let arc = drive_command(keys(true, false, false, true), &robot, false);
        assert!(arc.left > arc.right);
        assert!(arc.left.abs() <= robot.max_wheel_speed + 1e-12);
        let slow = drive_command(
            DriveKeys {
                slow: true,
                ..keys(true, false, false, false)
            },
            &robot,
            false,
        );
        let full = drive_command(keys(true, false, false, false), &robot, false);
        assert!((slow.left - 0.5 * full.left).abs() < 1e-12);
    }

    #[test]
    fn keys_map_to_actions_and_every_action_has_a_key() {
        assert_eq!(action_for(KeyCode::Space), Some(Action::ToggleMagnet));
        assert_eq!(action_for(KeyCode::Digit2), Some(Action::Round(2)));
        for k in [KeyCode::KeyW, KeyCode::KeyA, KeyCode::KeyS, KeyCode::KeyD] {
            assert_eq!(action_for(k), None, "{k:?} drives, it is not an action");
        }
        let held = DriveKeys::from_pressed(|k| k == KeyCode::KeyA || k == KeyCode::ArrowUp);
        assert!(held.left && held.forward && !held.right && !held.back);
        for a in [
            Action::ToggleMagnet,
            Action::TogglePause,
            Action::Step,
            Action::Faster,
            Action::Slower,
            Action::Restart,
            Action::Round(1),
            Action::Round(3),
            Action::ToggleAutopilot,
            Action::NextLocalizer,
            Action::Freeze,
            Action::Help,
            Action::NextView,
            Action::ScrubBack,
            Action::ScrubForward,
            Action::Live,
        ] {
            assert!(KEYS.iter().any(|(_, b, _)| *b == a), "{a:?} has no key");
        }
    }

    #[test]
    fn pause_step_speed_and_panel_state() {
        let mut ui = UiState::default();
        assert_eq!(ui.tick_budget(), None);
        ui.apply(Action::TogglePause, 3);
        assert_eq!(ui.tick_budget(), Some(0));
        ui.apply(Action::Step, 3);
        ui.apply(Action::Step, 3);
        assert_eq!(ui.tick_budget(), Some(2));
        ui.apply(Action::TogglePause, 3);
        assert_eq!(ui.tick_budget(), None);
        for _ in 0..10 {
            ui.apply(Action::Faster, 3);
        }
        assert_eq!(ui.speed(), 8.0);
        for _ in 0..10 {
            ui.apply(Action::Slower, 3);
        }
        assert_eq!(ui.speed(), 0.25);
        ui.apply(Action::NextLocalizer, 3);
        ui.apply(Action::NextLocalizer, 3);
        ui.apply(Action::NextLocalizer, 3);
        assert_eq!(ui.localizer, 0);
        ui.apply(Action::Freeze, 3);
        assert!(ui.frozen);
        ui.apply(Action::Round(3), 3);
        assert_eq!((ui.round, ui.restart), (Some(3), true));
        for _ in 0..4 {
            ui.apply(Action::NextView, 3);
        }
        assert_eq!(ui.view, ViewMode::Orbit);
    }

    #[test]
    fn the_timeline_pauses_the_run_moves_by_frames_and_goes_live_as_it_found_it() {
        let mut ui = UiState::default();
        ui.apply(Action::ScrubBack, 1);
        ui.apply(Action::ScrubBack, 1);
        ui.apply_nudge(100, 3);
        assert_eq!(ui.scrub, Some(94));
        assert!(ui.paused, "looking back pauses the run");
        ui.apply(Action::ScrubForward, 1);
        ui.apply_nudge(100, 3);
        assert_eq!(ui.scrub, Some(97));
        for _ in 0..10 {
            ui.apply(Action::ScrubForward, 1);
        }
        ui.apply_nudge(100, 3);
        assert_eq!(ui.scrub, Some(100), "not past now");
        for _ in 0..100 {
            ui.apply(Action::ScrubBack, 1);
        }
        ui.apply_nudge(100, 3);
        assert_eq!(ui.scrub, Some(1), "not before the first tick");
        ui.apply(Action::Live, 1);
        assert_eq!(ui.scrub, None);
        assert!(!ui.paused, "it was running: it runs again");
        // Paused before: live again stays paused.
        ui.apply(Action::TogglePause, 1);
        ui.scrub_to(40);
        ui.apply(Action::Live, 1);
        assert!(ui.paused);
        // P while looking back: now, and running.
        ui.scrub_to(40);
        ui.apply(Action::TogglePause, 1);
        assert_eq!((ui.scrub, ui.paused), (None, false));
        // A restart leaves the timeline.
        ui.scrub_to(10);
        ui.apply(Action::Restart, 1);
        assert_eq!((ui.scrub, ui.paused), (None, false));
        // No run yet: nothing to look back on.
        let mut fresh = UiState::default();
        fresh.apply(Action::ScrubBack, 1);
        fresh.apply_nudge(0, 3);
        assert_eq!(fresh.scrub, None);
    }

    #[test]
    fn keys_typed_into_a_text_field_neither_act_nor_drive() {
        let typed = [
            KeyCode::KeyW,
            KeyCode::Digit1,
            KeyCode::KeyR,
            KeyCode::Space,
        ];
        let held = |k: KeyCode| k == KeyCode::KeyW || k == KeyCode::ArrowLeft;
        let (actions, keys) = read_keys(true, typed, held);
        assert!(actions.is_empty());
        assert_eq!(keys, DriveKeys::default());
        let (actions, keys) = read_keys(false, typed, held);
        assert_eq!(
            actions,
            [Action::Round(1), Action::Restart, Action::ToggleMagnet]
        );
        assert!(keys.forward && keys.left && !keys.back);
    }
}
