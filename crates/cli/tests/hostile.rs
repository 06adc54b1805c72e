//! What a careless user or an attacker may hand the binary: each is refused with
//! a message naming the file (and line) or the flag, or read as meant; none
//! panics, none runs on without bound.
mod common;

use common::{BIN, crescendo, stderr};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Child, Command, Stdio};

/// A minimal NFF header: a 64 x 64 view, a black background, a light, a fill.
const CAM: &str = "v\nfrom 0 0 5\nat 0 0 0\nup 0 1 0\nangle 40\nhither 0\nresolution 64 64\nb 0 0 0\nl 2 2 2\n\
                   f 1 0 0 1 0 0 0 0\n";

fn write(dir: &Path, name: &str, text: impl AsRef<[u8]>) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

fn gzip(text: &str) -> Vec<u8> {
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    gz.write_all(text.as_bytes()).unwrap();
    gz.finish().unwrap()
}

/// Runs the binary; asserts it failed without a panic, and returns its stderr.
fn refused(args: &[&str]) -> String {
    let o = crescendo(args);
    let err = stderr(&o);
    assert!(!o.status.success(), "{args:?} succeeded: {err}");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    err
}

#[test]
fn a_sphere_whose_bounds_overflow_f32_is_refused_at_its_line() {
    let dir = tempfile::tempdir().unwrap();
    for sphere in ["s -3.4e38 0 0 3.4e38", "s 1e30 1e30 1e30 1e30"] {
        let scene = write(dir.path(), "far.nff", format!("{CAM}{sphere}\n"));
        let out = dir.path().join("far.png");
        let err = refused(&["render", &scene, "-o", out.to_str().unwrap()]);
        assert!(err.contains("far.nff:11:1: expected a sphere within 1e18 of the origin"), "{err}");
        assert!(!out.exists());
    }
}

#[test]
fn every_member_of_a_concatenated_gzip_is_read() {
    let dir = tempfile::tempdir().unwrap();
    let two = [gzip(&format!("{CAM}s 0 0 0 1\n")), gzip("s 2 0 0 1\ns 4 0 0 1\n")].concat();
    let scene = write(dir.path(), "two.nff.gz", two);
    let o = crescendo(&["info", &scene]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("spheres 3"), "{out}");
}

#[test]
fn an_endless_or_binary_file_is_refused_at_its_first_bytes() {
    let err = refused(&["info", "/dev/zero"]);
    assert!(err.contains("/dev/zero:1:1: expected UTF-8 text, found a NUL byte"), "{err}");
    // A checkpoint's state is refused before it is read when it would not fit.
    let err = refused(&["render", "--resume", "/dev/zero"]);
    assert!(err.contains("/dev/zero: not a crescendo checkpoint"), "{err}");
    let dir = tempfile::tempdir().unwrap();
    let mut journal = b"crescKPT".to_vec();
    journal.extend(crescendo_session::CHECKPOINT_FORMAT.to_le_bytes());
    // A commit record (kind 2) whose body is a state's length, and no pieces.
    let body = u64::MAX.to_le_bytes();
    journal.extend(2u32.to_le_bytes());
    journal.extend((body.len() as u64).to_le_bytes());
    journal.extend(xxhash_rust::xxh3::xxh3_128(&body).to_le_bytes());
    journal.extend(body);
    let huge = write(dir.path(), "huge.ckpt", &journal);
    let err = refused(&["render", "--resume", &huge]);
    assert!(
        err.contains("huge.ckpt: its last checkpoint holds 18446744073709551615 bytes of state, more than"),
        "{err}"
    );
}

#[test]
fn a_byte_order_mark_is_no_character_of_the_scene() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "bom.nff", format!("\u{feff}{CAM}x\n"));
    let err = refused(&["info", &scene]);
    assert!(err.contains("bom.nff:11:1: expected one of v, b, l, f, c, s, p, pp, found `x`"), "{err}");
    let scene = write(dir.path(), "bom2.nff", format!("\u{feff}{CAM}s 0 0 0 1\n"));
    assert!(crescendo(&["info", &scene]).status.success());
}

#[test]
fn threads_and_float_flags_outside_their_range_are_refused() {
    let err = refused(&["render", "--threads", "1000000", "-o", "/nonexistent/x.png"]);
    assert!(err.contains("expected a number of threads from 1 to 1024, found `1000000`"), "{err}");
    for bad in ["NaN", "nan", "inf", "-inf"] {
        let err = refused(&["render", &format!("--min-weight={bad}"), "-o", "/nonexistent/x.png"]);
        assert!(err.contains(&format!("expected a finite number, found `{bad}`")), "{err}");
    }
    let err = refused(&["diff", "a.png", "b.png", "--scale", "inf"]);
    assert!(err.contains("--scale"), "{err}");
}

