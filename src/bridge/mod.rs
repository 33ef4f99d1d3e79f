//! The robot bridge (`rafsim match SCENARIO --bridge …`): a team's own program drives the
//! simulated robot, as SimTwo's remote control lets it drive SimTwo's, over JSON lines on its
//! stdin and stdout or a TCP connection ([`protocol`]; docs/formats.md, "The robot bridge").
//!
//! The bridge is one more [`Controller`]: each control period (0.04 s, the real robot's, unless
//! said otherwise) it sends the program what the robot's own sensors give (the clock, the
//! encoders, the magnet's current sense, and as they come the camera's frames or the built-in
//! detector's markers), and **the simulation waits for the answer** (lock-step): a run is the
//! same whatever the program's speed, and `--record` keeps its commands like any run's, so
//! `rafsim replay` plays it again without the program. Between two periods the last command
//! holds. Paced at real time (`--speed`), it does not wait: the last command that has come holds,
//! as on a real robot. A program runs one attempt: each attempt starts it again (stdio) or waits for a new
//! connection (TCP), at the attempt's first tick.
//!
//! Headless, that first tick waits for the program to connect and say hello. The window must
//! keep drawing meanwhile: it asks [`Controller::waiting`] before each tick, which reaches and
//! greets the program without blocking, and holds the run (no tick at all) while the program has
//! not yet connected or answered, its HUD saying what is awaited (`sim::plugin::DriverWait`).
//! Either way the program sees the same messages and the run is the same.
//!
//! A program that exits, closes the link, breaks the protocol or is silent past the time-out
//! ends the run (`ControllerFailed`; the report's `program.failure` says why) and never hangs
//! it. Native only: the page has no processes or sockets.

mod link;
pub mod protocol;

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use base64::Engine;

use crate::control::{ControlInput, Controller, MakeController, ProgramReport};
use crate::level::LoadedLevel;
use crate::robot::DriveCommand;
use link::{Link, Listener, Silence};
use protocol::{Command, SimHello, Subscriptions};

/// How the program is reached.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkSpec {
    /// rafsim starts it (the program and its arguments) and talks over its stdin and stdout.
    Stdio(Vec<String>),
    /// The program connects to this address.
    Tcp(SocketAddr),
}

impl LinkSpec {
    /// `stdio` (with the program after `--`) or `tcp:HOST:PORT`.
    pub fn parse(text: &str, program: &[String]) -> Result<Self, String> {
        match text.split_once(':') {
            None if text == "stdio" => {
                if program.is_empty() {
                    Err("--bridge stdio: the program to start goes after `--`, \
                         e.g. `--bridge stdio -- python3 my_robot.py`"
                        .into())
                } else {
                    Ok(Self::Stdio(program.to_vec()))
                }
            }
            Some(("tcp", addr)) => {
                if !program.is_empty() {
                    return Err(format!(
                        "--bridge {text}: the program connects by itself; nothing goes after `--`"
                    ));
                }
                addr.parse().map(Self::Tcp).map_err(|_| {
                    format!("--bridge {text}: `{addr}` is not an address like 127.0.0.1:7000")
                })
            }
            _ => Err(format!(
                "--bridge {text}: `stdio` (and the program after `--`) or `tcp:HOST:PORT`"
            )),
        }
    }
}

/// A bridge's settings (the command line's).
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeOptions {
    pub link: LinkSpec,
    /// Seconds between two `sense` messages.
    pub period: f64,
    /// How long to wait for each answer, the hello included (s).
    pub timeout: f64,
    /// How long a TCP bridge waits for the program to connect (s).
    pub connect: f64,
    /// Real time (`--speed`): the simulation does not wait; each period the last command that
    /// has come holds (lock-step otherwise: the simulation waits for each answer).
    pub real_time: bool,
}

impl BridgeOptions {
    pub fn new(link: LinkSpec) -> Self {
        Self {
            link,
            period: 0.04,
            timeout: 10.0,
            connect: 60.0,
            real_time: false,
        }
    }

    pub fn check(&self) -> Result<(), String> {
        if !(self.period.is_finite() && self.period > 0.0 && self.period <= 1.0) {
            return Err("--control-period: seconds in (0, 1]".into());
        }
        if !(self.timeout.is_finite() && self.timeout > 0.0 && self.timeout <= 3600.0) {
            return Err("--bridge-timeout: seconds in (0, 3600]".into());
        }
        Ok(())
    }
}

