//! `fitroom view` against a real kiosk: `/window.json` is a contract-3 object the
//! consumer also wrote as a line, `/window.glb` its glTF scene, `/status.json` the
//! processes up, nothing that writes, idle clients cannot stall it; and in headless
//! Chromium the page's three.js view drew the scene's meshes and shows the window's
//! numbers.
//!
//! The browser is Debian's `chromium` (`FITROOM_CHROMIUM`, else `/usr/bin/chromium`);
//! `.ci/run` installs it. Without it the browser test fails in CI (`CI=true`) and is
//! skipped, saying so, elsewhere.

#![allow(clippy::unwrap_used)]

use std::io::{BufRead as _, BufReader, Read as _, Write as _};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use fitroom_shared_types::parameters::SimulationParametersJson;
use fitroom_shared_types::{PARAMETERS_FORMAT, PARAMETERS_VERSION};

mod support;

use support::*;

/// `fitroom view`'s bound connection cap (src/view/mod.rs, `MAX_CONNECTIONS`).
const MAX_CONNECTIONS: usize = 16;

/// One HTTP/1.1 request; the status code and the body.
fn http(addr: SocketAddr, method: &str, path: &str) -> (u16, Vec<u8>) {
    try_http(addr, method, path).unwrap()
}

/// One HTTP/1.1 request, or the error of the connection.
fn try_http(addr: SocketAddr, method: &str, path: &str) -> std::io::Result<(u16, Vec<u8>)> {
    let mut stream = TcpStream::connect(addr)?;
    // A bound on a broken server, not a timed assertion.
    stream.set_read_timeout(Some(Duration::from_secs(30)))?;
    write!(
        stream,
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )?;
    let mut bytes = Vec::new();
    stream.read_to_end(&mut bytes)?;
    let end = bytes
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .unwrap_or_else(|| panic!("no response head: {:?}", String::from_utf8_lossy(&bytes)));
    let head = String::from_utf8_lossy(&bytes[..end]).into_owned();
    let code = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("bad status line: {head}"));
    Ok((code, bytes[end + 4..].to_vec()))
}

/// The browser, or `None` (skip) outside CI when there is none.
fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("FITROOM_CHROMIUM")
        .map_or_else(|| PathBuf::from("/usr/bin/chromium"), PathBuf::from);
    if path.exists() {
        return Some(path);
    }
    assert!(
        !std::env::var("CI").is_ok_and(|v| v == "true"),
        "no Chromium at {}: .ci/run installs Debian's chromium package; run the tests through .ci/run",
        path.display()
    );
    eprintln!(
        "skipped the browser part: no Chromium at {} (apt-get install chromium, or set FITROOM_CHROMIUM)",
        path.display()
    );
    None
}

/// The page's DOM after Chromium ran it for `budget_ms` of virtual time.
fn dump_dom(browser: &Path, url: &str, budget_ms: u32) -> String {
    let profile = tempfile::tempdir().unwrap();
    let out = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            // WebGL on the CPU (SwiftShader): there is no GPU in CI.
            "--enable-unsafe-swiftshader",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--window-size=1280,800",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg(format!("--virtual-time-budget={budget_ms}"))
        .arg("--dump-dom")
        .arg(url)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let dom = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success() && dom.contains("</html>"),
        "chromium failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    dom
}

/// The value of attribute `name` on the page's `<body>`.
fn body_attribute<'a>(dom: &'a str, name: &str) -> Option<&'a str> {
    let body = &dom[dom.find("<body")?..];
    let body = &body[..body.find('>')?];
    let start = body.find(&format!("{name}=\""))? + name.len() + 2;
    Some(&body[start..start + body[start..].find('"')?])
}

/// The text of the element with id `id`.
fn element_text<'a>(dom: &'a str, id: &str) -> Option<&'a str> {
    let at = dom.find(&format!("id=\"{id}\""))?;
    let start = at + dom[at..].find('>')? + 1;
    Some(&dom[start..start + dom[start..].find('<')?])
}

