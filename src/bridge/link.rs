//! The pipe to the program: its stdin and stdout (a child rafsim starts; its stderr passes
//! through), or a TCP connection it makes. Lines from the program are read on a thread of
//! their own and handed over through a channel, so that waiting for one can time out on any
//! link; a line over [`MAX_LINE`] or not UTF-8 ends the link. Lines to it are written on a
//! thread too: a program that stops reading (a frame is 400 kB, a pipe holds 64) fails its
//! write within the time-out instead of blocking the simulation.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, sync_channel};
use std::time::{Duration, Instant};

use super::protocol::MAX_LINE;

/// Why no line came.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Silence {
    /// Nothing within the time given.
    TimedOut,
    /// The program closed the link (exited), or sent what cannot be a line.
    Closed(String),
}

pub struct Link {
    /// Lines for the writer thread, and its word on each (written, or why not).
    out: Option<SyncSender<String>>,
    written: Receiver<Result<(), std::io::Error>>,
    lines: Receiver<Result<String, String>>,
    child: Option<Child>,
    /// The TCP connection, shut down on drop so that its reader thread ends.
    socket: Option<TcpStream>,
    /// Lines received so far (for the report's "line 12 from the program").
    pub received: u64,
}

/// A TCP address the program is to connect to, bound, until the program comes or the wait
/// given runs out.
pub struct Listener {
    listener: TcpListener,
    at: SocketAddr,
    wait: Duration,
    deadline: Instant,
}

impl Listener {
    /// Binds `addr` and says on stderr how long it waits there (counted from now).
    pub fn bind(addr: SocketAddr, wait: Duration) -> Result<Self, String> {
        let listener = TcpListener::bind(addr).map_err(|e| format!("--bridge tcp:{addr}: {e}"))?;
        let at = listener.local_addr().unwrap_or(addr);
        listener
            .set_nonblocking(true)
            .map_err(|e| format!("tcp:{at}: {e}"))?;
        eprintln!(
            "bridge: waiting {:.0} s for a program to connect to tcp:{at}",
            wait.as_secs_f64()
        );
        Ok(Self {
            listener,
            at,
            wait,
            deadline: Instant::now() + wait,
        })
    }

    /// `tcp:127.0.0.1:7000`, the port the system chose for port 0.
    pub fn describe(&self) -> String {
        format!("tcp:{}", self.at)
    }

    /// What it waits for, for the window: `a program to connect to tcp:… (52 s left)`.
    pub fn waiting_for(&self) -> String {
        let left = self.deadline.saturating_duration_since(Instant::now());
        format!(
            "a program to connect to {} ({:.0} s left)",
            self.describe(),
            left.as_secs_f64().ceil()
        )
    }

    /// The program's link once it has connected: `block`, waiting for it until the deadline;
    /// else `None` at once while it has not. An error past the deadline.
    pub fn accept(&self, block: bool) -> Result<Option<Link>, String> {
        let at = self.at;
        let stream = loop {
            match self.listener.accept() {
                Ok((s, _)) => break s,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::Interrupted | std::io::ErrorKind::ConnectionAborted
                    ) => {}
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    if Instant::now() >= self.deadline {
                        return Err(format!(
                            "no program connected to tcp:{at} within {:.0} s",
                            self.wait.as_secs_f64()
                        ));
                    }
                    if !block {
                        return Ok(None);
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
                Err(e) => return Err(format!("tcp:{at}: {e}")),
            }
        };
        let setup = |s: &TcpStream| -> std::io::Result<TcpStream> {
            s.set_nonblocking(false)?;
            s.set_nodelay(true)?;
            s.try_clone()
        };
        let read = setup(&stream).map_err(|e| format!("tcp:{at}: {e}"))?;
        let socket = stream.try_clone().ok();
        let (out, written) = writer(stream);
        Ok(Some(Link {
            out: Some(out),
            written,
            lines: reader(read),
            child: None,
            socket,
            received: 0,
        }))
    }
}