/// Makes a [`Bridge`] for each attempt.
#[derive(Debug)]
pub struct BridgeSetup {
    pub options: BridgeOptions,
    /// Attempts started so far (the next one's number).
    attempts: std::sync::atomic::AtomicU32,
}

impl BridgeSetup {
    pub fn new(options: BridgeOptions) -> Self {
        Self {
            options,
            attempts: 0.into(),
        }
    }
}

impl MakeController for BridgeSetup {
    fn make(&self, level: &Arc<LoadedLevel>) -> Box<dyn Controller> {
        let attempt = self
            .attempts
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        Box::new(Bridge::start(&self.options, level.clone(), attempt))
    }
}

/// The controller whose commands come from the program.
pub struct Bridge {
    /// In a mutex only to be `Sync` (a controller is); `&mut self` reaches it without locking.
    link: Option<std::sync::Mutex<Link>>,
    /// A TCP bridge's address, bound at the run's first tick, until the program connects.
    listener: Option<Listener>,
    /// When rafsim's hello went out, until the program's came.
    greeted: Option<Instant>,
    /// What the link is, for the report (the address a TCP link was bound at).
    link_name: String,
    level: Arc<LoadedLevel>,
    options: BridgeOptions,
    attempt: u32,
    hello: Option<protocol::ProgramHello>,
    last: DriveCommand,
    /// The last frame sent or whose markers were sent (its tick).
    sent_frame: Option<u64>,
    /// The factory server's answer to the last period's request.
    factory_answer: Option<String>,
    periods: u64,
    round_trip: (f64, f64),
    /// Real time: the sense waiting for its answer (when sent, its tick), and the periods that
    /// went by without one.
    pending: Option<(Instant, u64)>,
    late: u64,
    clamped: u64,
    failure: Option<String>,
    done: bool,
    /// The control period in use (s): the one asked for, rounded to whole ticks at the hello.
    period: f64,
}

impl Bridge {
    /// A bridge to the program, reached at the run's first tick (not here: the run that made
    /// it may still hold the last attempt's link, or its address).
    fn start(options: &BridgeOptions, level: Arc<LoadedLevel>, attempt: u32) -> Self {
        let link_name = match &options.link {
            LinkSpec::Stdio(p) => format!("stdio: {}", p.join(" ")),
            LinkSpec::Tcp(a) => format!("tcp:{a}"),
        };
        Self {
            link: None,
            listener: None,
            greeted: None,
            link_name,
            level,
            options: options.clone(),
            attempt,
            hello: None,
            last: DriveCommand::STOP,
            sent_frame: None,
            factory_answer: None,
            periods: 0,
            round_trip: (0.0, 0.0),
            pending: None,
            late: 0,
            clamped: 0,
            failure: None,
            done: false,
            period: options.period,
        }
    }

    fn link(&mut self) -> Result<&mut Link, String> {
        self.link
            .as_mut()
            .map(|m| {
                m.get_mut()
                    .unwrap_or_else(std::sync::PoisonError::into_inner)
            })
            .ok_or_else(|| "no link".to_string())
    }

    fn fail(&mut self, why: String) -> DriveCommand {
        self.failure = Some(why);
        self.link = None;
        self.listener = None;
        self.last = DriveCommand::STOP;
        DriveCommand::STOP
    }

    /// The program's next line, or why there is none.
    fn answer(&mut self, what: &str) -> Result<String, String> {
        self.answer_within(what, Duration::from_secs_f64(self.options.timeout))
    }

    /// The program's next line within `wait`, or why there is none.
    fn answer_within(&mut self, what: &str, wait: Duration) -> Result<String, String> {
        self.link()?.recv(wait).map_err(|s| self.silence(s, what))
    }

    /// Why no answer to `what` came: the time-out passed, or the link closed.
    fn silence(&self, silence: Silence, what: &str) -> String {
        match silence {
            Silence::TimedOut => format!(
                "no answer to {what} within {} s (--bridge-timeout)",
                self.options.timeout
            ),
            Silence::Closed(why) => format!("{why}, waiting for the answer to {what}"),
        }
    }

    fn line_no(&mut self) -> u64 {
        self.link().map_or(0, |l| l.received)
    }

