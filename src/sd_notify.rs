//! The systemd notification protocol (`sd_notify(3)`), by hand: a datagram of
//! `KEY=value` lines to the Unix socket named by `$NOTIFY_SOCKET` (a path, or `@name` for
//! the abstract namespace). `deploy/fitroom.service` runs the kiosk with `Type=notify`
//! and `WatchdogSec=`: the launcher says [`ready`] once its three processes are up, feeds
//! the [`watchdog`] every [`watchdog_ping_period`] while the pipeline is healthy, and says
//! [`stopping`] on shutdown.
//!
//! Without `$NOTIFY_SOCKET` (a terminal, a test, another supervisor) every function is a
//! no-op. A failed send is logged at debug level and never an error: the service manager
//! is told, or it is not, and fitroom runs the same.
//!
//! The free functions read the environment once per process; [`Notifier`] is the same
//! with its inputs given by value ([`Notifier::from_env_values`]), so tests never touch
//! the process-global environment.

use std::ffi::OsStr;
use std::os::linux::net::SocketAddrExt;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::sync::OnceLock;
use std::time::Duration;

/// The variables the service manager sets for its main process. A launcher removes
/// them from its children's environment (`Command::env_remove`), so that only the main
/// process speaks to systemd (`NotifyAccess=main`).
pub const ENV_VARS: [&str; 3] = ["NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID"];

/// Where the notifications go, and the watchdog interval the service manager expects.
#[derive(Clone, Debug, Default)]
pub struct Notifier {
    socket: Option<SocketAddr>,
    watchdog: Option<Duration>,
}

impl Notifier {
    /// From `$NOTIFY_SOCKET`, `$WATCHDOG_USEC` and `$WATCHDOG_PID`.
    #[must_use]
    pub fn from_env() -> Self {
        let socket = std::env::var_os("NOTIFY_SOCKET");
        let usec = std::env::var("WATCHDOG_USEC").ok();
        let pid = std::env::var("WATCHDOG_PID").ok();
        Self::from_env_values(socket.as_deref(), usec.as_deref(), pid.as_deref())
    }

    /// From the values of `$NOTIFY_SOCKET`, `$WATCHDOG_USEC` and `$WATCHDOG_PID` (absent:
    /// `None`). A socket that is neither an absolute path nor `@name` disables the
    /// notifications; a `WATCHDOG_PID` that is not this process's pid, or an unparsable
    /// or zero `WATCHDOG_USEC`, disables the watchdog.
    #[must_use]
    pub fn from_env_values(
        socket: Option<&OsStr>,
        watchdog_usec: Option<&str>,
        watchdog_pid: Option<&str>,
    ) -> Self {
        let socket = socket.and_then(parse_socket);
        let watchdog = if socket.is_some() {
            parse_watchdog(watchdog_usec, watchdog_pid, std::process::id())
        } else {
            None
        };
        Self { socket, watchdog }
    }

    /// True when a service manager listens.
    #[must_use]
    pub fn is_enabled(&self) -> bool {
        self.socket.is_some()
    }

    /// `READY=1` with a status line: start-up is complete.
    pub fn ready(&self, status: &str) {
        self.send(&format!("READY=1\nSTATUS={}", one_line(status)));
    }

    /// `WATCHDOG=1`: the service is alive. Send every [`Self::watchdog_ping_period`].
    pub fn watchdog(&self) {
        self.send("WATCHDOG=1");
    }

    /// `STOPPING=1`: shutdown has begun.
    pub fn stopping(&self) {
        self.send("STOPPING=1");
    }

    /// `STATUS=…`: the free-form line `systemctl status` shows.
    pub fn status(&self, text: &str) {
        self.send(&format!("STATUS={}", one_line(text)));
    }

    /// The watchdog interval the service manager enforces (`WatchdogSec=`), when it
    /// enforces one on this process.
    #[must_use]
    pub fn watchdog_interval(&self) -> Option<Duration> {
        self.watchdog
    }

    /// How often to send [`Self::watchdog`]: half the interval, as `sd_watchdog_enabled(3)`
    /// recommends.
    #[must_use]
    pub fn watchdog_ping_period(&self) -> Option<Duration> {
        self.watchdog.map(|interval| interval / 2)
    }

    /// Sends `state` (newline-separated `KEY=value` assignments) as one datagram; a
    /// no-op without a socket. Failures are logged at debug level.
    pub fn send(&self, state: &str) {
        let Some(addr) = &self.socket else { return };
        let result = UnixDatagram::unbound().and_then(|s| s.send_to_addr(state.as_bytes(), addr));
        match result {
            Ok(n) if n == state.len() => {}
            Ok(n) => tracing::debug!(sent = n, len = state.len(), "sd_notify: short send"),
            Err(e) => tracing::debug!("sd_notify: cannot notify {addr:?}: {e}"),
        }
    }
}

/// A `$NOTIFY_SOCKET` value as a socket address: `/path` or `@abstract-name`.
fn parse_socket(value: &OsStr) -> Option<SocketAddr> {
    let bytes = value.as_bytes();
    let addr = match bytes.first() {
        Some(b'/') => SocketAddr::from_pathname(value),
        Some(b'@') => SocketAddr::from_abstract_name(&bytes[1..]),
        _ => {
            tracing::debug!("sd_notify: unsupported NOTIFY_SOCKET {value:?}");
            return None;
        }
    };
    addr.map_err(|e| tracing::debug!("sd_notify: bad NOTIFY_SOCKET {value:?}: {e}"))
        .ok()
}