impl Link {
    /// Starts `program` (its arguments after it) with its stdin and stdout piped to rafsim.
    pub fn stdio(program: &[String]) -> Result<Self, String> {
        let (exe, args) = program
            .split_first()
            .ok_or("--bridge stdio needs the program after `--`: `-- python3 my_robot.py`")?;
        let mut command = Command::new(exe);
        command
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        // Its own process group, so that the end of the link ends what it started too (a
        // wrapper's program: `sh -c 'python3 robot.py'`).
        #[cfg(unix)]
        std::os::unix::process::CommandExt::process_group(&mut command, 0);
        let mut child = command
            .spawn()
            .map_err(|e| format!("cannot start `{exe}`: {e}"))?;
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            let _ = child.kill();
            return Err(format!("`{exe}`: no pipes to its stdin and stdout"));
        };
        let (out, written) = writer(stdin);
        Ok(Self {
            out: Some(out),
            written,
            lines: reader(stdout),
            child: Some(child),
            socket: None,
            received: 0,
        })
    }

    /// Sends one line (a newline is added), waiting up to `timeout` for it to be written.
    pub fn send(&mut self, line: &str, timeout: Duration) -> Result<(), String> {
        let sent = self
            .out
            .as_ref()
            .is_some_and(|o| o.send(line.to_string()).is_ok());
        let written = if sent {
            self.written.recv_timeout(timeout)
        } else {
            Err(RecvTimeoutError::Disconnected)
        };
        match written {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::BrokenPipe | std::io::ErrorKind::ConnectionReset
                ) =>
            {
                Err(format!("the program closed the link{}", self.exit_status()))
            }
            Ok(Err(e)) => Err(format!("cannot write to the program: {e}")),
            Err(RecvTimeoutError::Timeout) => Err(format!(
                "the program stopped reading: a line to it was not taken within {} s \
                 (--bridge-timeout)",
                timeout.as_secs_f64()
            )),
            Err(RecvTimeoutError::Disconnected) => {
                Err(format!("the program closed the link{}", self.exit_status()))
            }
        }
    }

    /// The program's next line, waiting up to `timeout`.
    pub fn recv(&mut self, timeout: Duration) -> Result<String, Silence> {
        match self.lines.recv_timeout(timeout) {
            Ok(Ok(line)) => {
                self.received += 1;
                Ok(line)
            }
            Ok(Err(why)) => Err(Silence::Closed(format!("{why}{}", self.exit_status()))),
            Err(RecvTimeoutError::Timeout) => Err(Silence::TimedOut),
            Err(RecvTimeoutError::Disconnected) => Err(Silence::Closed(format!(
                "the program closed the link{}",
                self.exit_status()
            ))),
        }
    }

    /// `" (it exited: exit status: 3)"` once the child has exited (waiting up to a second).
    fn exit_status(&mut self) -> String {
        let Some(child) = &mut self.child else {
            return String::new();
        };
        for _ in 0..500 {
            if let Ok(Some(status)) = child.try_wait() {
                return format!(" (it exited: {status})");
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        String::new()
    }
}

impl Drop for Link {
    /// The program's stdin closes (it may stop on its own); a moment later what is still
    /// running of its process group (the program, and what a wrapper started) is killed, and
    /// the program reaped either way.
    fn drop(&mut self) {
        // The writer thread ends with its channel and drops the program's stdin.
        self.out = None;
        if let Some(s) = self.socket.take() {
            let _ = s.shutdown(std::net::Shutdown::Both);
        }
        if let Some(mut child) = self.child.take() {
            let mut exited = false;
            for _ in 0..50 {
                if matches!(child.try_wait(), Ok(Some(_))) {
                    exited = true;
                    break;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            #[cfg(unix)]
            if let Ok(group) = libc::pid_t::try_from(child.id()) {
                // SAFETY: kill(2) with a negative pid signals that process group; it touches no
                // memory of ours.
                unsafe { libc::kill(-group, libc::SIGKILL) };
            }
            if !exited {
                let _ = child.kill();
                let _ = child.wait();
            }
        }
    }
}

/// Writes each line given (and its newline) on a thread, saying how each went; the first
/// error ends it.
fn writer(
    mut to: impl Write + Send + 'static,
) -> (SyncSender<String>, Receiver<Result<(), std::io::Error>>) {
    let (tx, lines) = sync_channel::<String>(1);
    let (done, written) = sync_channel(1);
    let spawned = std::thread::Builder::new()
        .name("bridge-writer".into())
        .spawn(move || {
            for line in lines {
                let r = to
                    .write_all(line.as_bytes())
                    .and_then(|()| to.write_all(b"\n"))
                    .and_then(|()| to.flush());
                let end = r.is_err();
                if done.send(r).is_err() || end {
                    return;
                }
            }
        });
    if spawned.is_err() {
        let (tx, _) = sync_channel(1);
        let (done, written) = sync_channel(1);
        let _ = done.send(Err(std::io::Error::other(
            "cannot start the thread that writes to the program",
        )));
        return (tx, written);
    }
    (tx, written)
}

/// Reads lines of at most [`MAX_LINE`] bytes on a thread; an error ends the stream.
fn reader(from: impl Read + Send + 'static) -> Receiver<Result<String, String>> {
    let (tx, rx) = sync_channel(16);
    let spawned = std::thread::Builder::new()
        .name("bridge-reader".into())
        .spawn(move || {
            let mut r = BufReader::new(from);
            let mut buf = Vec::new();
            loop {
                buf.clear();
                let read = (&mut r)
                    .take(MAX_LINE as u64 + 1)
                    .read_until(b'\n', &mut buf);
                let line = match read {
                    Ok(0) => Err("the program closed the link".to_string()),
                    Ok(_) if buf.last() != Some(&b'\n') && buf.len() > MAX_LINE => {
                        Err(format!("the program sent a line over {MAX_LINE} bytes"))
                    }
                    Ok(_) => {
                        while matches!(buf.last(), Some(b'\n' | b'\r')) {
                            buf.pop();
                        }
                        String::from_utf8(std::mem::take(&mut buf))
                            .map_err(|_| "the program sent a line that is not UTF-8".to_string())
                    }
                    Err(e) => Err(format!("cannot read from the program: {e}")),
                };
                let end = line.is_err();
                if tx.send(line).is_err() || end {
                    return;
                }
            }
        });
    if spawned.is_err() {
        let (tx, rx) = sync_channel(1);
        let _ = tx.send(Err("cannot start the thread that reads the program".into()));
        return rx;
    }
    rx
}
