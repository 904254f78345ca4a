//! What the end-to-end tests share: the binaries, scratch directories, ports, child processes
//! killed when dropped, a coordinator and workers, and HTTP from the test.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

/// `hemoflux-worker`, from its own package, built beside `hemoflux` (`cargo test --workspace` builds
/// it: the worker package's own tests need it).
pub fn worker_bin() -> PathBuf {
    let worker =
        hemoflux_bin().with_file_name(format!("hemoflux-worker{}", std::env::consts::EXE_SUFFIX));
    assert!(
        worker.is_file(),
        "{} is not built: run the tests with `cargo test --workspace`, or build it first with \
         `cargo build -p hemoflux-worker`",
        worker.display()
    );
    worker
}

pub fn hemoflux_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_hemoflux"))
}

pub fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("service")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A child process killed (SIGKILL) when dropped.
pub struct Proc(pub Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Proc {
    pub fn kill9(&mut self) {
        self.0.kill().unwrap();
        self.0.wait().unwrap();
    }
}

/// A coordinator on `db` at `port` (0: any), without a token unless `extra` gives one.
pub fn coordinator(db: &Path, port: u16, extra: &[&str]) -> (Proc, String) {
    let open: &[&str] = if extra.contains(&"--token") {
        &[]
    } else {
        &["--insecure-no-token"]
    };
    let (child, url) = serve(db, port, &[open, extra].concat(), Stdio::null());
    (Proc(child), url)
}

/// `hemoflux serve` on `db` at `port` with `args` and `stderr`, and the URL its first line gives.
pub fn serve(db: &Path, port: u16, args: &[&str], stderr: Stdio) -> (Child, String) {
    let mut child = Command::new(hemoflux_bin())
        .args([
            "serve",
            "--db",
            db.to_str().unwrap(),
            "--bind",
            &format!("127.0.0.1:{port}"),
        ])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(stderr)
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .trim()
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("coordinator said {line:?}"))
        .to_string();
    (child, url)
}

pub fn worker(url: &str, name: &str, extra: &[&str]) -> Proc {
    Proc(
        Command::new(worker_bin())
            .args(["--server", url, "--name", name])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    )
}

/// Milliseconds since the epoch, as a worker reports its times.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

pub fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
}

pub async fn post(url: &str, path: &str, body: &Value) -> (u16, Value) {
    let r = reqwest::Client::new()
        .post(format!("{url}{path}"))
        .json(body)
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

pub async fn get(url: &str, path: &str) -> Value {
    reqwest::get(format!("{url}{path}"))
        .await
        .unwrap()
        .json()
        .await
        .unwrap()
}

pub async fn metric(url: &str, name: &str) -> f64 {
    let text = reqwest::get(format!("{url}/metrics"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    text.lines()
        .find_map(|l| l.strip_prefix(name).and_then(|v| v.trim().parse().ok()))
        .unwrap_or_else(|| panic!("{name} not in {text}"))
}

/// Polls the sweep until `done` holds or the deadline passes.
pub async fn wait_for(url: &str, sweep: i64, secs: f64, done: impl Fn(&Value) -> bool) -> Value {
    let deadline = Instant::now() + Duration::from_secs_f64(secs);
    loop {
        if let Ok(r) = reqwest::get(format!("{url}/v1/sweeps/{sweep}")).await {
            if let Ok(v) = r.json::<Value>().await {
                if done(&v) {
                    return v;
                }
            }
        }
        assert!(
            Instant::now() < deadline,
            "sweep {sweep} did not get there in {secs} s"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}