/// `$WATCHDOG_USEC` when it is meant for the process `own_pid`.
fn parse_watchdog(usec: Option<&str>, pid: Option<&str>, own_pid: u32) -> Option<Duration> {
    if let Some(pid) = pid
        && pid.trim().parse::<u32>().ok() != Some(own_pid)
    {
        return None;
    }
    match usec?.trim().parse::<u64>() {
        Ok(0) | Err(_) => None,
        Ok(usec) => Some(Duration::from_micros(usec)),
    }
}

/// A status text without the newlines that would end its assignment.
fn one_line(text: &str) -> String {
    text.replace(['\n', '\r'], " ")
}

/// The process's notifier, from the environment as it was at the first call.
fn global() -> &'static Notifier {
    static NOTIFIER: OnceLock<Notifier> = OnceLock::new();
    NOTIFIER.get_or_init(Notifier::from_env)
}

/// [`Notifier::ready`] of this process.
pub fn ready(status: &str) {
    global().ready(status);
}

/// [`Notifier::watchdog`] of this process.
pub fn watchdog() {
    global().watchdog();
}

/// [`Notifier::stopping`] of this process.
pub fn stopping() {
    global().stopping();
}

/// [`Notifier::status`] of this process.
pub fn status(text: &str) {
    global().status(text);
}

/// [`Notifier::watchdog_interval`] of this process.
#[must_use]
pub fn watchdog_interval() -> Option<Duration> {
    global().watchdog_interval()
}

/// [`Notifier::watchdog_ping_period`] of this process.
#[must_use]
pub fn watchdog_ping_period() -> Option<Duration> {
    global().watchdog_ping_period()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fake `$NOTIFY_SOCKET`: a datagram socket bound in a temporary directory.
    fn fake_socket() -> (tempfile::TempDir, std::path::PathBuf, UnixDatagram) {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("notify");
        let socket = UnixDatagram::bind(&path).expect("bind");
        socket
            .set_read_timeout(Some(Duration::from_secs(5)))
            .expect("timeout");
        (dir, path, socket)
    }

    fn receive(socket: &UnixDatagram) -> String {
        let mut buf = [0u8; 512];
        let n = socket.recv(&mut buf).expect("a notification");
        String::from_utf8(buf[..n].to_vec()).expect("utf-8")
    }

    #[test]
    fn ready_status_watchdog_stopping_arrive_as_datagrams() {
        let (_dir, path, socket) = fake_socket();
        let notifier = Notifier::from_env_values(Some(path.as_os_str()), None, None);
        assert!(notifier.is_enabled());
        notifier.ready("3 processes up");
        assert_eq!(receive(&socket), "READY=1\nSTATUS=3 processes up");
        notifier.watchdog();
        assert_eq!(receive(&socket), "WATCHDOG=1");
        notifier.status("consumer\nrestarted");
        assert_eq!(receive(&socket), "STATUS=consumer restarted");
        notifier.stopping();
        assert_eq!(receive(&socket), "STOPPING=1");
    }

    #[test]
    fn abstract_namespace_socket() {
        let name = format!("fitroom-sd-notify-test-{}", std::process::id());
        let addr = SocketAddr::from_abstract_name(name.as_bytes()).expect("abstract name");
        let socket = UnixDatagram::bind_addr(&addr).expect("bind abstract");
        socket
            .set_read_timeout(Some(Duration::from_secs(5)))
            .expect("timeout");
        let value = format!("@{name}");
        let notifier = Notifier::from_env_values(Some(OsStr::new(&value)), None, None);
        notifier.watchdog();
        assert_eq!(receive(&socket), "WATCHDOG=1");
    }

    #[test]
    fn without_a_socket_everything_is_a_no_op() {
        let notifier = Notifier::from_env_values(None, Some("10000000"), None);
        assert!(!notifier.is_enabled());
        assert_eq!(notifier.watchdog_interval(), None);
        notifier.ready("nobody listens");
        notifier.watchdog();
        notifier.stopping();
        let relative = Notifier::from_env_values(Some(OsStr::new("notify.sock")), None, None);
        assert!(!relative.is_enabled());
    }

    #[test]
    fn a_vanished_socket_is_not_an_error() {
        let (dir, path, socket) = fake_socket();
        drop(socket);
        drop(dir);
        let notifier = Notifier::from_env_values(Some(path.as_os_str()), None, None);
        notifier.ready("the manager went away");
    }

    #[test]
    fn watchdog_interval_from_watchdog_usec() {
        let (_dir, path, _socket) = fake_socket();
        let socket = Some(path.as_os_str());
        let own = std::process::id().to_string();
        let n = |usec, pid| Notifier::from_env_values(socket, usec, pid);
        let ten = Some(Duration::from_secs(10));
        assert_eq!(n(Some("10000000"), None).watchdog_interval(), ten);
        assert_eq!(n(Some("10000000"), Some(&own)).watchdog_interval(), ten);
        assert_eq!(
            n(Some("10000000"), None).watchdog_ping_period(),
            Some(Duration::from_secs(5))
        );
        let other = std::process::id().wrapping_add(1).to_string();
        assert_eq!(n(Some("10000000"), Some(&other)).watchdog_interval(), None);
        assert_eq!(n(Some("10000000"), Some("x")).watchdog_interval(), None);
        assert_eq!(n(Some("0"), None).watchdog_interval(), None);
        assert_eq!(n(Some("ten"), None).watchdog_interval(), None);
        assert_eq!(n(None, Some(&own)).watchdog_interval(), None);
    }
}