#[test]
fn view_serves_the_kiosk_s_latest_window_and_the_page_draws_it_with_its_numbers() {
    let _slot = PipelineSlot::take();
    let isolation = Isolation::new("view");
    let tmp = tempfile::tempdir().unwrap();
    let config = kiosk_config(tmp.path(), &isolation);
    let output = tmp.path().join("parameters.jsonl");
    let log = tmp.path().join("launcher.log");
    let _show = ShowOnFailure(log.clone());
    let _kiosk = Launcher::start_with_stderr(&run_args(&config, &output), Stdio::null(), &log);

    let mut args = vec![
        "view".to_owned(),
        "--listen".to_owned(),
        "127.0.0.1:0".to_owned(),
    ];
    args.extend(isolation.args());
    let mut view = Launcher::start(&args, Stdio::piped());
    let mut line = String::new();
    BufReader::new(view.child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr: SocketAddr = line
        .trim()
        .strip_prefix("fitroom view: http://")
        .and_then(|a| a.strip_suffix('/'))
        .unwrap_or_else(|| panic!("`fitroom view` printed {line:?}, not its address"))
        .parse()
        .unwrap();

    // The latest window: a contract-3 object, one the consumer also wrote as a line.
    let mut body = Vec::new();
    eventually("a window on /window.json", Duration::from_secs(90), || {
        let (code, b) = http(addr, "GET", "/window.json");
        body = b;
        code == 200
    });
    let value: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(value["format"], PARAMETERS_FORMAT);
    assert_eq!(value["version"], PARAMETERS_VERSION);
    let window: SimulationParametersJson = serde_json::from_value(value).unwrap();
    eventually(
        "the window in the kiosk's output",
        Duration::from_secs(30),
        || read_lines(&output).contains(&window),
    );
    let (code, glb) = http(addr, "GET", "/window.glb");
    assert_eq!(code, 200);
    assert_eq!(&glb[..4], b"glTF");
    let (code, status) = http(addr, "GET", "/status.json");
    assert_eq!(code, 200);
    let status: serde_json::Value = serde_json::from_slice(&status).unwrap();
    assert_eq!(status["format"], "fitroom-status");
    assert_eq!(status["running"], true, "{status}");
    // Read-only: nothing but GET, and nothing outside what it serves.
    assert_eq!(http(addr, "POST", "/window.json").0, 405);
    assert_eq!(http(addr, "GET", "/../Cargo.toml").0, 404);

    // Clients that connect and send nothing hold at most the connection cap; the next
    // one is still answered at once (503), and once they have timed out, served again.
    let idle: Vec<TcpStream> = (0..MAX_CONNECTIONS + 4)
        .map(|_| TcpStream::connect(addr).unwrap())
        .collect();
    // Answered, or closed by the server when this client was slower than its 50 ms for a
    // connection over the cap; not left hanging (that would be a read timeout).
    match try_http(addr, "GET", "/window.json") {
        Ok((code, _)) => assert!(code == 503 || code == 200, "{code}"),
        Err(e) => assert!(
            matches!(
                e.kind(),
                std::io::ErrorKind::BrokenPipe | std::io::ErrorKind::ConnectionReset
            ),
            "{e}"
        ),
    }
    eventually(
        "served again after the idle clients",
        Duration::from_secs(30),
        || try_http(addr, "GET", "/window.json").is_ok_and(|(code, _)| code == 200),
    );
    drop(idle);

    let Some(browser) = chromium() else { return };
    let dom = dump_dom(&browser, &format!("http://{addr}/"), 10_000);
    let attr = |name| {
        body_attribute(&dom, name).unwrap_or_else(|| panic!("no data-{name} on <body>:\n{dom}"))
    };
    // The scene's meshes: 15 spheres, 10 capsules (two caps and a cone each) and the
    // avatar; and pixels other than the background in the canvas.
    let meshes: usize = attr("data-meshes").parse().unwrap();
    assert!(meshes > 15 + 10, "{meshes} meshes\n{dom}");
    let drawn: usize = attr("data-drawn").parse().unwrap();
    assert!(drawn > 0, "nothing drawn\n{dom}");
    // 64 × 64 pixels are sampled; the background shows around a standing person.
    assert!(
        drawn < 64 * 64,
        "every sample differs from the background\n{dom}"
    );
    // The numbers are those of the window the page shows (to its rounding, 1 mm).
    let (session, index) = attr("data-window").split_once(':').unwrap();
    let (session, index): (u64, u32) = (session.parse().unwrap(), index.parse().unwrap());
    let mut shown = None;
    eventually(
        "the shown window in the output",
        Duration::from_secs(30),
        || {
            shown = read_lines(&output)
                .into_iter()
                .find(|w| w.session == session && w.window.index == index);
            shown.is_some()
        },
    );
    let shown = shown.unwrap();
    for key in ["height_mm", "shoulder_width_mm"] {
        let measure = fitroom_shared_types::Measure::from_key(key).unwrap();
        let expected = shown.body.get(measure).unwrap();
        let text = element_text(&dom, &format!("m-{key}"))
            .unwrap_or_else(|| panic!("no #m-{key} on the page\n{dom}"));
        let on_page: f32 = text.trim().parse().unwrap();
        assert!(
            (on_page - expected).abs() <= 0.5 + 1e-3,
            "{key}: the page shows {on_page}, the window says {expected}"
        );
        let sd = shown.stddev.get(measure).unwrap();
        let text = element_text(&dom, &format!("sd-{key}")).unwrap();
        let sd_on_page: f32 = text.trim().trim_start_matches('±').trim().parse().unwrap();
        assert!(
            (sd_on_page - sd).abs() <= 0.05 + 1e-3,
            "{key}: the page shows ± {sd_on_page}, the window's stddev is {sd}"
        );
    }
    if let Some(size) = &shown.scale.size {
        assert_eq!(element_text(&dom, "size").unwrap(), size.size);
    }
    assert!(
        element_text(&dom, "kiosk").unwrap().contains("running"),
        "{dom}"
    );
}