    /// The program's link: starts the program (stdio) or binds its address (TCP) the first
    /// time; then, `block`ing until the connect wait runs out or not at all, takes its
    /// connection. `false`: not connected yet.
    fn reach(&mut self, block: bool) -> Result<bool, String> {
        if self.link.is_some() {
            return Ok(true);
        }
        // Neither a link nor a listener (and no failure, which ends the calls): the first time.
        if self.listener.is_none() {
            match &self.options.link {
                LinkSpec::Stdio(program) => {
                    self.link = Some(std::sync::Mutex::new(Link::stdio(program)?));
                    return Ok(true);
                }
                LinkSpec::Tcp(addr) => {
                    let wait = Duration::from_secs_f64(self.options.connect);
                    let listener = Listener::bind(*addr, wait)?;
                    self.link_name = listener.describe();
                    self.listener = Some(listener);
                }
            }
        }
        let Some(listener) = &self.listener else {
            return Err("no link".into());
        };
        match listener.accept(block)? {
            Some(link) => {
                self.listener = None;
                self.link = Some(std::sync::Mutex::new(link));
                Ok(true)
            }
            None => Ok(false),
        }
    }

    /// The handshake: rafsim's hello out once the program is reached, the program's back;
    /// `block`ing for each (the connect wait, then the answer's time-out) or not at all.
    /// `false`: not done yet.
    fn greet(&mut self, input: &ControlInput, block: bool) -> Result<bool, String> {
        if self.hello.is_some() {
            return Ok(true);
        }
        if !self.reach(block)? {
            return Ok(false);
        }
        let timeout = Duration::from_secs_f64(self.options.timeout);
        let sent = match self.greeted {
            Some(sent) => sent,
            None => {
                let tick_hz = (1.0 / input.dt).round() as u32;
                self.period = self.period_ticks(input.dt) as f64 * input.dt;
                let hello = SimHello::new(
                    &self.level,
                    input.robot,
                    self.attempt,
                    self.period,
                    tick_hz,
                    input.camera_hz,
                );
                let text = serde_json::to_string(&hello).map_err(|e| e.to_string())?;
                self.link()?.send(&text, timeout)?;
                *self.greeted.insert(Instant::now())
            }
        };
        let wait = if block {
            timeout.saturating_sub(sent.elapsed())
        } else {
            Duration::ZERO
        };
        let line = match self.link()?.recv(wait) {
            Ok(line) => line,
            Err(Silence::TimedOut) if !block && sent.elapsed() < timeout => return Ok(false),
            Err(s) => return Err(self.silence(s, "rafsim's hello")),
        };
        let hello = protocol::parse_hello(&line)
            .map_err(|e| format!("line {} from the program: {e}", self.line_no()))?;
        self.hello = Some(hello);
        Ok(true)
    }

    /// What the handshake waits for: the program to connect, or its hello.
    fn awaited(&self) -> String {
        match (&self.listener, self.greeted) {
            (Some(l), _) => l.waiting_for(),
            (None, Some(_)) => format!("the hello of the program on {}", self.link_name),
            (None, None) => format!("the program on {}", self.link_name),
        }
    }

    fn period_ticks(&self, dt: f64) -> u64 {
        ((self.options.period / dt).round() as u64).max(1)
    }

