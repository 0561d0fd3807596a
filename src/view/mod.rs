//! `fitroom view`: a read-only page on 127.0.0.1 that shows a running kiosk live — the
//! colliders and the scaled avatar in 3-D (three.js, served from this binary: the kiosk
//! is offline), the window's numbers with their error bars, and the processes' state.
//!
//! - `GET /`: the page (`page/index.html`); it polls the two documents below and the
//!   glTF scene when a new window arrived;
//! - `GET /window.json`: the latest contract-3 object (404 until the first window);
//! - `GET /window.glb`: that window as binary glTF ([`fitroom_gltf::Exporter::glb`]);
//! - `GET /status.json`: the processes' state, the document of `fitroom status --json`;
//! - `GET /three/...`: the vendored three.js files (`page/three/README.md`).
//!
//! Nothing it serves changes the kiosk. The HTTP side is bounded so a browser cannot
//! stall it: at most [`MAX_CONNECTIONS`] at once (more are answered 503 and closed), one
//! request per connection, a request head of at most [`MAX_REQUEST_HEAD`] bytes read
//! within [`HEAD_DEADLINE`], writes that time out; the shared-memory side
//! ([`ipc`]) runs on the main thread and never waits on a client.

mod ipc;

use std::io::{Read as _, Write as _};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use fitroom_transport::cli::IpcArgs;

use crate::config::FitroomConfig;
use crate::ipc::effective_ipc;

/// The vendored three.js release (`page/three/README.md`).
pub const THREE_VERSION: &str = "0.182.0";

/// The default `--listen` address.
pub const DEFAULT_LISTEN: &str = "127.0.0.1:8730";

/// Options of `fitroom view`.
#[derive(clap::Args, Debug, Clone)]
pub struct ViewArgs {
    /// Configuration file whose `[ipc]` names the kiosk (as given to `fitroom run`); its
    /// `[consumer.avatar]` is the avatar's reference body.
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub ipc: IpcArgs,
    /// Where the page is served (port 0: a free port). The bound address is printed on
    /// stdout as `fitroom view: http://ADDR/`.
    #[arg(long, value_name = "ADDR", default_value = DEFAULT_LISTEN)]
    pub listen: SocketAddr,
}

/// Connections served at once; one more is answered 503 and closed.
pub const MAX_CONNECTIONS: usize = 16;
/// Bytes of a request head read at most.
pub const MAX_REQUEST_HEAD: usize = 8192;
/// The whole request head must arrive within this.
pub const HEAD_DEADLINE: Duration = Duration::from_secs(3);
/// A response write that makes no progress for this long ends the connection.
const WRITE_TIMEOUT: Duration = Duration::from_secs(5);

const INDEX_HTML: &str = include_str!("page/index.html");

/// The static files: path, content type, body.
const STATIC_FILES: [(&str, &str, &str); 6] = [
    ("/", "text/html; charset=utf-8", INDEX_HTML),
    (
        "/three/build/three.module.min.js",
        JS,
        include_str!("page/three/build/three.module.min.js"),
    ),
    (
        "/three/build/three.core.min.js",
        JS,
        include_str!("page/three/build/three.core.min.js"),
    ),
    (
        "/three/addons/loaders/GLTFLoader.js",
        JS,
        include_str!("page/three/addons/loaders/GLTFLoader.js"),
    ),
    (
        "/three/addons/utils/BufferGeometryUtils.js",
        JS,
        include_str!("page/three/addons/utils/BufferGeometryUtils.js"),
    ),
    (
        "/three/addons/controls/OrbitControls.js",
        JS,
        include_str!("page/three/addons/controls/OrbitControls.js"),
    ),
];
const JS: &str = "text/javascript; charset=utf-8";

/// The latest window, as served.
#[derive(Debug)]
pub struct ServedWindow {
    /// The contract-3 object (one JSON document, the consumer's line).
    pub json: String,
    /// Its glTF scene, or why there is none.
    pub glb: Result<Vec<u8>, String>,
}

/// What the HTTP side serves; the shared-memory side replaces its parts.
#[derive(Debug, Default)]
pub struct Snapshot {
    pub window: Option<Arc<ServedWindow>>,
    pub status_json: Arc<String>,
}

/// One response.
#[derive(Debug, PartialEq)]
pub struct Response {
    pub status: &'static str,
    pub content_type: &'static str,
    pub body: Body,
}

/// A response body, shared with the snapshot it came from (no copy per request).
#[derive(Debug, PartialEq)]
pub enum Body {
    Static(&'static str),
    Text(String),
    Window(Arc<ServedWindow>, WindowPart),
    Status(Arc<String>),
}

/// Which part of a [`ServedWindow`] a body is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WindowPart {
    Json,
    Glb,
}

impl PartialEq for ServedWindow {
    fn eq(&self, other: &Self) -> bool {
        self.json == other.json && self.glb == other.glb
    }
}

