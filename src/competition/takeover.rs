//! A student's robot with the autopilot ready to take over: the window's A key hands the wheels
//! and the magnet to the autopilot, and back; Tab changes the localizer it steers on.
//!
//! The switch is shared with whoever flips it (the window's input system) and read once per
//! tick in the input phase, exactly like the keyboard's [`crate::control::Teleop`] command; what
//! either produced is in the run's `CommandLog`, so a run with takeovers replays byte for byte.
//! Each takeover starts a fresh autopilot: it plans from the factory server's board as it is
//! then, not from a plan the student's driving has made stale; a change of localizer keeps the
//! plan.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use crate::competition::autopilot::{Autopilot, AutopilotSetup};
use crate::control::{ControlInput, Controller, MakeController};
use crate::level::LoadedLevel;
use crate::localization::LocalizerId;
use crate::robot::DriveCommand;

/// Who drives, shared between the run's controller and the window.
#[derive(Debug)]
pub struct TakeoverSwitch {
    autopilot: AtomicBool,
    localizer: Mutex<LocalizerId>,
}

impl TakeoverSwitch {
    pub fn new(autopilot: bool, localizer: LocalizerId) -> Arc<Self> {
        Arc::new(Self {
            autopilot: AtomicBool::new(autopilot),
            localizer: Mutex::new(localizer),
        })
    }

    pub fn autopilot(&self) -> bool {
        self.autopilot.load(Ordering::Relaxed)
    }

    pub fn set_autopilot(&self, on: bool) {
        self.autopilot.store(on, Ordering::Relaxed);
    }

    /// The localizer the autopilot steers on.
    pub fn localizer(&self) -> LocalizerId {
        self.localizer
            .lock()
            .map(|l| *l)
            .unwrap_or_else(|e| *e.into_inner())
    }

    pub fn set_localizer(&self, id: LocalizerId) {
        match self.localizer.lock() {
            Ok(mut l) => *l = id,
            Err(e) => *e.into_inner() = id,
        }
    }
}

/// Makes a [`Takeover`] for each run (every restart gets a fresh one on the same switch).
#[derive(Debug, Clone)]
pub struct TakeoverSetup {
    pub autopilot: AutopilotSetup,
    pub switch: Arc<TakeoverSwitch>,
    /// Whether the switch may put the autopilot on the truth (a run that steers on it: the
    /// truth scenarios), so that its controller is given the truth.
    pub truth: bool,
}

impl MakeController for TakeoverSetup {
    fn make(&self, level: &Arc<LoadedLevel>) -> Box<dyn Controller> {
        Box::new(Takeover {
            setup: self.clone(),
            level: level.clone(),
            autopilot: None,
        })
    }

    fn sees_truth(&self) -> bool {
        self.truth
    }
}

/// Teleop, or the autopilot while the switch says so.
pub struct Takeover {
    setup: TakeoverSetup,
    level: Arc<LoadedLevel>,
    /// The autopilot of the current takeover, and the localizer it was made for.
    autopilot: Option<(Autopilot, LocalizerId)>,
}

impl Controller for Takeover {
    fn command(&mut self, input: &ControlInput) -> DriveCommand {
        if !self.setup.switch.autopilot() {
            self.autopilot = None;
            return input.teleop;
        }
        let localizer = self.setup.switch.localizer();
        let (autopilot, steering) = self.autopilot.get_or_insert_with(|| {
            let setup = AutopilotSetup {
                localizer,
                ..self.setup.autopilot.clone()
            };
            (Autopilot::new(setup, self.level.clone()), localizer)
        });
        if *steering != localizer {
            autopilot.set_localizer(localizer);
            *steering = localizer;
        }
        autopilot.command(input)
    }

    fn status(&self) -> String {
        match &self.autopilot {
            Some((a, l)) => format!("autopilot on {l}: {}", a.status()),
            None => "teleop".into(),
        }
    }

    fn journal(&self) -> &[String] {
        match &self.autopilot {
            Some((a, _)) => a.journal(),
            None => &[],
        }
    }
}
