//! The factory server of the rules (§6, field spec §5): ASCII requests, four-letter answers.
//! `IWP`/`OWP` give the incoming and outgoing warehouse slots, `MAP`/`MBP` machine A's and B's
//! in the rules' order (1 input upper, 2 output upper, 3 input lower, 4 output lower), `B`, `G`,
//! `R`, or `X` for empty; `PING` → `PONG`; `CTL` → `T` and the whole seconds left in the run.
//! Before the referee's go every request is answered `STOP`. Anything else (empty, oversized,
//! binary, unknown) gets no answer and changes nothing.
//!
//! [`answer`] is the whole protocol as a pure function of the referee's state; the in-process
//! API (what the autopilot asks) and the UDP server ([`super::udp`]) both call it.

use crate::control::Factory;
use crate::level::SlotKind;

use super::referee::Referee;

/// The longest request read; longer datagrams are ignored.
pub const MAX_REQUEST: usize = 32;

/// A request of the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Request {
    Iwp,
    Owp,
    Map,
    Mbp,
    Ping,
    Ctl,
}

impl Request {
    /// Parses a datagram: the request's letters, optionally followed by a line end.
    pub fn parse(bytes: &[u8]) -> Option<Self> {
        if bytes.len() > MAX_REQUEST {
            return None;
        }
        let text = std::str::from_utf8(bytes).ok()?;
        let text = text.strip_suffix('\n').unwrap_or(text);
        let text = text.strip_suffix('\r').unwrap_or(text);
        Some(match text {
            "IWP" => Self::Iwp,
            "OWP" => Self::Owp,
            "MAP" => Self::Map,
            "MBP" => Self::Mbp,
            "PING" => Self::Ping,
            "CTL" => Self::Ctl,
            _ => return None,
        })
    }
}

impl Request {
    /// The four slot requests with the wire word of each.
    pub const SLOTS: [(Request, &'static str); 4] = [
        (Request::Iwp, "IWP"),
        (Request::Owp, "OWP"),
        (Request::Map, "MAP"),
        (Request::Mbp, "MBP"),
    ];

    /// The slot kinds whose letters the request answers, in the level's slot order; empty for
    /// `PING` and `CTL`.
    pub fn slot_kinds(self) -> &'static [SlotKind] {
        match self {
            Self::Iwp => &[SlotKind::Incoming],
            Self::Owp => &[SlotKind::Outgoing],
            Self::Map => &[SlotKind::MachineAInput, SlotKind::MachineAOutput],
            Self::Mbp => &[SlotKind::MachineBInput, SlotKind::MachineBOutput],
            Self::Ping | Self::Ctl => &[],
        }
    }
}

/// The answer to `request` at `tick`, and whether it was a real (not `STOP`) answer, which
/// starts the run's clock.
pub fn answer(referee: &Referee, tick: u64, request: Request) -> (String, bool) {
    if !referee.go(tick) {
        return ("STOP".into(), false);
    }
    let text = match request {
        Request::Iwp | Request::Owp | Request::Map | Request::Mbp => {
            referee.letters(request.slot_kinds())
        }
        Request::Ping => "PONG".into(),
        Request::Ctl => format!("T{}", referee.seconds_left(tick).floor() as u64),
    };
    (text, true)
}

/// The factory as the robot's own program sees it through the in-process API: asking is free
/// of side effects until the input phase hands the asks to the referee (the first real answer
/// starts the clock).
pub struct FactoryDesk<'a> {
    referee: &'a Referee,
    tick: u64,
    asked: std::cell::Cell<bool>,
}

impl<'a> FactoryDesk<'a> {
    pub fn new(referee: &'a Referee, tick: u64) -> Self {
        Self {
            referee,
            tick,
            asked: std::cell::Cell::new(false),
        }
    }

    /// Whether a real answer was given.
    pub fn answered(&self) -> bool {
        self.asked.get()
    }
}

impl Factory for FactoryDesk<'_> {
    /// Asks the server; `None` for a request it would not answer.
    fn ask(&self, request: &str) -> Option<String> {
        let r = Request::parse(request.as_bytes())?;
        let (text, real) = answer(self.referee, self.tick, r);
        if real {
            self.asked.set(true);
        }
        Some(text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_only_the_protocol() {
        assert_eq!(Request::parse(b"IWP"), Some(Request::Iwp));
        assert_eq!(Request::parse(b"CTL\r\n"), Some(Request::Ctl));
        assert_eq!(Request::parse(b"PING\n"), Some(Request::Ping));
        for bad in [
            &b""[..],
            b"iwp",
            b"IWP ",
            b"IWPX",
            b"\xff\xfe",
            b"IWP\0",
            &[b'A'; 100][..],
        ] {
            assert_eq!(Request::parse(bad), None, "{bad:?}");
        }
    }
}