    /// This period's `sense`: the clock, the encoders, the magnet, the factory server's answer,
    /// and what the program subscribed to of a frame it has not had yet.
    fn sense(&mut self, input: &ControlInput) -> String {
        let subscribe = self
            .hello
            .as_ref()
            .map_or(Subscriptions::default(), |h| h.subscribe);
        let mut sense = serde_json::json!({
            "type": "sense",
            "tick": input.tick,
            "time": input.tick as f64 * input.dt,
            "encoders": [input.encoders.0, input.encoders.1],
            "holding": input.holding,
        });
        if let Some(answer) = self.factory_answer.take() {
            sense["factory"] = answer.into();
        }
        if let Some(sight) = input.camera
            && self.sent_frame != Some(sight.tick)
            && (subscribe.markers || subscribe.frames)
        {
            self.sent_frame = Some(sight.tick);
            if subscribe.markers {
                let detections: Vec<_> = sight
                    .markers
                    .unwrap_or_default()
                    .iter()
                    .map(|o| {
                        serde_json::json!({
                            "id": o.id, "corners": o.corners, "rvec": o.rvec, "tvec": o.tvec,
                        })
                    })
                    .collect();
                sense["markers"] = serde_json::json!({
                    "tick": sight.tick, "time": sight.time, "detections": detections,
                });
            }
            if subscribe.frames {
                sense["frame"] = serde_json::json!({
                    "tick": sight.tick,
                    "time": sight.time,
                    "width": sight.frame.width,
                    "height": sight.frame.height,
                    "encoding": "base64",
                    "data": "",
                });
                // The frame's 400 kB of base64 go straight into the line (they need no JSON
                // escaping), not through a JSON value and its serializer.
                let text = sense.to_string();
                let at = text.find(r#""data":"""#).map(|i| i + r#""data":""#.len());
                if let Some(at) = at {
                    let pixels = &sight.frame.pixels;
                    let mut line = String::with_capacity(text.len() + pixels.len() * 4 / 3 + 4);
                    line.push_str(&text[..at]);
                    base64::engine::general_purpose::STANDARD.encode_string(pixels, &mut line);
                    line.push_str(&text[at..]);
                    return line;
                }
                return text;
            }
        }
        sense.to_string()
    }

    /// One period's exchange: the sense out, the command back (in real time: the answer to
    /// the last sense if it has come, and a new sense once the last is answered).
    fn exchange(&mut self, input: &ControlInput) -> Result<DriveCommand, String> {
        if !self.options.real_time {
            // A line already waiting answers nothing asked: the program is out of step.
            match self.link()?.recv(Duration::ZERO) {
                Ok(line) => {
                    let shown: String = line.chars().take(60).collect();
                    return Err(format!(
                        "line {} from the program: `{shown}` before the sense of tick {} \
                         (one command answers each sense)",
                        self.line_no(),
                        input.tick
                    ));
                }
                Err(Silence::Closed(why)) => return Err(why),
                Err(Silence::TimedOut) => {}
            }
            let sense = self.sense(input);
            let started = Instant::now();
            let timeout = Duration::from_secs_f64(self.options.timeout);
            self.link()?.send(&sense, timeout)?;
            let line = self.answer(&format!("the sense of tick {}", input.tick))?;
            self.answered(started);
            return self.apply(&line, input);
        }
        // Real time: the answer to the last sense if it has come (else the last command holds,
        // as on a real robot), then this period's sense if none is waiting for its answer.
        let mut drive = self.last;
        if let Some((sent, tick)) = self.pending {
            match self.link()?.recv(Duration::ZERO) {
                Ok(line) => {
                    self.answered(sent);
                    self.pending = None;
                    drive = self.apply(&line, input)?;
                }
                Err(Silence::TimedOut) => {
                    self.late += 1;
                    if sent.elapsed().as_secs_f64() > self.options.timeout {
                        return Err(
                            self.silence(Silence::TimedOut, &format!("the sense of tick {tick}"))
                        );
                    }
                }
                Err(s) => return Err(self.silence(s, &format!("the sense of tick {tick}"))),
            }
        }
        if self.pending.is_none() {
            let sense = self.sense(input);
            let timeout = Duration::from_secs_f64(self.options.timeout);
            self.link()?.send(&sense, timeout)?;
            self.pending = Some((Instant::now(), input.tick));
        }
        Ok(drive)
    }

    fn answered(&mut self, sent: Instant) {
        let rtt = 1000.0 * sent.elapsed().as_secs_f64();
        self.periods += 1;
        self.round_trip = (self.round_trip.0 + rtt, self.round_trip.1.max(rtt));
    }

    /// The program's command line, applied: the wheels within the motors' range, the factory
    /// request asked (its answer goes out in the next sense), done.
    fn apply(&mut self, line: &str, input: &ControlInput) -> Result<DriveCommand, String> {
        let command: Command = protocol::parse_command(line)
            .map_err(|e| format!("line {} from the program: {e}", self.line_no()))?;
        let (drive, clamped) = command.drive(input.robot.max_wheel_speed);
        self.clamped += clamped;
        if let Some(request) = &command.factory {
            self.factory_answer = Some(
                input
                    .factory
                    .and_then(|f| f.ask(request))
                    .unwrap_or_default(),
            );
        }
        self.done = command.done;
        Ok(drive)
    }
}

impl Controller for Bridge {
    fn command(&mut self, input: &ControlInput) -> DriveCommand {
        if self.failure.is_some() {
            return DriveCommand::STOP;
        }
        if let Err(e) = self.greet(input, true) {
            return self.fail(e);
        }
        if self.done {
            // The program has nothing left to do: the wheels stop, nothing more is sent.
            return DriveCommand::STOP;
        }
        if !input.tick.is_multiple_of(self.period_ticks(input.dt)) {
            return self.last;
        }
        match self.exchange(input) {
            Ok(c) => {
                self.last = c;
                c
            }
            Err(e) => self.fail(e),
        }
    }