#[test]
fn a_cell_larger_than_the_image_or_a_region_outside_it_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "s.nff", format!("{CAM}s 0 0 0 1\n"));
    let out = dir.path().join("out");
    let run = |steps: &str| refused(&["render", &scene, "--steps", steps, "--out-dir", out.to_str().unwrap()]);
    let err = run("cell=65536 depth=1");
    assert!(err.contains("--steps: step 1: cell=65536: larger than a 64x64 image needs (at most cell=64)"), "{err}");
    let err = run("depth=1; region=0,0,100,10");
    assert!(err.contains("--steps: step 2: region=0,0,100,10: outside the 64x64 image"), "{err}");
    assert!(!out.exists(), "refused before any work");
    let o = crescendo(&["render", &scene, "--steps", "cell=64 depth=1", "--out-dir", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_memory_limit_nothing_fits_in_says_so() {
    let err = refused(&["render", "--size", "64x64", "--max-memory", "1", "-o", "/nonexistent/x.png"]);
    assert!(err.contains("no image of its shape fits: give --max-memory of at least"), "{err}");
    assert!(!err.contains("0x0"), "{err}");
}

#[test]
fn a_checkpoint_with_bytes_appended_or_of_another_scene_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "s.nff", format!("{CAM}s 0 0 0 1\n"));
    let ckpt = dir.path().join("s.ckpt");
    // A session's checkpoint (a plain render's is a journal, read to its longest whole prefix).
    let out = dir.path().join("steps");
    let (out, ckpt_path) = (out.to_str().unwrap(), ckpt.to_str().unwrap());
    let args =
        ["render", &scene, "--steps", "depth=2", "--out-dir", out, "--checkpoint", ckpt_path, "--keep-checkpoint"];
    let o = crescendo(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&ckpt).unwrap();
    let appended = write(dir.path(), "appended.ckpt", [&bytes[..], b"junk"].concat());
    // Bytes after the last commit are what a write cut short leaves: passed over, and said.
    let o = crescendo(&["checkpoint", &appended]);
    assert!(o.status.success(), "{}", stderr(&o));
    let said = stderr(&o);
    assert!(said.contains("appended.ckpt: the last 4 bytes are not a whole checkpoint"), "{said}");
    assert!(!said.contains("truncated"), "{said}");
    std::fs::write(&scene, format!("{CAM}s 0 0 0 2\n")).unwrap();
    let err = refused(&["render", "--resume", ckpt.to_str().unwrap()]);
    assert!(err.contains(&format!("s.ckpt: made from another scene than {scene}, or it changed since")), "{err}");
}

