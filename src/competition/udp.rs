//! The factory server on a real UDP socket (not in the browser build): polled once per tick by
//! the referee phase, it drains what has arrived (at most [`MAX_PER_TICK`] datagrams, so a flood
//! cannot stall a tick), answers each valid request to its sender with [`super::factory::answer`]
//! and ignores everything else.

use std::net::{SocketAddr, UdpSocket};

use bevy::prelude::Resource;

use super::factory::{MAX_REQUEST, Request, answer};
use super::referee::Referee;

/// Datagrams read per tick at most; the rest wait in the socket's buffer for the next tick.
pub const MAX_PER_TICK: usize = 256;

/// The factory server's socket and its counters.
#[derive(Debug, Resource)]
pub struct UdpFactory {
    socket: UdpSocket,
    pub answered: u64,
    pub ignored: u64,
}

impl UdpFactory {
    /// Binds `addr` (port 0: an ephemeral port, see [`UdpFactory::local_addr`]).
    pub fn bind(addr: SocketAddr) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(addr)?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            answered: 0,
            ignored: 0,
        })
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Answers what has arrived; a real answer starts the run's clock.
    pub fn serve(&mut self, referee: &mut Referee, tick: u64) {
        let mut buf = [0u8; MAX_REQUEST + 1];
        for _ in 0..MAX_PER_TICK {
            let (n, from) = match self.socket.recv_from(&mut buf) {
                Ok(x) => x,
                // WouldBlock: nothing more; other errors (e.g. ICMP port unreachable reported
                // on Windows) are a sender's problem, not the match's.
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(_) => continue,
            };
            // A datagram longer than the buffer is truncated to MAX_REQUEST + 1 bytes, which
            // the parser refuses as oversized.
            let Some(request) = Request::parse(&buf[..n]) else {
                self.ignored += 1;
                continue;
            };
            let (text, real) = answer(referee, tick, request);
            if real {
                referee.answered(tick);
            }
            if self.socket.send_to(text.as_bytes(), from).is_ok() {
                self.answered += 1;
            }
        }
    }
}