impl Body {
    fn bytes(&self) -> &[u8] {
        match self {
            Body::Static(s) => s.as_bytes(),
            Body::Text(s) => s.as_bytes(),
            Body::Window(w, WindowPart::Json) => w.json.as_bytes(),
            Body::Window(w, WindowPart::Glb) => w.glb.as_deref().unwrap_or_default(),
            Body::Status(s) => s.as_bytes(),
        }
    }
}

fn text(status: &'static str, body: &str) -> Response {
    Response {
        status,
        content_type: "text/plain; charset=utf-8",
        body: Body::Text(format!("{body}\n")),
    }
}

/// The response to `method path` (the query string ignored) from `snapshot`.
#[must_use]
pub fn route(method: &str, target: &str, snapshot: &Snapshot) -> Response {
    if method != "GET" {
        return text(
            "405 Method Not Allowed",
            "fitroom view only reads: GET only",
        );
    }
    let path = target.split_once('?').map_or(target, |(p, _)| p);
    match path {
        "/window.json" => match &snapshot.window {
            Some(w) => Response {
                status: "200 OK",
                content_type: "application/json",
                body: Body::Window(Arc::clone(w), WindowPart::Json),
            },
            None => text("404 Not Found", "no window yet"),
        },
        "/window.glb" => match &snapshot.window {
            Some(w) => match &w.glb {
                Ok(_) => Response {
                    status: "200 OK",
                    content_type: "model/gltf-binary",
                    body: Body::Window(Arc::clone(w), WindowPart::Glb),
                },
                Err(e) => text("500 Internal Server Error", &format!("no glTF scene: {e}")),
            },
            None => text("404 Not Found", "no window yet"),
        },
        "/status.json" => Response {
            status: "200 OK",
            content_type: "application/json",
            body: Body::Status(Arc::clone(&snapshot.status_json)),
        },
        _ => match STATIC_FILES.iter().find(|(p, _, _)| *p == path) {
            Some((_, content_type, body)) => Response {
                status: "200 OK",
                content_type,
                body: Body::Static(body),
            },
            None => text("404 Not Found", &format!("{path} is not served")),
        },
    }
}

