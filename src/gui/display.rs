//! Whether the window can open: an X server at `$DISPLAY` (native only; the browser has its
//! canvas).

use std::time::Duration;

use super::GuiError;

/// Whether an X server answers at `$DISPLAY` (winit would panic without one).
pub fn display_available() -> Result<(), GuiError> {
    let display = std::env::var("DISPLAY").unwrap_or_default();
    if display.is_empty() {
        return Err(GuiError::NoDisplay(
            "no display ($DISPLAY is not set)".into(),
        ));
    }
    #[cfg(unix)]
    {
        // ":N" or ":N.S" is the local socket; "host:N" is TCP port 6000 + N.
        let (host, rest) = display.split_once(':').unwrap_or(("", display.as_str()));
        let n: u16 = rest
            .split('.')
            .next()
            .and_then(|n| n.parse().ok())
            .ok_or_else(|| {
                GuiError::NoDisplay(format!("$DISPLAY `{display}` is not a display name"))
            })?;
        let reachable = if host.is_empty() || host == "unix" {
            std::os::unix::net::UnixStream::connect(format!("/tmp/.X11-unix/X{n}")).is_ok()
        } else {
            std::net::TcpStream::connect_timeout(
                &std::net::ToSocketAddrs::to_socket_addrs(&(host, 6000 + n))
                    .ok()
                    .and_then(|mut a| a.next())
                    .ok_or_else(|| {
                        GuiError::NoDisplay(format!("$DISPLAY `{display}`: unknown host"))
                    })?,
                Duration::from_secs(2),
            )
            .is_ok()
        };
        if !reachable {
            return Err(GuiError::NoDisplay(format!(
                "no X server answers at $DISPLAY `{display}`"
            )));
        }
    }
    Ok(())
}