#[test]
fn a_plans_scene_outside_its_folder_is_not_quoted() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "s.nff", format!("{CAM}s 0 0 0 1\n"));
    let plan = dir.path().join("deep/er/plan");
    let o = crescendo(&["plan", &scene, "--tiles", "2", "--align", "16", "--out-dir", plan.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    write(dir.path(), "shadow", "root:$6$SECRETSALT$SECRETHASH:19000:0:99999:7:::\n");
    let json = plan.join("plan.json");
    let text = std::fs::read_to_string(&json).unwrap();
    let value: serde_json::Value = serde_json::from_str(&text).unwrap();
    let was = value["frames"][0]["scene"].as_str().unwrap().to_string();
    for (path, quoted) in [("../../../shadow", false), ("shadow", true)] {
        if quoted {
            write(&plan, "shadow", "root:$6$SECRETSALT$SECRETHASH:19000:0:99999:7:::\n");
        }
        std::fs::write(&json, text.replace(&format!("\"{was}\""), &format!("\"{path}\""))).unwrap();
        let err = refused(&["render", "--plan", plan.to_str().unwrap(), "--tile", "0"]);
        assert!(!err.contains("SECRETHASH"), "{err}");
        assert_eq!(err.contains("root:$6$"), quoted, "{err}");
        assert!(err.contains("shadow:1:1: expected one of v, b, l, f, c, s, p, pp, found"), "{err}");
    }
}

// --- The viewer ---------------------------------------------------------------------

/// `crescendo view` on a port of its own; the child, its port and its token.
struct Viewer {
    child: Child,
    port: u16,
    token: String,
}

impl Viewer {
    fn start(args: &[&str]) -> Viewer {
        let mut child = Command::new(BIN)
            .args(["view", "--port", "0", "--size", "32x32", "--threads", "1"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        // crescendo view: http://ADDR:PORT/?token=TOKEN
        let url = line.trim().rsplit(' ').next().unwrap().to_string();
        let (address, token) = url.trim_start_matches("http://").split_once("/?token=").unwrap();
        let port = address.rsplit(':').next().unwrap().parse().unwrap();
        Viewer { child, port, token: token.to_string() }
    }

    /// A GET of `path` sending `host` as the Host; the status line's code and the body.
    fn get(&self, path: &str, host: &str) -> (u16, String) {
        let mut stream = TcpStream::connect(("127.0.0.1", self.port)).unwrap();
        let request = format!("GET {path}?token={} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n", self.token);
        stream.write_all(request.as_bytes()).unwrap();
        let mut response = String::new();
        stream.read_to_string(&mut response).unwrap();
        let code = response.split(' ').nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
        (code, response.split_once("\r\n\r\n").map_or(String::new(), |(_, b)| b.to_string()))
    }

    /// An open WebSocket, past the handshake.
    fn socket(&self) -> TcpStream {
        let mut stream = TcpStream::connect(("127.0.0.1", self.port)).unwrap();
        let request = format!(
            "GET /ws?token={} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
             Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n",
            self.token, self.port
        );
        stream.write_all(request.as_bytes()).unwrap();
        let mut head = Vec::new();
        while !head.ends_with(b"\r\n\r\n") {
            let mut byte = [0u8];
            stream.read_exact(&mut byte).unwrap();
            head.push(byte[0]);
        }
        assert!(head.starts_with(b"HTTP/1.1 101"), "{}", String::from_utf8_lossy(&head));
        stream.set_read_timeout(Some(std::time::Duration::from_secs(20))).unwrap();
        stream
    }
}

impl Drop for Viewer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A client's frame: FIN, `opcode`, masked (as a client must) unless `unmasked`.
fn frame(opcode: u8, payload: &[u8], unmasked: bool) -> Vec<u8> {
    let mut out = vec![0x80 | opcode];
    let mask_bit = if unmasked { 0 } else { 0x80 };
    match payload.len() {
        n if n < 126 => out.push(mask_bit | n as u8),
        n if n < 65536 => {
            out.push(mask_bit | 126);
            out.extend((n as u16).to_be_bytes());
        }
        n => {
            out.push(mask_bit | 127);
            out.extend((n as u64).to_be_bytes());
        }
    }
    if unmasked {
        out.extend(payload);
    } else {
        let key = [1u8, 2, 3, 4];
        out.extend(key);
        out.extend(payload.iter().enumerate().map(|(i, b)| b ^ key[i % 4]));
    }
    out
}

/// Reads the server's frames until a close frame: its code and reason; `None`
/// when the connection ends without one.
fn close_of(stream: &mut TcpStream) -> Option<(u16, String)> {
    loop {
        let mut head = [0u8; 2];
        stream.read_exact(&mut head).ok()?;
        let len = match head[1] & 0x7f {
            126 => {
                let mut b = [0u8; 2];
                stream.read_exact(&mut b).ok()?;
                u16::from_be_bytes(b) as usize
            }
            127 => {
                let mut b = [0u8; 8];
                stream.read_exact(&mut b).ok()?;
                u64::from_be_bytes(b) as usize
            }
            n => n as usize,
        };
        let mut payload = vec![0u8; len];
        stream.read_exact(&mut payload).ok()?;
        if head[0] & 0x0f == 0x8 {
            let code = u16::from_be_bytes([payload[0], payload[1]]);
            return Some((code, String::from_utf8_lossy(&payload[2..]).into_owned()));
        }
    }
}

#[test]
fn a_socket_broken_by_its_client_is_closed_with_a_code_and_a_reason() {
    let viewer = Viewer::start(&[]);
    let cases: [(Vec<u8>, u16); 3] = [
        (frame(0x1, &[b' '; 20_000], false), 1009),
        (frame(0x1, b"{\"type\":\"final\xff\"}", false), 1007),
        (frame(0x1, b"{\"type\":\"final\"}", true), 1002),
    ];
    for (bytes, code) in cases {
        let mut ws = viewer.socket();
        ws.write_all(&bytes).unwrap();
        let close = close_of(&mut ws);
        assert!(close.as_ref().is_some_and(|(c, reason)| *c == code && !reason.is_empty()), "{close:?}, not {code}");
    }
}

#[test]
fn a_wildcard_bind_takes_the_machines_own_names_and_the_allowed_ones() {
    let viewer = Viewer::start(&["--bind", "0.0.0.0", "--allow-host", "proxy.example"]);
    let port = viewer.port;
    for host in [format!("127.0.0.1:{port}"), format!("localhost:{port}"), "proxy.example".into()] {
        assert_eq!(viewer.get("/state.json", &host).0, 200, "{host}");
    }
    assert_eq!(viewer.get("/state.json", &format!("evil.example:{port}")).0, 403);
}

#[test]
fn the_state_forgets_a_scene_error_once_the_scene_is_fixed_with_no_tab_open() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "s.nff", format!("{CAM}s 0 0 0 1\n"));
    let viewer = Viewer::start(&[&scene]);
    let host = format!("127.0.0.1:{}", viewer.port);
    let error_is = |want: bool| {
        // The watcher reads the file once writes stop; a bounded wait for it.
        for _ in 0..200 {
            let (_, body) = viewer.get("/state.json", &host);
            let state: serde_json::Value = serde_json::from_str(&body).unwrap_or_default();
            if state["scene_error"].is_string() == want && state["type"] == "state" {
                return true;
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        false
    };
    assert!(error_is(false));
    std::fs::write(&scene, format!("{CAM}s 0 0 0\n")).unwrap();
    assert!(error_is(true), "the broken scene's error shows");
    std::fs::write(&scene, format!("{CAM}s 0 0 0 1\n")).unwrap();
    assert!(error_is(false), "the fixed scene's error is gone");
}