    /// Reaches the program and greets it without blocking: what is still to come.
    fn waiting(&mut self, input: &ControlInput) -> Option<String> {
        if self.failure.is_some() {
            return None;
        }
        match self.greet(input, false) {
            Ok(true) => None,
            Ok(false) => Some(self.awaited()),
            Err(e) => {
                self.fail(e);
                None
            }
        }
    }

    fn finished(&self) -> bool {
        self.done
    }

    fn status(&self) -> String {
        match (&self.failure, &self.hello) {
            (Some(f), _) => format!("bridge failed: {f}"),
            (None, Some(h)) => format!("{} {} over the bridge", h.name, h.version),
            (None, None) => format!("bridge: waiting for {}", self.awaited()),
        }
    }

    fn failure(&self) -> Option<String> {
        self.failure.clone()
    }

    fn program(&self) -> Option<ProgramReport> {
        let hello = self.hello.clone();
        Some(ProgramReport {
            name: hello.as_ref().map(|h| h.name.clone()).unwrap_or_default(),
            version: hello.map(|h| h.version).unwrap_or_default(),
            link: self.link_name.clone(),
            periods: self.periods,
            round_trip_ms_mean: self.round_trip.0 / self.periods.max(1) as f64,
            round_trip_ms_max: self.round_trip.1,
            real_time: self.options.real_time,
            control_period: self.period,
            late: self.late,
            clamped: self.clamped,
            failure: self.failure.clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_link_is_named_on_the_command_line() {
        let p = vec!["python3".to_string(), "robot.py".to_string()];
        assert_eq!(LinkSpec::parse("stdio", &p), Ok(LinkSpec::Stdio(p.clone())));
        assert!(
            LinkSpec::parse("stdio", &[])
                .unwrap_err()
                .contains("after `--`")
        );
        assert_eq!(
            LinkSpec::parse("tcp:127.0.0.1:7000", &[]),
            Ok(LinkSpec::Tcp("127.0.0.1:7000".parse().unwrap()))
        );
        assert!(
            LinkSpec::parse("tcp:7000", &[])
                .unwrap_err()
                .contains("127.0.0.1:7000")
        );
        assert!(
            LinkSpec::parse("tcp:127.0.0.1:7000", &p)
                .unwrap_err()
                .contains("connects")
        );
        assert!(
            LinkSpec::parse("serial", &[])
                .unwrap_err()
                .contains("tcp:HOST:PORT")
        );
        let mut o = BridgeOptions::new(LinkSpec::Tcp("127.0.0.1:1".parse().unwrap()));
        assert!(o.check().is_ok());
        o.period = 0.0;
        assert!(o.check().unwrap_err().contains("--control-period"));
    }
}

/// `rafsim bench bridge`'s other end: a program that answers every `sense` at once with the
/// same command (subscribing to the frames when asked), so that the benchmark measures the
/// bridge and not a program.
pub fn peer(frames: bool) -> std::io::Result<()> {
    use std::io::{BufRead, Write};
    let stdin = std::io::stdin();
    let mut lines = stdin.lock();
    let mut out = std::io::stdout().lock();
    let mut line = String::new();
    if lines.read_line(&mut line)? == 0 {
        return Ok(());
    }
    let subscribe = if frames { r#"["frames"]"# } else { "[]" };
    writeln!(
        out,
        r#"{{"type":"hello","name":"bench peer","version":"1","subscribe":{subscribe}}}"#
    )?;
    out.flush()?;
    loop {
        line.clear();
        if lines.read_line(&mut line)? == 0 {
            return Ok(());
        }
        out.write_all(br#"{"type":"command","left":0.1,"right":0.1}"#)?;
        out.write_all(b"\n")?;
        out.flush()?;
    }
}

/// The in-process twin of [`peer`]: the same command every tick (`bench bridge`'s baseline).
#[derive(Debug)]
pub struct SameCommand;

impl MakeController for SameCommand {
    fn make(&self, _: &Arc<LoadedLevel>) -> Box<dyn Controller> {
        struct Same;
        impl Controller for Same {
            fn command(&mut self, _: &ControlInput) -> DriveCommand {
                DriveCommand {
                    left: 0.1,
                    right: 0.1,
                    magnet: false,
                }
            }
        }
        Box::new(Same)
    }
}