/// `fitroom view`.
pub fn run(args: &ViewArgs) -> anyhow::Result<()> {
    let config = FitroomConfig::load(args.config.as_deref())?;
    let ipc = effective_ipc(&config, &args.ipc)?;
    let avatar = config.consumer.avatar.reference();
    let mut follower = ipc::KioskFollower::open(&ipc)?;
    let listener = TcpListener::bind(args.listen)
        .with_context(|| format!("cannot listen on --listen {}", args.listen))?;
    let addr = listener
        .local_addr()
        .context("cannot read the listening address")?;
    let exporter = fitroom_gltf::Exporter::new(avatar.height_mm, avatar.shoulder_width_mm)
        .context("cannot build the avatar of [consumer.avatar]")?;
    let stop = crate::status::stop_flag()?;
    let snapshot = Arc::new(Mutex::new(Snapshot::default()));
    let server = {
        let (stop, snapshot) = (Arc::clone(&stop), Arc::clone(&snapshot));
        std::thread::Builder::new()
            .name("view-http".to_owned())
            .spawn(move || serve(&listener, &stop, &snapshot))
            .context("cannot start the HTTP thread")?
    };
    {
        let mut out = std::io::stdout().lock();
        writeln!(out, "fitroom view: http://{addr}/").context("cannot write stdout")?;
        out.flush().context("cannot write stdout")?;
    }
    tracing::info!(
        service_root = ipc.service_root,
        "serving the kiosk's live view on http://{addr}/"
    );
    let mut last_status: Option<Instant> = None;
    while !stop.load(Ordering::Relaxed) {
        if let Some(p) = follower.newest_window() {
            let json = p.to_json();
            let glb = exporter.glb(&json).map_err(|e| e.to_string());
            if let Err(e) = &glb {
                tracing::warn!(
                    session = p.session,
                    window = p.window,
                    "no glTF scene for the window: {e}"
                );
            }
            let served = ServedWindow {
                json: p.to_json_line(),
                glb,
            };
            lock(&snapshot).window = Some(Arc::new(served));
        }
        if last_status.is_none_or(|t| t.elapsed() >= Duration::from_millis(500)) {
            last_status = Some(Instant::now());
            let status = serde_json::to_string(&follower.status()).unwrap_or_default();
            lock(&snapshot).status_json = Arc::new(status);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    server
        .join()
        .map_err(|_| anyhow::anyhow!("the HTTP thread panicked"))?
}

fn lock(snapshot: &Mutex<Snapshot>) -> std::sync::MutexGuard<'_, Snapshot> {
    snapshot.lock().unwrap_or_else(|e| e.into_inner())
}

/// Accepts connections until `stop`, each on a short-lived thread of its own, at most
/// [`MAX_CONNECTIONS`] at once.
fn serve(
    listener: &TcpListener,
    stop: &AtomicBool,
    snapshot: &Mutex<Snapshot>,
) -> anyhow::Result<()> {
    listener
        .set_nonblocking(true)
        .context("cannot make the listener non-blocking")?;
    let active = Arc::new(AtomicUsize::new(0));
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((mut stream, _)) => {
                let _ = stream.set_nonblocking(false);
                let _ = stream.set_write_timeout(Some(WRITE_TIMEOUT));
                if active.load(Ordering::Acquire) >= MAX_CONNECTIONS {
                    busy(&mut stream);
                    continue;
                }
                // The request is answered from the snapshot of now: a copy of two `Arc`s.
                let now = {
                    let s = lock(snapshot);
                    Snapshot {
                        window: s.window.clone(),
                        status_json: Arc::clone(&s.status_json),
                    }
                };
                active.fetch_add(1, Ordering::AcqRel);
                let guard = Active(Arc::clone(&active));
                let spawned = std::thread::Builder::new()
                    .name("view-request".to_owned())
                    .spawn(move || {
                        let _guard = guard;
                        respond(stream, &now);
                    });
                if let Err(e) = spawned {
                    tracing::warn!("cannot start a request thread: {e}");
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(e) => {
                tracing::warn!("cannot accept a connection: {e}");
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
    Ok(())
}

/// Answers 503 to a connection over the cap, on the accept loop itself, so within a
/// bounded 100 ms or so: what of the request has arrived is read first (a socket closed
/// with unread bytes is reset, and the client would see no answer).
fn busy(stream: &mut TcpStream) {
    let _ = stream.set_read_timeout(Some(Duration::from_millis(50)));
    let _ = stream.set_write_timeout(Some(Duration::from_millis(50)));
    let mut buf = [0u8; 1024];
    let _ = stream.read(&mut buf);
    write_response(
        stream,
        &text("503 Service Unavailable", "busy: too many connections"),
    );
    let _ = stream.shutdown(std::net::Shutdown::Write);
}

/// Counts a connection being served while it lives.
struct Active(Arc<AtomicUsize>);

impl Drop for Active {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::AcqRel);
    }
}

/// Reads one request head (bounded in size and time) and answers it; the connection is
/// closed after it.
fn respond(mut stream: TcpStream, snapshot: &Snapshot) {
    let started = Instant::now();
    let mut head = Vec::new();
    let mut buf = [0u8; 1024];
    while !head.windows(4).any(|w| w == b"\r\n\r\n") && head.len() < MAX_REQUEST_HEAD {
        let left = HEAD_DEADLINE.saturating_sub(started.elapsed());
        if left.is_zero() || stream.set_read_timeout(Some(left)).is_err() {
            return;
        }
        match stream.read(&mut buf) {
            Ok(0) | Err(_) => return,
            Ok(n) => head.extend_from_slice(&buf[..n]),
        }
    }
    let request_line = String::from_utf8_lossy(&head)
        .lines()
        .next()
        .unwrap_or_default()
        .to_owned();
    let mut parts = request_line.split_whitespace();
    let (method, target) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    write_response(&mut stream, &route(method, target, snapshot));
}

fn write_response(stream: &mut TcpStream, response: &Response) {
    let body = response.body.bytes();
    let head = format!(
        "HTTP/1.1 {}\r\nContent-Type: {}\r\nContent-Length: {}\r\nCache-Control: no-store\r\n\
         X-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n",
        response.status,
        response.content_type,
        body.len()
    );
    let _ = stream.write_all(head.as_bytes());
    let _ = stream.write_all(body);
    let _ = stream.flush();
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn routes_serve_the_page_the_window_and_nothing_that_writes() {
        let empty = Snapshot::default();
        assert_eq!(route("GET", "/window.json", &empty).status, "404 Not Found");
        assert_eq!(route("GET", "/window.glb", &empty).status, "404 Not Found");
        assert_eq!(route("POST", "/", &empty).status, "405 Method Not Allowed");
        assert_eq!(
            route("GET", "/../Cargo.toml", &empty).status,
            "404 Not Found"
        );
        let page = route("GET", "/?x=1", &empty);
        assert_eq!(page.status, "200 OK");
        assert!(page.body.bytes().starts_with(b"<!doctype html>"));
        // The page's import map names what is served.
        assert!(INDEX_HTML.contains("\"three\": \"/three/build/three.module.min.js\""));
        assert!(INDEX_HTML.contains("\"three/addons/\": \"/three/addons/\""));
        // Every file the page imports is served, with a JavaScript type (modules need it).
        for (path, _, _) in &STATIC_FILES[1..] {
            let r = route("GET", path, &empty);
            assert_eq!((r.status, r.content_type), ("200 OK", JS), "{path}");
        }
        let window = Arc::new(ServedWindow {
            json: "{\"format\":\"x\"}".to_owned(),
            glb: Err("no avatar".to_owned()),
        });
        let some = Snapshot {
            window: Some(Arc::clone(&window)),
            status_json: Arc::new("{}".to_owned()),
        };
        let json = route("GET", "/window.json", &some);
        assert_eq!(json.body.bytes(), window.json.as_bytes());
        let glb = route("GET", "/window.glb", &some);
        assert_eq!(glb.status, "500 Internal Server Error");
        assert!(String::from_utf8_lossy(glb.body.bytes()).contains("no avatar"));
    }
}
